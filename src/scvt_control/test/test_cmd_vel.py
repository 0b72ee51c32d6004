"""
MOSTS driven by cmd_vel through the real graph, from this test's probe.

The plant (mosts_sim), shift_controller, pivot_sequencer and variator_planner are started by
mosts_bringup.launcher as `make demo` starts them (no recorder), and this test's probe
publishes geometry_msgs/Twist.

The simulation runs on the plant's /clock and every node follows it (use_sim_time). The
command streams last so long in simulated time, read from the stamps of odom and
joint_states (the plant's simulated time, 50 Hz), so a starved machine slows the whole
run down instead of shortening the strokes. The probe spins its own executor on the
test's thread, publishing cmd_vel at about 20 Hz (wall time) while it waits.

- NaN and infinite Twists are refused and logged, never forwarded: the reference stays
  REGULATE at neutral and the robot does not move;
- linear.x 0.5 m/s for 4 s (the time of 2 m; the ramps up and down are the same, so
  they cancel) drives the robot 2 m straight within 5 % (odom);
- a stream that stops: the robot keeps going for the command timeout, then the wheels
  come to rest and the variator to neutral (REGULATE 0);
- a mission goal is rejected while cmd_vel moves the robot and accepted once it has
  stopped; cmd_vel during the mission is ignored (a warning), the robot stands still;
- angular.z 0.5 rad/s: the pivot switch swings, then pi/2 / 0.5 s of the stream from
  the sequencer's PIVOT turn the robot 90 deg within 3 deg (odom yaw);
- with cmd_vel_stamped a planner of its own takes geometry_msgs/TwistStamped.

Distance and angle are read where the planner's motion ends (reference back at REGULATE,
the wheels slower than the sequencer's stopped_speed); at neutral the shift loop's
offset of a few hundredths of a degree lets the wheels creep on for a while (printed).
"""
import math
import os
import tempfile
import time

import pytest
import yaml

rclpy = pytest.importorskip('rclpy')
# the imports after the guard are a sorted block of their own (I100 compares across the guard)
from geometry_msgs.msg import Twist, TwistStamped  # noqa: E402, I100
from mosts_bringup.launcher import Graph, GraphOptions  # noqa: E402
from mosts_testing import free_domain_id, NodeProcess, workspace_root  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from scvt_core import interfaces as contract  # noqa: E402
from scvt_core.params import load_parameters  # noqa: E402
from scvt_core.vehicle import wrap_angle, yaw_of_quaternion  # noqa: E402
from scvt_msgs.action import FollowMission  # noqa: E402
from scvt_msgs.msg import PivotState, ShiftReference  # noqa: E402
from scvt_ros.qos import of  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

DOMAIN = free_domain_id()
# half real time: the shift loop's staleness limits are on the wall clock, so a stall of
# a loaded 2-core machine costs half as much simulated motion
RTF = float(os.environ.get('MOSTS_CMD_VEL_RTF', '0.5'))
STARTUP = 60.0                     # wall seconds for the graph to come up on a loaded machine
PUBLISH_PERIOD = 0.05              # cmd_vel period [s, wall]
WHEELS = (contract.JOINT_NAMES[1], contract.JOINT_NAMES[2])
VARIATOR = contract.JOINT_NAMES[3]
TIMEOUT = 0.5                      # the planner's cmd_vel.command_timeout [s]
# from the last command to the wheels at rest at neutral: the timeout, the ramp down from
# 0.5 m/s (v/a + a/j = 0.5 + 0.2 s; nothing is made up after a timeout), the probe's
# settle (0.3 s), 1 s for the shift loop to bring the variator to neutral and 1 s for a
# planner that takes its queued commands late on a loaded machine [s, simulated]
STOP_BUDGET = TIMEOUT + 0.7 + 0.3 + 1.0 + 1.0


def _stopped_wheel_speed() -> float:
    """
    Return the pivot sequencer's stopped_speed at the wheel: the graph's own 'at rest' [rad/s].

    stopped_speed is in config/pivot_sequencer.yaml, at the output shaft.
    """
    with open(os.path.join(workspace_root(), 'config', 'pivot_sequencer.yaml')) as fh:
        cfg = yaml.safe_load(fh)
    return (cfg['/**/pivot_sequencer']['ros__parameters']['stopped_speed']
            / load_parameters().vehicle.wheel_gear_ratio)


# 0.25 rad/s (18 mm/s at the rim, 4 % of the 6.85 rad/s of 0.5 m/s): at neutral
# (REGULATE) the shift loop's offset of a few hundredths of a degree lets the wheels creep
# below it for a while after a stop
STOPPED = _stopped_wheel_speed()


class Probe:
    """
    The test's node: cmd_vel out; odom, joint_states, the reference and the sequencer's state in.

    joint_states carries the wheels and the variator. Spun on the calling thread only.
    """

    def __init__(self, context):
        self.node = rclpy.create_node('cmd_vel_probe', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        n = self.node
        self.pub = n.create_publisher(Twist, contract.CMD_VEL.name, of(contract.CMD_VEL))
        self.odom = self.joints = self.seq = None
        self.sim_time = -math.inf        # the newest odom or joint_states stamp [s]
        self.refs = []                   # (stamp, mode, angle) of every shift reference
        n.create_subscription(Odometry, contract.ODOM.name, self._set('odom'),
                              of(contract.ODOM))
        n.create_subscription(JointState, contract.JOINT_STATES.name, self._set('joints'),
                              of(contract.JOINT_STATES))
        n.create_subscription(PivotState, contract.SEQUENCER_STATE.name, self._set('seq'),
                              of(contract.SEQUENCER_STATE))
        n.create_subscription(ShiftReference, contract.SHIFT_REFERENCE.name,
                              lambda m: self.refs.append((stamp_of(m), m.mode, m.variator_angle)),
                              of(contract.SHIFT_REFERENCE, 200))
        self.missions = ActionClient(n, FollowMission, 'follow_mission')
        self.command = None              # the Twist streamed, None: silence
        self._sent = -math.inf

    def _set(self, name):
        def store(msg):
            setattr(self, name, msg)
            if name != 'seq':
                self.sim_time = max(self.sim_time, stamp_of(msg))
        return store

    def now(self) -> float:
        """Return the simulated time: the newest plant stamp seen."""
        return self.sim_time

    def send(self, command) -> None:
        """Stream ``command`` from now on (None: silence); the first one goes out now."""
        self.command = command
        self._sent = -math.inf
        self.spin(0.0)

    def spin(self, timeout: float = 0.02) -> None:
        if self.command is not None and time.monotonic() - self._sent >= PUBLISH_PERIOD:
            self.pub.publish(self.command)
            self._sent = time.monotonic()
        self.executor.spin_once(timeout_sec=timeout)

    def wait(self, pred, timeout: float) -> bool:
        """Spin (streaming the command) until pred() or ``timeout`` wall seconds."""
        deadline = time.monotonic() + timeout
        while not pred():
            if time.monotonic() > deadline:
                return bool(pred())
            self.spin()
        return True

    def stream_for(self, command, sim_seconds: float) -> float:
        """Stream ``command`` for ``sim_seconds`` of simulated time; the sim time then."""
        self.send(command)
        t0 = self.now()
        assert self.wait(lambda: self.now() - t0 >= sim_seconds, 20.0 * sim_seconds / RTF + 20), \
            'simulated time stands still'
        return self.now()

    def pose(self):
        p, q = self.odom.pose.pose.position, self.odom.pose.pose.orientation
        return p.x, p.y, yaw_of_quaternion(q.x, q.y, q.z, q.w)

    def wheel_speeds(self):
        m = self.joints
        return tuple(m.velocity[m.name.index(j)] for j in WHEELS)

    def variator_angle(self) -> float:
        m = self.joints
        return m.position[m.name.index(VARIATOR)]

    def at_rest(self, tol: float = STOPPED) -> bool:
        """Both wheels slower than ``tol`` [rad/s]."""
        return self.joints is not None and max(map(abs, self.wheel_speeds())) < tol

    def settle(self, sim_seconds: float = 0.3, timeout: float = 30.0) -> bool:
        """
        Wait until the planner's reference is REGULATE (neutral) and the wheels stay at rest.

        They must stay at rest for ``sim_seconds`` of simulated time.
        """
        since = [None]

        def settled():
            neutral = self.refs and self.refs[-1][1] == ShiftReference.MODE_REGULATE
            if not (self.at_rest() and neutral):
                since[0] = None
                return False
            since[0] = self.now() if since[0] is None else since[0]
            return self.now() - since[0] >= sim_seconds
        return self.wait(settled, timeout / RTF)

    def send_goal(self, mission_yaml: str, timeout: float = 30.0):
        """Send a follow_mission goal; return its goal handle (accepted or not)."""
        assert self.wait(self.missions.server_is_ready, timeout), 'no follow_mission server'
        fut = self.missions.send_goal_async(FollowMission.Goal(mission_yaml=mission_yaml))
        assert self.wait(fut.done, timeout), 'no goal response'
        return fut.result()

    def close(self) -> None:
        self.missions.destroy()
        self.executor.shutdown()
        self.node.destroy_node()


def stamp_of(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def twist(vx: float = 0.0, wz: float = 0.0, **other) -> Twist:
    t = Twist()
    t.linear.x, t.angular.z = float(vx), float(wz)
    for name, value in other.items():
        part, axis = name.split('_')
        setattr(getattr(t, part), axis, float(value))
    return t


@pytest.fixture(scope='module')
def rig():
    log_dir = tempfile.mkdtemp(prefix='mosts-cmd-vel-')
    graph = Graph(GraphOptions(hardware='sim', record=False, use_sim_time=True,
                               real_time_factor=RTF, log_dir=log_dir, domain_id=DOMAIN))
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    probe = None
    try:
        graph.start()
        probe = Probe(context)
        up = probe.wait(lambda: probe.odom is not None and probe.joints is not None
                        and probe.seq is not None and probe.seq.state == PivotState.STATE_DRIVE
                        and probe.pub.get_subscription_count() > 0 and len(probe.refs) > 0,
                        STARTUP)
        assert up, f'graph did not come up\n{graph.logs()}'
        yield graph, probe
    finally:
        if probe is not None:
            probe.close()
        rclpy.try_shutdown(context=context)
        codes = graph.stop()
        assert all(c in (0, -2) for c in codes.values()), f'unclean exits {codes}\n{graph.logs()}'


def planner_log(graph) -> str:
    return graph.procs['variator_planner'].output()


def test_nan_and_inf_are_refused_and_never_forwarded(rig):
    graph, probe = rig
    assert probe.settle()
    x0, y0, yaw0 = probe.pose()
    n_refs = len(probe.refs)
    bad = [twist(math.nan, 0.0), twist(0.0, math.inf), twist(-math.inf, 0.3),
           twist(0.5, 0.0, linear_y=math.nan), twist(0.5, 0.0, angular_x=-math.inf)]
    for t in bad:
        probe.stream_for(t, 0.4)
    probe.send(None)
    probe.wait(lambda: False, 0.5)
    x, y, yaw = probe.pose()
    refs = probe.refs[n_refs:]
    print(f'NaN/inf: {len(refs)} references, moved {math.hypot(x - x0, y - y0) * 1e3:.2f} mm, '
          f'{math.degrees(wrap_angle(yaw - yaw0)):+.3f} deg')
    assert refs, 'the planner stopped publishing its reference'
    assert all(m == ShiftReference.MODE_REGULATE and a == 0.0 for _, m, a in refs), \
        'a refused command reached the shift controller'
    assert math.hypot(x - x0, y - y0) < 1e-3 and abs(wrap_angle(yaw - yaw0)) < 1e-3
    assert probe.at_rest()
    log = planner_log(graph)
    assert 'refused: every component must be finite' in log, log[-3000:]
    assert 'nan' in log and 'inf' in log


def test_linear_x_stream_drives_two_metres_straight(rig):
    graph, probe = rig
    assert probe.settle()
    x0, y0, yaw0 = probe.pose()
    probe.stream_for(twist(0.5), 4.0)             # 2 m at 0.5 m/s
    probe.send(twist())                            # released: zero commands
    assert probe.settle(0.0), 'the robot did not come to rest'
    x, y, yaw = probe.pose()                       # where the planner's motion ended
    probe.settle(0.5)
    probe.send(None)
    along = (x - x0) * math.cos(yaw0) + (y - y0) * math.sin(yaw0)
    across = -(x - x0) * math.sin(yaw0) + (y - y0) * math.cos(yaw0)
    creep = math.hypot(probe.pose()[0] - x, probe.pose()[1] - y)
    print(f'drive: {along:.4f} m along ({100 * (along - 2.0) / 2.0:+.2f} %), '
          f'{across * 1e3:+.2f} mm across, heading '
          f'{math.degrees(wrap_angle(yaw - yaw0)):+.3f} deg; {creep * 1e3:.1f} mm more at '
          'neutral in the 0.5 s after')
    assert along == pytest.approx(2.0, rel=0.05), planner_log(graph)[-3000:]
    assert abs(across) < 0.01 and abs(wrap_angle(yaw - yaw0)) < math.radians(0.5)


def test_stopping_the_stream_stops_the_robot(rig):
    graph, probe = rig
    assert probe.settle()
    x0, y0, _ = probe.pose()
    t_last = probe.stream_for(twist(0.5), 2.0)
    moving_at_silence = max(map(abs, probe.wheel_speeds()))
    probe.send(None)                               # the stream stops, no zero command
    # still driving within the timeout
    probe.wait(lambda: probe.now() - t_last >= 0.6 * TIMEOUT, 30.0)
    still_moving = max(map(abs, probe.wheel_speeds()))
    assert probe.settle(), 'the wheels do not come to rest'
    t_rest = probe.now()
    creep, theta = [0.0], [0.0]

    def watch():
        creep[0] = max(creep[0], *map(abs, probe.wheel_speeds()))
        theta[0] = max(theta[0], abs(probe.variator_angle()))
        return probe.now() - t_rest >= 1.0
    probe.wait(watch, 30.0)
    x, y, _ = probe.pose()
    _, mode, angle = probe.refs[-1]
    print(f'stop: {moving_at_silence:.2f} rad/s at the last command, {still_moving:.2f} rad/s '
          f'{0.6 * TIMEOUT:.2f} s later, at rest {t_rest - t_last:.2f} s after it, '
          f'{math.hypot(x - x0, y - y0):.3f} m in all; in the second after: wheels at most '
          f'{creep[0]:.3f} rad/s, variator at most {math.degrees(theta[0]):.4f} deg')
    assert moving_at_silence > 4.0 and still_moving > 4.0      # 6.85 rad/s at 0.5 m/s
    assert t_rest - t_last < STOP_BUDGET
    assert mode == ShiftReference.MODE_REGULATE and angle == 0.0
    assert creep[0] < STOPPED and theta[0] < math.radians(0.1)


def test_missions_and_cmd_vel_take_turns(rig):
    graph, probe = rig
    assert probe.settle()
    still = 'name: still\nsegments:\n  - {type: wait, time: 2.0}\n'
    probe.stream_for(twist(0.3), 1.0)
    rejected = probe.send_goal(still)
    assert not rejected.accepted and not probe.at_rest()
    probe.send(twist())
    assert probe.settle()
    gh = probe.send_goal(still)
    assert gh.accepted, planner_log(graph)[-3000:]
    result = gh.get_result_async()
    x0, y0, _ = probe.pose()
    probe.send(twist(0.5))                         # ignored while the mission runs
    moved = [0.0]

    def done():
        moved[0] = max(moved[0], *map(abs, probe.wheel_speeds()))
        return result.done()
    assert probe.wait(done, 30.0 / RTF)
    probe.send(None)
    x, y, _ = probe.pose()
    log = planner_log(graph)
    print(f'missions: rejected while driving, then {result.result().result.message!r}; '
          f'wheels at most {moved[0]:.3f} rad/s and {math.hypot(x - x0, y - y0) * 1e3:.1f} mm '
          'under cmd_vel during the mission')
    assert result.result().result.success
    # 0.5 m/s for the 2 s of the mission would be 6.85 rad/s and 1 m; the creep at
    # neutral is a few tenths of a rad/s and millimetres
    assert moved[0] < 1.0 and math.hypot(x - x0, y - y0) < 0.05
    assert 'rejected: cmd_vel moves the robot' in log
    assert 'cmd_vel ignored: a mission runs' in log


def test_angular_z_stream_turns_ninety_degrees(rig):
    graph, probe = rig
    assert probe.settle()
    _, _, yaw0 = probe.pose()
    w = 0.5
    probe.send(twist(0.0, w))
    # the planner asks for PIVOT after mode_hold and the switch swings (pivot.switch_time)
    assert probe.wait(lambda: probe.seq.state == PivotState.STATE_PIVOT, 30.0 / RTF), \
        planner_log(graph)[-3000:]
    probe.stream_for(twist(0.0, w), (math.pi / 2) / w)
    probe.send(twist())
    assert probe.settle(0.0), 'the robot did not come to rest'
    _, _, yaw = probe.pose()                       # where the planner's motion ended
    probe.settle(0.5)
    probe.send(None)
    turned = math.degrees(wrap_angle(yaw - yaw0))
    drift = math.degrees(wrap_angle(probe.pose()[2] - yaw))
    print(f'turn: {turned:.3f} deg ({turned - 90.0:+.3f} deg); {drift:+.3f} deg more at '
          'neutral in the 0.5 s after')
    assert turned == pytest.approx(90.0, abs=3.0), planner_log(graph)[-3000:]


def test_cmd_vel_stamped_takes_twist_stamped():
    """
    A planner of its own with cmd_vel_stamped: a TwistStamped reaches the follower.

    The planner runs in the namespace /stamped, without the graph; a NaN TwistStamped is
    refused and logged.
    """
    proc = NodeProcess('scvt_control', 'variator_planner', [
        '--ros-args', '-r', '__ns:=/stamped', '-p', 'cmd_vel_stamped:=true'],
        domain_id=DOMAIN, name='stamped_planner')
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    node = rclpy.create_node('stamped_probe', namespace='/stamped', context=context)
    try:
        pub = node.create_publisher(TwistStamped, contract.CMD_VEL.name, of(contract.CMD_VEL))
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + STARTUP
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert pub.get_subscription_count() == 1, proc.output()
        msg = TwistStamped()
        msg.twist.linear.x = math.nan
        while 'refused' not in proc.output() and time.monotonic() < deadline:
            pub.publish(msg)
            executor.spin_once(timeout_sec=0.1)
        assert 'cmd_vel (linear.x nan' in proc.output(), proc.output()
        executor.shutdown()
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        assert proc.stop() in (0, -2), proc.output()
