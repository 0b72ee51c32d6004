"""
The plant node in its own process: topics, services, watchdog, parameters, /clock, regulation.

The hardware-interface topics, services, the command watchdog, run-time parameters, /clock,
the open-loop instability of the paper force model, and regulation with the
shift_controller node in another process.

Values and counts are asserted, no wall-clock timing (shared 2-core machine).
"""
import math
import os
import signal

import mosts_testing as testing
import pytest

DOMAIN = testing.free_domain_id()

rclpy = pytest.importorskip('rclpy')
# the imports that need rclpy follow the skip, so their order starts again here (I100)
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402, I100
from mosts_testing.ros_helpers import (current, Probe, probe_fixture,  # noqa: E402
                                       PROCESS_STARTUP, stamp_of, stop_cleanly)
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from scvt_core import interfaces  # noqa: E402
from scvt_core.params import load_parameters  # noqa: E402
from scvt_msgs.msg import (MotorState, PivotSwitchState, ScvtState, ShiftCommand,  # noqa: E402
                           ShiftReference)
from scvt_msgs.srv import SetPlantState  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402

ROOT = testing.workspace_root()
MOSTS_YAML = os.path.join(ROOT, 'config', 'mosts.yaml')
PLANT_YAML = os.path.join(ROOT, 'config', 'plant.yaml')
CTRL_YAML = os.path.join(ROOT, 'config', 'shift_controller.yaml')
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
SCVT = load_parameters().scvt


class PlantProbe(Probe):
    """
    Probe of the plant node: its topics, the commands it gets, its service clients.

    Records the plant's topics (the newest message and a count of each); publishes shift
    commands and references; holds the plant's service clients.
    """

    def __init__(self):
        super().__init__('plant_probe')
        n = self.node
        self.n, self.last = {}, {}
        self.since = 0.0                # the running test's start (ros_helpers.current)
        self.diagnostics = []
        sensor = qos_profile_sensor_data
        for key, typ, name, qos in (
                ('scvt', ScvtState, 'scvt/state', sensor),
                ('motor', MotorState, 'motor/state', sensor),
                ('pivot', PivotSwitchState, 'pivot_switch/state', sensor),
                ('joints', JointState, 'joint_states', sensor),
                # reliable: matches a reliable publisher only
                ('odom', Odometry, 'odom', RELIABLE),
                ('clock', Clock, '/clock', RELIABLE)):
            self.n[key] = 0
            n.create_subscription(typ, name, self._recorder(key), qos)
        try:
            from tf2_msgs.msg import TFMessage
        except ImportError:
            self.tf_available = False
        else:
            self.tf_available = True
            self.n['tf'] = 0
            n.create_subscription(TFMessage, '/tf', self._recorder('tf'), RELIABLE)
        n.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)
        self.cmd_pub = n.create_publisher(ShiftCommand, 'scvt/shift_command', RELIABLE)
        self.ref_pub = n.create_publisher(ShiftReference, 'scvt/shift_reference', RELIABLE)
        self.reset = n.create_client(Trigger, 'plant/reset')
        self.pause = n.create_client(SetBool, 'plant/pause')
        self.set_state = n.create_client(SetPlantState, 'plant/set_state')
        self.command = None            # (mode, force) sent at 100 Hz while set
        self.reference = None          # a REGULATE angle sent at 20 Hz while set
        n.create_timer(0.01, self._send_command)
        n.create_timer(0.05, self._send_reference)

    def _recorder(self, key):
        def cb(msg):
            if hasattr(msg, 'header') and not current(msg, self.since):
                return                  # an earlier test's plant, delivered late
            self.n[key] += 1
            self.last[key] = msg
        return cb

    def _on_diag(self, msg):
        self.diagnostics.extend(s for s in msg.status if s.name.startswith('plant'))

    def _send_command(self):
        if self.command is not None:
            mode, force = self.command
            self.cmd_pub.publish(ShiftCommand(mode=mode, shifting_force=force))

    def _send_reference(self):
        if self.reference is not None:
            self.ref_pub.publish(ShiftReference(mode=ShiftReference.MODE_REGULATE,
                                                variator_angle=self.reference))

    def theta(self):
        return self.last['scvt'].variator_angle

    def counts_beyond(self, **least):
        """Return a predicate: every topic's count passed the given number."""
        start = dict(self.n)
        return lambda: all(self.n[k] > start[k] + v for k, v in least.items())

    def clock(self):
        """Return the newest /clock [s]."""
        c = self.last['clock'].clock
        return c.sec + c.nanosec * 1e-9

    def set_theta(self, theta):
        """plant/set_state to ``theta`` at rest, the motor at its current speed."""
        speed = self.last['scvt'].input_speed
        return self.call(self.set_state, SetPlantState.Request(variator_angle=theta,
                                                               input_speed=speed))


probe = probe_fixture(PlantProbe)


@pytest.fixture
def fresh(probe):
    """
    Return the probe with nothing of an earlier test.

    No command or reference sent, no messages kept.
    """
    probe.command = probe.reference = None
    probe.since = probe.node.get_clock().now().nanoseconds * 1e-9
    probe.last.clear()
    probe.diagnostics.clear()
    yield probe
    probe.command = probe.reference = None


def plant_proc(*extra, name='plant'):
    return testing.NodeProcess('mosts_sim', 'plant', ['--ros-args', '--params-file', MOSTS_YAML,
                                                      '--params-file', PLANT_YAML, *extra],
                               domain_id=DOMAIN, name=name)


def test_topics_services_watchdog_and_clock(fresh):
    probe = fresh
    proc = plant_proc('-p', 'plant:publish_clock:=true',
                      '-p', 'plant:initial_variator_angle:=0.05', name='plant_topics')
    try:
        assert probe.wait(probe.counts_beyond(scvt=50, motor=50, pivot=5, joints=5, odom=5,
                                              clock=5), PROCESS_STARTUP), proc.output()
        s, c = probe.last['scvt'], probe.clock()
        # with publish_clock the stamps are simulated time: near /clock, far from the epoch
        assert abs(stamp_of(s) - c) < 1.0 and c < 1e6
        # no shift command yet: the watchdog holds the variator where it started
        assert s.variator_angle == pytest.approx(0.05, abs=1e-9)
        assert s.right_output_speed > 0.0
        assert s.left_output_speed == pytest.approx(s.right_output_speed)
        assert probe.last['motor'].armature_voltage == pytest.approx(12.0)
        assert probe.wait(lambda: any(d.level == DiagnosticStatus.WARN and 'watchdog' in
                                      d.message for d in probe.diagnostics), 10.0), \
            [d.message for d in probe.diagnostics]

        # joint_states names the joints of the graph contract
        j = probe.last['joints']
        assert tuple(j.name) == interfaces.JOINT_NAMES
        assert len(j.position) == len(j.velocity) == len(interfaces.JOINT_NAMES)
        # odom: reliable (the probe's reliable subscription gets it), a real covariance
        o = probe.last['odom']
        assert o.header.frame_id == interfaces.ODOM_FRAME
        assert o.child_frame_id == interfaces.BASE_FRAME
        assert any(v != 0.0 for v in o.pose.covariance)
        assert any(v != 0.0 for v in o.twist.covariance)
        assert tuple(o.pose.covariance) == pytest.approx(interfaces.ODOM_POSE_COVARIANCE)
        infos = probe.node.get_publishers_info_by_topic('odom')
        assert infos and all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                             for i in infos)
        if probe.tf_available:
            assert probe.wait(lambda: probe.n['tf'] > 5, 10.0), proc.output()
            t = probe.last['tf'].transforms[0]
            assert (t.header.frame_id, t.child_frame_id) == (interfaces.ODOM_FRAME,
                                                             interfaces.BASE_FRAME)
        # set_state refuses bad values with a reason, takes good ones
        r = probe.call(probe.set_state, SetPlantState.Request(variator_angle=3.0,
                                                              input_speed=700.0))
        assert not r.success and 'variator_angle' in r.message
        r = probe.call(probe.set_state, SetPlantState.Request(variator_angle=0.1,
                                                              input_speed=math.nan))
        assert not r.success and 'motor_speed' in r.message
        # at neutral the wheels stand still: the pose stays where it was set
        pose = {'x': 1.0, 'y': 2.0, 'yaw': 0.5}
        r = probe.call(probe.set_state, SetPlantState.Request(variator_angle=0.0,
                                                              input_speed=700.0, **pose))
        assert r.success, r.message

        def at(x, y, yaw):
            p = probe.last['odom'].pose.pose
            return abs(p.position.x - x) < 1e-9 and abs(p.position.y - y) < 1e-9 and \
                abs(2.0 * math.atan2(p.orientation.z, p.orientation.w) - yaw) < 1e-9
        assert probe.wait(lambda: at(**pose) and probe.theta() == 0.0, 10.0), \
            probe.last['odom'].pose.pose

        # a force command moves theta; without commands the watchdog locks it again
        r = probe.call(probe.set_state, SetPlantState.Request(variator_angle=0.1,
                                                              input_speed=700.0, **pose))
        assert r.success, r.message
        assert probe.wait(lambda: abs(probe.theta() - 0.1) < 1e-9, 10.0)
        probe.command = (ShiftCommand.MODE_FORCE, 0.3)
        assert probe.wait(lambda: abs(probe.theta() - 0.1) > 1e-3, 10.0), proc.output()
        probe.command = None
        probe.spin_for(1.0)
        th1, n1 = probe.theta(), probe.n['scvt']
        probe.spin_for(0.5)
        assert probe.n['scvt'] > n1 and probe.theta() == th1

        # pause stops simulated time (and /clock); reset goes back to the initial state
        assert probe.call(probe.pause, SetBool.Request(data=True)).success
        probe.spin_for(0.3)
        c1 = probe.clock()
        probe.spin_for(0.5)
        assert probe.clock() == c1
        assert probe.call(probe.pause, SetBool.Request(data=False)).success
        assert probe.wait(lambda: probe.clock() > c1, 10.0)
        assert probe.call(probe.reset, Trigger.Request()).success
        assert probe.wait(lambda: abs(probe.theta() - 0.05) < 1e-9, 10.0)
        # the pose from the origin again: it drives along x only (y was 2 and more)
        assert probe.wait(lambda: abs(probe.last['odom'].pose.pose.position.y) < 1e-9
                          and probe.last['odom'].pose.pose.orientation.z == 0.0, 10.0), \
            probe.last['odom'].pose.pose
        assert probe.clock() >= c1                         # sim time never goes back
    finally:
        stop_cleanly(proc)


def test_open_loop_of_the_paper_force_model_is_unstable(fresh):
    """
    With force_model 'paper' (the default) the open loop of eq. 3 is unstable.

    The forces are the paper's given F_i, F_o, and the open loop of eq. 3 is the saddle of
    eq. 14. At a small theta with the wheels loaded, HOLD keeps the variator where it is, while
    FORCE with zero shifting force lets theta run off to an end of its range.
    """
    probe = fresh
    proc = plant_proc(name='plant_open_loop')
    try:
        assert probe.wait(probe.counts_beyond(scvt=20), PROCESS_STARTUP), proc.output()
        theta0 = 0.1
        probe.command = (ShiftCommand.MODE_HOLD, 0.0)
        assert probe.set_theta(theta0).success
        assert probe.wait(lambda: abs(probe.theta() - theta0) < 1e-9, 10.0)
        # the wheels are loaded: the output turns and the load's force is there
        s = probe.last['scvt']
        assert s.right_output_speed > 1.0 and abs(s.output_force) > 1.0, s
        start = probe.n['scvt']
        probe.spin_for(1.5)
        assert probe.n['scvt'] > start + 20
        assert probe.theta() == pytest.approx(theta0, abs=1e-9)   # HOLD: it stays

        probe.command = (ShiftCommand.MODE_FORCE, 0.0)
        limits = (SCVT.variator_angle_min, SCVT.variator_angle_max)
        assert probe.wait(lambda: min(abs(probe.theta() - lim) for lim in limits) < 1e-6,
                          20.0), (probe.last['scvt'], proc.output())
    finally:
        stop_cleanly(proc)


def test_parameters_refused_with_reasons_and_sigterm(fresh):
    probe = fresh
    proc = plant_proc(name='plant_params')
    try:
        assert probe.wait(probe.counts_beyond(scvt=10), PROCESS_STARTUP), proc.output()
        r = probe.set_parameter('plant', 'real_time_factor', math.nan)
        assert not r.successful and 'real_time_factor' in r.reason
        r = probe.set_parameter('plant', 'scvt.mu_kinetic', 0.5)     # > mu_static
        assert not r.successful and 'mu_kinetic' in r.reason
        r = probe.set_parameter('plant', 'force_model', 'magic')
        assert not r.successful and 'force_model' in r.reason
        r = probe.set_parameter('plant', 'initial_variator_angle', 1.4)  # beyond the range
        assert not r.successful and 'variator_angle' in r.reason
        r = probe.set_parameter('plant', 'step', 0.002)                 # fixed at start
        assert not r.successful and r.reason
        assert probe.set_parameter('plant', 'real_time_factor', 2.0).successful
        assert probe.set_parameter('plant', 'vehicle.road_grade', math.radians(10)).successful
        # still running after the rebuild
        assert probe.wait(probe.counts_beyond(scvt=50), 20.0), proc.output()
        proc.signal(signal.SIGTERM)
        proc.proc.wait(30.0)
    finally:
        stop_cleanly(proc)


def test_regulation_with_the_shift_controller_node(fresh):
    """
    Plant and shift_controller, two processes: the variator is regulated to 8 deg.

    It stays near 8 deg while the robot speeds up.
    """
    probe = fresh
    plant = plant_proc(name='plant_regulation')
    ctrl = testing.NodeProcess('scvt_control', 'shift_controller',
                               ['--ros-args', '--params-file', MOSTS_YAML,
                                '--params-file', CTRL_YAML], domain_id=DOMAIN)
    target = math.radians(8.0)
    try:
        assert probe.wait(probe.counts_beyond(scvt=10), PROCESS_STARTUP), plant.output()
        probe.reference = target
        assert probe.wait(lambda: abs(probe.theta() - target) < math.radians(0.2),
                          PROCESS_STARTUP), ctrl.output()[-3000:] + plant.output()[-3000:]
        worst, end = 0.0, probe.n['scvt'] + 300
        while probe.n['scvt'] < end:
            probe.spin_for(0.02)
            worst = max(worst, abs(probe.theta() - target))
        print(f'\nworst error after reaching 8 deg: {math.degrees(worst):.3f} deg')
        assert worst < math.radians(1.0)
        assert probe.last['odom'].twist.twist.linear.x > 0.5
    finally:
        stop_cleanly(ctrl, plant)
