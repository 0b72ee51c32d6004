"""plant node in its own process: topics, services, watchdog, /clock, and closed loop with
the shift_controller node (H-MODEL's) in another process (a regulation test).

Nothing is asserted on wall-clock timing (shared 2-core machine): counts and values only.
"""
import math
import os
import threading
import time

import pytest

rclpy = pytest.importorskip('rclpy')

from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_srvs.srv import SetBool, Trigger  # noqa: E402

import mosts_testing as testing  # noqa: E402
from mosts_testing import call_service, wait_until  # noqa: E402
from scvt_msgs.msg import (MotorState, PivotSwitchState, ScvtState, ShiftCommand,  # noqa: E402
                           ShiftReference)
from scvt_msgs.srv import SetPlantState  # noqa: E402

ROOT = testing.workspace_root()
MOSTS_YAML = os.path.join(ROOT, 'config', 'mosts.yaml')
PLANT_YAML = os.path.join(ROOT, 'config', 'plant.yaml')
CTRL_YAML = os.path.join(ROOT, 'config', 'shift_controller.yaml')
DOMAIN = testing.free_domain_id()
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


class Probe:
    def __init__(self):
        self.node = rclpy.create_node('plant_probe')
        self.lock = threading.Lock()
        self.n = {'scvt': 0, 'motor': 0, 'pivot': 0, 'odom': 0, 'clock': 0}
        self.scvt = self.motor = self.odom = self.pivot = self.clock = None
        n = self.node
        n.create_subscription(ScvtState, 'scvt/state', self._cb('scvt'), qos_profile_sensor_data)
        n.create_subscription(MotorState, 'motor/state', self._cb('motor'), qos_profile_sensor_data)
        n.create_subscription(PivotSwitchState, 'pivot_switch/state', self._cb('pivot'),
                              qos_profile_sensor_data)
        n.create_subscription(Odometry, 'odom', self._cb('odom'), qos_profile_sensor_data)
        n.create_subscription(Clock, '/clock', self._cb('clock'), 10)
        self.cmd = n.create_publisher(ShiftCommand, 'scvt/shift_command', RELIABLE)
        self.ref = n.create_publisher(ShiftReference, 'scvt/shift_reference', RELIABLE)
        self.reset = n.create_client(Trigger, 'plant/reset')
        self.pause = n.create_client(SetBool, 'plant/pause')
        self.set_state = n.create_client(SetPlantState, 'plant/set_state')
        self.ex = SingleThreadedExecutor()
        self.ex.add_node(n)
        self.running = True
        self.th = threading.Thread(target=self._spin, daemon=True)
        self.th.start()

    def _cb(self, key):
        def cb(msg):
            with self.lock:
                self.n[key] += 1
                setattr(self, key, msg)
        return cb

    def _spin(self):
        while self.running:
            self.ex.spin_once(timeout_sec=0.05)

    def wait(self, pred, timeout=20.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self.lock:
                if pred():
                    return True
            time.sleep(0.02)
        return False

    def call(self, client, req, timeout=30.0):
        return call_service(client, req, lambda pred, t: wait_until(pred, t, 0.02), timeout)

    def close(self):
        self.running = False
        self.th.join(2.0)
        self.node.destroy_node()


@pytest.fixture(scope='module')
def probe():
    os.environ['ROS_DOMAIN_ID'] = str(DOMAIN)
    rclpy.init()
    p = Probe()
    yield p
    p.close()
    rclpy.try_shutdown()


def plant_proc(*extra):
    return testing.NodeProcess('mosts_sim', 'plant', ['--ros-args', '--params-file', MOSTS_YAML,
                                                      '--params-file', PLANT_YAML, *extra],
                               domain_id=DOMAIN)


def test_topics_services_watchdog_and_clean_exit(probe):
    proc = plant_proc('-p', 'plant:publish_clock:=true', '-p', 'plant:initial_variator_angle:=0.05')
    try:
        assert probe.wait(lambda: probe.n['scvt'] > 50 and probe.n['odom'] > 5
                          and probe.n['pivot'] > 5 and probe.n['clock'] > 5), proc.output()
        with probe.lock:
            s, c = probe.scvt, probe.clock
        # stamps are sim time: close to /clock, far from the epoch
        assert abs((s.header.stamp.sec + s.header.stamp.nanosec * 1e-9)
                   - (c.clock.sec + c.clock.nanosec * 1e-9)) < 1.0
        assert s.variator_angle == pytest.approx(0.05)    # HOLD (no commands): locked
        assert s.right_output_speed > 0 and s.left_output_speed == pytest.approx(s.right_output_speed)
        assert probe.motor.armature_voltage == pytest.approx(12.0)
        # set_state refuses bad values, accepts good ones
        r = probe.call(probe.set_state, SetPlantState.Request(variator_angle=3.0, input_speed=700.0))
        assert not r.success and 'variator_angle' in r.message
        r = probe.call(probe.set_state, SetPlantState.Request(variator_angle=0.1, input_speed=700.0,
                                                              x=1.0, y=2.0, yaw=0.5))
        assert r.success
        assert probe.wait(lambda: abs(probe.scvt.variator_angle - 0.1) < 1e-9)
        # a force command moves theta; silence -> watchdog HOLD locks it again
        for _ in range(20):
            probe.cmd.publish(ShiftCommand(mode=ShiftCommand.MODE_FORCE, shifting_force=0.3))
            time.sleep(0.005)
        assert probe.wait(lambda: abs(probe.scvt.variator_angle - 0.1) > 1e-3)
        time.sleep(1.0)
        with probe.lock:
            th1 = probe.scvt.variator_angle
        time.sleep(0.5)
        with probe.lock:
            assert probe.scvt.variator_angle == th1
        # pause stops the sim clock; reset goes back to the initial state
        assert probe.call(probe.pause, SetBool.Request(data=True)).success
        time.sleep(0.3)
        with probe.lock:
            c1 = probe.clock.clock.sec + probe.clock.clock.nanosec * 1e-9
        time.sleep(0.5)
        with probe.lock:
            c2 = probe.clock.clock.sec + probe.clock.clock.nanosec * 1e-9
        assert c2 == c1
        assert probe.call(probe.pause, SetBool.Request(data=False)).success
        assert probe.call(probe.reset, Trigger.Request()).success
        assert probe.wait(lambda: abs(probe.scvt.variator_angle - 0.05) < 1e-9)
        assert probe.wait(lambda: abs(probe.odom.pose.pose.position.x) < 0.5)
        with probe.lock:
            c3 = probe.clock.clock.sec + probe.clock.clock.nanosec * 1e-9
        assert c3 >= c2                                    # sim time never goes back
    finally:
        rc = proc.stop()
    out = open(proc.log_path, encoding='utf-8', errors='replace').read()
    assert rc == 0 and 'Traceback' not in out, out


def test_regulation_with_shift_controller_node(probe):
    """plant + shift_controller, two processes: the variator is regulated to 8 deg.

    The controller uses the plant's contact forces (force_source state); with its own
    estimate (force_source estimate) the loop does not converge against this plant
    (reported to the lead: lag of the estimated inertial forces).
    """
    plant = plant_proc()
    ctrl = testing.NodeProcess('scvt_control', 'shift_controller',
                               ['--ros-args', '--params-file', MOSTS_YAML, '--params-file', CTRL_YAML,
                                '-p', 'shift_controller:force_source:=state'],
                               domain_id=DOMAIN)
    target = math.radians(8.0)
    try:
        assert probe.wait(lambda: probe.n['scvt'] > 10), plant.output()
        end = time.monotonic() + 30.0
        ok = False
        while time.monotonic() < end:
            probe.ref.publish(ShiftReference(mode=ShiftReference.MODE_REGULATE, variator_angle=target))
            with probe.lock:
                th = probe.scvt.variator_angle if probe.scvt else 0.0
                wout = probe.scvt.right_output_speed if probe.scvt else 0.0
            if abs(th - target) < math.radians(0.2):
                ok = True
                break
            time.sleep(0.05)
        print(f'theta {math.degrees(th):.3f} deg (target 8), output speed {wout:.1f} rad/s')
        assert ok, ctrl.output()[-2000:] + plant.output()[-2000:]
        # stays near it while the robot speeds up (the output contacts may slip briefly)
        worst = 0.0
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            probe.ref.publish(ShiftReference(mode=ShiftReference.MODE_REGULATE, variator_angle=target))
            with probe.lock:
                worst = max(worst, abs(probe.scvt.variator_angle - target))
            time.sleep(0.02)
        print(f'worst error over 1.5 s after reaching: {math.degrees(worst):.3f} deg')
        assert worst < math.radians(1.0)
        with probe.lock:
            assert probe.odom.twist.twist.linear.x > 0.5
    finally:
        rc_c = ctrl.stop()
        rc_p = plant.stop()
    out = open(plant.log_path, encoding='utf-8', errors='replace').read()
    assert rc_p == 0 and 'Traceback' not in out, out
    assert rc_c == 0


def test_runtime_parameters_and_sigterm(probe):
    import signal

    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    proc = plant_proc()
    cli = probe.node.create_client(SetParameters, 'plant/set_parameters')
    try:
        assert probe.wait(lambda: probe.n['scvt'] > 10), proc.output()

        def set_double(name, value):
            req = SetParameters.Request(parameters=[Parameter(name=name, value=ParameterValue(
                type=ParameterType.PARAMETER_DOUBLE, double_value=value))])
            return probe.call(cli, req).results[0]

        r = set_double('real_time_factor', float('nan'))
        assert not r.successful and 'real_time_factor' in r.reason
        r = set_double('scvt.mu_kinetic', 0.5)             # > mu_static: physically refused
        assert not r.successful and 'mu_kinetic' in r.reason
        assert set_double('real_time_factor', 2.0).successful
        assert set_double('vehicle.road_grade', math.radians(10)).successful
        n0 = probe.n['scvt']
        assert probe.wait(lambda: probe.n['scvt'] > n0 + 50)   # still running after rebuild
    finally:
        probe.node.destroy_client(cli)
        proc.signal(signal.SIGTERM)
        try:
            proc.proc.wait(10)
        finally:
            rc = proc.stop()
    out = open(proc.log_path, encoding='utf-8', errors='replace').read()
    assert rc == 0 and 'Traceback' not in out, out
