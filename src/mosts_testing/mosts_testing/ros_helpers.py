"""
rclpy helpers of the process-level node tests.

A probe node spun by the test's own thread, action goals, parameters, the graph's node names,
and test-only node modules run as processes.

Everything of a probe runs on the thread that calls it: it spins its executor only
while it waits (:meth:`Probe.wait`, :meth:`Probe.spin_for`). rclpy 7.1.6's
``ActionClient.send_goal_async`` sends the request before it registers the response's
future, so a goal sent from one thread while another spins the client's node can lose
its response; with one thread that cannot happen.
"""
from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
import uuid

from action_msgs.msg import GoalStatus
from mosts_bringup.process import NodeProcess, ros_env
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
import rclpy
from rclpy.executors import SingleThreadedExecutor

from . import call_service

__all__ = ['Probe', 'probe_fixture', 'node_fixture', 'ModuleProcess', 'log_of', 'stamp_of',
           'current', 'parameter_value', 'stop_cleanly', 'fatal_lines', 'PROCESS_STARTUP',
           'SIM_TIME_LIMIT']

# how long a node process may take to start on a loaded machine (imports, discovery) [s]
PROCESS_STARTUP = 40.0


def log_of(proc) -> str:
    """Everything a NodeProcess wrote so far (also after it stopped)."""
    return proc.output()


def stop_cleanly(*procs) -> None:
    """
    Stop every process (Ctrl-C, escalating), then assert that each exited 0.

    Each must also have exited without a traceback.
    """
    codes = []
    for p in procs:
        try:
            codes.append(p.stop())
        except Exception as exc:  # noqa: BLE001 - the others must be stopped too
            codes.append(exc)
    for p, rc in zip(procs, codes):
        out = p.output()
        assert rc == 0, f'{p.name} exited {rc}:\n{out}'
        assert 'Traceback' not in out, f'{p.name}:\n{out}'


def fatal_lines(proc) -> list:
    """
    Wait for a node process refused at start-up; return its FATAL log lines.

    The process must exit by itself with code 1 and no traceback.
    """
    try:
        proc.proc.wait(PROCESS_STARTUP)
    finally:
        rc = proc.stop()
    out = proc.output()
    assert rc == 1, out
    assert 'Traceback' not in out, out
    return [line for line in out.splitlines() if 'FATAL' in line]


def stamp_of(msg) -> float:
    """Return a message's header stamp [s]."""
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


# stamps below this are simulated time (seconds since a simulation started), not the
# machine's clock [s]
SIM_TIME_LIMIT = 1.0e6


def current(msg, since: float) -> bool:
    """
    Return whether a message is of the test that began at ``since`` (the machine's clock, [s]).

    It is when stamped since then, or on a simulated clock. A process of an earlier test can
    have its last messages delivered late on a loaded machine, and its entries linger in the
    graph for a while; the tests go by stamps and namespaces, not by arrival.
    """
    t = stamp_of(msg)
    return t >= since or t < SIM_TIME_LIMIT


def parameter_value(value) -> ParameterValue:
    """Return the ParameterValue of a Python bool, int, float or str."""
    if isinstance(value, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
    if isinstance(value, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
    if isinstance(value, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=str(value))


class Probe:
    """The test's node with its own single-threaded executor, spun while it waits."""

    def __init__(self, name: str):
        self.node = rclpy.create_node(name)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._param_clients = {}

    @classmethod
    @contextlib.contextmanager
    def running(cls, *args, **kwargs):
        """Initialise rclpy and yield one probe of this class; close both after."""
        rclpy.init()
        probe = cls(*args, **kwargs)
        try:
            yield probe
        finally:
            probe.close()
            rclpy.try_shutdown()

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return
            self.executor.spin_once(timeout_sec=min(0.02, left))

    def wait(self, pred, timeout: float) -> bool:
        """Spin until ``pred()`` is true (True) or ``timeout`` s passed (its last answer)."""
        deadline = time.monotonic() + timeout
        while not pred():
            if time.monotonic() >= deadline:
                return bool(pred())
            self.executor.spin_once(timeout_sec=0.02)
        return True

    def call(self, client, request, timeout: float = 30.0):
        """Return the response to an idempotent service request (mosts_testing.call_service)."""
        return call_service(client, request, self.wait, timeout)

    def set_parameters(self, node_name: str, values: dict, timeout: float = 30.0) -> list:
        """
        Set ``values`` ({name: value}) on ``node_name`` in one SetParameters request.

        ``node_name`` as this probe resolves it. Return the SetParametersResults.
        """
        client = self._param_clients.get(node_name)
        if client is None:
            client = self.node.create_client(SetParameters, f'{node_name}/set_parameters')
            self._param_clients[node_name] = client
        req = SetParameters.Request(parameters=[
            Parameter(name=k, value=parameter_value(v)) for k, v in values.items()])
        return list(self.call(client, req, timeout).results)

    def set_parameter(self, node_name: str, name: str, value, timeout: float = 30.0):
        """Set one parameter; return its SetParametersResult."""
        return self.set_parameters(node_name, {name: value}, timeout)[0]

    def node_names(self) -> list:
        """(name, namespace) of every node of the graph this probe sees (itself too)."""
        return list(self.node.get_node_names_and_namespaces())

    def nodes_named(self, name: str, namespace: str, timeout: float = 10.0,
                    settle: float = 1.0) -> list:
        """
        Return the graph's nodes ``name`` in ``namespace``.

        The answer comes once one is seen and the graph stayed ``settle`` s more.
        """
        def found():
            return [(n, ns) for n, ns in self.node_names() if (n, ns) == (name, namespace)]
        self.wait(found, timeout)
        self.spin_for(settle)
        return found()

    # -- actions ---------------------------------------------------------------------
    def send_goal(self, client, goal, timeout: float = 30.0, feedback_callback=None,
                  settle: float = 0.5):
        """
        Send ``goal`` by ``client``; return its goal handle (accepted or not).

        The server (rmw_fastrtps) drops a response when the client's response reader
        has not matched yet, and ``wait_for_server`` only says that the client has seen
        the server: after it, the probe spins ``settle`` s before it sends. A goal is
        not idempotent and is sent once.
        """
        assert self.wait(client.server_is_ready, timeout), \
            f'action server not available in {timeout} s'
        self.spin_for(settle)
        goal_id = _uuid()
        fut = client.send_goal_async(goal, feedback_callback=feedback_callback,
                                     goal_uuid=goal_id)
        assert self.wait(fut.done, timeout), f'no goal response in {timeout} s'
        return fut.result()

    def result(self, goal_handle, timeout: float):
        """Return the result response (``.status``, ``.result``) of an accepted goal."""
        fut = goal_handle.get_result_async()
        assert self.wait(fut.done, timeout), f'no result in {timeout} s'
        return fut.result()

    def interrupt_goal(self, proc, goal_handle, timeout: float = 30.0) -> float:
        """
        Send SIGINT (Ctrl-C) to ``proc`` while ``goal_handle``'s goal runs.

        The goal must end ABORTED with 'shutting down'. Return the steady time of the signal.
        """
        result = goal_handle.get_result_async()
        t_sig = time.monotonic()
        proc.signal(signal.SIGINT)
        assert self.wait(result.done, timeout), ('no result after Ctrl-C', proc.output())
        assert result.result().status == GoalStatus.STATUS_ABORTED, result.result()
        assert result.result().result.message == 'shutting down', result.result().result
        return t_sig

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def probe_fixture(cls, *args):
    """Return a module-scoped fixture ``probe``: one ``cls(*args)`` for the module's tests."""
    @pytest.fixture(scope='module', name='probe')
    def _probe():
        with cls.running(*args) as probe:
            yield probe
    return _probe


def node_fixture(node_name: str, name: str = 'node'):
    """Return a module-scoped fixture ``name``: rclpy initialised and one bare node."""
    @pytest.fixture(scope='module', name=name)
    def _node():
        rclpy.init()
        node = rclpy.create_node(node_name)
        try:
            yield node
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
    return _node


def _uuid():
    from unique_identifier_msgs.msg import UUID
    return UUID(uuid=list(uuid.uuid4().bytes))


class ModuleProcess(NodeProcess):
    """
    A test-only Python module run as ``python -m <module> <args>`` in its own process.

    It runs with the graph's environment, as :class:`NodeProcess` runs an executable (the same
    output, signal and stop methods).
    """

    def __init__(self, module: str, args=(), domain_id: int | None = None,
                 env: dict | None = None, log_dir: str | None = None,
                 name: str | None = None):
        import tempfile
        self.package, self.executable = 'python', module
        self.name = name or module.rsplit('.', 1)[-1]
        self.log_dir = log_dir or tempfile.mkdtemp(prefix='mosts-test-')
        self.log_path = os.path.join(self.log_dir, f'{self.name}.log')
        self._log = open(self.log_path, 'wb')
        full_env = ros_env(domain_id if domain_id is not None else 0, env)
        self.proc = subprocess.Popen([sys.executable, '-m', module, *args], stdout=self._log,
                                     stderr=subprocess.STDOUT, env=full_env,
                                     start_new_session=True)
