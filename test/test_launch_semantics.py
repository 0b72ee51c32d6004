"""What ``ros2 launch mosts_bringup mosts.launch.py`` gives each node, checked on the
running nodes.

launch_ros is not installable here, so the graph is started as launch_ros starts it:
mosts_bringup.launcher builds each node's argv from the same description the launch
file uses (mosts_bringup.graph: name and namespace remaps, the physical parameters, the
node's own file, the launch arguments' overrides under the node's full name, last). The
test then asks the nodes over rcl_interfaces what they got:

- a launch argument wins over the node's own file (``rate:=500`` over
  shift_controller.yaml's 250; ``use_sim_time:=true`` turns on the plant's
  ``publish_clock`` over plant.yaml's false, and sim time in every other node);
- the node's file wins over the physical parameters' defaults, and the physical
  parameters reach every node that takes them;
- ``namespace:=robot1`` moves every node, topic and service under /robot1, and each
  role is exactly one node in the graph (no helper nodes, no duplicate names);
- on hardware the driver and the shift controller share the control_host process, and
  each keeps its name and gets its own sections (the controller its hardware file).
"""
from __future__ import annotations

import time

import pytest
import rclpy
from rcl_interfaces.srv import GetParameters
from rclpy.parameter import parameter_value_to_python

from mosts_bringup.launcher import Graph, GraphOptions

NAMESPACE = '/robot1'
ROLES = ('plant', 'shift_controller', 'pivot_sequencer', 'variator_planner')


def _launch(opts: GraphOptions):
    graph = Graph(opts)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=graph.domain_id)
    node = rclpy.create_node('launch_semantics_probe', context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        graph.start()
        yield graph, node, executor
    finally:
        codes = graph.stop()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
        assert all(c in (0, None) for c in codes.values()), (codes, graph.logs())


@pytest.fixture(scope='module')
def launched(tmp_path_factory):
    yield from _launch(GraphOptions(hardware='sim', namespace=NAMESPACE, use_sim_time=True,
                                    rate=500.0, record=False,
                                    log_dir=str(tmp_path_factory.mktemp('launch'))))


@pytest.fixture(scope='module')
def launched_hardware(tmp_path_factory):
    """The hardware graph (driver on the MCU emulator): driver and controller in one process."""
    yield from _launch(GraphOptions(hardware='hil', namespace=NAMESPACE, rate=500.0,
                                    record=False,
                                    log_dir=str(tmp_path_factory.mktemp('launch_hw'))))


def _wait(executor, condition, timeout: float):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
        value = condition()
        if value:
            return value
    return condition()


def _parameters(launched, node_name: str, names: list) -> dict:
    graph, node, executor = launched
    client = node.create_client(GetParameters, f'{NAMESPACE}/{node_name}/get_parameters')
    try:
        assert _wait(executor, client.service_is_ready, 60.0), \
            f'{node_name}: no get_parameters service\n{graph.logs()}'
        for _ in range(5):          # a response can be lost while discovery settles
            future = client.call_async(GetParameters.Request(names=names))
            _wait(executor, future.done, 5.0)
            if future.done() and future.result() is not None:
                values = future.result().values
                return {n: parameter_value_to_python(v) for n, v in zip(names, values)}
        raise AssertionError(f'{node_name}: get_parameters did not answer')
    finally:
        node.destroy_client(client)


def test_each_role_is_one_node_under_the_namespace(launched):
    graph, node, executor = launched

    def roles():
        found = [(n, ns) for n, ns in node.get_node_names_and_namespaces()
                 if n != node.get_name()]
        return found if all((r, NAMESPACE) in found for r in ROLES) else None
    found = _wait(executor, roles, 60.0)
    assert found, f'not every node came up: {node.get_node_names_and_namespaces()}'
    # the namespace holds the roles and nothing else, each once; nowhere else is a node
    # of a role's name or a hidden helper (another test's client may linger in the
    # domain until its discovery lease ends: it is neither)
    assert sorted(x for x in found if x[1] == NAMESPACE) == \
        sorted((r, NAMESPACE) for r in ROLES), found
    strays = [(n, ns) for n, ns in found if ns != NAMESPACE
              and (n.startswith('_') or any(n.startswith(r) for r in ROLES))]
    assert not strays, found


def test_a_launch_argument_wins_over_the_nodes_own_file(launched):
    assert _parameters(launched, 'shift_controller', ['rate'])['rate'] == 500.0
    plant = _parameters(launched, 'plant', ['publish_clock', 'use_sim_time', 'tick_period'])
    assert plant == {'publish_clock': True, 'use_sim_time': False, 'tick_period': 0.004}
    for name in ('shift_controller', 'pivot_sequencer', 'variator_planner'):
        assert _parameters(launched, name, ['use_sim_time'])['use_sim_time'] is True, name


def test_the_nodes_file_and_the_physical_parameters_reach_the_node(launched):
    ctl = _parameters(launched, 'shift_controller',
                      ['k1', 'integral_gain', 'scvt.normal_force', 'scvt.shifting_force_max'])
    assert ctl == {'k1': 100.0, 'integral_gain': 100.0, 'scvt.normal_force': 981.0,
                   'scvt.shifting_force_max': 5.0}
    seq = _parameters(launched, 'pivot_sequencer', ['stopped_speed', 'pivot.current_limit'])
    assert seq == {'stopped_speed': 1.0, 'pivot.current_limit': 1.5}


def test_topics_and_services_follow_the_namespace(launched):
    graph, node, executor = launched
    want = {f'{NAMESPACE}/scvt/state', f'{NAMESPACE}/scvt/shift_command',
            f'{NAMESPACE}/odom', f'{NAMESPACE}/shift_controller/status', '/clock', '/tf'}

    def topics():
        names = {n for n, _ in node.get_topic_names_and_types()}
        return names if want <= names else None
    names = _wait(executor, topics, 30.0)
    assert names, f'missing {want - {n for n, _ in node.get_topic_names_and_types()}}'
    assert not any(n.startswith('/scvt/') or n == '/odom' for n in names), sorted(names)
    services = {n for n, _ in node.get_service_names_and_types()}
    assert f'{NAMESPACE}/plant/set_state' in services
    assert f'{NAMESPACE}/shift_controller/hold' in services


def test_the_hosted_nodes_keep_their_names_and_their_own_parameters(launched_hardware):
    graph, node, executor = launched_hardware
    assert 'control_host' in graph.procs and 'driver' not in graph.procs
    roles = ('driver', 'shift_controller', 'pivot_sequencer', 'variator_planner')

    def found():
        names = [(n, ns) for n, ns in node.get_node_names_and_namespaces()
                 if ns == NAMESPACE]
        return names if all((r, NAMESPACE) in names for r in roles) else None
    names = _wait(executor, found, 60.0)
    assert names and sorted(names) == sorted((r, NAMESPACE) for r in roles), \
        node.get_node_names_and_namespaces()
    # the launch argument over both files, the hardware file over the node's own file
    ctl = _parameters(launched_hardware, 'shift_controller',
                      ['rate', 'k1', 'state_timeout', 'scvt.normal_force', 'use_sim_time'])
    assert ctl == {'rate': 500.0, 'k1': 400.0, 'state_timeout': 0.015,
                   'scvt.normal_force': 981.0, 'use_sim_time': False}
    drv = _parameters(launched_hardware, 'driver', ['port', 'autostart', 'scvt.normal_force'])
    assert drv == {'port': graph.arguments()['port'], 'autostart': True,
                   'scvt.normal_force': 981.0}
