"""shift_controller node in its own process against a plant process over DDS.

The plant (test/shift_test_plant.py) integrates eq. 3 with scvt_core.model in real
time at 1 kHz. Asserted: the variator converges to a regulated target, gains changes
are validated at run time, NaN references are refused without reaching the actuator,
the hold service works, and after the plant stops the controller commands HOLD and
reports STALE. No timing is asserted tightly (shared 2-core machine).
"""
import math
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402

import mosts_testing as testing  # noqa: E402
from mosts_testing import call_service, wait_until  # noqa: E402
from scvt_msgs.msg import ScvtState, ShiftCommand, ShiftControllerStatus, \
    ShiftReference  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = testing.workspace_root()
MOSTS_YAML = os.path.join(ROOT, 'config', 'mosts.yaml')
NODE_YAML = os.path.join(ROOT, 'config', 'shift_controller.yaml')
DOMAIN = testing.free_domain_id()


class Probe:
    """Test-side node: publishes references, records what the controller does."""

    def __init__(self):
        self.node = rclpy.create_node('shift_controller_probe')
        self.lock = threading.Lock()
        self.state = None
        self.status = None
        self.cmds = []
        self.trace = None
        self.t_ref = None
        self.state_reference = None
        self.diagnostics = []
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)
        self.node.create_subscription(ScvtState, 'scvt/state', self._on_state,
                                      qos_profile_sensor_data)
        self.node.create_subscription(ShiftControllerStatus, 'shift_controller/status',
                                      self._on_status, qos_profile_sensor_data)
        self.node.create_subscription(ShiftCommand, 'scvt/shift_command', self._on_cmd,
                                      QoSProfile(depth=50,
                                                 reliability=ReliabilityPolicy.RELIABLE))
        self.ref_pub = self.node.create_publisher(
            ShiftReference, 'scvt/shift_reference',
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self.hold = self.node.create_client(SetBool, 'shift_controller/hold')
        self.params = self.node.create_client(SetParameters, 'shift_controller/set_parameters')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.running = True
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        while self.running:
            self.executor.spin_once(timeout_sec=0.05)

    def _on_state(self, msg):
        with self.lock:
            self.state = msg
            ref = self.state_reference
        if ref is not None:   # reference as a function of the plant's (simulated) time
            t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            if self.t_ref is None:
                self.t_ref = t
            r = ref(t - self.t_ref)
            self.ref_pub.publish(r)
            with self.lock:
                if self.trace is not None:
                    running = self.status is not None and \
                        self.status.state == ShiftControllerStatus.STATE_RUNNING
                    self.trace.append((t - self.t_ref, running,
                                       msg.variator_angle - r.variator_angle))

    def _on_diag(self, msg):
        with self.lock:
            self.diagnostics.extend(st for st in msg.status
                                    if st.name.startswith('shift_controller'))

    def _on_status(self, msg):
        with self.lock:
            self.status = msg

    def _on_cmd(self, msg):
        with self.lock:
            self.cmds.append((time.monotonic(), msg.mode, msg.shifting_force))
            del self.cmds[:-2000]

    def reference(self, theta_d, mode=ShiftReference.MODE_REGULATE):
        m = ShiftReference()
        m.mode = mode
        m.variator_angle = theta_d
        self.ref_pub.publish(m)

    def wait(self, pred, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if pred(self):
                    return True
            time.sleep(0.02)
        return False

    def regulate(self, target, tol=2e-3, timeout=15.0):
        """Send a REGULATE target (re-sent every 0.2 s: discovery may still be under way,
        and the topic is not latched) until the variator settles there."""
        pred = _converged(target, tol)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.reference(target)
            if self.wait(pred, 0.2):
                return True
        return False

    def call(self, client, request, timeout=20.0):
        return call_service(client, request, lambda pred, t: wait_until(pred, t, 0.01),
                            timeout)

    def set_double(self, name, value):
        req = SetParameters.Request()
        req.parameters = [Parameter(name=name, value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=value))]
        return self.call(self.params, req).results[0]

    def close(self):
        self.running = False
        self.thread.join(2.0)
        self.node.destroy_node()


def _start_plant(args, log_dir, lockstep=True):
    log = open(os.path.join(log_dir, 'shift_test_plant.log'), 'wb')
    args = [*args, '--lockstep'] if lockstep else list(args)
    proc = subprocess.Popen([sys.executable, '-m', 'mosts_testing.shift_test_plant', *args],
                            stdout=log, stderr=subprocess.STDOUT,
                            env=testing.ros_env(DOMAIN), start_new_session=True)
    return proc, log


def _stop(proc, log):
    if proc.poll() is None:
        proc.send_signal(2)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    log.close()
    return proc.returncode


@pytest.fixture(scope='module')
def ros():
    os.environ['ROS_DOMAIN_ID'] = str(DOMAIN)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rclpy.init()
    probe = Probe()
    yield probe
    probe.close()
    rclpy.try_shutdown()


def _log(proc):
    """The process's whole log (also after stop(), which closes NodeProcess's handle)."""
    with open(proc.log_path, 'rb') as fh:
        return fh.read().decode('utf-8', 'replace')


def _controller(extra=(), name='shift_controller'):
    return testing.NodeProcess(
        'scvt_control', 'shift_controller',
        ['--ros-args', '--params-file', MOSTS_YAML, '--params-file', NODE_YAML, *extra],
        domain_id=DOMAIN, name=name)


def _converged(target, tol):
    def pred(pr):
        s = pr.state
        return s is not None and abs(s.variator_angle - target) < tol and \
            abs(s.variator_velocity) < 0.05 and pr.status is not None and \
            pr.status.state == ShiftControllerStatus.STATE_RUNNING
    return pred


def test_closed_loop_regulation_then_hold_when_plant_stops(ros):
    ctrl = _controller(['-p', 'shift_controller:force_source:=state'])
    plant, plog = _start_plant(['--theta0', '0.3', '--fi', '1.0', '--fo', '1.0'], ctrl.log_dir)
    try:
        assert ctrl.wait_for_output('shift_controller running', 20), ctrl.output()
        assert ros.wait(lambda pr: pr.state is not None, 20), 'no plant state'
        # no reference yet: IDLE, commanding HOLD, plant stays put at 0.3 (a saddle!)
        assert ros.wait(lambda pr: pr.status is not None and
                        pr.status.state == ShiftControllerStatus.STATE_IDLE, 10)
        assert abs(ros.state.variator_angle - 0.3) < 1e-9
        with ros.lock:
            assert all(m == ShiftCommand.MODE_HOLD for _, m, _ in ros.cmds)
        target = 0.5
        assert ros.regulate(target), \
            f'no convergence: state={ros.state}, status={ros.status}\n{ctrl.output()}'
        st = ros.status
        assert st.phi == pytest.approx(math.pi / 4)
        assert st.input_force == 1.0 and st.output_force == 1.0
        assert abs(st.tracking_error) < 5e-3 and not st.saturated
        assert st.loop_period > 0

        # a second target, through the saddle's other side of phi = 45 deg
        assert ros.regulate(1.0), f'state={ros.state}'

        # NaN / out-of-range reference: refused, HOLD (FAULT), nothing non-finite sent
        ros.reference(math.nan)
        assert ros.wait(lambda pr: pr.status.state == ShiftControllerStatus.STATE_FAULT, 10)
        ros.reference(5.0)
        time.sleep(0.2)
        with ros.lock:
            assert all(math.isfinite(f) for _, _, f in ros.cmds)
            assert ros.cmds[-1][1] == ShiftCommand.MODE_HOLD
        assert ros.state.variator_velocity == 0.0      # held
        assert ros.regulate(0.6), f'state={ros.state}'

        # plant stops publishing: HOLD and STALE (timeout 50 ms + generous margin)
        t_stop = time.monotonic()
        assert _stop(plant, plog) is not None
        assert ros.wait(lambda pr: pr.status.state == ShiftControllerStatus.STATE_STALE, 10)

        time.sleep(0.2)
        with ros.lock:
            cmds = list(ros.cmds)
        assert cmds[-1][1] == ShiftCommand.MODE_HOLD
        # first HOLD of the final, unbroken HOLD run
        k = len(cmds) - 1
        while k > 0 and cmds[k - 1][1] == ShiftCommand.MODE_HOLD:
            k -= 1
        print(f'\nHOLD {cmds[k][0] - t_stop:.3f} s after the plant process was told to stop')
        assert cmds[k][0] - t_stop < 2.0
        assert ctrl.wait_for_output('HOLD: scvt/state stale', 5)
        # ... and reported on /diagnostics (1 Hz) as an error naming the staleness
        with ros.lock:
            ros.diagnostics.clear()
        assert ros.wait(lambda pr: any(d.level == DiagnosticStatus.ERROR and 'stale' in d.message
                                       for d in pr.diagnostics), 5), ros.diagnostics

        # the plant comes back: the controller recovers by itself
        plant, plog = _start_plant(['--theta0', '0.6'], ctrl.log_dir)
        assert ros.regulate(0.6, timeout=20), f'no recovery: {ros.status}'
    finally:
        _stop(plant, plog)
        rc = ctrl.stop()
    out = _log(ctrl)
    assert rc == 0, out
    assert 'Traceback' not in out, out


def test_paper_tracking_test_over_dds(ros):
    """The paper's test (theta0 = 42 deg, F_i = F_o = 1 N, theta_d = pi/3 sin(pi t/2 + phi))
    with the controller and the plant in separate processes. The plant publishes the
    reference on its own simulated clock (lockstep) and traces theta - theta_d; the trace
    must follow the model's (control.simulate_shift, case A, 1 kHz sampled loop).
    The controller's delay compensation is off: in lockstep the loop delay is one to two
    steps, not the half period it assumes."""
    from scvt_core import control
    from scvt_core.params import load_parameters
    duration = 3.0
    # Timeouts 0.5 s here: on a loaded machine the plant process stalls > 50 ms now and
    # then; the controller then rightly HOLDs, and a HOLD (which locks the variator, its
    # velocity of ~1 rad/s going to 0) kicks the error by ~0.04 rad. In lockstep a stalled
    # plant does not advance, so waiting longer is harmless; staleness itself is tested
    # with the default 50 ms above.
    ctrl = _controller(['-p', 'shift_controller:force_source:=state',
                        '-p', 'shift_controller:delay_compensation:=false',
                        '-p', 'shift_controller:state_timeout:=0.5',
                        '-p', 'shift_controller:force_timeout:=0.5',
                        '-p', 'shift_controller:reference_timeout:=0.5'], name='ctrl_track')
    trace_path = os.path.join(ctrl.log_dir, 'trace.csv')
    plant, plog = _start_plant(['--theta0', repr(control.PAPER_INITIAL_ANGLE), '--track-paper',
                                '--trace', trace_path], ctrl.log_dir)
    try:
        assert ctrl.wait_for_output('shift_controller running', 20), ctrl.output()

        def advanced(pr):
            s = pr.state
            return s is not None and s.header.stamp.sec + s.header.stamp.nanosec * 1e-9 \
                > 1.0 + duration + 1.0
        assert ros.wait(advanced, 90), 'plant did not advance'
    finally:
        _stop(plant, plog)
        ctrl.stop()
    data = np.loadtxt(trace_path, delimiter=',', skiprows=1, ndmin=2)
    m = data[:, 0] <= duration
    t, theta, theta_d, mode = data[m, 0], data[m, 1], data[m, 2], data[m, 3]
    e = theta - theta_d
    held = int(np.sum(mode == ShiftCommand.MODE_HOLD))
    p = load_parameters().scvt
    sim = control.simulate_shift(p, control.ShiftControlLaw(p), duration,
                                 control.PAPER_INITIAL_ANGLE, control_period=1e-3)
    dev = np.abs(e - np.interp(t, sim.t, sim.error))
    late = t > 1.5
    print(f'\nDDS tracking: peak error {e.min():.4f} rad (model {sim.error.min():.4f}), '
          f'max |e| after 1.5 s {np.abs(e[late]).max():.2e} rad, deviation from the model '
          f'median {np.median(dev):.1e} max {dev.max():.1e} rad; {len(t)} steps, {held} held')
    assert len(t) > 0.9 * duration / 1e-3
    assert held <= 2, f'{held} steps were taken in HOLD'
    assert dev.max() < 0.02             # lockstep loop delay is 1-3 steps, not the model's ZOH
    assert np.median(dev) < 5e-3
    assert np.abs(e[late]).max() < 0.01
    assert -0.1 < e.min() < -0.02          # the paper-like error dip (model: -0.048)
    assert e.max() < 5e-3                  # no overshoot beyond loop noise


def test_estimated_forces_gains_and_hold_service(ros):
    ros.state = ros.status = None
    # (timeouts 0.5 s: see test_paper_tracking_test_over_dds; staleness is tested above)
    # this test plant gives F_i, F_o as forces (the paper's reading, a real saddle):
    # the 'measured' estimate, not the contact-sticking 'kinematic' one (phi = theta)
    ctrl = _controller(['-p', 'shift_controller:estimator.method:=measured',
                        '-p', 'shift_controller:estimator.motor_friction:=false',
                        '-p', 'shift_controller:state_timeout:=0.5',
                        '-p', 'shift_controller:force_timeout:=0.5'], name='ctrl_estimate')
    # F_o from the reflected paper load, here at a crawl (wheel 2.5 mrad/s, inside the
    # load's tanh smoothing: F_o = 31.5 N * tanh(0.05) = 1.57 N, so the open-loop pole
    # stays near the paper's ~12 1/s; at full load it is ~58 1/s and a loaded 2-core
    # machine's DDS latency spikes would dominate the test). F_i = 0.67 N: phi ~ 0.4 rad.
    plant, plog = _start_plant(['--forces', 'estimate', '--theta0', '0.35', '--fi', '0.67',
                                '--output-speed', '0.01'], ctrl.log_dir)
    try:
        assert ctrl.wait_for_output('shift_controller running', 20), ctrl.output()
        assert ros.wait(lambda pr: pr.state is not None, 20)
        assert ros.regulate(0.45), f'{ros.status}\n{ctrl.output()}'
        st = ros.status
        assert math.isnan(ros.state.input_force)           # hardware-like: no force sensors
        assert st.input_force == pytest.approx(0.67, rel=1e-3)
        assert st.output_force == pytest.approx(2.5215 / 4.0 / 0.02 * math.tanh(0.05), rel=1e-2)
        assert st.phi == pytest.approx(math.atan2(0.67, st.output_force), rel=1e-3)

        # running: /diagnostics reports OK with the loop figures (or WARN 'loop slow'
        # when a slowed shared machine stretched the mean period past 1.5 ms: reported,
        # as it should be)
        with ros.lock:
            ros.diagnostics.clear()
        assert ros.wait(lambda pr: any((d.level == DiagnosticStatus.OK or (
                                           d.level == DiagnosticStatus.WARN
                                           and d.message.startswith('loop slow'))) and
                                       {'rate_achieved_hz', 'saturated_steps',
                                        'state_age_p99_ms'} <= {kv.key for kv in d.values}
                                       for d in pr.diagnostics), 5), ros.diagnostics
        # saturation is reported, not hidden: a force limit (0.04 N) below the demand of a
        # step 0.45 -> 0.40 rad (about 0.053 N at first) but above the force the saddle
        # needs in between (< 0.034 N), so the variator still gets there
        with ros.lock:
            ros.diagnostics.clear()
        assert ros.set_double('scvt.shifting_force_max', 0.04).successful
        seen = []

        def saturated(pr):
            if pr.status.saturated:
                seen.append((pr.status.shifting_force, pr.status.shifting_force_demand))
            return bool(seen)
        ros.reference(0.40)
        assert ros.wait(saturated, 5)
        assert seen[0][0] == pytest.approx(-0.04) and seen[0][1] < -0.04
        assert ros.regulate(0.40)
        assert ros.wait(lambda pr: any(d.level == DiagnosticStatus.WARN and 'saturated' in
                                       d.message for d in pr.diagnostics), 5), ros.diagnostics
        assert ros.set_double('scvt.shifting_force_max', 5.0).successful

        # gains: an unstable set is refused with a reason, case B accepted
        res = ros.set_double('k1', -5.0)
        assert not res.successful and 'k1' in res.reason
        res = ros.set_double('k2', 1e5)
        assert not res.successful
        assert ros.set_double('k1', 50.0).successful
        assert ros.set_double('k2', 10.0 * math.sqrt(2.0)).successful
        assert ros.regulate(0.43), f'{ros.state}\n{ros.status}\n{_log(ctrl)}'

        # hold service: HOLD while requested, released afterwards
        assert ros.call(ros.hold, SetBool.Request(data=True)).success
        t0 = time.monotonic()
        assert ros.wait(lambda pr: pr.cmds and pr.cmds[-1][1] == ShiftCommand.MODE_HOLD
                        and pr.cmds[-1][0] > t0, 5)
        ros.reference(0.5)
        time.sleep(0.3)
        assert abs(ros.state.variator_angle - 0.43) < 3e-3      # locked, not moving
        assert ros.call(ros.hold, SetBool.Request(data=False)).success
        assert ros.regulate(0.5), f'{ros.state}\n{ros.status}\n{_log(ctrl)}'
    finally:
        _stop(plant, plog)
        rc = ctrl.stop()
    assert rc == 0 and 'Traceback' not in _log(ctrl), _log(ctrl)


def test_state_triggered_steps_and_watchdog_hold(ros):
    """trigger 'state': a step per scvt/state as it arrives (here the lockstep plant's
    ping-pong: the plant steps on each command, the controller on each state), and the
    loop converges as the timer's does; when the states stop, its rate/10 watchdog timer
    still commands HOLD and reports STALE. The trigger is fixed at start."""
    ros.state = ros.status = None
    ctrl = _controller(['-p', 'shift_controller:force_source:=state',
                        '-p', 'shift_controller:trigger:=state'], name='ctrl_state')
    plant, plog = _start_plant(['--theta0', '0.3', '--fi', '1.0', '--fo', '1.0'], ctrl.log_dir)
    try:
        assert ctrl.wait_for_output('(state-triggered)', 20), ctrl.output()
        assert ros.wait(lambda pr: pr.state is not None, 20), 'no plant state'
        assert ros.regulate(0.5), f'{ros.state}\n{ros.status}\n{_log(ctrl)}'
        assert ros.status.loop_period > 0 and abs(ros.status.tracking_error) < 5e-3
        req = SetParameters.Request()
        req.parameters = [Parameter(name='trigger', value=ParameterValue(
            type=ParameterType.PARAMETER_STRING, string_value='timer'))]
        res = ros.call(ros.params, req).results[0]
        assert not res.successful and 'fixed' in res.reason
        assert _stop(plant, plog) is not None
        assert ros.wait(lambda pr: pr.status.state == ShiftControllerStatus.STATE_STALE, 10)
        time.sleep(0.2)
        with ros.lock:
            assert ros.cmds[-1][1] == ShiftCommand.MODE_HOLD
    finally:
        _stop(plant, plog)
        rc = ctrl.stop()
    assert rc == 0 and 'Traceback' not in _log(ctrl), _log(ctrl)


def test_late_states_are_stale_and_other_clocks_fall_back(ros):
    """States that keep arriving but were sampled 200 ms ago (their stamps, on the node
    clock) are stale: STALE and HOLD although the feed never stops (control.sample_time).
    Then the lockstep plant, whose stamps are its simulated time (another clock): the
    controller says so and judges staleness by arrival, and the loop runs."""
    ros.state = ros.status = None
    ctrl = _controller(['-p', 'shift_controller:force_source:=state'], name='ctrl_late')
    plant, plog = _start_plant(['--theta0', '0.3', '--stamp-lag', '0.2'], ctrl.log_dir,
                               lockstep=False)
    try:
        assert ctrl.wait_for_output('shift_controller running', 20), ctrl.output()
        assert ros.wait(lambda pr: pr.state is not None, 20), 'no plant state'
        ros.reference(0.5)
        assert ros.wait(lambda pr: pr.status is not None and
                        pr.status.state == ShiftControllerStatus.STATE_STALE, 10), ros.status
        n0 = ros.state.header.stamp.sec + ros.state.header.stamp.nanosec * 1e-9
        time.sleep(0.5)
        ros.reference(0.5)
        time.sleep(0.3)
        with ros.lock:
            recent = [m for t, m, _ in ros.cmds if t > time.monotonic() - 0.3]
            n1 = ros.state.header.stamp.sec + ros.state.header.stamp.nanosec * 1e-9
        assert n1 > n0 + 0.5, 'the feed stopped: the test needs it running'
        assert recent and all(m == ShiftCommand.MODE_HOLD for m in recent)
        assert ros.status.state == ShiftControllerStatus.STATE_STALE
        assert abs(ros.state.variator_angle - 0.3) < 1e-9        # held
        assert ctrl.wait_for_output('HOLD: scvt/state stale', 5), _log(ctrl)
        assert _stop(plant, plog) is not None
        plant, plog = _start_plant(['--theta0', '0.3', '--fi', '1.0', '--fo', '1.0'],
                                   ctrl.log_dir)
        assert ros.regulate(0.5, timeout=20), f'{ros.status}\n{_log(ctrl)}'
        assert ctrl.wait_for_output("away from this node's clock", 5), _log(ctrl)
    finally:
        _stop(plant, plog)
        rc = ctrl.stop()
    assert rc == 0 and 'Traceback' not in _log(ctrl), _log(ctrl)


def test_sigterm_exits_cleanly():
    ctrl = _controller(name='ctrl_sigterm')
    try:
        assert ctrl.wait_for_output('shift_controller running', 20), ctrl.output()
        ctrl.signal(15)
        ctrl.proc.wait(10)
    finally:
        ctrl.stop()
    assert ctrl.proc.returncode == 0, _log(ctrl)
    assert 'Traceback' not in _log(ctrl), ctrl.output()


def test_invalid_startup_parameters_refused():
    ctrl = _controller(['-p', 'shift_controller:k1:=-1.0'], name='ctrl_bad')
    try:
        ctrl.proc.wait(20)
    finally:
        ctrl.stop()
    out = _log(ctrl)
    assert ctrl.proc.returncode == 1, out
    assert 'k1' in out and 'Traceback' not in out, out
