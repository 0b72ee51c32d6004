"""
pivot_sequencer node in its own process against a small simulated pivot switch.

The simulated switch runs in this test's probe. Tested: switch to PIVOT and back, a second
goal for the same switch joins it, refusals with their reasons, the switch timeout, the
`pivot` action through a fake follow_mission server, Ctrl-C mid-swing, one node in the
graph.

The simulated switch (:class:`FakeHardware`) publishes pivot_switch/state (50 Hz),
joint_states (wheel speeds the test sets) and odom (a heading the test sets), and follows
pivot_switch/command like the device: MOVING while driven, then the current jumps to the
stall current at the end stop (or, with ``reach_limit`` False, stays at the running
current: a switch whose current never reaches the preset limit); it switches its motor
off itself at the end stop and 200 ms after the last command.
"""
import math
import signal
import time

import mosts_testing as testing
import pytest
import yaml

DOMAIN = testing.free_domain_id()

rclpy = pytest.importorskip('rclpy')
# the imports after the guard are a sorted block of their own (I100 compares across the guard)
from action_msgs.msg import GoalStatus  # noqa: E402, I100
from mosts_testing.ros_helpers import (current, fatal_lines, Probe,  # noqa: E402
                                       probe_fixture, PROCESS_STARTUP,
                                       stop_cleanly)
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse  # noqa: E402
from rclpy.task import Future  # noqa: E402
from scvt_core import interfaces as graph  # noqa: E402
from scvt_msgs.action import FollowMission, Pivot, SwitchMode  # noqa: E402
from scvt_msgs.msg import PivotState, PivotSwitchCommand, PivotSwitchState  # noqa: E402
from scvt_ros.qos import of  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

# Generous staleness: the simulated switch runs in this (Python, possibly starved)
# process. switch_timeout 6 s against a 1 s swing; the join test slows the swing down.
SEQ_PARAMS = ('switch_timeout:=6.0', 'pivot.switch_time:=1.0', 'stop_settle_time:=0.05',
              'feedback_timeout:=2.0', 'server_timeout:=2.0')
PIVOT, DRIVE = SwitchMode.Goal.MODE_PIVOT, SwitchMode.Goal.MODE_DRIVE
STALL_CURRENT, RUNNING_CURRENT = 3.0, 0.6      # [A]; the sequencer's limit is 1.5 A


class FakeHardware(Probe):
    """The probe: a simulated pivot switch, wheels and heading, and the test's clients."""

    def __init__(self):
        super().__init__('pivot_sequencer_probe')
        n = self.node
        self.reach_limit, self.swing_time = True, 1.0
        self.wheel_speed = 0.0               # joint_states wheel velocity [rad/s]
        self.yaw = 0.0                       # odom heading [rad]
        self.publish_switch = self.publish_joints = True
        self.progress, self.direction = 0.0, 0
        self.last_cmd, self.t_end_stop, self.t = None, -math.inf, time.monotonic()
        self.cmds = []                       # (monotonic arrival, direction)
        # only the messages of the running test are kept (ros_helpers.current)
        self.since = 0.0
        self.states = []                     # pivot_sequencer/state: (name, detail)
        self.switch_pub = n.create_publisher(PivotSwitchState, graph.PIVOT_SWITCH_STATE.name,
                                             of(graph.PIVOT_SWITCH_STATE))
        self.joint_pub = n.create_publisher(JointState, graph.JOINT_STATES.name,
                                            of(graph.JOINT_STATES))
        self.odom_pub = n.create_publisher(Odometry, graph.ODOM.name, of(graph.ODOM))
        n.create_subscription(PivotSwitchCommand, graph.PIVOT_SWITCH_COMMAND.name,
                              self._on_cmd, of(graph.PIVOT_SWITCH_COMMAND, depth=100))
        n.create_subscription(PivotState, graph.SEQUENCER_STATE.name, self._on_state,
                              of(graph.SEQUENCER_STATE))
        n.create_timer(1.0 / graph.SLOW_RATE, self._tick)
        self.switch = ActionClient(n, SwitchMode, 'switch_mode')
        self.pivot = ActionClient(n, Pivot, 'pivot')
        self.missions = []                   # the follow_mission goals the fake server got
        self.mission_server = None

    def reset(self):
        self.reach_limit, self.swing_time = True, 1.0
        self.wheel_speed, self.yaw = 0.0, 0.0
        self.publish_switch = self.publish_joints = True
        self.progress, self.direction, self.last_cmd = 0.0, 0, None
        self.since = self.node.get_clock().now().nanoseconds * 1e-9
        self.cmds.clear()
        self.states.clear()
        self.missions.clear()

    def _on_state(self, msg):
        if current(msg, self.since):
            self.states.append((msg.state_name, msg.detail))

    def _on_cmd(self, msg):
        if not current(msg, self.since):
            return
        self.direction = int(msg.direction)
        self.last_cmd = time.monotonic()
        self.cmds.append((self.last_cmd, self.direction))

    def _tick(self):
        now = time.monotonic()
        dt, self.t = now - self.t, now
        stamp = self.node.get_clock().now().to_msg()
        if self.last_cmd is None or now - self.last_cmd > 0.2:
            self.direction = 0                   # the device's own command watchdog
        at_end = False
        if self.direction != 0:
            self.progress = min(1.0, max(0.0, self.progress
                                         + self.direction * dt / self.swing_time))
            at_end = self.progress in (0.0, 1.0)
        amps = 0.0 if self.direction == 0 else (
            STALL_CURRENT if at_end and self.reach_limit else RUNNING_CURRENT)
        if at_end and self.reach_limit and self.direction != 0:
            self.t_end_stop = now
            self.direction, self.last_cmd = 0, None  # the switch stops itself at the limit
        m = PivotSwitchState()
        m.header.stamp = stamp
        m.mode = (PivotSwitchState.MODE_PIVOT if self.progress >= 1.0 else
                  PivotSwitchState.MODE_DRIVE if self.progress <= 0.0 else
                  PivotSwitchState.MODE_MOVING)
        m.motor_on = self.direction != 0
        m.motor_direction = self.direction
        m.motor_current = amps
        m.end_stop = now - self.t_end_stop < 0.1     # held 0.1 s, like the plant
        if self.publish_switch:
            self.switch_pub.publish(m)
        if self.publish_joints:
            j = JointState(name=list(graph.JOINT_NAMES))
            j.header.stamp = stamp
            j.position = [0.0] * len(graph.JOINT_NAMES)
            j.velocity = [0.0, self.wheel_speed, self.wheel_speed, 0.0]
            self.joint_pub.publish(j)
        o = Odometry()
        o.header.stamp = stamp
        o.header.frame_id, o.child_frame_id = graph.ODOM_FRAME, graph.BASE_FRAME
        o.pose.pose.orientation.z = math.sin(0.5 * self.yaw)
        o.pose.pose.orientation.w = math.cos(0.5 * self.yaw)
        self.odom_pub.publish(o)

    # -- a fake follow_mission server: turns the heading by the mission's angle ----------
    def serve_missions(self, outcome_message='fake mission done'):
        self.mission_server = ActionServer(
            self.node, FollowMission, 'follow_mission', execute_callback=self._mission,
            goal_callback=lambda _g: GoalResponse.ACCEPT,
            cancel_callback=lambda _g: CancelResponse.ACCEPT)
        self._outcome = outcome_message

    def stop_serving(self):
        if self.mission_server is not None:
            self.mission_server.destroy()
            self.mission_server = None

    async def _mission(self, goal_handle):
        text = goal_handle.request.mission_yaml
        self.missions.append(text)
        seg = yaml.safe_load(text)['segments'][0]
        turn = seg['angle'] * (1.0 if seg['direction'] == 'ccw' else -1.0)
        done = Future()
        steps = [0]

        def turning():                  # 10 steps of 50 ms, feedback at each
            steps[0] += 1
            self.yaw += turn / 10.0
            goal_handle.publish_feedback(FollowMission.Feedback(
                segment_index=0, segment_count=1, segment_label='pivot',
                segment_progress=steps[0] / 10.0))
            if steps[0] == 10:
                timer.cancel()
                done.set_result(True)
        timer = self.node.create_timer(0.05, turning)
        await done
        self.node.destroy_timer(timer)
        goal_handle.succeed()
        return FollowMission.Result(success=True, message=self._outcome)

    # -- helpers -----------------------------------------------------------------------
    def state_name(self):
        return self.states[-1][0] if self.states else None

    def switch_to(self, mode, timeout=30.0, settle=0.5):
        """Send a switch_mode goal; return its result response (None: rejected)."""
        gh = self.send_goal(self.switch, SwitchMode.Goal(target_mode=mode), settle=settle)
        if not gh.accepted:
            return None
        return self.result(gh, timeout)


probe = probe_fixture(FakeHardware)


@pytest.fixture
def hw(probe):
    probe.reset()
    yield probe
    probe.stop_serving()
    probe.reset()


def sequencer(*params, name='pivot_sequencer', ros_args=()):
    extra = [a for p in params for a in ('-p', p)]
    return testing.NodeProcess('scvt_control', 'pivot_sequencer',
                               ['--ros-args', *ros_args, *extra], domain_id=DOMAIN, name=name)


def start(hw, *params, name='pivot_sequencer'):
    seq = sequencer(*SEQ_PARAMS, *params, name=name)
    assert seq.wait_for_output('pivot_sequencer ready', PROCESS_STARTUP), seq.output()
    # its state (stamped since the test began: this sequencer's) reaches this late
    # subscriber; the sequencer sees the feedback
    assert hw.wait(lambda: hw.state_name() == 'DRIVE', 20.0), (hw.states, seq.output())
    hw.spin_for(0.5)
    return seq


def test_switch_to_pivot_and_back_and_a_second_goal_joins(hw):
    seq = start(hw)
    try:
        r = hw.switch_to(PIVOT)
        assert r is not None and r.status == GoalStatus.STATUS_SUCCEEDED, (r, seq.output())
        assert r.result.success and r.result.mode == PivotSwitchState.MODE_PIVOT
        assert r.result.duration >= 0.9 * hw.swing_time        # the swing itself
        assert 'switched to PIVOT' in r.result.message
        assert hw.wait(lambda: hw.state_name() == 'PIVOT', 5.0), hw.states
        r = hw.switch_to(DRIVE)
        assert r is not None and r.result.success, (r, seq.output())
        assert r.result.mode == PivotSwitchState.MODE_DRIVE
        assert hw.wait(lambda: hw.state_name() == 'DRIVE', 5.0), hw.states
        names = [n for n, _ in hw.states]
        for name in ('STOPPING', 'SWITCHING_TO_PIVOT', 'PIVOT', 'SWITCHING_TO_DRIVE'):
            assert name in names, names
        # the switch motor ran only during the swings and is OFF now
        assert {d for _, d in hw.cmds} == {0, 1, -1}
        assert hw.cmds[-1][1] == 0
        # the mode engaged: success at once
        r = hw.switch_to(DRIVE)
        assert r.result.success and 'already' in r.result.message, r.result

        # while a switch runs, a goal for the same target joins it (both succeed with
        # the one switch's outcome), one for the other target is rejected
        hw.swing_time = 3.0
        g1 = hw.send_goal(hw.switch, SwitchMode.Goal(target_mode=PIVOT))
        assert g1.accepted
        assert hw.wait(lambda: hw.state_name() in ('STOPPING', 'SWITCHING_TO_PIVOT'), 5.0)
        g2 = hw.send_goal(hw.switch, SwitchMode.Goal(target_mode=PIVOT), settle=0.0)
        g3 = hw.send_goal(hw.switch, SwitchMode.Goal(target_mode=DRIVE), settle=0.0)
        assert hw.state_name() in ('STOPPING', 'SWITCHING_TO_PIVOT'), hw.states  # running
        assert g2.accepted and not g3.accepted
        r1, r2 = hw.result(g1, 30.0), hw.result(g2, 30.0)
        assert r1.status == r2.status == GoalStatus.STATUS_SUCCEEDED, (r1, r2)
        assert r1.result.message == r2.result.message and 'PIVOT' in r1.result.message
        assert r1.result.duration == r2.result.duration >= 0.9 * hw.swing_time
    finally:
        stop_cleanly(seq)


def test_refusals_with_reasons_and_the_switch_timeout(hw):
    seq = start(hw)
    try:
        # wheels turning: 10 rad/s at the wheel is 40 rad/s at the output shaft
        hw.wheel_speed = 10.0
        hw.spin_for(0.3)
        r = hw.switch_to(PIVOT)
        assert r.status == GoalStatus.STATUS_ABORTED and not r.result.success
        assert 'wheels turn at' in r.result.message, r.result.message
        hw.wheel_speed = 0.0
        # no joint_states: the sequencer cannot tell the wheels stopped
        hw.publish_joints = False
        hw.spin_for(2.5)                     # > feedback_timeout
        r = hw.switch_to(PIVOT)
        assert r.status == GoalStatus.STATUS_ABORTED
        assert 'no fresh output speed' in r.result.message, r.result.message
        hw.publish_joints = True
        # no pivot_switch/state
        hw.publish_switch = False
        hw.spin_for(2.5)
        r = hw.switch_to(PIVOT)
        assert r.status == GoalStatus.STATUS_ABORTED
        assert 'no fresh pivot_switch/state' in r.result.message, r.result.message
        hw.publish_switch = True
        hw.spin_for(0.5)
        assert hw.state_name() == 'DRIVE'         # refusals change nothing
        assert all(d == 0 for _, d in hw.cmds)    # the switch motor never ran

        # a switch whose current never reaches the limit: FAULT at the timeout, motor OFF
        hw.reach_limit = False
        r = hw.switch_to(PIVOT, timeout=40.0)
        assert r.status == GoalStatus.STATUS_ABORTED
        assert 'timed out' in r.result.message and 'limit 1.50 A' in r.result.message, \
            r.result.message
        assert hw.wait(lambda: hw.state_name() == 'FAULT', 5.0), hw.states
        t0 = time.monotonic()
        hw.spin_for(0.5)
        after = [d for t, d in hw.cmds if t > t0]
        assert after and all(d == 0 for d in after), after       # OFF, re-sent
        assert hw.direction == 0
    finally:
        stop_cleanly(seq)


def test_pivot_action_through_follow_mission(hw):
    seq = start(hw)
    try:
        # no follow_mission server: refused after server_timeout with the reason
        gh = hw.send_goal(hw.pivot, Pivot.Goal(angle=0.5))
        assert gh.accepted
        r = hw.result(gh, 30.0)
        assert r.status == GoalStatus.STATUS_ABORTED
        assert 'follow_mission server' in r.result.message, r.result.message
        # invalid angles are rejected outright
        for bad in (math.nan, 0.0, 7.0):
            assert not hw.send_goal(hw.pivot, Pivot.Goal(angle=bad), settle=0.0).accepted

        hw.serve_missions()
        feedback = []
        for angle in (0.6, -0.4):
            yaw0 = hw.yaw
            gh = hw.send_goal(hw.pivot, Pivot.Goal(angle=angle),
                              feedback_callback=lambda m: feedback.append(m.feedback))
            assert gh.accepted
            r = hw.result(gh, 30.0)
            assert r.status == GoalStatus.STATUS_SUCCEEDED, (r, seq.output())
            assert r.result.success and 'fake mission done' in r.result.message
            # one pivot mission of that angle went to follow_mission
            seg = yaml.safe_load(hw.missions[-1])['segments'][0]
            assert seg['type'] == 'pivot' and seg['angle'] == pytest.approx(abs(angle))
            assert seg['direction'] == ('ccw' if angle > 0 else 'cw')
            assert hw.yaw - yaw0 == pytest.approx(angle)
            # the achieved heading change from odom (read when the mission ended)
            assert r.result.angle == pytest.approx(angle, abs=0.15)
        assert len(hw.missions) == 2
        assert feedback and max(f.progress for f in feedback) > 0.5
    finally:
        stop_cleanly(seq)


def test_ctrl_c_mid_swing_aborts_the_goal_and_switches_the_motor_off(hw):
    """
    SIGINT while the switch motor runs: the goal ends, the motor goes OFF, exit code 0.

    The switch_mode client gets its goal's end (ABORTED, 'shutting down'), an OFF command
    goes out after the signal, and the exit code is 0.
    """
    hw.swing_time = 5.0
    seq = start(hw)
    try:
        gh = hw.send_goal(hw.switch, SwitchMode.Goal(target_mode=PIVOT))
        assert gh.accepted
        assert hw.wait(lambda: hw.cmds and hw.cmds[-1][1] == 1, 20.0), (hw.cmds, seq.output())
        t_sig = hw.interrupt_goal(seq, gh)
        assert hw.wait(lambda: any(t > t_sig and d == 0 for t, d in hw.cmds), 10.0), hw.cmds
        seq.proc.wait(30.0)
    finally:
        stop_cleanly(seq)
    assert 'never retrieved' not in seq.output(), seq.output()


def test_one_node_in_the_graph_sigterm_and_bad_parameters(hw):
    # (a namespace of its own: an earlier test's sequencer may linger in the graph)
    seq = sequencer(name='seq_one_node', ros_args=('-r', '__ns:=/one_node',
                                                   '-r', '__node:=pivot_sequencer'))
    try:
        assert seq.wait_for_output('pivot_sequencer ready', PROCESS_STARTUP), seq.output()
        assert len(hw.nodes_named('pivot_sequencer', '/one_node',
                                  timeout=PROCESS_STARTUP)) == 1, hw.node_names()
        seq.signal(signal.SIGTERM)
        seq.proc.wait(30.0)
    finally:
        stop_cleanly(seq)
    # switch_timeout must exceed pivot.switch_time (2 s)
    bad = sequencer('switch_timeout:=0.5', name='seq_bad')
    fatal = fatal_lines(bad)
    assert len(fatal) == 1 and 'switch_timeout' in fatal[0], bad.output()
