"""
shift_controller node in its own process against a plant process over DDS.

The plant (mosts_testing.shift_test_plant) integrates eq. 3 with scvt_core.model, in
real time at the contract's state rate or in lockstep with the controller. Asserted:
the variator converges to a regulated target; after the plant stops the controller
commands HOLD within state_timeout and a watchdog period of the last state and reports
STALE; the paper's tracking test over DDS follows the model; gains change at run time
and unstable or too fast sets are refused with a reason; the hold service; rejected
states and references give HOLD (FAULT); states that arrive late are stale; stamps on
another clock fall back to the arrival with a warning; one node in the graph.
Bounds are generous (shared 2-core machine).
"""
import math
import os
import signal
import time

import mosts_testing as testing
import numpy as np
import pytest

DOMAIN = testing.free_domain_id()

rclpy = pytest.importorskip('rclpy')
# the imports after the guard are a sorted block of their own (I100 compares across the guard)
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402, I100
from mosts_testing.ros_helpers import (current, fatal_lines, ModuleProcess,  # noqa: E402
                                       Probe, probe_fixture, PROCESS_STARTUP,
                                       stamp_of, stop_cleanly)
from scvt_core import interfaces as graph  # noqa: E402
from scvt_msgs.msg import (ScvtState, ShiftCommand, ShiftControllerStatus,  # noqa: E402
                           ShiftReference)
from scvt_ros.qos import of  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402

ROOT = testing.workspace_root()
MOSTS_YAML = os.path.join(ROOT, 'config', 'mosts.yaml')
NODE_YAML = os.path.join(ROOT, 'config', 'shift_controller.yaml')
STATE_TIMEOUT = 0.05                      # the controller's default
WATCHDOG_PERIOD = 1.0 / graph.SLOW_RATE   # the controller's watchdog timer
# how late a timer callback may run on a loaded machine
SCHEDULING_SLACK = 0.25
RUNNING = ShiftControllerStatus.STATE_RUNNING


class ControllerProbe(Probe):
    """
    Publishes references (and, for the fault test, states); records what comes back.

    It records the plant's states, the controller's commands, status and diagnostics.
    """

    def __init__(self):
        super().__init__('shift_controller_probe')
        n = self.node
        self.state = self.status = None
        self.state_stamps = set()          # stamps of the states received
        self.cmds = []                     # (stamp [s], mode, force)
        # Only the messages of the running test are kept (ros_helpers.current: a loaded
        # machine can deliver an earlier test's last messages late). This probe can lag
        # behind the 250 Hz streams there too, so the assertions go by stamps.
        self.since = 0.0
        self.statuses = []
        self.diagnostics = []
        self.sent_states = {}              # stamp -> ScvtState of the states sent here
        self.fake_state = None             # (theta, theta_dot) published at 100 Hz
        n.create_subscription(ScvtState, graph.SCVT_STATE.name, self._on_state,
                              of(graph.SCVT_STATE))
        n.create_subscription(ShiftControllerStatus, graph.CONTROLLER_STATUS.name,
                              self._on_status, of(graph.CONTROLLER_STATUS))
        n.create_subscription(ShiftCommand, graph.SHIFT_COMMAND.name, self._on_cmd,
                              of(graph.SHIFT_COMMAND, depth=100))
        n.create_subscription(DiagnosticArray, graph.DIAGNOSTICS.name, self._on_diag, 10)
        self.ref_pub = n.create_publisher(ShiftReference, graph.SHIFT_REFERENCE.name,
                                          of(graph.SHIFT_REFERENCE))
        self.state_pub = n.create_publisher(ScvtState, graph.SCVT_STATE.name,
                                            of(graph.SCVT_STATE))
        self.hold = n.create_client(SetBool, 'shift_controller/hold')
        n.create_timer(0.01, self._send_fake_state)

    def reset(self):
        self.state = self.status = self.fake_state = None
        self.since = self.node.get_clock().now().nanoseconds * 1e-9
        self.state_stamps.clear()
        self.cmds.clear()
        self.statuses.clear()
        self.diagnostics.clear()
        self.sent_states.clear()

    def _on_state(self, msg):
        if not current(msg, self.since):
            return
        self.state = msg
        self.state_stamps.add(stamp_of(msg))

    def _on_status(self, msg):
        if not current(msg, self.since):
            return
        self.status = msg
        self.statuses.append(msg)
        del self.statuses[:-2000]

    def _on_cmd(self, msg):
        if not current(msg, self.since):
            return
        self.cmds.append((stamp_of(msg), msg.mode, msg.shifting_force))
        del self.cmds[:-5000]

    def _on_diag(self, msg):
        if not current(msg, self.since):
            return
        self.diagnostics.extend(s for s in msg.status if s.name.startswith('shift_controller'))

    def _send_fake_state(self):
        if self.fake_state is None:
            return
        s = ScvtState()
        s.header.stamp = self.node.get_clock().now().to_msg()
        s.variator_angle, s.variator_velocity = self.fake_state
        s.input_speed = 700.0
        s.left_output_speed = s.right_output_speed = 100.0
        s.input_force = s.output_force = 1.0
        self.sent_states[stamp_of(s)] = s
        self.state_pub.publish(s)

    def reference(self, theta_d, mode=ShiftReference.MODE_REGULATE):
        self.ref_pub.publish(ShiftReference(mode=mode, variator_angle=theta_d))

    def state_is(self, *states):
        return lambda: self.status is not None and self.status.state in states

    def regulate(self, target, tol=2e-3, timeout=30.0):
        """
        Send a REGULATE target until the variator rests there.

        The target is sent again every 0.2 s: the topic is not latched and discovery may
        still be under way.
        """
        def converged():
            s, st = self.state, self.status
            return s is not None and abs(s.variator_angle - target) < tol and \
                abs(s.variator_velocity) < 0.05 and st is not None and st.state == RUNNING
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.reference(target)
            if self.wait(converged, 0.2):
                return True
        return False


probe = probe_fixture(ControllerProbe)


@pytest.fixture
def ros(probe):
    probe.reset()
    yield probe
    probe.reset()


def controller(*params, name='shift_controller', ros_args=()):
    """Start the controller with the workspace's parameter files and ``name:=value`` overrides."""
    extra = [a for p in params for a in ('-p', f'shift_controller:{p}')]
    return testing.NodeProcess(
        'scvt_control', 'shift_controller',
        ['--ros-args', *ros_args, '--params-file', MOSTS_YAML, '--params-file', NODE_YAML,
         *extra], domain_id=DOMAIN, name=name)


def start_plant(*args, log_dir=None, name='shift_test_plant'):
    return ModuleProcess('mosts_testing.shift_test_plant', [str(a) for a in args],
                         domain_id=DOMAIN, log_dir=log_dir, name=name)


def wait_ready(ros, ctrl, plant):
    assert ctrl.wait_for_output('shift_controller stepping', PROCESS_STARTUP), ctrl.output()
    assert ros.wait(lambda: ros.state is not None and ros.status is not None,
                    PROCESS_STARTUP), (ctrl.output(), plant.output())


def test_closed_loop_regulation_then_hold_when_the_plant_stops(ros):
    ctrl = controller('force_source:=state')
    plant = start_plant('--theta0', 0.3, '--fi', 1.0, '--fo', 1.0, log_dir=ctrl.log_dir)
    try:
        wait_ready(ros, ctrl, plant)
        # no reference yet: IDLE and HOLD; the plant stays at 0.3 (on a saddle)
        assert ros.wait(ros.state_is(ShiftControllerStatus.STATE_IDLE), 10.0), ros.status
        assert ros.wait(lambda: len(ros.cmds) > 10, 10.0), ctrl.output()
        assert ros.state.variator_angle == pytest.approx(0.3, abs=1e-12)
        assert all(m == ShiftCommand.MODE_HOLD for _, m, _ in ros.cmds)

        assert ros.regulate(0.5), f'no convergence: {ros.state}\n{ros.status}\n{ctrl.output()}'
        st = ros.status
        assert st.phi == pytest.approx(math.pi / 4)
        assert st.input_force == 1.0 and st.output_force == 1.0
        assert abs(st.tracking_error) < 5e-3 and not st.saturated
        assert st.loop_period > 0.0
        # a command answers a state, stamped with that state's stamp (this probe may
        # miss states of the best-effort stream: some of them)
        recent = ros.cmds[-50:]
        assert recent[-1][1] == ShiftCommand.MODE_FORCE
        assert sum(t in ros.state_stamps for t, _, _ in recent) >= 5, recent
        # a second target, on the saddle's other side of phi = 45 deg
        assert ros.regulate(1.0), f'{ros.state}\n{ros.status}'

        # NaN and out-of-range references are refused: HOLD (FAULT), nothing non-finite sent
        ros.reference(math.nan)
        assert ros.wait(ros.state_is(ShiftControllerStatus.STATE_FAULT), 10.0), ros.status
        fault = stamp_of(ros.status)          # the stamp of the state it answered
        ros.reference(5.0)
        assert ros.wait(lambda: ros.cmds[-1][0] > fault + 0.5
                        and stamp_of(ros.state) > fault + 0.5, 20.0)
        assert ros.status.state == ShiftControllerStatus.STATE_FAULT
        assert all(math.isfinite(f) for _, _, f in ros.cmds)
        assert all(m == ShiftCommand.MODE_HOLD for t, m, _ in ros.cmds if t >= fault)
        assert ros.state.variator_velocity == 0.0              # held
        assert ros.regulate(0.6), f'{ros.state}\n{ros.status}'

        # the plant stops: HOLD within state_timeout and one watchdog period of the
        # newest state (the watchdog's commands carry the controller's clock)
        stop_cleanly(plant)
        ros.spin_for(0.1)                   # the states still queued here
        last = max(ros.state_stamps)
        assert ros.wait(ros.state_is(ShiftControllerStatus.STATE_STALE), 10.0), ros.status
        assert ros.wait(lambda: any(t > last and m == ShiftCommand.MODE_HOLD
                                    for t, m, _ in ros.cmds), 10.0), ros.cmds[-10:]
        ros.spin_for(0.2)
        after = [(t, m) for t, m, _ in ros.cmds if t > last]
        assert after[-1][1] == ShiftCommand.MODE_HOLD, after
        first_hold = next(t for t, m in after if m == ShiftCommand.MODE_HOLD)
        print(f'\nHOLD {first_hold - last:.3f} s after the newest state')
        assert STATE_TIMEOUT - 1e-3 <= first_hold - last \
            <= STATE_TIMEOUT + WATCHDOG_PERIOD + SCHEDULING_SLACK, (first_hold - last, after)
        # ... and on /diagnostics (1 Hz) as an error naming the staleness (the log's
        # warnings share one throttle: not asserted)
        ros.diagnostics.clear()
        assert ros.wait(lambda: any(d.level == DiagnosticStatus.ERROR and 'stale' in d.message
                                    for d in ros.diagnostics), 10.0), ros.diagnostics

        # the plant comes back: the controller recovers by itself
        plant = start_plant('--theta0', 0.6, log_dir=ctrl.log_dir, name='shift_test_plant_2')
        assert ros.regulate(0.6, timeout=PROCESS_STARTUP), f'no recovery: {ros.status}'
    finally:
        stop_cleanly(plant, ctrl)


def test_paper_tracking_test_over_dds(ros):
    """
    The paper's test over DDS, the controller and the plant in separate processes, in lockstep.

    The paper's test: theta0 = 42 deg, F_i = F_o = 1 N, theta_d = pi/3 sin(pi t/2 + phi). In
    lockstep the plant advances one control period per command and publishes the reference
    on its own simulated clock, so the loop is the sampled loop of the model
    (control.simulate_shift, case A, a zero-order hold at the contract's rate), whatever the
    machine's load. The delay compensation is off: in lockstep the plant waits for the
    command, so a state is never older than it says.
    """
    from scvt_core import control
    from scvt_core.params import load_parameters
    duration = 3.0
    period = 1.0 / graph.CONTROL_RATE
    # the paper's law (eq. 26, no integral term), as the model runs it; timeouts 1 s: a
    # stalled process stalls the lockstep plant too (no harm done), but a HOLD in between
    # would kick the error; staleness is tested with the defaults
    ctrl = controller('force_source:=state', 'delay_compensation:=false', 'integral_gain:=0.0',
                      'state_timeout:=1.0', 'force_timeout:=1.0', 'reference_timeout:=1.0',
                      name='ctrl_track')
    trace_path = os.path.join(ctrl.log_dir, 'trace.csv')
    plant = start_plant('--lockstep', '--period', period, '--track-paper', '--log-every', 250,
                        '--theta0', repr(control.PAPER_INITIAL_ANGLE), '--trace', trace_path,
                        log_dir=ctrl.log_dir)
    try:
        wait_ready(ros, ctrl, plant)
        # lockstep runs as fast as the two processes answer: wait for the periods, not time
        periods = 250 * math.ceil((duration + 1.0) / period / 250)
        assert plant.wait_for_output(f'lockstep period {periods}', 300.0), \
            (ctrl.output(), plant.output())
    finally:
        stop_cleanly(plant, ctrl)
    data = np.loadtxt(trace_path, delimiter=',', skiprows=1, ndmin=2)
    assert data.shape[0] > 0 and data.shape[1] == 5, 'empty trace'
    m = data[:, 0] <= duration + 1e-9
    t, theta, theta_d, mode = data[m, 0], data[m, 1], data[m, 2], data[m, 3]
    e = theta - theta_d
    held = int(np.sum(mode == ShiftCommand.MODE_HOLD))
    p = load_parameters().scvt
    sim = control.simulate_shift(p, control.ShiftControlLaw(p), duration,
                                 control.PAPER_INITIAL_ANGLE, control_period=period)
    dev = np.abs(e - np.interp(t, sim.t, sim.error))
    late = t > 1.5
    print(f'\nDDS tracking: peak error {e.min():.4f} rad (model {sim.error.min():.4f}), '
          f'max |e| after 1.5 s {np.abs(e[late]).max():.2e} rad, deviation from the model '
          f'median {np.median(dev):.1e} max {dev.max():.1e} rad; {len(t)} steps, {held} held')
    assert len(t) >= round(duration / period) - 1
    assert held == 0, f'{held} steps were taken in HOLD'
    assert dev.max() < 0.015               # case B gains: 0.027
    assert np.median(dev) < 3e-3
    assert np.abs(e[late]).max() < 0.01
    assert -0.1 < e.min() < -0.02          # the paper-like error dip
    assert e.max() < 5e-3                  # no overshoot beyond loop noise


def test_rejected_states_hold_in_fault(ros):
    """
    Invalid states sent by this test are answered with HOLD (FAULT); a valid state closes the loop.

    Each of a NaN angle, an angle beyond the mechanical range and a velocity beyond the rate
    limit is answered with HOLD (FAULT); a valid state closes the loop again.
    """
    # (timeouts 1 s: this test process sends the states and may stall)
    ctrl = controller('force_source:=state', 'state_timeout:=1.0', 'force_timeout:=1.0',
                      name='ctrl_fault')
    try:
        assert ctrl.wait_for_output('shift_controller stepping', PROCESS_STARTUP), \
            ctrl.output()
        ros.fake_state = (0.3, 0.0)

        def running():
            ros.reference(0.3)
            return ros.status is not None and ros.status.state == RUNNING
        assert ros.wait(running, PROCESS_STARTUP), (ros.status, ctrl.output())

        def answer(kind):
            """
            Return the mode of the commands answering the states sent since ``kind`` was set.

            Best effort: a state may be lost on the way, so any of them.
            """
            since = max(ros.sent_states)

            def answered():
                return [m for t, m, _ in ros.cmds if t > since and t in ros.sent_states]
            assert ros.wait(answered, 10.0), (kind, ros.cmds[-5:])
            modes = answered()
            assert len(set(modes)) == 1, (kind, modes)
            return modes[0]
        for kind, bad in (('nan', (math.nan, 0.0)), ('beyond the range', (2.0, 0.0)),
                          ('too fast', (0.3, 100.0))):
            ros.fake_state = bad
            assert answer(kind) == ShiftCommand.MODE_HOLD, kind
            assert ros.wait(ros.state_is(ShiftControllerStatus.STATE_FAULT), 10.0), \
                (kind, ros.status)
            ros.fake_state = (0.3, 0.0)
            assert ros.wait(running, 10.0), (kind, ros.status)
            assert answer(kind) == ShiftCommand.MODE_FORCE
        assert all(math.isfinite(f) for _, _, f in ros.cmds)
    finally:
        ros.fake_state = None
        stop_cleanly(ctrl)


def test_estimated_forces_gains_and_hold_service(ros):
    # the test plant gives F_i, F_o as forces (the paper's reading, a real saddle): the
    # 'measured' estimate, not the contact-sticking 'kinematic' one (phi = theta).
    # (timeouts 0.5 s: see test_paper_tracking_test_over_dds)
    ctrl = controller('estimator.method:=measured', 'estimator.motor_friction:=false',
                      'force_source:=estimate', 'state_timeout:=0.5', 'force_timeout:=0.5',
                      name='ctrl_estimate')
    # F_o from the reflected paper load, here at a crawl (wheel 2.5 mrad/s, inside the
    # load's tanh smoothing: F_o = 31.5 N * tanh(0.05) = 1.57 N, so the open-loop pole
    # stays near the paper's ~12 1/s). F_i = 0.67 N: phi ~ 0.4 rad.
    plant = start_plant('--forces', 'estimate', '--theta0', 0.35, '--fi', 0.67,
                        '--output-speed', 0.01, log_dir=ctrl.log_dir)
    try:
        wait_ready(ros, ctrl, plant)
        assert ros.regulate(0.45), f'{ros.status}\n{ctrl.output()}'
        st = ros.status
        assert math.isnan(ros.state.input_force)          # hardware-like: no force sensors
        assert st.input_force == pytest.approx(0.67, rel=1e-3)
        assert st.output_force == pytest.approx(2.5215 / 4.0 / 0.02 * math.tanh(0.05), rel=1e-2)
        assert st.phi == pytest.approx(math.atan2(0.67, st.output_force), rel=1e-3)

        # /diagnostics carries the loop's figures
        ros.diagnostics.clear()
        assert ros.wait(lambda: any({'rate_achieved_hz', 'saturated_steps', 'state_age_p99_ms',
                                     'force_source'} <= {kv.key for kv in d.values}
                                    for d in ros.diagnostics), 10.0), ros.diagnostics
        # saturation is reported: a force limit (0.04 N) below the demand of a step
        # 0.45 -> 0.40 rad but above the force the saddle needs on the way
        ros.diagnostics.clear()
        assert ros.set_parameter('shift_controller', 'scvt.shifting_force_max',
                                 0.04).successful
        ros.statuses.clear()
        ros.reference(0.40)
        assert ros.wait(lambda: any(s.saturated for s in ros.statuses), 10.0)
        sat = next(s for s in ros.statuses if s.saturated)
        assert sat.shifting_force == pytest.approx(-0.04) and sat.shifting_force_demand < -0.04
        assert ros.regulate(0.40)
        assert ros.wait(lambda: any(d.level == DiagnosticStatus.WARN and 'saturated' in
                                    d.message for d in ros.diagnostics), 10.0), ros.diagnostics
        assert ros.set_parameter('shift_controller', 'scvt.shifting_force_max', 5.0).successful

        # gains: unstable or too fast sets are refused with a reason, case B accepted
        r = ros.set_parameter('shift_controller', 'k1', -5.0)         # outside its range
        assert not r.successful and 'k1' in r.reason, r.reason
        r = ros.set_parameter('shift_controller', 'k1', 0.0)          # s^2 + k2 s: unstable
        assert not r.successful and 'k1' in r.reason and 'unstable' in r.reason, r.reason
        r = ros.set_parameter('shift_controller', 'k2', 1.0e4)
        assert not r.successful and 'too fast' in r.reason, r.reason
        # refused sets change nothing: the loop still runs on case A
        assert ros.regulate(0.42)
        assert ros.set_parameter('shift_controller', 'k1', 50.0).successful
        assert ros.set_parameter('shift_controller', 'k2', 10.0 * math.sqrt(2.0)).successful
        assert ros.regulate(0.43), f'{ros.state}\n{ros.status}\n{ctrl.output()}'

        # hold service: HOLD while requested, released afterwards
        assert ros.call(ros.hold, SetBool.Request(data=True)).success
        n = len(ros.cmds)
        assert ros.wait(lambda: len(ros.cmds) > n + 10
                        and ros.cmds[-1][1] == ShiftCommand.MODE_HOLD, 10.0)
        ros.reference(0.5)
        ros.spin_for(0.3)
        assert ros.cmds[-1][1] == ShiftCommand.MODE_HOLD
        assert abs(ros.state.variator_angle - 0.43) < 3e-3      # locked, not moving
        assert ros.call(ros.hold, SetBool.Request(data=False)).success
        assert ros.regulate(0.5), f'{ros.state}\n{ros.status}\n{ctrl.output()}'
    finally:
        stop_cleanly(plant, ctrl)


def test_late_states_are_stale_and_other_clocks_fall_back(ros):
    """
    Late states are stale; stamps on another clock fall back to the arrival.

    States that keep arriving but were sampled 200 ms ago (their stamps, on the node clock)
    are stale: STALE and HOLD although the feed never stops. Then the lockstep plant with
    its simulated time as stamps (another clock): the controller says so, judges staleness
    by arrival, and the loop runs.
    """
    ctrl = controller('force_source:=state', name='ctrl_late')
    plant = start_plant('--theta0', 0.3, '--stamp-lag', 0.2, log_dir=ctrl.log_dir)
    try:
        wait_ready(ros, ctrl, plant)
        ros.reference(0.5)
        assert ros.wait(ros.state_is(ShiftControllerStatus.STATE_STALE), 10.0), ros.status
        n0, s0 = len(ros.cmds), stamp_of(ros.state)
        ros.reference(0.5)
        # the feed keeps coming (half a second of it), and every answer is HOLD
        assert ros.wait(lambda: stamp_of(ros.state) > s0 + 0.5 and len(ros.cmds) > n0 + 5,
                        20.0), 'the feed stopped: the test needs it running'
        recent = ros.cmds[n0:]
        assert all(m == ShiftCommand.MODE_HOLD for _, m, _ in recent), recent
        assert ros.status.state == ShiftControllerStatus.STATE_STALE
        assert ros.state.variator_angle == pytest.approx(0.3, abs=1e-12)    # held
        ros.diagnostics.clear()
        assert ros.wait(lambda: any(d.level == DiagnosticStatus.ERROR and 'scvt/state stale'
                                    in d.message for d in ros.diagnostics), 10.0), \
            ros.diagnostics
        stop_cleanly(plant)

        plant = start_plant('--lockstep', '--sim-stamps', '--theta0', 0.3,
                            log_dir=ctrl.log_dir, name='shift_test_plant_sim')
        assert ros.regulate(0.5, timeout=PROCESS_STARTUP), f'{ros.status}\n{ctrl.output()}'
        assert stamp_of(ros.state) < 1e6                      # simulated time indeed
        assert ctrl.wait_for_output("away from this node's clock", 5.0), ctrl.output()
    finally:
        stop_cleanly(plant, ctrl)


def test_one_node_in_the_graph_and_sigterm(ros):
    """
    Started with its name remapped to its own, the process is one node of that name.

    SIGTERM ends it with exit code 0.
    """
    # (a namespace of its own: an earlier test's controller may linger in the graph)
    ctrl = controller(name='ctrl_one_node', ros_args=('-r', '__ns:=/one_node',
                                                      '-r', '__node:=shift_controller'))
    try:
        assert ctrl.wait_for_output('shift_controller stepping', PROCESS_STARTUP), \
            ctrl.output()
        named = ros.nodes_named('shift_controller', '/one_node', timeout=PROCESS_STARTUP)
        assert len(named) == 1, ros.node_names()
        ctrl.signal(signal.SIGTERM)
        ctrl.proc.wait(30.0)
    finally:
        stop_cleanly(ctrl)


def test_invalid_startup_parameters_refused():
    ctrl = controller('k1:=-1.0', name='ctrl_bad')
    fatal = fatal_lines(ctrl)
    assert len(fatal) == 1 and 'k1' in fatal[0], ctrl.output()
