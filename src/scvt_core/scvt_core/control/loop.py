"""
One step of the shift loop per measured state: supervisor, force estimate, control law.

Pure Python (no rclpy). The shift_controller node hands each arriving scvt/state to
:meth:`ShiftLoop.on_state` and publishes the command it returns, stamped with the
stamp of that state (the sample the command answers); motor/state feeds the force
estimate (:meth:`ShiftLoop.on_motor`), scvt/shift_reference the reference
(:meth:`ShiftLoop.on_reference`). When states stop coming, :meth:`ShiftLoop.watchdog`
steps without one, so the supervisor commands HOLD on the stale feed.

Times: ``now`` is the node's loop clock (staleness of arrivals, the loop period): steady
on wall time, the simulated time under use_sim_time;
``age`` is how old the state's sample is on the node clock (its stamp to the node's
ROS time), so a feed that arrives late is as stale as one that stopped
(:func:`scvt_core.control.supervisor.sample_time`).

Delay compensation: the state a command answers is already ``age`` old when the step
runs, the command needs ``command_latency`` to reach the hardware, and it acts from then
until the next one, half a period on average: with ``delay_compensation`` the law
predicts state and reference that far ahead (``ShiftControlLaw.lookahead``), at most
two periods. The paper force model's open-loop saddle (eq. 14) reaches about 56 1/s in
the paper mission, so a delay left uncompensated costs stability, not only accuracy
(docs/architecture.md).

Neutral lock: with a REGULATE reference at neutral (theta_d = 0, where the output stops
whatever the input speed) the loop locks the actuator (MODE_HOLD, theta_dot = 0) once the
variator is within ``neutral_lock`` of it, and stays locked while the reference stays there
and the angle within twice that. At neutral the wheel speed's gain on the angle is the
input speed (about 700 rad/s per rad at 7000 rpm), and the closed loop cancels the saddle's
3150 rad/s^2 per rad with a quantized angle: it holds neutral only to a few sensor counts,
and the wheels creep at 1-5 rad/s where the pivot switch needs them below 1 rad/s. The lock
holds the angle exactly and costs no shifting force.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

from .estimator import ForceEstimator, METHODS as ESTIMATOR_METHODS
from .law import advance_reference, Gains, ShiftControlLaw, validate_gains
from .supervisor import sample_time, ShiftSupervisor, SupervisorState
from ..latency import LatencyHistogram
from ..params import MostsParams

__all__ = ['LoopConfig', 'StepOutput', 'LoopStats', 'ShiftLoop', 'FORCE_SOURCES',
           'REFERENCE_REGULATE', 'REFERENCE_TRACK', 'NEUTRAL_LOCKED']

FORCE_SOURCES = ('estimate', 'state')
# scvt_msgs/ShiftReference.MODE_*
REFERENCE_REGULATE, REFERENCE_TRACK = 0, 1
# StepOutput.reason while the neutral lock holds (state RUNNING, command HOLD)
NEUTRAL_LOCKED = 'locked at neutral'


@dataclass(frozen=True)
class LoopConfig:
    gains: Gains = Gains(100.0, 20.0)
    rate: float = 250.0                  # nominal state rate [Hz]
    state_timeout: float = 0.05          # [s]
    reference_timeout: float = 0.1       # [s]
    force_timeout: float = 0.05          # [s]
    force_source: str = 'estimate'
    delay_compensation: bool = True
    command_latency: float = 0.001       # decision to the hardware taking it [s]
    integral_gain: float = 100.0         # ki of the law's integral term [1/s^3]; 0: eq. 26
    angle_margin: float = 0.0            # [rad]
    accel_filter_tau: float = 0.005      # [s]
    motor_friction: bool = True
    spin_loss: bool = False              # the estimate subtracts the model's spin loss
    estimator_method: str = 'given'
    load_model: str = 'paper'
    neutral_lock: float = 0.0005         # [rad]; 0: never lock (the module docstring)

    def __post_init__(self):
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise ValueError(f'rate must be finite and > 0, got {self.rate!r}')
        if self.force_source not in FORCE_SOURCES:
            raise ValueError(f'force_source must be one of {FORCE_SOURCES}, '
                             f'got {self.force_source!r}')
        if self.estimator_method not in ESTIMATOR_METHODS:
            raise ValueError(f'estimator method must be one of {ESTIMATOR_METHODS}, '
                             f'got {self.estimator_method!r}')
        if not (math.isfinite(self.command_latency) and self.command_latency >= 0):
            raise ValueError(f'command_latency must be finite and >= 0, got '
                             f'{self.command_latency!r}')
        if not (math.isfinite(self.neutral_lock) and self.neutral_lock >= 0):
            raise ValueError(f'neutral_lock must be finite and >= 0, got '
                             f'{self.neutral_lock!r}')
        validate_gains(self.gains, loop_period=1.0 / self.rate)


@dataclass
class StepOutput:
    """One decision: the command and what the status message reports."""

    hold: bool
    shifting_force: float                # F_s sent [N] (0 with HOLD)
    state: SupervisorState
    reason: str
    state_stamp: float                   # stamp of the state it answers [s, node clock]
    reference_mode: int
    reference_angle: float
    variator_angle: float
    tracking_error: float
    tracking_error_rate: float = math.nan
    shifting_force_demand: float = math.nan
    saturated: bool = False
    phi: float = math.nan
    input_force: float = math.nan
    output_force: float = math.nan
    loop_period: float = math.nan
    warnings: tuple = ()


@dataclass
class LoopStats:
    """Counters of one diagnostics period."""

    steps: int = 0
    period_sum: float = 0.0
    period_max: float = 0.0
    saturated: int = 0
    limits: dict = field(default_factory=dict)
    rejected: int = 0
    holds: int = 0                       # entries into HOLD from the closed loop
    stale_holds: int = 0                 # ... on a stale or rejected input
    neutral_locks: int = 0               # entries into the neutral lock
    abs_error_max: float = 0.0
    state_age: LatencyHistogram = field(default_factory=LatencyHistogram)

    @property
    def mean_period(self) -> float:
        return self.period_sum / self.steps if self.steps else math.nan


class ShiftLoop:
    """The shift controller's core (see the module docstring)."""

    def __init__(self, params: MostsParams, config: LoopConfig):
        self.stats = LoopStats()
        self.last_state = SupervisorState.IDLE
        self.last_reason = 'starting'
        self._sup = None
        self._est = None
        self.configure(params, config)
        self._last_step = None           # steady time of the last step
        self._last_state_arrival = None
        self._was_hold = True
        self._locked = False
        self._fresh_start = True
        self._ref_mode = REFERENCE_REGULATE
        self._state_forces = None        # finite (F_i, F_o) of the last state, or None
        self.force_source_used = 'none'
        self._stamp = math.nan

    # -- configuration -----------------------------------------------------------------
    def configure(self, params: MostsParams, config: LoopConfig) -> None:
        """Build the cores (raises ValueError); the supervisor's inputs carry over."""
        law = ShiftControlLaw(params.scvt, config.gains, angle_margin=config.angle_margin,
                              integral_gain=config.integral_gain)
        sup = ShiftSupervisor(params.scvt, state_timeout=config.state_timeout,
                              reference_timeout=config.reference_timeout,
                              force_timeout=config.force_timeout)
        est = self._est
        if est is None or est.p != params or est.method != config.estimator_method:
            est = ForceEstimator(params, accel_filter_tau=config.accel_filter_tau,
                                 load_model=config.load_model,
                                 motor_friction=config.motor_friction,
                                 method=config.estimator_method)
            if self._est is not None:
                est.update_switch(self._est.switch_mode)
        est.motor_friction = config.motor_friction
        est.spin_loss = config.spin_loss
        if self._sup is not None:
            sup.carry_over(self._sup)
        self.params, self.config, self._law, self._sup, self._est = params, config, law, sup, est

    def set_hold(self, hold: bool) -> None:
        self._sup.set_hold(hold)

    # -- inputs ------------------------------------------------------------------------
    def on_motor(self, now: float, stamp: float, current: float, speed: float) -> str | None:
        """motor/state: the force estimate's input side. Returns a rejection reason."""
        try:
            self._est.update_motor(stamp, current, speed)
        except ValueError as exc:
            self.stats.rejected += 1
            return f'motor/state rejected: {exc}'
        if self.config.force_source == 'estimate' or self._state_forces is None:
            if self._est.ready:
                e = self._est.estimate()
                if self._sup.update_forces(now, e.input_force, e.output_force) is None:
                    self.force_source_used = 'estimate'
        return None

    def on_switch(self, mode: int) -> None:
        """
        Take pivot_switch/state's mode (PivotSwitchState.MODE_*, the plant's PIVOT_*).

        For the force estimate (the frame of the wheels' load, and none while the switch
        swings); an unknown mode leaves the frame to the output speeds.
        """
        self._est.update_switch(mode)

    def on_reference(self, now: float, mode: int, theta: float, theta_dot: float,
                     theta_ddot: float) -> str | None:
        """scvt/shift_reference. Returns a rejection reason."""
        if mode not in (REFERENCE_REGULATE, REFERENCE_TRACK):
            self.stats.rejected += 1
            self._sup.reference_fault = f'unknown reference mode {mode}'
            return f'scvt/shift_reference rejected: unknown mode {mode}'
        reason = self._sup.update_reference(now, mode == REFERENCE_TRACK, theta, theta_dot,
                                            theta_ddot)
        if reason:
            self.stats.rejected += 1
            return f'scvt/shift_reference rejected: {reason}'
        self._ref_mode = mode
        return None

    def on_state(self, now: float, age: float, stamp: float, theta: float,
                 theta_dot: float, left_output_speed: float, right_output_speed: float,
                 input_force: float = math.nan, output_force: float = math.nan) -> StepOutput:
        """
        Take scvt/state, then run the step that answers it.

        ``stamp`` is the state's own stamp [s, node clock] (0 or less: unstamped), ``age`` its
        age then (node clock - stamp).
        """
        warnings = []
        t_sample = now
        if stamp > 0.0:
            t_sample, same_clock = sample_time(now, age)
            if not same_clock:
                warnings.append(f"scvt/state stamps {age:.3g} s away from this node's "
                                'clock (simulated time without use_sim_time?): stale by '
                                'arrival')
            est_stamp = stamp
        else:
            est_stamp, age = now, 0.0
        self._last_state_arrival = now
        reason = self._sup.update_state(t_sample, theta, theta_dot)
        if reason:
            self.stats.rejected += 1
            warnings.append(f'scvt/state rejected: {reason}')
        try:
            self._est.update_outputs(est_stamp, left_output_speed, right_output_speed)
            self._est.update_angle(theta)
        except ValueError as exc:
            warnings.append(f'scvt/state output speeds rejected: {exc}')
        finite = math.isfinite(input_force) and math.isfinite(output_force)
        self._state_forces = (input_force, output_force) if finite else None
        if self.config.force_source == 'state' and finite:
            self._sup.update_forces(now, input_force, output_force)
            self.force_source_used = 'state'
        if stamp > 0.0:
            self.stats.state_age.add(age)
        return self._step(now, stamp, max(age, 0.0), tuple(warnings))

    def watchdog(self, now: float) -> StepOutput | None:
        """
        Step without a state when none came for two periods: HOLD on a stale feed.

        Return None while states arrive.
        """
        last = self._last_state_arrival
        if last is not None and now - last <= 2.0 / self.config.rate:
            return None
        if self._last_step is not None and now - self._last_step <= 2.0 / self.config.rate:
            return None
        return self._step(now, self._stamp, 0.0, ())

    # -- the step ----------------------------------------------------------------------
    def _step(self, now: float, stamp: float, age: float, warnings: tuple) -> StepOutput:
        st = self.stats
        period = math.nan
        if self._last_step is not None:
            period = now - self._last_step
            st.steps += 1
            st.period_sum += period
            st.period_max = max(st.period_max, period)
        self._last_step = now
        self._stamp = stamp
        sup = self._sup
        decision = sup.decide(now, need_forces=True)
        theta = sup.state[0] if sup.state is not None else math.nan
        ref_angle = sup.reference[1] if sup.reference is not None else math.nan
        fi, fo = sup.forces if sup.forces is not None else (math.nan, math.nan)
        out = StepOutput(True, 0.0, decision.state, decision.reason, stamp, self._ref_mode,
                         ref_angle, theta, theta - ref_angle, input_force=fi, output_force=fo,
                         loop_period=period, warnings=warnings)
        if decision.hold:
            # a stale or rejected input is a gap in a running loop; any other HOLD (no
            # input yet, the hold service) ends in a fresh start
            if decision.state not in (SupervisorState.STALE, SupervisorState.FAULT):
                self._fresh_start = True
            if not self._was_hold:
                st.holds += 1
                if decision.state in (SupervisorState.STALE, SupervisorState.FAULT):
                    st.stale_holds += 1
                    out.warnings = warnings + (f'HOLD: {decision.reason}',)
            self._was_hold = True
            self._locked = False
        elif self._neutral_lock(sup):
            if not self._locked:
                st.neutral_locks += 1
            out.reason = NEUTRAL_LOCKED
            self._was_hold = self._locked = True
        else:
            self._locked = False
            if self._was_hold:
                # the integral carries over a gap and the neutral lock, not a fresh start
                self._law.reset(integral=self._fresh_start)
                self._fresh_start = False
            self._was_hold = False
            self._closed_loop(now, age, out)
        self.last_state, self.last_reason = out.state, out.reason
        return out

    def _neutral_lock(self, sup: ShiftSupervisor) -> bool:
        """Whether this step locks at neutral (the module docstring)."""
        tol = self.config.neutral_lock
        track, theta_d = sup.reference[0], sup.reference[1]
        if tol <= 0.0 or track or theta_d != 0.0:
            return False
        return abs(sup.state[0]) <= (2.0 * tol if self._locked else tol)

    def _closed_loop(self, now: float, age: float, out: StepOutput) -> None:
        sup, law, cfg = self._sup, self._law, self.config
        th, thd = sup.state
        track, td, tdd, tddd = sup.reference
        if track:      # the reference arrived a while ago: move it along its derivatives
            ref_age = min(max(now - sup.reference_time, 0.0), sup.reference_timeout)
            td, tdd = advance_reference(td, tdd, tddd, ref_age)
        period = 1.0 / cfg.rate
        law.lookahead = (min(age + cfg.command_latency + 0.5 * period, 2.0 * period)
                         if cfg.delay_compensation else 0.0)
        c = law.compute(th, thd, out.input_force, out.output_force, td, tdd, tddd,
                        dt=period)
        if not math.isfinite(c.shifting_force):     # cannot happen with valid inputs
            out.state = SupervisorState.FAULT
            out.reason = 'non-finite shifting force computed'
            out.warnings = out.warnings + ('non-finite shifting force computed: HOLD',)
            return
        out.hold = False
        out.shifting_force = c.shifting_force
        out.reference_angle = c.theta_d
        out.tracking_error = c.error
        out.tracking_error_rate = c.error_rate
        out.shifting_force_demand = c.shifting_force_demand
        out.saturated = c.saturated
        out.phi = c.phi
        st = self.stats
        if c.saturated:
            st.saturated += 1
            for lim in c.limits:
                st.limits[lim] = st.limits.get(lim, 0) + 1
        st.abs_error_max = max(st.abs_error_max, abs(c.error))

    def reset_stats(self) -> LoopStats:
        """Return the period's counters, and start a fresh set for the next period."""
        done, self.stats = self.stats, LoopStats()
        return done
