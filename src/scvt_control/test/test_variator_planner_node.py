"""
variator_planner node in its own process.

With the whole graph (plant, shift_controller, pivot_sequencer, planner, each its own
process) on the plant's /clock: a mission with a pivot completes, and the planner's
time is the simulated time. Against a small simulated robot in this test's probe
(:class:`FakeRobot`: motor/state, joint_states from the references, and a pivot
sequencer that takes switch_mode goals but never answers them while its latched state
follows them): a lost switch_mode answer is recovered from the sequencer's state, a
second goal and parameter changes are refused while a mission runs, refusals give their
reasons, cancel ramps to neutral, Ctrl-C mid-mission ends the goal, one node.
"""
import math
import os
import time

import mosts_testing as testing
import pytest

DOMAIN = testing.free_domain_id()

rclpy = pytest.importorskip('rclpy')
# the imports after the guard are a sorted block of their own (I100 compares across the guard)
from action_msgs.msg import GoalStatus  # noqa: E402, I100
from mosts_testing.ros_helpers import (current, Probe, PROCESS_STARTUP, stamp_of,  # noqa: E402
                                       stop_cleanly)
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.action import ActionClient, ActionServer, CancelResponse, GoalResponse  # noqa: E402
from rclpy.task import Future  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from scvt_core import interfaces as graph  # noqa: E402
from scvt_core.params import load_parameters  # noqa: E402
from scvt_core.planning import load_mission, plan_mission  # noqa: E402
from scvt_msgs.action import FollowMission, SwitchMode  # noqa: E402
from scvt_msgs.msg import MissionState, MotorState, PivotState, ShiftReference  # noqa: E402
from scvt_ros.qos import of  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

ROOT = testing.workspace_root()
CFG = os.path.join(ROOT, 'config')
PARAMS = load_parameters()
MOTOR_SPEED, VOLTAGE, CURRENT = 720.0, 12.0, 5.0      # the fake robot's motor (60 W)
# The fake robot is kinematic, not a plant: the planner follows its plan feed-forward
# (the rotation feedback is tested in scvt_core's runner tests and here with the plant)
FAKE_ROBOT_PARAMS = ('position_gain:=0.0', 'switch_speed:=100.0', 'motor_timeout:=1.0',
                     'require_controller:=false',
                     'energy_max_gap:=1.0')

SHORT = """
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
GRAPH_MISSION = """
name: graph
segments:
  - {type: straight, label: run, distance: 1.0, time: 2.0}
  - {type: pivot, label: left, angle_deg: 45, direction: ccw, time: 1.5}
"""
# the whole graph at half real time: headroom for five processes on a 2-core machine
GRAPH_RTF = 0.5


def planned(text):
    """Return the plan of a mission text (its duration, distance and segments)."""
    return plan_mission(load_mission(text), PARAMS, predict=False)


class FakeRobot:
    """
    On the probe's node while started: a kinematic drive and a pivot sequencer.

    The drive publishes motor/state and joint_states; its variator angle is the reference
    (the wheels integrated on the references' stamps, so a starved test process does not
    distort them). The pivot sequencer: ``pivot_sequencer/state`` (latched) as the test sets
    it, and a switch_mode server that accepts every goal and lets its latched state go to
    the target (STOPPING, SWITCHING, the mode) without ever answering.
    """

    def __init__(self, node):
        self.node = node
        self.state_pub = self.server = self.state_timer = self.drive_timer = None
        self.goals, self.unanswered = [], []

    # -- the pivot sequencer ---------------------------------------------------------
    def sequencer(self, state=PivotState.STATE_DRIVE, name='DRIVE'):
        """Publish the latched sequencer state (and serve switch_mode from now on)."""
        n = self.node
        if self.state_pub is None:
            self.state_pub = n.create_publisher(PivotState, graph.SEQUENCER_STATE.name,
                                                of(graph.SEQUENCER_STATE))
            self.server = ActionServer(n, SwitchMode, 'switch_mode',
                                       execute_callback=self._switch,
                                       goal_callback=lambda _g: GoalResponse.ACCEPT,
                                       cancel_callback=lambda _g: CancelResponse.ACCEPT)
            self.state_timer = n.create_timer(0.1, self._publish_state)
        self.seq = (state, name)
        self._publish_state()

    def _publish_state(self):
        if self.state_pub is not None:
            msg = PivotState(state=self.seq[0], state_name=self.seq[1], detail='fake')
            msg.header.stamp = self.node.get_clock().now().to_msg()
            self.state_pub.publish(msg)

    async def _switch(self, goal_handle):
        pivot = goal_handle.request.target_mode == SwitchMode.Goal.MODE_PIVOT
        self.goals.append('pivot' if pivot else 'drive')
        steps = [(PivotState.STATE_STOPPING, 'STOPPING'),
                 ((PivotState.STATE_SWITCHING_TO_PIVOT, 'SWITCHING_TO_PIVOT') if pivot
                  else (PivotState.STATE_SWITCHING_TO_DRIVE, 'SWITCHING_TO_DRIVE')),
                 ((PivotState.STATE_PIVOT, 'PIVOT') if pivot
                  else (PivotState.STATE_DRIVE, 'DRIVE'))]
        if self.seq[1] != steps[-1][1]:
            def advance():
                self.sequencer(*steps.pop(0))
                if not steps:
                    self.node.destroy_timer(timer)
            timer = self.node.create_timer(0.2, advance)
        never = Future()                  # the answer that is lost
        self.unanswered.append(never)
        await never
        goal_handle.abort()
        return SwitchMode.Result(success=False, message='test ended')

    # -- the drive -------------------------------------------------------------------
    def drive(self):
        n = self.node
        self.theta, self.t_ref = 0.0, None
        self.wheel = [0.0, 0.0]               # left, right wheel angles [rad]
        self.motor_pub = n.create_publisher(MotorState, graph.MOTOR_STATE.name,
                                            of(graph.MOTOR_STATE))
        self.joint_pub = n.create_publisher(JointState, graph.JOINT_STATES.name,
                                            of(graph.JOINT_STATES))
        self.drive_timer = n.create_timer(0.01, self._tick)

    def wheel_speeds(self):
        """Left and right wheel speeds [rad/s] at the present variator angle."""
        w = math.tan(self.theta) * MOTOR_SPEED / PARAMS.vehicle.wheel_gear_ratio
        pivot = self.state_pub is not None and self.seq[1] == 'PIVOT'
        return (-w if pivot else w), w

    def on_reference(self, msg):
        if self.drive_timer is None:
            return
        t = stamp_of(msg)
        if self.t_ref is not None and 0.0 < t - self.t_ref < 0.5:
            left, right = self.wheel_speeds()
            self.wheel[0] += left * (t - self.t_ref)
            self.wheel[1] += right * (t - self.t_ref)
        self.t_ref = t
        self.theta = msg.variator_angle

    def _tick(self):
        stamp = self.node.get_clock().now().to_msg()
        m = MotorState(armature_voltage=VOLTAGE, armature_current=CURRENT, speed=MOTOR_SPEED)
        m.header.stamp = stamp
        self.motor_pub.publish(m)
        left, right = self.wheel_speeds()
        j = JointState(name=list(graph.JOINT_NAMES))
        j.header.stamp = stamp
        j.position = [0.0, self.wheel[0], self.wheel[1], self.theta]
        j.velocity = [MOTOR_SPEED, left, right, 0.0]
        self.joint_pub.publish(j)

    def stop(self, spin):
        """
        Destroy every entity (the graph test runs the real nodes on these names).

        The goals never answered end first (``spin(seconds)`` lets them).
        """
        n = self.node
        for fut in self.unanswered:
            if not fut.done():
                fut.set_result(None)
        spin(0.2)
        if self.drive_timer is not None:
            n.destroy_timer(self.drive_timer)
            n.destroy_publisher(self.motor_pub)
            n.destroy_publisher(self.joint_pub)
            self.drive_timer = None
        if self.state_pub is not None:
            n.destroy_timer(self.state_timer)
            n.destroy_publisher(self.state_pub)
            self.server.destroy()
            self.state_pub = self.server = None


class PlannerProbe(Probe):

    def __init__(self):
        super().__init__('variator_planner_probe')
        n = self.node
        # only the messages of the running test are kept (ros_helpers.current)
        self.refs, self.states = [], []
        self.since = 0.0
        self.clock = None
        self.odom = None
        self.robot = FakeRobot(n)
        n.create_subscription(ShiftReference, graph.SHIFT_REFERENCE.name, self._on_ref,
                              of(graph.SHIFT_REFERENCE, depth=100))
        n.create_subscription(MissionState, graph.MISSION_STATE.name, self._on_state,
                              of(graph.MISSION_STATE))
        n.create_subscription(Clock, graph.CLOCK.name, self._on_clock, of(graph.CLOCK))
        n.create_subscription(Odometry, graph.ODOM.name, self._on_odom, of(graph.ODOM))
        self.client = ActionClient(n, FollowMission, 'follow_mission')

    def _on_ref(self, msg):
        if not current(msg, self.since):
            return
        self.refs.append(msg)
        del self.refs[:-20000]
        self.robot.on_reference(msg)

    def _on_state(self, msg):
        if current(msg, self.since):
            self.states.append(msg)

    def _on_clock(self, msg):
        self.clock = msg.clock.sec + msg.clock.nanosec * 1e-9

    def _on_odom(self, msg):
        self.odom = msg

    def reset(self):
        self.robot.stop(self.spin_for)
        self.robot = FakeRobot(self.node)
        self.since = self.node.get_clock().now().nanoseconds * 1e-9
        self.refs.clear()
        self.states.clear()

    def now(self):
        return self.node.get_clock().now().nanoseconds * 1e-9

    def caught_up(self, since, timeout=20.0):
        """
        Wait until the references stamped 0.5 s after ``since`` came.

        On a loaded machine this probe works through a backlog of the reliable stream.
        """
        assert self.wait(lambda: self.refs and stamp_of(self.refs[-1]) > since + 0.5,
                         timeout), 'no references after the end'

    def mission(self, text='', mission_file='', feedback=None, settle=0.5):
        return self.send_goal(self.client, FollowMission.Goal(mission_yaml=text,
                                                              mission_file=mission_file),
                              feedback_callback=feedback, settle=settle)

    def refused(self, text='', mission_file='', timeout=30.0):
        """Return the message of a mission goal that was accepted and then aborted."""
        gh = self.mission(text, mission_file)
        assert gh.accepted
        r = self.result(gh, timeout)
        assert r.status == GoalStatus.STATUS_ABORTED and not r.result.success, r
        return r.result.message


@pytest.fixture(scope='module')
def probe():
    with PlannerProbe.running() as p:
        yield p
        p.reset()


@pytest.fixture
def ros(probe):
    probe.reset()
    yield probe
    probe.reset()


def node(pkg, exe, *params, name=None, ros_args=()):
    """Start a node of the graph with the workspace's parameter files and overrides."""
    extra = [a for p in params for a in ('-p', f'{exe}:{p}')]
    return testing.NodeProcess(
        pkg, exe, ['--ros-args', *ros_args, '--params-file', os.path.join(CFG, 'mosts.yaml'),
                   '--params-file', os.path.join(CFG, f'{exe}.yaml'), *extra],
        domain_id=DOMAIN, name=name or exe)


def planner(*params, name='variator_planner', ros_args=()):
    return node('scvt_control', 'variator_planner', *params, name=name, ros_args=ros_args)


def ready(ros, proc):
    """
    Assert that the planner is up and this probe sees it.

    It sees its mission/state (stamped since the test began: this planner's) and its
    follow_mission server.
    """
    assert proc.wait_for_output('variator_planner ready', PROCESS_STARTUP), proc.output()
    assert ros.wait(lambda: ros.states and ros.client.server_is_ready(), PROCESS_STARTUP), \
        proc.output()


def test_mission_through_the_graph_on_the_plants_clock(ros):
    """
    A mission with a pivot completes through the whole graph, on the plant's simulated time.

    The graph: plant (publish_clock, half real time) + shift_controller + pivot_sequencer +
    planner, all on use_sim_time. The mission with a pivot completes, its elapsed time is
    simulated time (at least the plan's, at most what this test saw of /clock from the goal
    to the result) and took about twice as long on the wall clock.
    """
    sim = ('use_sim_time:=true',)
    procs = [node('mosts_sim', 'plant', 'publish_clock:=true',
                  f'real_time_factor:={GRAPH_RTF}'),
             node('scvt_control', 'shift_controller', *sim),
             node('scvt_control', 'pivot_sequencer', *sim),
             planner(*sim)]
    plan = planned(GRAPH_MISSION)
    try:
        ready(ros, procs[3])
        # the graph is up: states flow, the sequencer says DRIVE
        assert ros.wait(lambda: ros.odom is not None and ros.clock is not None
                        and ros.states, PROCESS_STARTUP), [p.output() for p in procs]
        ros.spin_for(2.0)
        feedback = []
        sim0, wall0 = ros.clock, time.monotonic()       # before the goal: bounds from above
        gh = ros.mission(GRAPH_MISSION, feedback=lambda m: feedback.append(m.feedback))
        assert gh.accepted
        r = ros.result(gh, 60.0 + 3.0 * plan.duration / GRAPH_RTF)
        sim_span, wall = ros.clock - sim0, time.monotonic() - wall0
        ros.spin_for(0.5)
        o = ros.odom
        yaw = 2.0 * math.atan2(o.pose.pose.orientation.z, o.pose.pose.orientation.w)
        print(f'\ngraph mission: {r.result.message}, {r.result.elapsed:.2f} s (plan '
              f'{plan.duration:.2f} s, sim seen {sim_span:.2f} s, wall {wall:.2f} s), '
              f'{r.result.distance:.2f} m, {r.result.energy:.1f} J; odom x '
              f'{o.pose.pose.position.x:.3f} y {o.pose.pose.position.y:.3f} yaw '
              f'{math.degrees(yaw):.1f} deg')
        assert r.status == GoalStatus.STATUS_SUCCEEDED and r.result.success, \
            (r.result.message, procs[3].output()[-3000:], procs[2].output()[-3000:])
        assert plan.duration - 1e-6 <= r.result.elapsed <= sim_span
        # the simulated clock, not the wall's: at half real time the wall took twice as long
        assert wall > 1.5 * r.result.elapsed
        assert r.result.distance == pytest.approx(plan.total_distance, rel=0.01)
        assert r.result.energy > 0.0
        assert o.pose.pose.position.x == pytest.approx(1.0, abs=0.2)
        assert math.degrees(yaw) == pytest.approx(45.0, abs=15.0)
        assert {f.segment_label for f in feedback} >= {'run', 'left'}
        assert ros.wait(lambda: ros.states[-1].segment_type == MissionState.SEGMENT_DONE,
                        10.0), ros.states[-1]
    finally:
        stop_cleanly(*reversed(procs))


def test_a_lost_switch_answer_is_recovered_from_the_sequencers_state(ros):
    """
    A switch_mode goal the sequencer never answers is recovered from its latched state.

    The sequencer takes each switch_mode goal and never answers it; its latched state goes
    to the target mode: the planner takes that as the switch done, and the mission
    completes. While it runs, a second goal and a parameter change are refused.
    """
    proc = planner(*FAKE_ROBOT_PARAMS, name='planner_lost_answer')
    ros.robot.sequencer()
    ros.robot.drive()
    plan = planned(SHORT)
    try:
        ready(ros, proc)
        ros.spin_for(1.0)
        feedback = []
        gh = ros.mission(SHORT, feedback=lambda m: feedback.append(m.feedback))
        assert gh.accepted
        assert ros.wait(lambda: len(feedback) >= 3, 20.0), proc.output()
        second = ros.mission(LONG, settle=0.0)
        assert not second.accepted
        res = ros.set_parameter('variator_planner', 'stop_accel', 1.0)
        assert not res.successful and 'mission runs' in res.reason, res
        r = ros.result(gh, 60.0)
        assert r.status == GoalStatus.STATUS_SUCCEEDED and r.result.success, \
            (r.result.message, proc.output())
        # a request the sequencer is slow to take up is asked again: the same target
        targets = [g for k, g in enumerate(ros.robot.goals)
                   if k == 0 or g != ros.robot.goals[k - 1]]
        assert targets == ['pivot', 'drive'], ros.robot.goals
        assert r.result.elapsed >= plan.duration - 1e-6     # a late switch makes it later
        assert r.result.distance == pytest.approx(plan.total_distance, rel=0.01)
        # energy from motor/state: 60 W over the mission
        assert r.result.energy == pytest.approx(VOLTAGE * CURRENT * r.result.elapsed, rel=0.1)
        assert {'out', 'turn', 'back'} <= {f.segment_label for f in feedback}
        assert max(f.segment_count for f in feedback) == len(plan.segments)
        assert all(a.energy <= b.energy + 1e-9 for a, b in zip(feedback, feedback[1:]))
        track = [m for m in ros.refs if m.mode == ShiftReference.MODE_TRACK]
        assert track and max(m.variator_angle for m in track) > 0.0
        assert all(math.isfinite(m.variator_angle) for m in ros.refs)
        ros.caught_up(ros.now())
        assert ros.refs[-1].mode == ShiftReference.MODE_REGULATE
        assert ros.refs[-1].variator_angle == 0.0
        assert ros.wait(lambda: ros.states[-1].segment_type == MissionState.SEGMENT_DONE, 5.0)
        seen = {s.segment_type for s in ros.states}
        assert {MissionState.SEGMENT_STRAIGHT, MissionState.SEGMENT_SWITCH_TO_PIVOT,
                MissionState.SEGMENT_PIVOT, MissionState.SEGMENT_SWITCH_TO_DRIVE} <= seen, seen
        # no mission: parameters change again
        assert ros.set_parameter('variator_planner', 'stop_accel', 1.0).successful
    finally:
        stop_cleanly(proc)


def test_refusals_with_their_reasons(ros):
    proc = planner(*FAKE_ROBOT_PARAMS, name='planner_refusals')
    try:
        ready(ros, proc)
        # nobody says the sequencer's state
        msg = ros.refused(SHORT)
        assert 'pivot_sequencer/state is unknown' in msg, msg
        # the sequencer not in DRIVE
        ros.robot.sequencer(PivotState.STATE_PIVOT, 'PIVOT')
        ros.spin_for(0.5)
        msg = ros.refused(SHORT)
        assert 'pivot_sequencer/state is PIVOT' in msg and 'DRIVE only' in msg, msg
        # in DRIVE, but no motor/state and joint_states
        ros.robot.sequencer()
        ros.spin_for(0.5)
        msg = ros.refused(SHORT)
        assert 'no fresh motor/state' in msg and 'joint_states' in msg, msg
        # a missing file, an invalid mission
        ros.robot.drive()
        ros.spin_for(1.0)
        msg = ros.refused(mission_file='no_such_mission.yaml')
        assert 'invalid mission' in msg and 'not found' in msg, msg
        msg = ros.refused('name: bad\nsegments:\n  - {type: straight, distance: 50, time: 1}\n')
        assert 'invalid mission' in msg and 'segments[0]' in msg, msg
        msg = ros.refused('name: empty\n')
        assert 'invalid mission' in msg, msg
    finally:
        stop_cleanly(proc)


def _long_mission(ros, proc):
    """LONG sent to ``proc`` on the fake robot in DRIVE: (its goal handle, its feedback)."""
    ros.robot.sequencer()
    ros.robot.drive()
    ready(ros, proc)
    ros.spin_for(1.0)
    feedback = []
    gh = ros.mission(LONG, feedback=lambda m: feedback.append(m.feedback))
    assert gh.accepted
    return gh, feedback


def test_cancel_ramps_to_neutral(ros):
    proc = planner(*FAKE_ROBOT_PARAMS, name='planner_cancel')
    try:
        gh, feedback = _long_mission(ros, proc)
        # well into the run: the variator off neutral
        assert ros.wait(lambda: feedback and feedback[-1].elapsed > 2.5, 30.0), proc.output()
        ros.refs.clear()
        cancel = gh.cancel_goal_async()
        assert ros.wait(cancel.done, 10.0)
        r = ros.result(gh, 30.0)
        assert r.status == GoalStatus.STATUS_CANCELED, r
        assert not r.result.success and 'cancel' in r.result.message, r.result.message
        ros.caught_up(ros.now())
        track = [m for m in ros.refs if m.mode == ShiftReference.MODE_TRACK]
        assert len(track) > 10
        assert abs(track[0].variator_angle) > 0.05            # it started off neutral
        # a ramp: the reference moves no faster than its own stated rate between two
        # stamps (no jump, whatever the ticks' spacing), and it ends at neutral
        stamps = [stamp_of(m) for m in track]
        peak_rate = max(abs(m.variator_velocity) for m in track)
        assert peak_rate < 0.5
        for a, b, ta, tb in zip(track, track[1:], stamps, stamps[1:]):
            assert abs(b.variator_angle - a.variator_angle) <= \
                1.5 * peak_rate * (tb - ta) + 1e-4, (a.variator_angle, b.variator_angle, tb - ta)
        assert abs(track[-1].variator_angle) < 0.01
        assert ros.refs[-1].mode == ShiftReference.MODE_REGULATE
        assert ros.refs[-1].variator_angle == 0.0
        assert ros.wait(lambda: ros.states[-1].segment_type == MissionState.SEGMENT_ABORTED,
                        5.0), ros.states[-1]
    finally:
        stop_cleanly(proc)


def test_ctrl_c_mid_mission_aborts_the_goal_and_exits_0(ros):
    proc = planner(*FAKE_ROBOT_PARAMS, name='planner_ctrl_c')
    try:
        gh, feedback = _long_mission(ros, proc)
        assert ros.wait(lambda: len(feedback) >= 3, 20.0), 'mission never ran'
        ros.interrupt_goal(proc, gh)
        proc.proc.wait(30.0)
    finally:
        stop_cleanly(proc)
    assert 'never retrieved' not in proc.output(), proc.output()


def test_ctrl_c_while_a_least_energy_plan_is_computed_aborts_the_goal(ros):
    # the paper's least-energy mission: seconds of optimisation, in a worker process
    proc = planner(name='planner_ctrl_c_planning')
    try:
        ready(ros, proc)
        gh = ros.mission(mission_file=os.path.join(CFG, 'missions', 'paper_least_energy.yaml'))
        assert gh.accepted
        assert ros.wait(lambda: 'optimising its least_energy moves' in proc.output(), 30.0), \
            proc.output()
        ros.interrupt_goal(proc, gh)
        assert proc.proc.wait(30.0) == 0, proc.output()
    finally:
        stop_cleanly(proc)


def test_one_node_in_the_graph(ros):
    # (a namespace of its own: an earlier test's planner may linger in the graph)
    proc = planner(name='planner_one_node', ros_args=('-r', '__ns:=/one_node',
                                                      '-r', '__node:=variator_planner'))
    try:
        assert proc.wait_for_output('variator_planner ready', PROCESS_STARTUP), proc.output()
        assert len(ros.nodes_named('variator_planner', '/one_node',
                                   timeout=PROCESS_STARTUP)) == 1, ros.node_names()
    finally:
        stop_cleanly(proc)
