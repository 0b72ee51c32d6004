"""launch/mosts.launch.py builds what mosts_bringup.graph describes.

``launch`` and ``launch_ros`` are not installable here, so the launch file runs against
stand-ins of the classes it uses that record their arguments: the declared arguments
are graph.ARGUMENTS with their defaults and choices, and the OpaqueFunction, given the
launch configurations, returns one Node (LifecycleNode for the driver) per graph
process with the name, the namespace and the parameter list [physical file, node file,
overrides] that mosts_bringup.launcher gives the same process; a host process (the
driver or the plant with the shift controller) unnamed, its overrides in a file under
each node's name. What the nodes then do with
that argv is test_launch_semantics.py.
"""
from __future__ import annotations

import importlib.util
import os
import sys
import types

import pytest
import yaml

from mosts_bringup import graph
from mosts_bringup.launcher import share

ROOT = os.path.normpath(os.path.join(os.path.dirname(__file__), '..'))
LAUNCH_FILE = os.path.join(ROOT, 'src', 'mosts_bringup', 'launch', 'mosts.launch.py')


class Recorded:
    """A launch action or substitution: its arguments, kept."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def _stub_modules() -> dict:
    names = {
        'launch': ['LaunchDescription'],
        'launch.actions': ['DeclareLaunchArgument', 'ExecuteProcess', 'OpaqueFunction',
                           'SetEnvironmentVariable', 'TimerAction'],
        'launch.conditions': ['IfCondition'],
        'launch.substitutions': ['LaunchConfiguration'],
        'launch_ros': [],
        'launch_ros.actions': ['LifecycleNode', 'Node'],
    }
    mods = {}
    for mod, classes in names.items():
        m = types.ModuleType(mod)
        for c in classes:
            setattr(m, c, type(c, (Recorded,), {}))
        mods[mod] = m
    return mods


@pytest.fixture()
def launch_file(monkeypatch):
    for name, module in _stub_modules().items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location('mosts_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _setup(launch_file, given: dict) -> list:
    ld = launch_file.generate_launch_description()
    opaque = [a for a in ld.args[0] if type(a).__name__ == 'OpaqueFunction']
    assert len(opaque) == 1
    configs = {name: a.default for name, a in graph.ARGUMENTS.items()}
    configs.update(given)
    context = types.SimpleNamespace(launch_configurations=configs)
    return opaque[0].kwargs['function'](context)


def test_every_graph_argument_is_declared_with_its_default_and_choices(launch_file):
    ld = launch_file.generate_launch_description()
    declared = {a.args[0]: a.kwargs for a in ld.args[0]
                if type(a).__name__ == 'DeclareLaunchArgument'}
    assert set(declared) == set(graph.ARGUMENTS)
    for name, arg in graph.ARGUMENTS.items():
        assert declared[name]['default_value'] == arg.default
        assert declared[name].get('choices', []) == list(arg.choices)


@pytest.mark.parametrize('given', [
    {},
    {'hardware': 'true', 'port': '/dev/ttyUSB3', 'namespace': 'robot1', 'rate': '500'},
    {'hardware': 'true', 'compose': 'false'},
    {'compose': 'false', 'namespace': 'robot1'},
    {'record': 'true', 'bag': '/tmp/b', 'use_sim_time': 'true'},
], ids=['sim', 'hardware-namespace', 'hardware-apart', 'sim-apart', 'record-sim-time'])
def test_the_nodes_are_the_graphs_with_their_parameter_files(launch_file, given):
    actions = _setup(launch_file, given)
    nodes = {a.kwargs.get('name', a.kwargs['executable']): a for a in actions
             if type(a).__name__ in ('Node', 'LifecycleNode')}
    args = graph.resolve(given)
    files = graph.Files.for_args(share, args)
    want = graph.processes_for(args)
    assert set(nodes) - {'robot_state_publisher'} == {p.name for p in want}
    for proc in want:
        n = nodes[proc.name]
        assert (n.kwargs['package'], n.kwargs['executable']) == (proc.package, proc.executable)
        assert n.kwargs['namespace'] == args['namespace']
        if proc.host:
            # unnamed, a plain Node; the overrides in a file, each node's section by name
            assert type(n).__name__ == 'Node' and 'name' not in n.kwargs
            *given_files, overrides_file = n.kwargs['parameters']
            assert given_files == proc.params_files(files)
            with open(overrides_file, encoding='utf-8') as fh:
                assert yaml.safe_load(fh) == proc.override_document(args['namespace'])
            os.unlink(overrides_file)
        else:
            spec, overrides = proc.nodes[0]
            assert type(n).__name__ == ('LifecycleNode' if spec.lifecycle else 'Node')
            # the files in the order launcher gives them, the overrides (a dict) last
            assert n.kwargs['parameters'] == [*files.of(spec), overrides], spec.name
        hardware_file = [f for f in proc.params_files(files) if f.endswith('.hardware.yaml')]
        assert hardware_file == ([os.path.join(share('mosts_bringup'), 'config',
                                               'shift_controller.hardware.yaml')]
                                 if 'shift_controller' in [s.name for s, _ in proc.nodes]
                                 and given.get('hardware') == 'true' else []), proc.name
        assert all(os.path.isfile(f) for f in proc.params_files(files)), proc.name
    if 'robot_state_publisher' in nodes:
        desc = nodes['robot_state_publisher'].kwargs['parameters'][0]['robot_description']
        assert '<robot' in desc and 'left_wheel_joint' in desc


def test_an_unknown_argument_or_a_bad_namespace_stops_the_launch(launch_file):
    with pytest.raises(graph.GraphError, match='unknown launch argument'):
        _setup(launch_file, {'rates': '500'})
    with pytest.raises(graph.GraphError, match='not a valid name'):
        _setup(launch_file, {'namespace': 'robot-1'})
