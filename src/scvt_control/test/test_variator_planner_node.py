"""variator_planner executable in its own process, with the real pivot_sequencer, the
fake pivot switch of test_pivot_sequencer_node and a small fake drive (this file run as
a script): a short mission with a pivot end to end, an invalid mission, a second goal,
and cancel (ramp to neutral).

The fake drive (``python test_variator_planner_node.py fake_drive``) publishes
motor/state (12 V, 5 A, 720 rad/s: 60 W) and scvt/state at 100 Hz, with the variator
following scvt/shift_reference ideally (theta = theta_d, output = tan(theta) * input).
"""
import math
import os
import signal
import subprocess
import sys
import time

import pytest

HERE = os.path.abspath(__file__)
SWITCH_SCRIPT = os.path.join(os.path.dirname(HERE), 'test_pivot_sequencer_node.py')
MOTOR_SPEED, VOLTAGE, CURRENT = 720.0, 12.0, 5.0


def fake_drive_main():
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

    from nav_msgs.msg import Odometry

    from scvt_core import vehicle
    from scvt_core.params import load_parameters
    from scvt_msgs.msg import MotorState, PivotSwitchState, ScvtState, ShiftReference

    vp = load_parameters().vehicle

    class FakeDrive(Node):
        def __init__(self):
            super().__init__('fake_drive')
            self.theta = 0.0
            self.pivot = False
            self.x = self.y = self.yaw = 0.0
            self.t_ref = None
            self.opub = self.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
            self.create_subscription(PivotSwitchState, 'pivot_switch/state', self.on_switch,
                                     qos_profile_sensor_data)
            self.mpub = self.create_publisher(MotorState, 'motor/state', qos_profile_sensor_data)
            self.spub = self.create_publisher(ScvtState, 'scvt/state', qos_profile_sensor_data)
            self.create_subscription(ShiftReference, 'scvt/shift_reference', self.on_ref,
                                     QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
            self.create_timer(0.01, self.tick)

        def on_ref(self, msg):
            # integrate the pose on the planner's own stamps (zero-order hold of theta
            # between references), so a starved test process does not distort it
            t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            if self.t_ref is not None and 0.0 < t - self.t_ref < 0.5:
                w_out = math.tan(self.theta) * MOTOR_SPEED
                wl, wr = vehicle.wheel_speeds_from_output(w_out, self.pivot, vp)
                v, yaw_rate = vehicle.wheel_speeds_to_twist(wl, wr, vp)
                self.x, self.y, self.yaw = vehicle.integrate_pose(self.x, self.y, self.yaw, v,
                                                                  yaw_rate, t - self.t_ref)
            self.t_ref = t
            self.theta = msg.variator_angle

        def on_switch(self, msg):
            self.pivot = msg.mode == PivotSwitchState.MODE_PIVOT

        def tick(self):
            stamp = self.get_clock().now().to_msg()
            m = MotorState()
            m.header.stamp = stamp
            m.armature_voltage, m.armature_current, m.speed = VOLTAGE, CURRENT, MOTOR_SPEED
            self.mpub.publish(m)
            s = ScvtState()
            s.header.stamp = stamp
            s.variator_angle = self.theta
            s.input_speed = MOTOR_SPEED
            s.left_output_speed = s.right_output_speed = math.tan(self.theta) * MOTOR_SPEED
            s.input_force = s.output_force = math.nan
            self.spub.publish(s)
            o = Odometry()
            o.header.stamp = stamp
            o.header.frame_id, o.child_frame_id = 'odom', 'base_link'
            o.pose.pose.position.x, o.pose.pose.position.y = self.x, self.y
            o.pose.pose.orientation.z = math.sin(0.5 * self.yaw)
            o.pose.pose.orientation.w = math.cos(0.5 * self.yaw)
            self.opub.publish(o)

    rclpy.init()
    node = FakeDrive()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__' and len(sys.argv) > 1 and sys.argv[1] == 'fake_drive':
    fake_drive_main()
    sys.exit(0)


rclpy = pytest.importorskip('rclpy')
from rclpy.action import ActionClient  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402

from scvt_ros.goal_sender import send_goal  # noqa: E402
from mosts_testing import NodeProcess, free_domain_id, ros_env  # noqa: E402
from scvt_msgs.action import FollowMission, Pivot  # noqa: E402
from scvt_msgs.msg import MissionState, MotorState, ShiftReference  # noqa: E402

from mosts_testing.ros_helpers import log_of, spin_until, wait_diagnostics_ok  # noqa: E402

DOMAIN = free_domain_id()
RATE = 50.0          # planner rate in the graph: light enough for the Python fakes

MISSION = """
name: short
segments:
  - {type: straight, label: out, distance: 0.6, time: 1.5}
  - {type: pivot, label: turn, angle_deg: 30, direction: ccw, time: 0.8, switch_time: 0.6}
  - {type: straight, label: back, distance: 0.4, time: 1.2}
"""
LONG = """
name: long
segments:
  - {type: straight, label: far, distance: 8.0, time: 8.0}
"""
# a planner alone in its own namespace, fed motor/state by this process: no drive-mode
# check, no wheel-rotation feedback or switch wait (no wheels), a generous motor timeout
ALONE = ['-p', 'rate:=100.0', '-p', 'require_drive_mode:=false', '-p', 'motor_timeout:=3.0',
         '-p', 'position_gain:=0.0', '-p', 'switch_speed:=100.0']


def planner_alone(ns, *params):
    return NodeProcess('scvt_control', 'variator_planner',
                       ['--ros-args', '-r', f'__ns:=/{ns}', *ALONE, *params],
                       domain_id=DOMAIN, name=f'{ns}_planner')


def motor_state(stamp):
    """The fake drive's 60 W motor/state (12 V, 5 A, 720 rad/s) at ``stamp``."""
    m = MotorState(armature_voltage=VOLTAGE, armature_current=CURRENT, speed=MOTOR_SPEED)
    m.header.stamp = stamp
    return m


class Script:
    def __init__(self, args):
        self.log = open(f'/tmp/mosts-vp-test-{os.getpid()}-{time.time_ns()}.log', 'w+b')
        self.proc = subprocess.Popen([sys.executable, *args], stdout=self.log,
                                     stderr=subprocess.STDOUT, env=ros_env(DOMAIN),
                                     start_new_session=True)

    def stop(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5)
        self.log.close()


@pytest.fixture(scope='module')
def graph():
    os.environ['ROS_DOMAIN_ID'] = str(DOMAIN)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    drive = Script([HERE, 'fake_drive'])
    switch = Script([SWITCH_SCRIPT, 'fake_switch', '1', '0.4', '0'])
    seq = NodeProcess('scvt_control', 'pivot_sequencer',
                      ['--ros-args', '-p', 'pivot.switch_time:=0.4', '-p', 'switch_timeout:=3.0',
                       '-p', 'feedback_timeout:=2.0'],
                      domain_id=DOMAIN)
    planner = NodeProcess('scvt_control', 'variator_planner',
                          ['--ros-args', '-p', f'rate:={RATE}', '-p', 'feedback_rate:=20.0',
                           '-p', 'stop_accel:=1.0', '-p', 'motor_timeout:=1.0',
                           # the test machine is shared: bridge scheduling gaps, and give
                           # the (Python) fake drive time to catch up before a switch
                           '-p', 'energy_max_gap:=1.0', '-p', 'switch_settle:=0.5',
                           # the fake drive is kinematic, not a plant: feed-forward only
                           # (the rotation feedback is tested in test_planner.py and
                           # end to end with the real plant in test/test_mission_e2e.py)
                           '-p', 'position_gain:=0.0', '-p', 'switch_speed:=100.0'],
                          domain_id=DOMAIN)
    rclpy.init()
    node = Node('test_variator_planner_client')
    refs, states = [], []
    node.create_subscription(ShiftReference, 'scvt/shift_reference', refs.append,
                             QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    node.create_subscription(MissionState, 'mission/state', states.append,
                             QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    client = ActionClient(node, FollowMission, 'follow_mission')
    assert planner.wait_for_output('variator_planner ready', 40), log_of(planner)
    assert seq.wait_for_output('pivot_sequencer ready', 40), log_of(seq)
    assert client.wait_for_server(timeout_sec=30)
    assert wait_diagnostics_ok(node, {'pivot_sequencer', 'variator_planner'}), \
        log_of(planner) + log_of(seq)
    yield node, client, refs, states, planner
    client.destroy()
    node.destroy_node()
    rclpy.try_shutdown()
    rc = planner.stop()
    seq.stop()
    switch.stop()
    drive.stop()
    out = log_of(planner)
    assert rc == 0, out
    assert 'Traceback' not in out, out


def send(node, client, text, feedback=None):
    return send_goal(node, client, FollowMission.Goal(mission_yaml=text),
                     lambda pred, t: spin_until(node, pred, t), feedback_callback=feedback)


def wait_result(node, gh, timeout):
    res = gh.get_result_async()
    assert spin_until(node, res.done, timeout), 'no result'
    return res.result()


def test_short_mission_with_pivot_end_to_end(graph):
    node, client, refs, states, planner = graph
    fbs = []
    gh = send(node, client, MISSION, lambda m: fbs.append(m.feedback))
    assert gh.accepted
    refs.clear()
    r = wait_result(node, gh, 40.0)
    assert r.result.success, (r.result.message, log_of(planner))
    # planned 1.5 + (0.6 + 0.8 + 0.6) + 1.2 = 4.7 s; switches may hold the clock a little
    assert 4.6 <= r.result.elapsed <= 8.0, r.result.elapsed
    assert r.result.distance == pytest.approx(1.0, rel=0.01)
    # energy from motor/state: 60 W for the mission's duration
    assert r.result.energy == pytest.approx(VOLTAGE * CURRENT * r.result.elapsed, rel=0.1)
    labels = {f.segment_label for f in fbs}
    assert {'out', 'turn', 'back'} <= labels, labels
    assert max(f.segment_count for f in fbs) == 5
    assert all(a.energy <= b.energy + 1e-9 for a, b in zip(fbs, fbs[1:]))
    tracked = [m for m in refs if m.mode == ShiftReference.MODE_TRACK]
    assert tracked and max(m.variator_angle for m in tracked) > 0.0
    # the loop runs at `rate` (RATE here) during the mission, not at idle_rate (20 Hz);
    # loose bound: the test machine is shared
    assert len(refs) > 0.5 * RATE * r.result.elapsed, len(refs)
    assert all(math.isfinite(m.variator_angle) for m in refs)
    spin_until(node, lambda: False, 0.3)
    assert refs[-1].mode == ShiftReference.MODE_REGULATE and refs[-1].variator_angle == 0.0
    assert spin_until(node, lambda: states and states[-1].segment_type ==
                      MissionState.SEGMENT_DONE, 3.0)
    seen = {s.segment_type for s in states}
    assert {MissionState.SEGMENT_STRAIGHT, MissionState.SEGMENT_SWITCH_TO_PIVOT,
            MissionState.SEGMENT_PIVOT, MissionState.SEGMENT_SWITCH_TO_DRIVE} <= seen, seen


def test_invalid_mission_refused_with_entry(graph):
    node, client, *_ = graph
    gh = send(node, client, 'name: bad\nsegments:\n  - {type: straight, distance: 50, time: 1}\n')
    assert gh.accepted
    r = wait_result(node, gh, 10.0)
    assert not r.result.success
    assert 'segments[0]' in r.result.message and 'speed limit' in r.result.message


def test_second_goal_rejected_and_cancel_ramps_to_neutral(graph):
    node, client, refs, states, planner = graph
    gh = send(node, client, LONG)
    assert gh.accepted
    spin_until(node, lambda: False, 3.0)          # well into the run: fast
    gh2 = send(node, client, MISSION)
    assert not gh2.accepted
    refs.clear()
    cf = gh.cancel_goal_async()
    assert spin_until(node, cf.done, 5.0)
    r = wait_result(node, gh, 20.0)
    assert not r.result.success and 'cancel' in r.result.message
    spin_until(node, lambda: False, 0.3)
    track = [m for m in refs if m.mode == ShiftReference.MODE_TRACK]
    assert len(track) > 10
    # smooth: the reference moves no faster than its own stated rate allows between
    # consecutive stamps (no jump; the planner's ticks may be irregular on a loaded
    # machine), and it ends at neutral
    stamp = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in track]
    peak_rate = max(abs(m.variator_velocity) for m in track)
    assert peak_rate < 0.5                       # a gentle ramp (about 0.07 rad/s here)
    for a, b, ta, tb in zip(track, track[1:], stamp, stamp[1:]):
        assert abs(b.variator_angle - a.variator_angle) <= 1.5 * peak_rate * (tb - ta) + 1e-4, \
            (a.variator_angle, b.variator_angle, tb - ta)
    assert abs(track[-1].variator_angle) < 0.01
    assert refs[-1].mode == ShiftReference.MODE_REGULATE and refs[-1].variator_angle == 0.0
    assert spin_until(node, lambda: states and states[-1].segment_type ==
                      MissionState.SEGMENT_ABORTED, 3.0)


def test_pivot_action_turns_by_the_angle_via_follow_mission(graph):
    from nav_msgs.msg import Odometry
    from rclpy.qos import qos_profile_sensor_data
    node, client, refs, states, planner = graph
    pc = ActionClient(node, Pivot, 'pivot')
    odom = []
    sub = node.create_subscription(Odometry, 'odom', odom.append, qos_profile_sensor_data)

    def yaw():
        q = odom[-1].pose.pose.orientation
        return 2.0 * math.atan2(q.z, q.w)
    try:
        assert pc.wait_for_server(timeout_sec=20)
        for angle in (0.6, -0.4):
            assert spin_until(node, lambda: len(odom) > 5, 5.0)
            spin_until(node, lambda: False, 1.0)        # let the fake catch up
            yaw0 = yaw()
            gh = send_goal(node, pc, Pivot.Goal(angle=angle),
                           lambda pred, t: spin_until(node, pred, t))
            assert gh.accepted
            res = gh.get_result_async()
            assert spin_until(node, res.done, 30.0)
            r = res.result().result
            assert r.success, (r.message, log_of(planner))
            # ideal fake drive: the odometry heading change is the requested one. The
            # result's angle is read when the mission ends, and a starved Python fake
            # may still be behind then (0.19..0.76 rad for 0.6 seen at load average 9),
            # so only its sign (+ = counter-clockwise) is checked here.
            assert math.copysign(1.0, r.angle) == math.copysign(1.0, angle)
            # once the fake has caught up, its odometry shows the full turn
            spin_until(node, lambda: False, 1.5)
            # (a starved fake also drops some references: 10 % seen at load average 3)
            assert yaw() - yaw0 == pytest.approx(angle, rel=0.15), (yaw() - yaw0, r.angle)
        bad = send_goal(node, pc, Pivot.Goal(angle=float('nan')),
                        lambda pred, t: spin_until(node, pred, t), timeout=10.0)
        assert not bad.accepted
    finally:
        node.destroy_subscription(sub)
        pc.destroy()


def test_refuses_to_start_without_drive_mode(graph):
    node = graph[0]
    lonely = NodeProcess('scvt_control', 'variator_planner',
                         ['--ros-args', '-r', '__ns:=/lonely', '-p', 'rate:=100.0'],
                         domain_id=DOMAIN, name='lonely_planner')
    client = ActionClient(node, FollowMission, '/lonely/follow_mission')
    try:
        assert lonely.wait_for_output('variator_planner ready', 40), log_of(lonely)
        assert client.wait_for_server(timeout_sec=20)
        gh = send(node, client, MISSION)
        assert gh.accepted
        r = wait_result(node, gh, 10.0)
        assert not r.result.success
        assert 'pivot_sequencer/state is unknown' in r.result.message, r.result.message
    finally:
        client.destroy()
        rc = lonely.stop()
    assert rc == 0 and 'Traceback' not in log_of(lonely), (rc, log_of(lonely))


def test_follows_the_node_clock_with_sim_time(graph):
    """use_sim_time: the plan runs on /clock (here 3x faster than the wall clock)."""
    from builtin_interfaces.msg import Time
    from rclpy.qos import qos_profile_sensor_data
    from rosgraph_msgs.msg import Clock
    node = graph[0]
    sim = planner_alone('simtime', '-p', 'use_sim_time:=true', '-p', 'energy_max_gap:=1.0')
    clock_pub = node.create_publisher(Clock, '/clock', 10)
    motor_pub = node.create_publisher(MotorState, '/simtime/motor/state', qos_profile_sensor_data)
    client = ActionClient(node, FollowMission, '/simtime/follow_mission')
    t_sim = [100.0]
    wall = [time.monotonic()]
    jumps = []            # every /clock advance [sim s]

    def tick():
        now = time.monotonic()
        t_sim[0] += 3.0 * (now - wall[0])
        jumps.append(3.0 * (now - wall[0]))
        wall[0] = now
        sec = int(t_sim[0])
        stamp = Time(sec=sec, nanosec=int((t_sim[0] - sec) * 1e9))
        clock_pub.publish(Clock(clock=stamp))
        motor_pub.publish(motor_state(stamp))
    timer = node.create_timer(0.005, tick)
    try:
        assert sim.wait_for_output('variator_planner ready', 40), log_of(sim)
        assert client.wait_for_server(timeout_sec=20)
        spin_until(node, lambda: False, 0.5)
        t_sent = t_sim[0]
        gh = send(node, client, 'name: sim\nsegments:\n  - {type: straight, distance: 1.0, '
                                'time: 3.0}\n')
        assert gh.accepted
        w0 = time.monotonic()
        r = wait_result(node, gh, 30.0)
        wall_time = time.monotonic() - w0
        sim_span = t_sim[0] - t_sent      # sim time this process saw from goal to result
        assert r.result.success, (r.result.message, log_of(sim))
        # sim seconds, at most the sim time this process saw pass from sending the goal to
        # the result. /clock comes from this (possibly starved) test process and advances
        # in jumps, and a planner that takes its tick late reads a clock that has run on
        # by then: no tighter upper bound holds (a fixed 4.0 s failed in CI at 4.05 s;
        # here 3.02-3.12 s, with jumps of at most 0.04-0.09 s)
        assert 3.0 - 1e-6 <= r.result.elapsed <= sim_span, \
            (r.result.elapsed, sim_span, max(jumps))
        assert wall_time < 0.9 * r.result.elapsed, wall_time       # ~1 s of wall time
        # energy on the message stamps (sim time): 60 W for at least the 3 s of the plan and
        # at most the sim time that passed between sending the goal and the result (the
        # integral starts at acceptance, and the clock's jumps can add a few tenths); on
        # wall time it would be ~60 J
        power = VOLTAGE * CURRENT
        assert 0.95 * power * 3.0 <= r.result.energy <= 1.02 * power * sim_span, \
            (r.result.energy, sim_span, r.result.elapsed)
    finally:
        node.destroy_timer(timer)
        client.destroy()
        rc = sim.stop()
    assert rc == 0 and 'Traceback' not in log_of(sim), (rc, log_of(sim))


def test_ctrl_c_mid_mission_aborts_the_goal_and_exits_clean(graph):
    """SIGINT while a mission runs: the client gets the goal's end (ABORTED, 'shutting
    down'), and the process exits 0 within a few seconds, without a traceback."""
    from action_msgs.msg import GoalStatus
    from rclpy.qos import qos_profile_sensor_data
    node = graph[0]
    p = planner_alone('ctrlc')
    motor_pub = node.create_publisher(MotorState, '/ctrlc/motor/state', qos_profile_sensor_data)
    client = ActionClient(node, FollowMission, '/ctrlc/follow_mission')
    feedback = []

    timer = node.create_timer(
        0.01, lambda: motor_pub.publish(motor_state(node.get_clock().now().to_msg())))
    try:
        assert p.wait_for_output('variator_planner ready', 40), log_of(p)
        assert client.wait_for_server(timeout_sec=20)
        # (a goal sent this early can lose its response: "failed to send response
        # (timeout)" in the planner's log, seen once on a loaded machine; send_goal
        # finds it in the status array then)
        gh = send(node, client, 'name: long\nsegments:\n  - {type: straight, distance: 5.0, '
                                'time: 20.0}\n', feedback=lambda f: feedback.append(f))
        assert gh.accepted
        assert spin_until(node, lambda: len(feedback) >= 3, 20.0), 'mission never ran'
        res = gh.get_result_async()
        p.signal(signal.SIGINT)
        t0 = time.monotonic()
        assert spin_until(node, res.done, 10.0), ('no result after Ctrl-C', log_of(p))
        assert res.result().status == GoalStatus.STATUS_ABORTED
        assert res.result().result.message == 'shutting down'
        p.proc.wait(10.0)
        exit_time = time.monotonic() - t0
    finally:
        node.destroy_timer(timer)
        client.destroy()
        rc = p.stop()
    assert rc == 0 and 'Traceback' not in log_of(p), (rc, log_of(p))
    assert 'shutting down during a mission' in log_of(p)
    assert 'never retrieved' not in log_of(p), log_of(p)   # no callback hit a destroyed node
    assert exit_time < 5.0, exit_time
