"""The architecture, checked on the sources (docs/architecture.md draws it).

- Dependencies run one way: scvt_msgs <- scvt_core (pure: no ROS) <- scvt_ros (the
  node layer) <- the role packages (scvt_control, mosts_driver, mosts_sim,
  mosts_analysis) <- mosts_bringup; mosts_testing (test-only) may use any of them and
  no production package uses it.
- rclpy is imported by node modules only: a package's ``nodes/`` modules, and the node
  layer scvt_ros (and the test-only mosts_testing).
- No package imports another package's node modules (``<pkg>.nodes``): what two
  packages share lives in the core or the node layer. The one exception is a
  composition, a process that hosts other packages' nodes (``COMPOSITIONS``).
- Every ``exec_depend`` of a package.xml matches an import of the package, and every
  import outside the standard library is declared: what rosdep installs is what runs.
- The licence is Apache-2.0: the LICENSE file and every package.xml.
"""
from __future__ import annotations

import ast
import os
import sys

import pytest
from catkin_pkg.package import parse_package

ROOT = os.path.normpath(os.path.join(os.path.dirname(__file__), '..'))
PY_PACKAGES = ['scvt_core', 'scvt_ros', 'scvt_control', 'mosts_driver', 'mosts_sim',
               'mosts_analysis', 'mosts_bringup', 'mosts_testing']
WORKSPACE = set(PY_PACKAGES) | {'scvt_msgs'}

# the workspace packages each package may import
ALLOWED = {
    'scvt_core': set(),
    'scvt_ros': {'scvt_core', 'scvt_msgs'},
    'scvt_control': {'scvt_core', 'scvt_ros', 'scvt_msgs'},
    'mosts_driver': {'scvt_core', 'scvt_ros', 'scvt_msgs'},
    'mosts_sim': {'scvt_core', 'scvt_ros', 'scvt_msgs', 'mosts_driver'},
    'mosts_analysis': {'scvt_core', 'scvt_ros', 'scvt_msgs', 'mosts_sim'},
    'mosts_bringup': {'scvt_core', 'scvt_ros', 'scvt_msgs', 'scvt_control', 'mosts_driver',
                      'mosts_sim', 'mosts_analysis'},
    'mosts_testing': WORKSPACE - {'mosts_testing'},
}
# the modules of mosts_bringup that host the nodes of other packages in one process
COMPOSITIONS = {os.path.join('nodes', 'control_host.py')}
# the node-layer packages (rclpy anywhere in them)
NODE_LAYER = {'scvt_ros', 'mosts_testing'}

# Python module -> rosdep key, for the imports that are not ROS packages of the same name
ROSDEP = {'numpy': 'python3-numpy', 'scipy': 'python3-scipy', 'yaml': 'python3-yaml',
          'serial': 'python3-serial', 'cobs': 'python3-cobs',
          'matplotlib': 'python3-matplotlib', 'rosbags': 'python3-rosbags-pip',
          'zstandard': 'python3-zstandard', 'pytest': 'python3-pytest',
          'dask': 'python3-dask', 'distributed': 'python3-distributed',
          # the decompressors of rosbags' storage formats, installed with it
          'backports': 'python3-rosbags-pip', 'lz4': 'python3-rosbags-pip'}
# imported by the interface packages' generated code, not declared by their users
IMPLICIT = {'rosidl_runtime_py', 'builtin_interfaces'}


def _sources(pkg: str):
    base = os.path.join(ROOT, 'src', pkg, pkg)
    for dirpath, _, files in os.walk(base):
        for f in sorted(files):
            if f.endswith('.py'):
                path = os.path.join(dirpath, f)
                yield os.path.relpath(path, base), path
    launch = os.path.join(ROOT, 'src', pkg, 'launch')
    if os.path.isdir(launch):
        for f in sorted(os.listdir(launch)):
            if f.endswith('.py'):
                yield os.path.join('launch', f), os.path.join(launch, f)


def _imports(path: str) -> list[str]:
    """The modules a file imports (absolute imports only; relative ones stay inside)."""
    tree = ast.parse(open(path, encoding='utf-8').read(), path)
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append(node.module)
    return out


def _top(module: str) -> str:
    return module.split('.')[0]


@pytest.mark.parametrize('pkg', PY_PACKAGES)
def test_dependencies_run_one_way(pkg):
    bad = [(rel, m) for rel, path in _sources(pkg) for m in _imports(path)
           if _top(m) in WORKSPACE and _top(m) != pkg and _top(m) not in ALLOWED[pkg]]
    assert not bad, f'{pkg} imports packages it must not depend on: {bad}'


@pytest.mark.parametrize('pkg', PY_PACKAGES)
def test_rclpy_only_in_node_modules(pkg):
    if pkg in NODE_LAYER:
        return
    bad = [rel for rel, path in _sources(pkg)
           if rel.split(os.sep)[0] not in ('nodes', 'launch')
           and any(_top(m) in ('rclpy', 'launch', 'launch_ros') for m in _imports(path))]
    assert not bad, f'{pkg}: rclpy imported outside its nodes/ modules: {bad}'


@pytest.mark.parametrize('pkg', PY_PACKAGES)
def test_no_package_imports_another_packages_nodes(pkg):
    bad = [(rel, m) for rel, path in _sources(pkg) for m in _imports(path)
           if _top(m) in WORKSPACE and _top(m) != pkg and '.nodes' in m
           and pkg != 'mosts_testing'
           and not (pkg == 'mosts_bringup' and rel in COMPOSITIONS)]
    assert not bad, f'{pkg} imports node modules of another package: {bad}'


def test_production_code_does_not_import_the_test_package():
    for pkg in set(PY_PACKAGES) - {'mosts_testing'}:
        bad = [rel for rel, path in _sources(pkg)
               if any(_top(m) == 'mosts_testing' for m in _imports(path))]
        assert not bad, f'{pkg} imports mosts_testing: {bad}'


def _declared(pkg: str) -> set[str]:
    p = parse_package(os.path.join(ROOT, 'src', pkg))
    return {d.name for d in p.exec_depends}


def _run_time(pkg: str) -> set[str]:
    """What a package needs without importing it: the recorder loads the message type of
    every recorded topic by name; the bringup runs the graph's executables; the test package
    runs the linters."""
    if pkg == 'mosts_analysis':
        from scvt_core import interfaces
        return {t.type.split('/')[0] for t in interfaces.TOPICS if t.recorded}
    if pkg == 'mosts_bringup':
        from mosts_bringup import graph
        return {spec.package for spec in graph.NODES}
    if pkg == 'mosts_testing':          # mosts_testing.style runs the linters by module name
        return {'ament_flake8', 'ament_pep257'}
    return set()


def _needed(pkg: str) -> set[str]:
    std = set(sys.stdlib_module_names)
    need = _run_time(pkg)
    for _, path in _sources(pkg):
        for m in _imports(path):
            top = _top(m)
            if top in std or top == pkg or top in IMPLICIT:
                continue
            need.add(ROSDEP.get(top, top))
    return need


@pytest.mark.parametrize('pkg', PY_PACKAGES)
def test_exec_depends_match_the_imports(pkg):
    declared, needed = _declared(pkg), _needed(pkg)
    assert not needed - declared, f'{pkg}: imported but not an exec_depend: {needed - declared}'
    assert not declared - needed, f'{pkg}: exec_depend never imported: {declared - needed}'


def test_the_licence_is_apache_2():
    text = open(os.path.join(ROOT, 'LICENSE'), encoding='utf-8').read()
    assert 'Apache License' in text and 'Version 2.0, January 2004' in text
    for pkg in sorted(WORKSPACE):
        p = parse_package(os.path.join(ROOT, 'src', pkg))
        assert [str(lic) for lic in p.licenses] == ['Apache-2.0'], pkg
