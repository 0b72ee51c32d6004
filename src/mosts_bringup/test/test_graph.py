"""mosts_bringup.graph: the launch arguments and the node list both front ends use."""
from mosts_bringup import graph
import pytest


def _names(args):
    return [spec.name for spec, _ in graph.nodes_for(graph.resolve(args))]


def test_sim_and_hardware_are_one_switch():
    sim, hw = _names({}), _names({'hardware': 'true'})
    assert 'plant' in sim and 'driver' not in sim
    assert 'driver' in hw and 'plant' not in hw
    assert set(sim) - {'plant'} == set(hw) - {'driver'}


def test_sim_time_only_with_the_plant():
    a = graph.resolve({'use_sim_time': 'true'})
    ov = {s.name: o for s, o in graph.nodes_for(a)}
    assert ov['plant']['publish_clock'] is True and ov['plant']['use_sim_time'] is False
    assert ov['shift_controller']['use_sim_time'] is True
    hw = {s.name: o for s, o in graph.nodes_for(graph.resolve(
        {'use_sim_time': 'true', 'hardware': 'true'}))}
    assert hw['shift_controller']['use_sim_time'] is False     # no /clock on hardware


def test_overrides_carry_the_arguments():
    a = graph.resolve({'rate': '500', 'real_time_factor': '2', 'port': '/dev/x',
                       'hardware': 'true', 'record': 'true', 'bag': 'b'})
    ov = {s.name: o for s, o in graph.nodes_for(a)}
    assert ov['shift_controller']['rate'] == 500.0
    assert ov['driver']['port'] == '/dev/x' and ov['driver']['autostart'] is True
    assert ov['recorder']['output'] == 'b'


@pytest.mark.parametrize('given,why', [
    ({'no_such_arg': '1'}, 'unknown launch argument'),
    ({'hardware': 'maybe'}, 'must be one of'),
    ({'namespace': 'robot/1x'}, 'not a valid name'),
    ({'namespace': 'a//b'}, 'not a valid name'),
    ({'namespace': 'a/'}, 'must not end'),
    ({'rate': 'fast'}, 'is not a number'),
    ({'rate': '1e9'}, 'outside'),
])
def test_bad_arguments_are_refused_with_a_reason(given, why):
    with pytest.raises(graph.GraphError, match=why):
        graph.nodes_for(graph.resolve(given))


def test_namespace_is_absolute_and_the_overrides_go_under_the_full_name():
    a = graph.resolve({'namespace': 'robot1'})
    assert a['namespace'] == '/robot1'
    spec = next(s for s in graph.NODES if s.name == 'plant')
    doc = graph.override_document(a['namespace'], spec, {'x': 1})
    assert list(doc) == ['/robot1/plant']
    argv = graph.launch_ros_argv(spec, a['namespace'], ['m.yaml', 'p.yaml'], 'o.yaml')
    assert argv[:5] == ['--ros-args', '-r', '__node:=plant', '-r', '__ns:=/robot1']
    assert argv[5:] == ['--params-file', 'm.yaml', '--params-file', 'p.yaml',
                        '--params-file', 'o.yaml']


def _processes(args):
    return {p.name: p for p in graph.processes_for(graph.resolve(args))}


def test_on_hardware_the_driver_hosts_the_shift_controller_in_one_process():
    hw = _processes({'hardware': 'true', 'namespace': 'robot1', 'rate': '500'})
    host = hw['control_host']
    assert [s.name for s, _ in host.nodes] == ['shift_controller', 'driver']
    assert 'driver' not in hw and 'shift_controller' not in hw
    assert host.host and (host.package, host.executable) == ('mosts_bringup', 'control_host')
    assert host.order == 3                  # stops with the controller, before the driver's
    # as any process: the namespace, but no __node remap (it would rename both nodes)
    files = graph.Files(share=lambda p: f'/share/{p}', hardware=True)
    argv = host.argv('/robot1', files, 'o.yaml')
    assert argv[:3] == ['--ros-args', '-r', '__ns:=/robot1']
    assert not any(a.startswith('__node') for a in argv)
    # the files of both nodes, each once, the node's own after the physical parameters
    assert host.params_files(files) == [
        '/share/scvt_core/config/mosts.yaml',
        '/share/mosts_bringup/config/shift_controller.yaml',
        '/share/mosts_bringup/config/shift_controller.hardware.yaml',
        '/share/mosts_bringup/config/driver.yaml']
    assert argv[-2:] == ['--params-file', 'o.yaml']
    # each node's overrides under its own full name, the last section of its files
    doc = host.override_document('/robot1', {'driver': {'baudrate': 1}})
    assert doc == {
        '/robot1/shift_controller': {'ros__parameters': {'use_sim_time': False, 'rate': 500.0}},
        '/robot1/driver': {'ros__parameters': {'port': '/dev/ttyACM0', 'autostart': True,
                                               'publish_tf': True, 'baudrate': 1}}}


def test_the_plant_hosts_the_shift_controller_in_the_simulation():
    sim = _processes({'use_sim_time': 'true'})
    host = sim['sim_control_host']
    assert [s.name for s, _ in host.nodes] == ['shift_controller', 'plant']
    assert 'plant' not in sim and 'shift_controller' not in sim
    doc = host.override_document('/')
    assert doc['/plant']['ros__parameters']['use_sim_time'] is False
    assert doc['/plant']['ros__parameters']['publish_clock'] is True
    assert doc['/shift_controller']['ros__parameters']['use_sim_time'] is True


def test_compose_false_runs_one_node_per_process():
    for given in ({'hardware': 'true', 'compose': 'false'}, {'compose': 'false'}):
        procs = _processes(given)
        assert all(not p.host and [s.name for s, _ in p.nodes] == [p.name]
                   for p in procs.values()), given
        assert set(procs) == set(_names(given)), given
