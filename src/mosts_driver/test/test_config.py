"""config/driver.yaml and the node's declared defaults agree (one set of values)."""
import os

from mosts_driver import settings
from mosts_driver.conversion import Calibration
import pytest
import yaml

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.realpath(__file__)), '..', '..',
                                     '..'))
# declared, valued by the graph contract (scvt_core.interfaces), so not in driver.yaml
CONTRACT_DEFAULTS = {'slow_rate', 'base_frame_id', 'odom_frame_id'}


def _section(name, node):
    with open(os.path.join(ROOT, 'config', name)) as fh:
        return yaml.safe_load(fh)[node]['ros__parameters']


def test_calibration_defaults_equal_driver_yaml():
    cal = _section('driver.yaml', 'driver')['calibration']
    assert Calibration(**cal) == Calibration()
    assert {'calibration.' + k for k in cal} == set(settings.CALIBRATION_PARAMETERS)


def test_node_defaults_equal_driver_yaml():
    sec = _section('driver.yaml', 'driver')
    for name, (default, _, _) in settings.NODE_PARAMETERS.items():
        if name not in CONTRACT_DEFAULTS:
            assert sec[name] == default, name
    assert set(sec) - {'calibration'} == set(settings.NODE_PARAMETERS) - CONTRACT_DEFAULTS


def test_the_defaults_pass_their_own_checks_and_refusals_name_the_parameter():
    from scvt_core.params import flatten, load_parameters
    values = {k: spec[0] for k, spec in {**settings.NODE_PARAMETERS,
                                         **settings.CALIBRATION_PARAMETERS}.items()}
    values.update(flatten(load_parameters()))
    assert settings.check(values) is None
    for change, word in (({'reconnect_backoff_min': 2.0}, 'reconnect_backoff_min'),
                         ({'autostart_retry_min': 9.0}, 'autostart_retry_min'),
                         ({'port': ' '}, 'port'),
                         ({'calibration.left_sign': 0.5}, 'left_sign'),
                         ({'vehicle.wheel_radius': -1.0}, 'vehicle.wheel_radius'),
                         ({'velocity_damping': 0.0}, 'velocity_damping')):
        assert word in settings.check({**values, **change}), change


def test_node_module_declares_the_settings_tables():
    pytest.importorskip('rclpy')
    from mosts_driver.nodes import driver
    from scvt_core import interfaces
    assert set(driver.NODE_PARAMETERS) == set(settings.NODE_PARAMETERS)
    assert driver.NODE_PARAMETERS['slow_rate'].default == interfaces.SLOW_RATE
    assert driver.NODE_PARAMETERS['base_frame_id'].default == interfaces.BASE_FRAME
