"""config/driver.yaml and the node's declared defaults agree (one set of values)."""
import os

import pytest
import yaml

from mosts_driver.conversion import Calibration, Geometry

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.realpath(__file__)), '..', '..',
                                     '..'))


def _section(name, node):
    with open(os.path.join(ROOT, 'config', name)) as fh:
        return yaml.safe_load(fh)[node]['ros__parameters']


def test_calibration_defaults_equal_driver_yaml():
    cal = _section('driver.yaml', 'driver')['calibration']
    assert Calibration(**cal) == Calibration()


def test_node_defaults_equal_driver_yaml():
    pytest.importorskip('rclpy')
    from mosts_driver.nodes.driver import LINK_PARAMETERS
    sec = _section('driver.yaml', 'driver')
    for name, (default, _, _) in LINK_PARAMETERS.items():
        assert sec[name] == default, name
    assert set(sec) - {'calibration'} == set(LINK_PARAMETERS)


def test_geometry_defaults_equal_mosts_yaml():
    with open(os.path.join(ROOT, 'config', 'mosts.yaml')) as fh:
        p = yaml.safe_load(fh)['/**']['ros__parameters']
    flat = {f'{g}.{k}': v for g, d in p.items() if isinstance(d, dict) for k, v in d.items()}
    assert Geometry.from_flat(flat) == Geometry()
    from mosts_driver.nodes.driver import PHYSICAL_PARAMETERS
    for name, (default, _) in PHYSICAL_PARAMETERS.items():
        assert flat[name] == default, name
