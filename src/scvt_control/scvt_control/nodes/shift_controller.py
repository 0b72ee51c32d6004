"""shift_controller: the S-CVT shift control loop (feedback linearization, eqs. 23-28).

Thin ROS shell around scvt_core.control (ShiftControlLaw, ShiftSupervisor) and
scvt_core.estimator (ForceEstimator). Fixed-rate loop (steady-clock timer, default
1 kHz): every tick it commands ``scvt/shift_command`` (FORCE with a saturated F_s, or
HOLD — the safe action) and publishes ``shift_controller/status``.

Subscribes  scvt/state (ScvtState, sensor data), motor/state (MotorState, sensor data),
            scvt/shift_reference (ShiftReference, reliable)
Publishes   scvt/shift_command (ShiftCommand, reliable depth 10),
            shift_controller/status (ShiftControllerStatus, sensor data),
            /diagnostics (DiagnosticArray, 1 Hz)
Service     shift_controller/hold (std_srvs/SetBool): force HOLD / release

Staleness is judged on the steady clock by message arrival (a dead publisher is
detected even when /clock stops too); message stamps (ROS time, sim time with
use_sim_time) feed the estimator's derivatives and stamp the outputs.
"""
from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from std_srvs.srv import SetBool

from scvt_msgs.msg import MotorState, ScvtState, ShiftCommand, ShiftControllerStatus, \
    ShiftReference

from scvt_core import params as mosts_params
from scvt_core.control import Gains, ShiftControlLaw, ShiftSupervisor, SupervisorState, \
    advance_reference, sample_time, validate_gains
from scvt_core.estimator import METHODS as ESTIMATOR_METHODS, ForceEstimator
from scvt_core.latency import LatencyHistogram
from scvt_ros.drain import Drain
from scvt_ros.parameters import descriptor as _descriptor
from scvt_ros.spin import run_node

FORCE_SOURCES = ('estimate', 'state')

# name: (default, description, range (lo, hi) or None, type)
NODE_PARAMETERS = {
    'rate': (1000.0, 'control loop rate [Hz] (steady-clock timer)', (10.0, 5000.0)),
    'trigger': ('timer', "what starts a control step: 'timer' (a steady-clock timer at "
                         "rate) or 'state' (each scvt/state as it arrives: no phase "
                         "between two free-running 1 kHz loops; a timer at rate/10 "
                         "steps when states stop, for HOLD); fixed at start", None),
    'k1': (100.0, 'position gain k1 = omega_n^2 of e" + k2 e\' + k1 e = 0 [1/s^2] '
                  '(Table 1 case A 100, case B 50)', (0.0, 1.0e6)),
    'k2': (20.0, 'velocity gain k2 = 2 zeta omega_n [1/s] (case A 20, case B 14.142)',
           (0.0, 1.0e4)),
    'state_timeout': (0.05, 'HOLD when the newest valid scvt/state sample is older than '
                            'this (by its stamp; unstamped: by arrival) [s]',
                      (0.002, 10.0)),
    'reference_timeout': (0.1, 'HOLD when a TRACK reference is older than this [s] '
                               '(a REGULATE target never goes stale)', (0.002, 10.0)),
    'force_timeout': (0.05, 'HOLD when the force inputs (motor/state for the estimate) '
                            'are older than this [s]', (0.002, 10.0)),
    'force_source': ('estimate', "F_i, F_o from 'estimate' (ForceEstimator: motor current "
                                 "and speed, output-shaft speeds) or 'state' (ScvtState "
                                 "input_force/output_force when finite, else the estimate)",
                     None),
    'delay_compensation': (True, 'predict state and reference half a period ahead '
                                 '(F_s is held for one period)', None),
    'angle_margin': (0.0, 'keep the reference this far inside the variator range [rad]',
                     (0.0, 0.5)),
    'estimator.accel_filter_tau': (0.005, 'time constant of the filtered speed '
                                          'derivatives of the force estimator [s]',
                                   (0.0, 1.0)),
    'estimator.motor_friction': (True, 'subtract motor.friction_torque in the input-force '
                                       'estimate (false for the ideal, lossless plant)', None),
    'estimator.method': ('kinematic', "'kinematic': |F| from the measurements, direction "
                                      "from the measured variator angle (phi = theta while "
                                      "the contacts stick, eq. 2); 'measured': F_i and F_o "
                                      "independently (sensitive to delay and noise)", None),
    'estimator.load_model': ('paper', "vehicle load model of the output-force estimate: "
                                      "'paper' (constant 2.5215 Nm) or 'rolling'", None),
    'diagnostics_period': (1.0, 'period of /diagnostics [s]', (0.1, 60.0)),
    'log_throttle': (1.0, 'minimum interval between repeated warnings [s]', (0.0, 60.0)),
}

# ranges of the physical parameters (values are checked by params.from_flat)
_SIGNED = {'scvt.variator_angle_min': (-math.pi / 2, 0.0),
           'scvt.variator_angle_max': (0.0, math.pi / 2),
           'vehicle.road_grade': (-math.pi / 2, math.pi / 2)}




class ShiftController(Node):
    """One control loop: supervisor decides HOLD/FORCE, the law computes F_s."""

    def __init__(self):
        super().__init__('shift_controller')
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        defaults = mosts_params.flatten(mosts_params.load_parameters())
        self._phys_names = sorted(defaults)
        for name in self._phys_names:
            rng = _SIGNED.get(name, (0.0, 1.0e12))
            self.declare_parameter(name, defaults[name], _descriptor(
                name, defaults[name], f'physical parameter {name} [SI] (config/mosts.yaml)',
                rng))
        for name, (default, desc, rng) in NODE_PARAMETERS.items():
            self.declare_parameter(name, default, _descriptor(name, default, desc, rng))

        values = {n: self.get_parameter(n).value for n in
                  self._phys_names + list(NODE_PARAMETERS)}
        reason = self._configure(values, initial=True)
        if reason:
            raise ValueError(f'invalid parameters: {reason}')
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._cmd_pub = self.create_publisher(
            ShiftCommand, 'scvt/shift_command',
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self._status_pub = self.create_publisher(
            ShiftControllerStatus, 'shift_controller/status', qos_profile_sensor_data)
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # 1 kHz inputs are taken in batches at the start of each control tick (drain.py)
        self._rx = Drain(self)
        if self._trigger == 'state':     # an executor callback per state: the step follows it
            self.create_subscription(ScvtState, 'scvt/state', self._on_state_step,
                                     qos_profile_sensor_data)
        else:
            self._rx.subscribe(ScvtState, 'scvt/state', self._on_state,
                               qos_profile_sensor_data)
        self._rx.subscribe(MotorState, 'motor/state', self._on_motor, qos_profile_sensor_data)
        self._rx.subscribe(ShiftReference, 'scvt/shift_reference', self._on_reference,
                           QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE))
        self.create_service(SetBool, 'shift_controller/hold', self._on_hold)

        # loop bookkeeping
        self._last_tick = None
        self._period = math.nan
        self._was_hold = True
        self._last_decision = None
        self._ref_mode = ShiftReference.MODE_REGULATE
        self._state_forces = None      # finite (F_i, F_o) of the last ScvtState, or None
        self._force_source_used = 'none'
        self._stats_reset()
        # age of the newest scvt/state at each decision (its stamp to this step's, ROS
        # clock), per diagnostics period: /diagnostics state_age_*
        self._state_stamp: float | None = None
        self._state_age = LatencyHistogram()
        self._timer = self._make_timer()
        self._diag_timer = self.create_timer(self._diag_period, self._publish_diagnostics,
                                             clock=self._steady)
        self.get_logger().info(
            f'shift_controller running at {self._rate:g} Hz ({self._trigger}-triggered), '
            f'k1={self._gains.k1:g}, '
            f'k2={self._gains.k2:g}, force_source={self._force_source}')

    # -- configuration -----------------------------------------------------------------
    def _configure(self, v: dict, initial: bool = False) -> str | None:
        """Build the cores from parameter values; returns a reason if refused."""
        try:
            phys = mosts_params.from_flat({n: v[n] for n in self._phys_names})
        except mosts_params.ParameterError as exc:
            return str(exc)
        for name in ('rate', 'k1', 'k2', 'state_timeout', 'reference_timeout',
                     'force_timeout', 'angle_margin', 'estimator.accel_filter_tau',
                     'diagnostics_period', 'log_throttle'):
            x = v[name]
            if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                return f'{name} must be a finite number, got {x!r}'
        if v['trigger'] not in ('timer', 'state'):
            return f"trigger must be 'timer' or 'state', got {v['trigger']!r}"
        if not initial and v['trigger'] != self._trigger:
            return 'trigger is fixed at start'
        if v['force_source'] not in FORCE_SOURCES:
            return f"force_source must be one of {FORCE_SOURCES}, got {v['force_source']!r}"
        if v['estimator.method'] not in ESTIMATOR_METHODS:
            return (f"estimator.method must be one of {ESTIMATOR_METHODS}, "
                    f"got {v['estimator.method']!r}")
        rate = float(v['rate'])
        if not 10.0 <= rate <= 5000.0:
            return f'rate must be within [10, 5000] Hz, got {rate}'
        gains = Gains(float(v['k1']), float(v['k2']))
        try:
            validate_gains(gains, loop_period=1.0 / rate)
            law = ShiftControlLaw(phys.scvt, gains, angle_margin=float(v['angle_margin']),
                                  lookahead=0.5 / rate if v['delay_compensation'] else 0.0)
            sup = ShiftSupervisor(phys.scvt, state_timeout=float(v['state_timeout']),
                                  reference_timeout=float(v['reference_timeout']),
                                  force_timeout=float(v['force_timeout']))
            est = ForceEstimator(phys, accel_filter_tau=float(v['estimator.accel_filter_tau']),
                                 load_model=v['estimator.load_model'],
                                 motor_friction=bool(v['estimator.motor_friction']),
                                 method=v['estimator.method'])
        except ValueError as exc:
            return str(exc)
        if not 0.1 <= float(v['diagnostics_period']) <= 60.0:
            return 'diagnostics_period must be within [0.1, 60] s'
        # accepted: swap in (keep the supervisor's inputs when only limits changed)
        old_sup = getattr(self, '_sup', None)
        if old_sup is not None:
            for attr in ('state_time', 'state', 'state_fault', 'reference_time', 'reference',
                         'reference_fault', 'force_time', 'forces', 'force_fault',
                         'hold_requested', 'rejected'):
                setattr(sup, attr, getattr(old_sup, attr))
        old_est = getattr(self, '_est', None)
        if old_est is not None and old_est.p == phys:
            est = old_est
            est.motor_friction = bool(v['estimator.motor_friction'])
        self._phys, self._law, self._sup, self._est = phys, law, sup, est
        self._gains = gains
        self._force_source = v['force_source']
        self._throttle = float(v['log_throttle'])
        self._diag_period = float(v['diagnostics_period'])
        old_rate = getattr(self, '_rate', None)
        self._rate = rate
        self._trigger = v['trigger']
        if not initial and old_rate != rate:
            self._timer.cancel()
            self.destroy_timer(self._timer)
            self._timer = self._make_timer()
        return None

    def _make_timer(self):
        if self._trigger == 'state':
            return self.create_timer(10.0 / self._rate, self._watchdog_tick,
                                     clock=self._steady)
        return self.create_timer(1.0 / self._rate, self._tick, clock=self._steady)

    def _on_set_parameters(self, changes):
        values = {n: self.get_parameter(n).value for n in
                  self._phys_names + list(NODE_PARAMETERS)}
        for p in changes:
            if p.name in values:
                values[p.name] = p.value
        reason = self._configure(values)
        if reason:
            self.get_logger().warning(f'parameter change refused: {reason}')
            return SetParametersResult(successful=False, reason=reason)
        if any(p.name in ('k1', 'k2') for p in changes):
            self.get_logger().info(f'gains set: k1={self._gains.k1:g}, k2={self._gains.k2:g} '
                                   f'(omega_n={self._gains.omega_n:.3g}, '
                                   f'zeta={self._gains.zeta:.3g})')
        return SetParametersResult(successful=True)

    # -- inputs -----------------------------------------------------------------------
    def _now(self) -> float:
        return self._steady.now().nanoseconds * 1e-9

    @staticmethod
    def _stamp(msg, fallback: float) -> float:
        s = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        return s if s > 0.0 else fallback

    def _warn(self, text: str) -> None:
        self.get_logger().warning(text, throttle_duration_sec=self._throttle)

    def _on_state(self, msg: ScvtState) -> None:
        now = self._now()
        self._stats['state_msgs'] += 1
        stamp = self._stamp(msg, 0.0)
        t_sample = now
        if stamp > 0.0:
            self._state_stamp = stamp
            # staleness by the sample's age (control.sample_time), not its arrival
            age = self.get_clock().now().nanoseconds * 1e-9 - stamp
            t_sample, same_clock = sample_time(now, age)
            if not same_clock:
                self._warn(f'scvt/state stamps {age:.3g} s away from this node\'s clock '
                           '(simulated time without use_sim_time?): stale by arrival')
        else:                           # unstamped: the estimator takes the receive time
            stamp = now
        reason = self._sup.update_state(t_sample, msg.variator_angle, msg.variator_velocity)
        if reason:
            self._stats['rejected'] += 1
            self._warn(f'scvt/state rejected: {reason}')
        try:
            self._est.update_outputs(stamp, msg.left_output_speed, msg.right_output_speed)
            self._est.update_angle(msg.variator_angle)
        except ValueError as exc:
            self._warn(f'scvt/state output speeds rejected: {exc}')
        fi, fo = msg.input_force, msg.output_force
        self._state_forces = (fi, fo) if math.isfinite(fi) and math.isfinite(fo) else None
        if self._force_source == 'state' and self._state_forces is not None:
            self._sup.update_forces(now, fi, fo)
            self._force_source_used = 'state'

    def _on_state_step(self, msg: ScvtState) -> None:
        """trigger 'state': the state, then the step that uses it."""
        self._on_state(msg)
        self._tick()

    def _watchdog_tick(self) -> None:
        """trigger 'state': step without a state when none came for two periods, so the
        supervisor commands HOLD on a stale feed as the timer would."""
        if self._last_tick is None or self._now() - self._last_tick > 2.0 / self._rate:
            self._tick()

    def _on_motor(self, msg: MotorState) -> None:
        now = self._now()
        try:
            self._est.update_motor(self._stamp(msg, now), msg.armature_current, msg.speed)
        except ValueError as exc:
            self._stats['rejected'] += 1
            self._warn(f'motor/state rejected: {exc}')
            return
        if self._force_source == 'estimate' or self._state_forces is None:
            if self._est.ready:
                e = self._est.estimate()
                if self._sup.update_forces(now, e.input_force, e.output_force) is None:
                    self._force_source_used = 'estimate'

    def _on_reference(self, msg: ShiftReference) -> None:
        now = self._now()
        if msg.mode not in (ShiftReference.MODE_REGULATE, ShiftReference.MODE_TRACK):
            self._stats['rejected'] += 1
            self._sup.reference_fault = f'unknown reference mode {msg.mode}'
            self._warn(f'scvt/shift_reference rejected: unknown mode {msg.mode}')
            return
        track = msg.mode == ShiftReference.MODE_TRACK
        reason = self._sup.update_reference(now, track, msg.variator_angle,
                                            msg.variator_velocity, msg.variator_acceleration)
        if reason:
            self._stats['rejected'] += 1
            self._warn(f'scvt/shift_reference rejected: {reason}')
        else:
            self._ref_mode = msg.mode

    def _on_hold(self, request, response):
        self._sup.set_hold(request.data)
        response.success = True
        response.message = 'HOLD forced' if request.data else 'HOLD released'
        self.get_logger().info(response.message)
        return response

    # -- loop -------------------------------------------------------------------------
    def _tick(self) -> None:
        self._rx.drain()
        now = self._now()
        if self._last_tick is not None:
            self._period = now - self._last_tick
            st = self._stats
            st['ticks'] += 1
            st['period_sum'] += self._period
            st['period_max'] = max(st['period_max'], self._period)
        self._last_tick = now
        sup = self._sup
        decision = sup.decide(now, need_forces=True)
        ros_now = self.get_clock().now()
        stamp = ros_now.to_msg()
        if self._state_stamp is not None:
            self._state_age.add(ros_now.nanoseconds * 1e-9 - self._state_stamp)
        cmd = ShiftCommand()
        cmd.header.stamp = stamp
        status = ShiftControllerStatus()
        status.header.stamp = stamp
        status.state = int(decision.state)
        status.reference_mode = self._ref_mode
        status.loop_period = self._period
        theta = sup.state[0] if sup.state is not None else math.nan
        status.variator_angle = theta
        status.reference_angle = sup.reference[1] if sup.reference is not None else math.nan
        fi, fo = sup.forces if sup.forces is not None else (math.nan, math.nan)
        status.input_force, status.output_force = fi, fo
        if decision.hold:
            cmd.mode = ShiftCommand.MODE_HOLD
            cmd.shifting_force = 0.0
            status.tracking_error = (theta - status.reference_angle)
            status.tracking_error_rate = math.nan
            status.shifting_force = 0.0
            status.shifting_force_demand = math.nan
            status.saturated = False
            status.phi = math.nan
            if not self._was_hold or self._last_decision != decision.reason:
                if decision.state in (SupervisorState.STALE, SupervisorState.FAULT):
                    self._warn(f'HOLD: {decision.reason}')
                self._stats['holds'] += 0 if self._was_hold else 1
            self._was_hold = True
        else:
            if self._was_hold:
                self._law.reset()
                self.get_logger().info('closed loop running', throttle_duration_sec=self._throttle)
            self._was_hold = False
            th, thd = sup.state
            track, td, tdd, tddd = sup.reference
            if track:   # the reference arrived `age` ago: move it along its derivatives
                age = min(max(now - sup.reference_time, 0.0), sup.reference_timeout)
                td, tdd = advance_reference(td, tdd, tddd, age)
            out = self._law.compute(th, thd, fi, fo, td, tdd, tddd)
            if not math.isfinite(out.shifting_force):   # cannot happen with valid inputs
                cmd.mode = ShiftCommand.MODE_HOLD
                cmd.shifting_force = 0.0
                status.state = ShiftControllerStatus.STATE_FAULT
                self._warn('non-finite shifting force computed: HOLD')
            else:
                cmd.mode = ShiftCommand.MODE_FORCE
                cmd.shifting_force = out.shifting_force
            status.reference_angle = out.theta_d
            status.tracking_error = out.error
            status.tracking_error_rate = out.error_rate
            status.shifting_force = cmd.shifting_force
            status.shifting_force_demand = out.shifting_force_demand
            status.saturated = out.saturated
            status.phi = out.phi
            if out.saturated:
                self._stats['saturated'] += 1
                for lim in out.limits:
                    self._stats['limits'][lim] = self._stats['limits'].get(lim, 0) + 1
            self._stats['abs_error_max'] = max(self._stats['abs_error_max'], abs(out.error))
        self._last_decision = decision.reason
        self._stats['last_reason'] = decision.reason
        self._stats['last_state'] = decision.state
        self._cmd_pub.publish(cmd)
        self._status_pub.publish(status)

    # -- diagnostics ------------------------------------------------------------------
    def _stats_reset(self) -> None:
        self._stats = {'ticks': 0, 'period_sum': 0.0, 'period_max': 0.0, 'saturated': 0,
                       'limits': {}, 'rejected': 0, 'holds': 0, 'state_msgs': 0,
                       'abs_error_max': 0.0, 'last_reason': 'starting',
                       'last_state': SupervisorState.IDLE}

    def _publish_diagnostics(self) -> None:
        st = self._stats
        n = st['ticks']
        mean = st['period_sum'] / n if n else math.nan
        state = st['last_state']
        level = DiagnosticStatus.OK
        msg = 'running'
        if state in (SupervisorState.STALE, SupervisorState.FAULT):
            level, msg = DiagnosticStatus.ERROR, f'HOLD: {st["last_reason"]}'
        elif state == SupervisorState.IDLE or self._was_hold:
            level, msg = DiagnosticStatus.OK, f'HOLD: {st["last_reason"]}'
        if level == DiagnosticStatus.OK and st['saturated']:
            level, msg = DiagnosticStatus.WARN, f'saturated in {st["saturated"]} steps ' \
                f'({", ".join(sorted(st["limits"]))})'
        if level == DiagnosticStatus.OK and n and mean > 1.5 / self._rate:
            level, msg = DiagnosticStatus.WARN, f'loop slow: mean period {mean * 1e3:.2f} ms'
        ds = DiagnosticStatus(level=level, name='shift_controller: control loop',
                              message=msg, hardware_id='scvt')
        kv = [('state', SupervisorState(state).name), ('reason', st['last_reason']),
              ('rate_target_hz', f'{self._rate:g}'),
              ('rate_achieved_hz', f'{1.0 / mean:.1f}' if n and mean > 0 else 'nan'),
              ('period_max_ms', f'{st["period_max"] * 1e3:.3f}'),
              ('saturated_steps', str(st['saturated'])),
              ('limits', ','.join(f'{k}:{v}' for k, v in sorted(st['limits'].items()))),
              ('rejected_inputs', str(st['rejected'])),
              ('state_messages', str(st['state_msgs'])),
              ('max_abs_tracking_error', f'{st["abs_error_max"]:.6f}'),
              ('force_source', f'{self._force_source} (using {self._force_source_used})'),
              ('k1', f'{self._gains.k1:g}'), ('k2', f'{self._gains.k2:g}'),
              *self._state_age.summary_ms('state_age')]
        ds.values = [KeyValue(key=k, value=v) for k, v in kv]
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = [ds]
        self._diag_pub.publish(arr)
        self._state_age.reset()
        last_reason, last_state = st['last_reason'], st['last_state']
        self._stats_reset()
        self._stats['last_reason'], self._stats['last_state'] = last_reason, last_state


def main(args=None):
    """Spin until SIGINT/SIGTERM (scvt_ros.spin: signals set a flag)."""
    return run_node(ShiftController, 'shift_controller', args, executor_kind='events')


if __name__ == '__main__':
    main()
