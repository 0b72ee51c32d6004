"""The workspace follows the ament conventions `ros2 run` and `colcon` rely on.

`ros2 run <pkg> <exe>` finds the package prefix through the ament index and runs
<prefix>/lib/<pkg>/<exe>; we resolve it the same way (ament_index_python) and check that
every console script declared in setup.cfg is installed there, is executable, and that
its entry point imports and has a callable main.
"""
import configparser
import importlib
import os

import pytest
from ament_index_python.packages import get_package_prefix, get_package_share_directory
from catkin_pkg.package import parse_package

ROOT = os.path.normpath(os.path.join(os.path.dirname(__file__), '..'))
PY_PACKAGES = ['scvt_core', 'scvt_ros', 'scvt_control', 'mosts_driver', 'mosts_sim',
               'mosts_analysis', 'mosts_bringup', 'mosts_testing']
ALL_PACKAGES = ['scvt_msgs'] + PY_PACKAGES


def console_scripts(pkg):
    cfg = configparser.ConfigParser()
    cfg.read(os.path.join(ROOT, 'src', pkg, 'setup.cfg'))
    lines = cfg.get('options.entry_points', 'console_scripts', fallback='').splitlines()
    return [tuple(p.strip() for p in line.split('=')) for line in lines if line.strip()]


@pytest.mark.parametrize('pkg', ALL_PACKAGES)
def test_package_xml_format3_valid(pkg):
    p = parse_package(os.path.join(ROOT, 'src', pkg))
    assert p.package_format == 3
    assert p.name == pkg
    p.validate()  # raises on an invalid maintainer e-mail etc.
    build_type = [e.content for e in p.exports if e.tagname == 'build_type']
    assert build_type == (['ament_cmake'] if pkg == 'scvt_msgs' else ['ament_python'])


@pytest.mark.parametrize('pkg', PY_PACKAGES)
def test_ament_python_layout(pkg):
    d = os.path.join(ROOT, 'src', pkg)
    assert os.path.isfile(os.path.join(d, 'resource', pkg)), 'ament index marker missing'
    assert os.path.isfile(os.path.join(d, pkg, '__init__.py'))
    cfg = configparser.ConfigParser()
    cfg.read(os.path.join(d, 'setup.cfg'))
    assert cfg['develop']['script_dir'] == f'$base/lib/{pkg}'
    assert cfg['install']['install_scripts'] == f'$base/lib/{pkg}'


@pytest.mark.parametrize('pkg', ALL_PACKAGES)
def test_package_registered_in_ament_index(pkg):
    prefix = get_package_prefix(pkg)
    assert os.path.isfile(os.path.join(prefix, 'share', 'ament_index', 'resource_index',
                                       'packages', pkg))
    assert os.path.isfile(os.path.join(get_package_share_directory(pkg), 'package.xml'))


@pytest.mark.parametrize('pkg,exe,target', [
    (pkg, exe, target) for pkg in PY_PACKAGES for exe, target in console_scripts(pkg)])
def test_executable_where_ros2_run_looks(pkg, exe, target):
    path = os.path.join(get_package_prefix(pkg), 'lib', pkg, exe)
    assert os.path.isfile(path), f'ros2 run {pkg} {exe}: {path} missing'
    assert os.access(path, os.X_OK)
    module, _, func = target.partition(':')
    mod = importlib.import_module(module)
    assert callable(getattr(mod, func)), f'{target} is not callable'


def test_expected_nodes_are_declared():
    exes = {(pkg, exe) for pkg in PY_PACKAGES for exe, _ in console_scripts(pkg)}
    for want in [('scvt_control', 'shift_controller'), ('scvt_control', 'variator_planner'),
                 ('scvt_control', 'pivot_sequencer'), ('mosts_analysis', 'recorder'),
                 ('mosts_analysis', 'energy_report'), ('mosts_sim', 'plant'),
                 ('mosts_sim', 'batch_mission'), ('mosts_sim', 'mcu_emulator'),
                 ('mosts_driver', 'driver')]:
        assert want in exes


def test_config_installed_once():
    """Each file of config/ has one installer: the physical parameters and the missions
    with the core, the node configuration and the DDS profile with the bringup."""
    core = get_package_share_directory('scvt_core')
    bringup = get_package_share_directory('mosts_bringup')
    assert os.path.isfile(os.path.join(core, 'config', 'mosts.yaml'))
    assert os.path.isfile(os.path.join(core, 'config', 'missions', 'paper.yaml'))
    assert os.path.isfile(os.path.join(bringup, 'config', 'fastdds_localhost_udp.xml'))
    assert os.path.isfile(os.path.join(bringup, 'config', 'plant.yaml'))
    assert not os.path.exists(os.path.join(bringup, 'config', 'mosts.yaml'))
