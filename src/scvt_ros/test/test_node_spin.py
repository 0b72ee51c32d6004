"""
scvt_ros.spin.run_node in a node process (mosts_testing.spin_test_node).

SIGINT and SIGTERM end the node with exit code 0; a goal that safe_stop() ends gets its
result to the client before the node is destroyed; a fatal ValueError at construction is
one FATAL line and exit code 1; the node spins rclpy's EventsExecutor without a busy loop
while a goal coroutine awaits; a signal that reaches Python only between two spins (no
callback ran after it) still ends the goal and sends its result.
"""
import os
import signal
import time

from mosts_testing import free_domain_id
import pytest

DOMAIN = free_domain_id()

rclpy = pytest.importorskip('rclpy')
# the imports after the guard are a sorted block of their own (I100 compares across the guard)
from action_msgs.msg import GoalStatus  # noqa: E402, I100
from mosts_testing.ros_helpers import (fatal_lines, ModuleProcess, Probe,  # noqa: E402
                                       probe_fixture, PROCESS_STARTUP)
from mosts_testing.spin_test_node import (ACTION, FATAL_MESSAGE,  # noqa: E402
                                          SHUTDOWN_MESSAGE)
from rclpy.action import ActionClient  # noqa: E402
from scvt_msgs.action import SwitchMode  # noqa: E402

MODULE = 'mosts_testing.spin_test_node'
# A node that waits uses a few per cent of a core; a busy loop takes what it can get,
# which beside the busy loops of a loaded 2-core machine is still more than half a core.
IDLE_CPU_BOUND = 0.5


probe = probe_fixture(Probe, 'spin_test_probe')


def spin_node(*args, name='spin_test'):
    return ModuleProcess(MODULE, list(args), domain_id=DOMAIN, name=name)


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far [s] (/proc/<pid>/stat)."""
    with open(f'/proc/{pid}/stat') as fh:
        fields = fh.read().rsplit(')', 1)[1].split()
    # after the command: state is field 3, utime 14 and stime 15 (1-based)
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_signal_ends_the_node_with_exit_code_0(sig):
    proc = spin_node(name=f'spin_{sig.name}')
    try:
        assert proc.wait_for_output('spin_test ready', PROCESS_STARTUP), proc.output()
        proc.signal(sig)
        proc.proc.wait(30.0)
    finally:
        rc = proc.stop()
    out = proc.output()
    assert rc == 0, out
    assert 'Traceback' not in out, out


def sigint_ends_a_waiting_goal(probe, proc, while_waiting) -> None:
    """
    Send the node a goal; once it waits, ``while_waiting(proc, result)``, then SIGINT.

    safe_stop() ends the goal: the client gets ABORTED with the node's message, then the node
    exits 0 without a traceback.
    """
    client = ActionClient(probe.node, SwitchMode, ACTION)
    try:
        assert proc.wait_for_output('spin_test ready', PROCESS_STARTUP), proc.output()
        assert 'executor EventsExecutor' in proc.output() or \
            proc.wait_for_output('executor EventsExecutor', 10.0), proc.output()
        gh = probe.send_goal(client, SwitchMode.Goal(target_mode=SwitchMode.Goal.MODE_PIVOT))
        assert gh.accepted
        result = gh.get_result_async()
        assert proc.wait_for_output('goal waiting', 20.0), proc.output()
        while_waiting(proc, result)
        proc.signal(signal.SIGINT)
        assert probe.wait(result.done, 30.0), ('no result after SIGINT', proc.output())
        res = result.result()
        assert res.status == GoalStatus.STATUS_ABORTED, res
        assert res.result.message == SHUTDOWN_MESSAGE
        proc.proc.wait(30.0)
    finally:
        client.destroy()
        rc = proc.stop()
    out = proc.output()
    assert rc == 0, out
    assert 'Traceback' not in out, out


def test_a_goal_ended_by_safe_stop_reaches_the_client_and_waiting_is_idle(probe):
    """
    While the goal's coroutine awaits, the node uses little CPU; SIGINT ends the goal.

    No busy loop of spin_once on the EventsExecutor.
    """
    def idle(proc, result):
        cpu0, wall0 = cpu_seconds(proc.pid), time.monotonic()
        probe.spin_for(5.0)
        cpu = cpu_seconds(proc.pid) - cpu0
        wall = time.monotonic() - wall0
        assert not result.done()
        print(f'\nwaiting node: {cpu:.2f} s of CPU in {wall:.2f} s')
        assert cpu < IDLE_CPU_BOUND * wall, (cpu, wall)
    sigint_ends_a_waiting_goal(probe, spin_node(name='spin_goal'), idle)


def test_a_signal_handled_between_two_spins_still_ends_the_goal(probe):
    """
    A SIGINT whose handler runs between two spins still ends the goal.

    With no callback for 30 s, the handler waits until the executor's 1 s spin returns.
    safe_stop() must still spin the executor until the goal has ended and its result went
    out.
    """
    sigint_ends_a_waiting_goal(probe, spin_node('--poll', '30', name='spin_between'),
                               lambda proc, result: probe.spin_for(0.3))


def test_a_fatal_value_error_at_construction_exits_1_with_one_fatal_line():
    proc = spin_node('--fatal', name='spin_fatal')
    fatal = fatal_lines(proc)
    assert len(fatal) == 1, proc.output()
    assert FATAL_MESSAGE in fatal[0], proc.output()
