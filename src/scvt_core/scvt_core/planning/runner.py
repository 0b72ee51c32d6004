"""
MissionRunner: runs a :class:`~scvt_core.planning.plan.Plan` on line (pure Python).

The node that follows a mission is a thin shell around it. Every time is one monotonic
clock in seconds (the node clock, so sim time works)::

    runner = MissionRunner(plan, RunnerConfig(...))     # predictor: optional
    runner.observe_motor_speed(now, speed)            # motor/state, each sample
    runner.observe_wheels(stamp, left, right)         # scvt/state output-shaft speeds
    runner.observe_wheel_positions(left, right)       # joint_states wheel angles
    runner.observe_sequencer(now, state, detail='')   # pivot_sequencer/state (SeqState)
    runner.switch_result(segment_index, success, message='')   # switch_mode result
    runner.start(now)                                 # once, with a fresh motor speed
    out = runner.step(now)                            # each reference period: RunnerOutput
    runner.cancel(now, fault=Fault.CANCELED, message='')   # operator cancel, shutdown

The observe_* methods and switch_result return None, or the reason they changed nothing
(a rejected sample, a late result); a switch_result for a segment that is not a switch
period, a step or a cancel before start and a second start raise. Per step the node publishes
``out.theta_d, out.theta_dot_d, out.theta_ddot_d`` as MODE_TRACK when ``out.track``, else
MODE_REGULATE theta = 0; sends a switch_mode goal for every ``out.switch_request``
(``target``, ``segment_index``; ``attempt`` > 1 is the same request again) and reports
its result with switch_result (a repeated goal the sequencer rejects as busy means the
earlier one got through: that is no result); when ``out.finished`` ends the mission goal
by ``out.result`` (SUCCEEDED, CANCELED, FAILED) with ``out.fault`` and ``out.message``.
A cancel while SWITCHING leaves the sequencer's swing to the node's switch_mode goal.

Phases: IDLE -> RUNNING (runs, turns, waits; a switch period once confirmed) -> CLOSING
(a switch period before its request) -> SWITCHING (requested, unconfirmed) -> RUNNING
... -> FINISHED; from any of them STOPPING (a sine-shaped ramp of the wheel speed to zero
at ``stop_accel``, then neutral: the variator is never left mid-ratio) -> FINISHED.
Every unsuccessful end names its :class:`Fault` and a message.

- The plan clock follows ``now``, except at the end of a switch period not yet
  confirmed: there it waits, however long (a late switch makes the mission late, never
  failed). The switch handshake (:mod:`scvt_core.planning.switching`): confirmed by the
  switch_mode result or by the sequencer's state showing the target mode after the
  request; a failed result or FAULT after the request is SWITCH_FAULT; a request the
  sequencer has not taken up ``resend_after`` after it is asked again.
- theta_d is re-planned every step from the measured motor speed (first-order filter
  ``motor_speed_filter_time``): ratio = G omega_w / omega_m, its derivatives from the
  predictor's omega_m' and omega_m'' at that speed
  (:class:`~scvt_core.planning.predictor.MotorSpeedPredictor`). A motor speed older than
  ``motor_timeout`` is predicted forward; none for ``motor_timeout + feed_grace``:
  FEED_STALE.
- Position feedback (``position_gain`` [1/s]): the plan is a feed-forward; the wheel
  rotation made is compared with the plan's and the wheel-speed reference becomes
  w_plan + k (phi_plan - phi_meas), the correction limited to ``max_correction`` of the
  segment's peak speed. Both are counted from the mission start in the coordinate the
  segment moves (:mod:`scvt_core.planning.rotation`: drive (l + r)/2 for runs, pivot
  (r - l)/2 for turns), so what one turn leaves over the next takes back.
- Closing: a switch is requested once the output shafts turn slower than
  ``switch_speed`` and the run or turn before it is within ``position_tolerance`` [rad of
  wheel] (a run) or ``heading_tolerance`` [rad of heading] (a turn), for
  ``switch_settle`` without a break. Until then the residual is corrected with PI,
  k e + k_i int(e) dt (``closing_integral_gain``; the integral runs while the shafts turn
  slower than ``switch_speed`` and the correction is within its limit), so that a dead
  band of the drive cannot leave a residual the wheels no longer follow. Once the plan
  clock waits at the end of the switch period, the run or turn has
  ``closing_factor |e| / (max_correction peak) + closing_settle`` to close its residual e
  (the time at the correction's speed limit, with margin); beyond it the switch is asked
  for as soon as the wheels are slow, and what is left of e goes to the next run or turn
  of the same mode (a late, slightly short run is not a fault). Wheels that still turn
  after twice the bound cannot be brought to rest: STALLED.
- Wheels more than ``max_position_error`` AHEAD of the plan of the run or turn
  followed or closed: RUNAWAY (behind the plan only makes the mission late).
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

from .plan import Plan, SegmentType
from .predictor import (MIN_MOTOR_SPEED, Mode, MotorSpeedInput, MotorSpeedPredictor,
                        variator_reference)
from .profile import StopRamp
from .rotation import WheelRotation
from .runner_types import (ClosedRun, DEFAULT_FAULT_MESSAGES, Fault, MissionResult, Phase,
                           RunnerConfig, RunnerOutput)
from .switching import SwitchHandshake, SwitchPeriod
from .. import vehicle

__all__ = ['MissionRunner', 'StopPlan']

_HOLD_EPS = 1e-9             # the plan clock waits this short of a switch period's end [s]


@dataclass(frozen=True)
class StopPlan:
    """A stop in progress: the ramp from ``start`` [s] and why."""

    start: float
    ramp: StopRamp
    mode: Mode
    distance: float
    segment_index: int
    fault: Fault
    message: str


@dataclass(frozen=True)
class _End:
    time: float
    result: MissionResult
    fault: Optional[Fault]
    message: str
    segment_index: int
    distance: float
    mode: Mode


@dataclass
class _Feedback:
    """The run or turn the position feedback is on."""

    segment_index: Optional[int] = None
    start: float = 0.0          # measured coordinate at its start [rad]
    integral: float = 0.0       # of the residual while closing [rad s]
    error: float = 0.0          # phi_plan - phi_meas [rad]


class MissionRunner(MotorSpeedInput):
    def __init__(self, plan: Plan, config: RunnerConfig | None = None,
                 predictor: MotorSpeedPredictor | None = None):
        if not isinstance(plan, Plan) or not plan.segments:
            raise ValueError(f'MissionRunner needs a Plan with segments, got {plan!r}')
        config = RunnerConfig() if config is None else config
        if not isinstance(config, RunnerConfig):
            raise TypeError(f'config must be a RunnerConfig, got {type(config).__name__}')
        self.plan = plan
        self.config = c = config
        self._p = plan.params
        self._pred = predictor or MotorSpeedPredictor(plan.params)
        vp = self._p.vehicle
        accel = plan.mission.limits.max_acceleration if c.stop_accel is None else c.stop_accel
        self._stop_alpha = accel / vp.wheel_radius                # wheel [rad/s^2]
        # a turn's tolerance as the right wheel's rotation
        self.turn_tolerance = (c.position_tolerance if c.heading_tolerance is None else
                               abs(vehicle.pivot_wheel_angle(c.heading_tolerance, vp)))
        self._t0: Optional[float] = None
        self._held = 0.0
        self._last_now: Optional[float] = None
        self._omega: Optional[float] = None       # filtered measured (or predicted) speed
        self._omega_stamp: Optional[float] = None
        self._phase = Phase.IDLE
        self._seg_index = 0                       # segment of the last plan step
        self._switch = SwitchHandshake(plan.segments, c.resend_after)
        self._rot = WheelRotation(vp.wheel_gear_ratio)
        self._fb = _Feedback()
        self._stop: Optional[StopPlan] = None
        self._end: Optional[_End] = None
        self._last: Optional[RunnerOutput] = None
        self.closed_run: Optional[ClosedRun] = None
        # planned (drive, pivot) coordinate at the start of each run or turn [rad]
        self._target_before: dict = {}
        acc = {Mode.DRIVE: 0.0, Mode.PIVOT: 0.0}
        for sg in plan.segments:
            if sg.type.is_motion:
                self._target_before[sg.index] = acc[sg.mode]
                acc[sg.mode] += sg.wheel_angle

    # state ---------------------------------------------------------------------------
    @property
    def phase(self) -> Phase:
        return self._phase

    @property
    def started(self) -> bool:
        return self._t0 is not None

    @property
    def finished(self) -> bool:
        return self._end is not None

    @property
    def position_error(self) -> float:
        """phi_plan - phi_meas of the run or turn the feedback is on [rad of wheel]."""
        return self._fb.error

    def plan_time(self, now: float) -> float:
        return now - self._t0 - self._held

    def measured_rotation(self, mode: Mode) -> float:
        """Return the drive or pivot coordinate made since :meth:`start` [rad]."""
        return self._rot.measured(mode)

    # inputs --------------------------------------------------------------------------
    def observe_wheels(self, stamp: float, left_output_speed: float,
                       right_output_speed: float) -> Optional[str]:
        """Measured output-shaft speeds [rad/s] at their own stamp [s]."""
        return self._rot.observe_speeds(stamp, left_output_speed, right_output_speed)

    def observe_wheel_positions(self, left: float, right: float) -> Optional[str]:
        """Measured (unwrapped) wheel angles [rad]; preferred over integrating speeds."""
        return self._rot.observe_positions(left, right)

    def observe_sequencer(self, now: float, state, detail: str = '') -> Optional[str]:
        """Take the pivot sequencer's latched state (scvt_core.sequencer.SeqState)."""
        return self._switch.observe(now, state, detail)

    def switch_result(self, segment_index: int, success: bool,
                      message: str = '') -> Optional[str]:
        """Take the switch_mode result for the switch period ``segment_index``."""
        return self._switch.result(segment_index, bool(success), message)

    # commands ------------------------------------------------------------------------
    def start(self, now: float) -> None:
        if self._t0 is not None:
            raise RuntimeError('MissionRunner already started')
        if not self.motor_fresh(now):
            raise RuntimeError('no fresh motor speed: cannot plan the variator angle')
        self._t0 = self._last_now = now
        self._phase = Phase.RUNNING
        self._rot.start()

    def cancel(self, now: float, fault: Fault = Fault.CANCELED, message: str = '') -> None:
        """Stop: ramp the wheels to zero, then neutral. Nothing once stopping or ended."""
        if self._t0 is None:
            raise RuntimeError('start() first')
        if not isinstance(fault, Fault):
            raise ValueError(f'fault must be a Fault, got {fault!r}')
        if self._end is None and self._stop is None:
            self._begin_stop(now, fault, message or DEFAULT_FAULT_MESSAGES[fault])

    # the step ------------------------------------------------------------------------
    def step(self, now: float) -> RunnerOutput:
        if self._t0 is None:
            raise RuntimeError('start() first')
        if not (isinstance(now, (int, float)) and math.isfinite(now)):
            raise ValueError(f'step: now must be finite, got {now!r}')
        dt = max(0.0, now - self._last_now)
        self._last_now = now
        c = self.config
        if self._end is None and self._stop is None \
                and now - self._omega_stamp > c.motor_timeout + c.feed_grace:
            self._begin_stop(now, Fault.FEED_STALE,
                             f'motor speed (motor/state) stale for {now - self._omega_stamp:.2f} '
                             f's: not back within feed_grace {c.feed_grace:g} s after '
                             f'motor_timeout {c.motor_timeout:g} s')
        if self._end is not None:
            out = self._finished_output()
        elif self._stop is not None:
            out = self._step_stop(now, dt)
        else:
            out = self._step_plan(now, dt)
        self._last = out
        return out

    def _motor(self, now: float, dt: float, ws: float, wa: float, mode: Mode) -> float:
        if not self.motor_fresh(now):       # predicted forward until the feed is back
            self._omega = max(MIN_MOTOR_SPEED, self._omega + dt * self._pred.motor_accel(
                self._omega, ws, wa, mode))
        return self._omega

    def _reference(self, wm: float, ws: float, wa: float, wj: float, mode: Mode):
        _, dwm, ddwm = self._pred.predict(wm, (ws, wa, wj), mode)
        return variator_reference(ws, wa, wm, dwm, self._p, wheel_jerk=wj, motor_jerk=ddwm)

    def _held_switch(self, tau: float):
        """Return the switch period whose end the plan clock reached unconfirmed, if any."""
        for seg in self.plan.segments[self._seg_index:]:
            if seg.t_end - _HOLD_EPS > tau:
                return None
            sw = self._switch.period(seg.index)
            if sw is not None and not sw.confirmed:
                return seg
        return None

    def _step_plan(self, now: float, dt: float) -> RunnerOutput:
        plan, c = self.plan, self.config
        tau = self.plan_time(now)
        held = self._held_switch(tau)
        if held is not None:
            end = held.t_end - _HOLD_EPS
            self._held += tau - end
            tau = end
            sw = self._switch.period(held.index)
            if sw.held_since is None:
                sw.held_since = now
                sw.residual, sw.bound = self._closing_bound()
        seg = plan.segment_at(tau)
        self._seg_index = seg.index
        sw = self._switch.period(seg.index)
        if sw is not None and sw.failure is not None:
            dist = self._last.distance if self._last is not None else seg.distance_before
            return self._finish(now, MissionResult.FAILED, Fault.SWITCH_FAULT,
                                f'{seg.label}: {sw.failure}', seg.index, dist, seg.mode)
        if tau >= plan.duration:
            # the last run or turn is not held for its residual: the mission's time (and
            # energy) is the plan's, as in the paper
            self._record_closed_run()
            end = plan.sample(plan.duration, prediction=False)
            return self._finish(now, MissionResult.SUCCEEDED, None, 'mission complete',
                                seg.index, end.distance, seg.mode)
        smp = plan.sample(tau, prediction=False)
        request = None
        if sw is None or sw.confirmed:
            self._phase = Phase.RUNNING
        elif not sw.requested:
            request = self._try_request(now, tau, seg, sw)
            self._phase = Phase.SWITCHING if request else Phase.CLOSING
            if request is None and sw.held_since is not None \
                    and now - sw.held_since > 2.0 * sw.bound:
                self._begin_stop(now, Fault.STALLED, self._stalled_message(now, seg, sw))
                return self._step_stop(now, dt)
        else:
            self._phase = Phase.SWITCHING
            request = self._switch.resend(now, sw)
        ws, closing = self._position_feedback(seg, smp, dt, sw)
        if self._runaway(seg):
            self._begin_stop(now, Fault.RUNAWAY,
                             f'{seg.label}: wheels {-self._fb.error:+.2f} rad of wheel '
                             f'rotation past the plan (more than max_position_error '
                             f'{c.max_position_error:g} rad)')
            return self._step_stop(now, dt)
        track = seg.type.is_motion or (closing and ws != 0.0)
        wm = self._motor(now, dt, ws, smp.wheel_accel, smp.mode)
        th = (self._reference(wm, ws, smp.wheel_accel, smp.wheel_jerk, smp.mode) if track
              else (0.0, 0.0, 0.0))
        return RunnerOutput(self._phase, track, *th, seg.index, seg.type, seg.label,
                            smp.progress, smp.distance, now - self._t0, tau, smp.mode,
                            ws, wm, request)

    # closing and switching -----------------------------------------------------------
    def _try_request(self, now, tau, seg, sw: SwitchPeriod):
        """
        Return the first request of switch period ``seg`` once the wheels are settled.

        Settled: slow and the run or turn before it within tolerance, for ``switch_settle``
        without a break (at most half the period; one slow reading of a quantised speed while
        the wheels still turn is not enough).
        """
        c, fb = self.config, self._fb
        settle = min(c.switch_settle, 0.5 * seg.duration)
        # past the closing bound the residual is left to the next run or turn of the same
        # mode (the feedback counts from the mission start): only the wheels must be slow
        within = (c.position_gain <= 0.0 or fb.segment_index is None
                  or abs(fb.error) < self._tolerance(fb.segment_index)
                  or (sw.held_since is not None and now - sw.held_since > sw.bound))
        still = self._rot.output_speed < c.switch_speed and within
        if not still:
            sw.still_since = None
        elif sw.still_since is None:
            sw.still_since = now
        if not (still and now - sw.still_since >= settle - 1e-9 and tau - seg.t_start >= settle):
            return None
        self._record_closed_run()
        return self._switch.request(now, sw)

    def _closing_bound(self):
        """(residual, bound [s]) of the run or turn the feedback closes."""
        c, fb = self.config, self._fb
        if c.position_gain <= 0.0 or fb.segment_index is None:
            return 0.0, c.closing_settle
        lim = self._correction_limit(self.plan.segments[fb.segment_index])
        return fb.error, c.closing_factor * abs(fb.error) / lim + c.closing_settle

    def _stalled_message(self, now, seg, sw: SwitchPeriod) -> str:
        c, fb = self.config, self._fb
        if c.position_gain > 0.0 and fb.segment_index is not None:
            prev = self.plan.segments[fb.segment_index]
            lim = self._correction_limit(prev)
            what = (f'{prev.label}: wheels do not come to rest, residual {fb.error:+.3f} rad '
                    f'of wheel rotation (tolerance {self._tolerance(prev.index):.3f} rad)')
            why = (f'{c.closing_factor:g} x {abs(sw.residual):.3f} rad / {lim:.2f} rad/s + '
                   f'{c.closing_settle:g} s')
        else:
            what, why = 'wheels not settled', f'closing_settle {c.closing_settle:g} s'
        return (f'{seg.label}: {what}, output shafts at {self._rot.output_speed:.2f} rad/s '
                f'(switch_speed {c.switch_speed:g}), {now - sw.held_since:.2f} s after the '
                f'planned switch period; closing bound {sw.bound:.2f} s = {why}')

    def _record_closed_run(self) -> None:
        fb = self._fb
        if fb.segment_index is None:
            return
        prev = self.plan.segments[fb.segment_index]
        made = self._rot.measured(prev.mode) - fb.start
        self.closed_run = ClosedRun(prev.index, prev.wheel_angle, made, fb.error)

    def _tolerance(self, seg_index: int) -> float:
        return (self.turn_tolerance if self.plan.segments[seg_index].type == SegmentType.PIVOT
                else self.config.position_tolerance)

    def _correction_limit(self, seg) -> float:
        return self.config.max_correction * max(abs(seg.peak_wheel_speed), 1e-6)

    def _runaway(self, seg) -> bool:
        """
        Return whether the wheels are more than max_position_error AHEAD of the plan.

        Ahead counts in the direction of the run or turn followed or closed (behind it only
        makes the mission late).
        """
        fb = self._fb
        if self.config.position_gain <= 0.0:
            return False
        ref = seg if seg.type.is_motion else (
            self.plan.segments[fb.segment_index] if fb.segment_index is not None else None)
        if ref is None:
            return False
        ahead = -fb.error if ref.wheel_angle >= 0.0 else fb.error
        return ahead > self.config.max_position_error

    def _position_feedback(self, seg, smp, dt: float, sw: Optional[SwitchPeriod]):
        """
        Return (wheel-speed reference, closing): the planned speed plus the correction.

        The correction is for the rotation not yet made. Outside a run or turn the residual of
        the one before is closed (the plan speed is 0 there) until a switch is requested; from
        then on the wheels are at neutral.
        """
        c, fb, rot = self.config, self._fb, self._rot
        if not seg.type.is_motion:
            if fb.segment_index is None or c.position_gain <= 0.0 or (
                    sw is not None and sw.requested):
                fb.segment_index, fb.error = None, 0.0
                return smp.wheel_speed, False
            prev = self.plan.segments[fb.segment_index]
            err = self._target_before[prev.index] + prev.wheel_angle - rot.measured(prev.mode)
            fb.error = err
            if abs(err) < self._tolerance(prev.index):
                # closed: the wheels come to rest for the switch (what is left of e goes to
                # the next run or turn of the same mode)
                fb.integral = 0.0
                return 0.0, True
            lim = self._correction_limit(prev)
            # integrated only while the wheels (nearly) stand: the dead band, not the
            # transient of the run's end, and held while the correction is at its limit
            integral = fb.integral + (err * dt if rot.output_speed < c.switch_speed else 0.0)
            u = c.position_gain * err + c.closing_integral_gain * integral
            if abs(u) <= lim:
                fb.integral = integral
            return max(-lim, min(lim, u)), True
        meas = rot.measured(seg.mode)
        if fb.segment_index != seg.index:          # a new run or turn
            fb.segment_index, fb.start = seg.index, meas
        fb.integral = 0.0
        fb.error = self._target_before[seg.index] + smp.wheel_angle - meas
        if c.position_gain <= 0.0:
            return smp.wheel_speed, False
        lim = self._correction_limit(seg)
        return smp.wheel_speed + max(-lim, min(lim, c.position_gain * fb.error)), False

    # stopping and the end ------------------------------------------------------------
    def _begin_stop(self, now: float, fault: Fault, message: str) -> None:
        last = self._last
        v = last.wheel_speed if last is not None and last.track else 0.0
        mode = last.mode if last is not None else self.plan.segments[0].mode
        self._stop = StopPlan(now, StopRamp.for_limit(v, self._stop_alpha), mode,
                              last.distance if last is not None else 0.0,
                              last.segment_index if last is not None else 0, fault, message)
        self._phase = Phase.STOPPING

    def _stop_distance(self, st: StopPlan, tau: float) -> float:
        if st.mode != Mode.DRIVE:
            return st.distance
        return st.distance + abs(st.ramp.displacement(tau)) * self._p.vehicle.wheel_radius

    def _step_stop(self, now: float, dt: float) -> RunnerOutput:
        st = self._stop
        tau = now - st.start
        ramp = st.ramp
        if tau >= ramp.duration:
            result = (MissionResult.CANCELED if st.fault == Fault.CANCELED
                      else MissionResult.FAILED)
            return self._finish(now, result, st.fault, st.message, st.segment_index,
                                self._stop_distance(st, ramp.duration), st.mode)
        v, a, j = ramp.evaluate(tau)
        wm = self._motor(now, dt, v, a, st.mode)
        th = self._reference(wm, v, a, j, st.mode)
        seg = self.plan.segments[st.segment_index]
        return RunnerOutput(Phase.STOPPING, True, *th, seg.index, seg.type, seg.label,
                            min(1.0, tau / ramp.duration), self._stop_distance(st, tau),
                            now - self._t0, self.plan_time(now), st.mode, v, wm,
                            fault=st.fault, message=st.message)

    def _finish(self, now, result, fault, message, seg_index, distance, mode) -> RunnerOutput:
        self._end = _End(now, result, fault, message, seg_index, distance, mode)
        self._stop = None
        self._phase = Phase.FINISHED
        return self._finished_output()

    def _finished_output(self) -> RunnerOutput:
        e = self._end
        seg = self.plan.segments[e.segment_index]
        wm = self._omega if self._omega is not None else math.nan
        return RunnerOutput(Phase.FINISHED, False, 0.0, 0.0, 0.0, seg.index, seg.type,
                            seg.label, 1.0 if e.result == MissionResult.SUCCEEDED else 0.0,
                            e.distance, e.time - self._t0, self.plan_time(e.time), e.mode,
                            0.0, wm, None, True, e.result, e.fault, e.message)
