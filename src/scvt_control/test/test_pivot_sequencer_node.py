"""pivot_sequencer executable in its own process against a small fake pivot-switch
process: switch to pivot and back, the timeout fault, refusals, clean shutdown.

The fake switch is this file run as a script (``python test_pivot_sequencer_node.py
fake_switch <reach_limit> <swing_time> [<publish_scvt>]``): it publishes
pivot_switch/state (100 Hz) and scvt/state (wheels stopped, 200 Hz, unless publish_scvt 0)
and follows pivot_switch/command like the device:
MOVING while driven, then the current jumps to the stall current at the end stop (or,
with reach_limit 0, stays at the running current forever: a switch whose current never
reaches the preset limit).
"""
import os
import signal
import subprocess
import sys
import time

import pytest

HERE = os.path.abspath(__file__)


def fake_switch_main(reach_limit: bool, swing_time: float, publish_scvt: bool = True):
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

    from scvt_msgs.msg import PivotSwitchCommand, PivotSwitchState, ScvtState

    class FakeSwitch(Node):
        def __init__(self):
            super().__init__('fake_pivot_switch')
            self.progress = 0.0
            self.direction = 0
            self.last_cmd = None
            self.commands = 0
            self.pub = self.create_publisher(PivotSwitchState, 'pivot_switch/state',
                                             qos_profile_sensor_data)
            self.spub = self.create_publisher(ScvtState, 'scvt/state', qos_profile_sensor_data)
            self.create_subscription(PivotSwitchCommand, 'pivot_switch/command', self.on_cmd,
                                     QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
            self.create_timer(0.01, self.tick)
            if publish_scvt:
                self.create_timer(0.005, self.tick_state)
            self.t = time.monotonic()
            self.t_end_stop = -1e9

        def on_cmd(self, msg):
            self.direction = int(msg.direction)
            self.last_cmd = time.monotonic()
            self.commands += 1

        def tick(self):
            now = time.monotonic()
            dt, self.t = now - self.t, now
            if self.last_cmd is None or now - self.last_cmd > 0.2:
                self.direction = 0               # the device's own command watchdog
            m = PivotSwitchState()
            m.header.stamp = self.get_clock().now().to_msg()
            at_end = False
            if self.direction != 0:
                self.progress = min(1.0, max(0.0, self.progress + self.direction * dt / swing_time))
                at_end = self.progress in (0.0, 1.0)
            if self.direction == 0:
                current = 0.0
            elif at_end:
                current = 3.0 if reach_limit else 0.6
            else:
                current = 0.6
            end_stop = at_end and reach_limit and self.direction != 0
            if end_stop:
                self.t_end_stop = now
            # like the plant: the flag is held for 0.1 s after the crossing
            end_stop = end_stop or (reach_limit and now - self.t_end_stop < 0.1)
            if self.progress >= 1.0:
                m.mode = PivotSwitchState.MODE_PIVOT
            elif self.progress <= 0.0:
                m.mode = PivotSwitchState.MODE_DRIVE
            else:
                m.mode = PivotSwitchState.MODE_MOVING
            if end_stop:
                self.direction = 0               # the switch stops itself at the limit
                self.last_cmd = None
            m.motor_on = self.direction != 0
            m.motor_direction = self.direction
            m.motor_current = current
            m.end_stop = end_stop
            self.pub.publish(m)

        def tick_state(self):
            s = ScvtState()
            s.header.stamp = self.get_clock().now().to_msg()
            s.input_speed = 700.0
            self.spub.publish(s)

    rclpy.init()
    node = FakeSwitch()
    print('fake switch ready', flush=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        print(f'fake switch commands received: {node.commands}', flush=True)
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__' and len(sys.argv) > 1 and sys.argv[1] == 'fake_switch':
    fake_switch_main(sys.argv[2] == '1', float(sys.argv[3]),
                     len(sys.argv) < 5 or sys.argv[4] == '1')
    sys.exit(0)


# ---- the test ---------------------------------------------------------------------------

rclpy = pytest.importorskip('rclpy')
from rclpy.action import ActionClient  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from scvt_ros.goal_sender import send_goal  # noqa: E402
from mosts_testing import NodeProcess, free_domain_id, ros_env  # noqa: E402
from scvt_msgs.action import SwitchMode  # noqa: E402
from scvt_msgs.msg import PivotState, PivotSwitchState  # noqa: E402

from mosts_testing.ros_helpers import log_of, spin_until, wait_diagnostics_ok  # noqa: E402

DOMAIN = free_domain_id()
# generous staleness: the test machine is shared and the fake switch is a Python process
SEQ_ARGS = ['--ros-args', '-p', 'switch_timeout:=3.0', '-p', 'pivot.switch_time:=1.0',
            '-p', 'stop_settle_time:=0.05', '-p', 'feedback_timeout:=2.0']


class FakeSwitchProcess:
    def __init__(self, reach_limit=True, swing_time=1.0):
        self.log = open(os.path.join('/tmp', f'fake-switch-{os.getpid()}-{time.time_ns()}.log'),
                        'w+b')
        self.proc = subprocess.Popen([sys.executable, HERE, 'fake_switch',
                                      '1' if reach_limit else '0', str(swing_time)],
                                     stdout=self.log, stderr=subprocess.STDOUT,
                                     env=ros_env(DOMAIN), start_new_session=True)

    def output(self):
        self.log.flush()
        self.log.seek(0)
        return self.log.read().decode('utf-8', 'replace')

    def stop(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        self.log.close()
        return self.proc.returncode


@pytest.fixture(scope='module')
def ros():
    os.environ['ROS_DOMAIN_ID'] = str(DOMAIN)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rclpy.init()
    node = Node('test_pivot_sequencer_client')
    yield node
    node.destroy_node()
    rclpy.try_shutdown()


def send_switch(node, client, mode, timeout=20.0):
    assert client.wait_for_server(timeout_sec=20.0), 'switch_mode server not up'
    gh = send_goal(node, client, SwitchMode.Goal(target_mode=mode),
                   lambda pred, t: spin_until(node, pred, t))
    if not gh.accepted:
        return None
    res = gh.get_result_async()
    assert spin_until(node, res.done, timeout), 'switch_mode result did not arrive'
    return res.result().result


def test_switch_to_pivot_and_back_then_refusal(ros):
    fake = FakeSwitchProcess(reach_limit=True, swing_time=1.0)
    seq = NodeProcess('scvt_control', 'pivot_sequencer', SEQ_ARGS, domain_id=DOMAIN)
    states = []
    sub = ros.create_subscription(
        PivotState, 'pivot_sequencer/state', lambda m: states.append(m.state_name),
        QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL))
    client = ActionClient(ros, SwitchMode, 'switch_mode')
    try:
        assert seq.wait_for_output('pivot_sequencer ready', 30), seq.output()
        # latched state arrives even though we subscribed late
        assert spin_until(ros, lambda: bool(states), 15.0), seq.output()
        assert states[-1] == 'DRIVE'
        assert wait_diagnostics_ok(ros, {'pivot_sequencer'}), log_of(seq)
        r = send_switch(ros, client, SwitchMode.Goal.MODE_PIVOT)
        assert r is not None and r.success, (r, seq.output())
        assert r.mode == PivotSwitchState.MODE_PIVOT
        assert r.duration >= 0.9          # the 1 s swing (success: before the 3 s timeout)
        r = send_switch(ros, client, SwitchMode.Goal.MODE_DRIVE)
        assert r is not None and r.success, (r, seq.output())
        assert r.mode == PivotSwitchState.MODE_DRIVE
        spin_until(ros, lambda: states[-1] == 'DRIVE', 3.0)
        for name in ('STOPPING', 'SWITCHING_TO_PIVOT', 'PIVOT', 'SWITCHING_TO_DRIVE'):
            assert name in states, states
        # already there: immediate success
        r = send_switch(ros, client, SwitchMode.Goal.MODE_DRIVE)
        assert r.success and 'already' in r.message
        # a second goal while one runs is rejected
        assert client.wait_for_server(timeout_sec=5.0)
        wait = lambda pred, t: spin_until(ros, pred, t)  # noqa: E731
        g1 = send_goal(ros, client, SwitchMode.Goal(target_mode=SwitchMode.Goal.MODE_PIVOT), wait)
        assert g1.accepted
        g2 = send_goal(ros, client, SwitchMode.Goal(target_mode=SwitchMode.Goal.MODE_DRIVE), wait)
        assert not g2.accepted
        res = g1.get_result_async()
        assert spin_until(ros, res.done, 20.0) and res.result().result.success
    finally:
        ros.destroy_subscription(sub)
        client.destroy()
        rc = seq.stop()
        fake.stop()
    out = log_of(seq)
    assert rc == 0, out
    assert 'Traceback' not in out, out


def test_switch_timeout_ends_in_fault_with_switch_off(ros):
    fake = FakeSwitchProcess(reach_limit=False, swing_time=1.0)
    seq = NodeProcess('scvt_control', 'pivot_sequencer', SEQ_ARGS, domain_id=DOMAIN)
    client = ActionClient(ros, SwitchMode, 'switch_mode')
    states = []
    sub = ros.create_subscription(
        PivotState, 'pivot_sequencer/state', lambda m: states.append((m.state_name, m.detail)),
        QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL))
    switch_states = []
    from rclpy.qos import qos_profile_sensor_data
    sub2 = ros.create_subscription(PivotSwitchState, 'pivot_switch/state',
                                   lambda m: switch_states.append(m), qos_profile_sensor_data)
    try:
        assert seq.wait_for_output('pivot_sequencer ready', 30), seq.output()
        spin_until(ros, lambda: len(switch_states) > 20, 10.0)
        assert wait_diagnostics_ok(ros, {'pivot_sequencer'}), log_of(seq)
        r = send_switch(ros, client, SwitchMode.Goal.MODE_PIVOT, timeout=20.0)
        assert r is not None and not r.success, seq.output()
        assert 'timed out' in r.message and 'limit 1.50 A' in r.message, r.message
        assert spin_until(ros, lambda: states and states[-1][0] == 'FAULT', 3.0), states
        # the switch motor is OFF afterwards (the device saw OFF commands)
        switch_states.clear()
        spin_until(ros, lambda: False, 0.6)
        assert switch_states and not any(m.motor_on for m in switch_states[-10:])
    finally:
        ros.destroy_subscription(sub)
        ros.destroy_subscription(sub2)
        client.destroy()
        rc = seq.stop()
        fake.stop()
    assert rc == 0 and 'Traceback' not in log_of(seq), log_of(seq)


def test_ctrl_c_during_a_swing_switches_the_motor_off_and_aborts(ros):
    """SIGINT while the switch motor runs: an OFF command goes out after the signal, the
    switch_mode client gets its goal's end (ABORTED, 'shutting down'), exit code 0."""
    from action_msgs.msg import GoalStatus
    from scvt_msgs.msg import PivotSwitchCommand
    fake = FakeSwitchProcess(reach_limit=True, swing_time=3.0)
    seq = NodeProcess('scvt_control', 'pivot_sequencer', SEQ_ARGS + [
        '-p', 'switch_timeout:=6.0'], domain_id=DOMAIN)
    client = ActionClient(ros, SwitchMode, 'switch_mode')
    cmds = []
    sub = ros.create_subscription(PivotSwitchCommand, 'pivot_switch/command',
                                  lambda m: cmds.append((time.monotonic(), m.direction)),
                                  QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE))
    try:
        assert seq.wait_for_output('pivot_sequencer ready', 30), seq.output()
        assert wait_diagnostics_ok(ros, {'pivot_sequencer'}), log_of(seq)
        assert client.wait_for_server(timeout_sec=20.0)
        gh = send_goal(ros, client, SwitchMode.Goal(target_mode=SwitchMode.Goal.MODE_PIVOT),
                       lambda pred, t: spin_until(ros, pred, t))
        assert gh.accepted
        assert spin_until(ros, lambda: cmds and cmds[-1][1] != 0, 10.0), (cmds, log_of(seq))
        res = gh.get_result_async()
        t_sig = time.monotonic()
        seq.signal(signal.SIGINT)
        assert spin_until(ros, res.done, 10.0), ('no result after Ctrl-C', log_of(seq))
        assert res.result().status == GoalStatus.STATUS_ABORTED
        assert res.result().result.message == 'shutting down'
        assert spin_until(ros, lambda: any(t > t_sig and d == 0 for t, d in cmds), 5.0), cmds
        seq.proc.wait(10.0)
    finally:
        ros.destroy_subscription(sub)
        client.destroy()
        rc = seq.stop()
        fake.stop()
    assert rc == 0 and 'Traceback' not in log_of(seq), (rc, log_of(seq))
    assert 'never retrieved' not in log_of(seq), log_of(seq)   # no callback hit a destroyed node


def test_sigterm_and_bad_parameters():
    seq = NodeProcess('scvt_control', 'pivot_sequencer', ['--ros-args', '-p',
                                                          'switch_timeout:=0.5'],
                      domain_id=DOMAIN)
    seq.proc.wait(30)
    seq.stop()
    out = log_of(seq)
    assert seq.proc.returncode != 0 and 'switch_timeout' in out, out
    seq = NodeProcess('scvt_control', 'pivot_sequencer', [], domain_id=DOMAIN)
    try:
        assert seq.wait_for_output('pivot_sequencer ready', 30), seq.output()
        seq.signal(signal.SIGTERM)
        seq.proc.wait(15)
    finally:
        seq.stop()
    assert seq.proc.returncode == 0, log_of(seq)
    assert 'Traceback' not in log_of(seq)
