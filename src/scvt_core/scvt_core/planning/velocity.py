"""
VelocityFollower: MOSTS driven by velocity commands (cmd_vel), pure Python.

MOSTS drives straight through the variator angle and turns on the spot only in pivot
mode, after the pivot switch has swung (a period of about 2 s): it cannot follow an
arc. The follower turns a stream of (linear.x, angular.z) commands into the variator reference
the :class:`~scvt_core.planning.runner.MissionRunner` gives, for the variator planner's
cmd_vel mode. Every time is one monotonic clock in seconds (the node clock)::

    f = VelocityFollower(params, FollowerConfig(...))    # predictor: optional
    f.command(now, linear_x, angular_z, extra=())        # each cmd_vel
    f.observe_motor_speed(now, speed)                    # motor/state
    f.observe_wheels(stamp, left_output, right_output)   # output-shaft speeds [rad/s]
    f.observe_wheel_positions(now, left, right)          # wheel angles [rad]
    f.observe_sequencer(now, state, detail='')           # pivot_sequencer/state (SeqState)
    f.switch_result(request_index, success, message='')  # switch_mode result
    out = f.step(now)                                    # each reference period
    f.stopped                                            # at rest, nothing asked
    f.clear()                                            # a mission takes the wheels

``command`` and the observe_* methods return None, or the reason they changed nothing
(a NaN or infinite component: the command is refused and never followed; the one
before it times out as usual). Per step the node publishes ``out.theta_d,
out.theta_dot_d, out.theta_ddot_d`` as MODE_TRACK when ``out.track``, else
MODE_REGULATE theta = 0, and sends a switch_mode goal for every ``out.switch_request``
(``target``; ``segment_index`` is the number of the follower's switch request,
``attempt`` > 1 the same request again), whose result goes to ``switch_result`` with
that number.

The mixing rule. Commands are clipped to ``max_speed`` and ``max_yaw_rate`` and
normalised by them (nv = |v| / max_speed, nw = |w| / max_yaw_rate); both below
``deadband``: a zero command. The follower prefers one mode, the sequencer's engaged
one at first, follows only that mode's component (linear.x in DRIVE, angular.z in
PIVOT) and drops the other. The preference passes to the other mode when the other
component leads by more than ``mode_margin`` (nw - nv > margin for PIVOT, nv - nw for
DRIVE) without a break for ``mode_hold``, so a noisy joystick does not swing the
switch; angular.z alone thus asks for PIVOT after ``mode_hold``. A zero command at rest
gives the preference back to the engaged mode (no switch for a command that went).

A mode change ramps the wheels to rest, waits until the output shafts turn slower than
``switch_speed`` for ``switch_settle``, asks for the switch (neutral while it swings;
the handshake of :mod:`scvt_core.planning.switching`: confirmed by the result or the
sequencer's state, asked again after ``resend_after``) and then follows the new command.
A failed switch (failed result, FAULT after the request, no confirmation within
``switch_timeout``) holds the wheels at neutral until the command is released (zero or
timed out); a command after that asks again (a request takes the sequencer out of
FAULT). The follower moves only in the mode the sequencer's latched state shows (or a
confirmed switch's target while the state still says switching): an unknown state,
FAULT or a switch another client asked for bring the wheels to rest at neutral.

No command for ``command_timeout``: ramp to a stop, then neutral. The ramp limits the
wheel speed's rim acceleration to min(``max_acceleration``, ``traction_fraction`` x the
S-CVT traction limit of the mode,
:func:`~scvt_core.planning.predictor.traction_acceleration_limit`) and its jerk to
``max_jerk`` (:func:`ramp_step`: the acceleration builds up and falls off again, so the
shift loop, omega_n = 10 rad/s, gets a reference it can follow to the end of a stop
without turning the wheels backwards; a step of acceleration overshoots it by about
0.2 deg of variator, a reverse creep of several cm/s at 0.5 m/s). theta_d is planned
from the measured motor speed as the runner does (filter ``motor_speed_filter_time``,
predicted forward when older than ``motor_timeout``; none for ``motor_timeout +
feed_grace``: a stop). In pivot mode the wheel speed is the right wheel's: + turns
counter-clockwise.

Rotation feedback. The shift loop leaves a tracking error of a few hundredths of a
degree of variator angle, a few per cent of a walking pace and more of a slow turn, so
the wheel rotation is made to follow the ramped reference's: from the start of a motion
(the wheels leaving rest) the reference rotation is the integral of the ramped wheel
speed, and the wheel speed sent is ramped + ``position_gain`` (reference - measured
rotation), the correction at most ``max_correction`` of the mode's top wheel speed, the
lag at most ``max_lag`` (a blocked wheel does not wind it up). The coordinates are the
runner's (:mod:`scvt_core.planning.rotation`: (l + r)/2 in drive, (r - l)/2 in pivot).
At the end of a motion the residual is closed until it is within
``position_tolerance`` or for ``closing_time``; then the wheels are at rest at neutral.
The feedback serves a live command only (a zero one, or a mode change, included): a
stop for a command that timed out, a stale motor feed or a lost mode ramps the wheels
down and makes nothing up. Without fresh wheel measurements (``motor_timeout``) there is
no correction.
"""
from __future__ import annotations

from dataclasses import dataclass, fields
from enum import StrEnum
import math
from typing import Mapping, Optional

from .predictor import (MIN_MOTOR_SPEED, Mode, MotorSpeedInput, MotorSpeedPredictor,
                        traction_acceleration_limit, variator_reference)
from .rotation import WheelRotation
from .runner_types import SwitchRequest
from .switching import SwitchHandshake, SwitchPeriod
from .. import vehicle
from ..sequencer import SeqState

__all__ = ['FollowerState', 'FollowerConfig', 'FollowerOutput', 'VelocityFollower',
           'FOLLOWER_PARAMETERS', 'follower_config', 'ramp_step']

_MODE_OF = {SeqState.DRIVE: Mode.DRIVE, SeqState.PIVOT: Mode.PIVOT}
_SWITCHING = (SeqState.STOPPING, SeqState.SWITCHING_TO_PIVOT, SeqState.SWITCHING_TO_DRIVE)
_NON_NEGATIVE = ('deadband', 'mode_margin', 'mode_hold', 'position_gain', 'closing_time',
                 'switch_settle', 'motor_speed_filter_time', 'feed_grace')


class FollowerState(StrEnum):
    IDLE = 'idle'              # at rest at neutral, no motion asked
    FOLLOWING = 'following'    # the command's component of the engaged mode
    STOPPING = 'stopping'      # to rest (the reason says why), or at rest before a switch
    SWITCHING = 'switching'    # switch requested, not yet confirmed: neutral
    HOLD = 'hold'              # cannot move (the reason says why): neutral


@dataclass(frozen=True)
class FollowerConfig:
    """
    Settings of a :class:`VelocityFollower` (SI units, radians of wheel rotation).

    The defaults are the deployed values of the variator_planner node
    (config/variator_planner.yaml says why).
    """

    max_speed: float = 1.0           # |linear.x| limit [m/s]
    max_yaw_rate: float = 1.0        # |angular.z| limit [rad/s]
    max_acceleration: float = 1.0    # rim acceleration and deceleration [m/s^2]
    max_jerk: float = 5.0            # rim jerk of the ramps [m/s^3]
    traction_fraction: float = 0.9   # share of the traction limit the ramp may use [-]
    command_timeout: float = 0.5     # no command this long: stop [s]
    deadband: float = 0.02           # normalised command below which it is zero [-]
    mode_margin: float = 0.1         # normalised lead the other component needs [-]
    mode_hold: float = 0.3           # ... without a break this long [s]
    position_gain: float = 3.0       # rotation feedback [1/s]; 0: none
    max_correction: float = 0.25     # of the mode's top wheel speed [-]
    max_lag: float = 3.0             # reference - measured rotation at most [rad]
    position_tolerance: float = 0.02  # residual left at the end of a motion [rad]
    closing_time: float = 2.0        # the residual is closed at most this long [s]
    switch_timeout: float = 10.0     # not confirmed this long after the request: failed [s]
    switch_speed: float = 1.0        # output shafts slower than this are at rest [rad/s]
    switch_settle: float = 0.05      # ... this long before a switch request [s]
    resend_after: float = 1.0        # a request not taken up is asked again [s]
    motor_timeout: float = 0.2       # [s]
    motor_speed_filter_time: float = 0.02   # [s]
    feed_grace: float = 0.5          # [s]

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            positive = f.name not in _NON_NEGATIVE
            ok = (isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                  and (v > 0 if positive else v >= 0))
            if not ok:
                raise ValueError(f'FollowerConfig.{f.name} must be a finite number '
                                 f'{"> 0" if positive else ">= 0"}, got {v!r}')
        for name in ('traction_fraction', 'max_correction'):
            if getattr(self, name) > 1.0:
                raise ValueError(f'FollowerConfig.{name} must be <= 1, got '
                                 f'{getattr(self, name)!r}')
        if self.deadband >= 1.0:
            raise ValueError(f'FollowerConfig.deadband must be < 1, got {self.deadband!r}')


# the follower's own node parameters (prefix cmd_vel.): description, range; the motor
# feed and switch settings are the mission runner's parameters of the same name
FOLLOWER_PARAMETERS = {
    'max_speed': ('|linear.x| limit [m/s]', (0.01, 5.0)),
    'max_yaw_rate': ('|angular.z| limit [rad/s]', (0.01, 10.0)),
    'max_acceleration': ('rim acceleration limit of the ramps [m/s^2]', (0.01, 10.0)),
    'max_jerk': ('rim jerk limit of the ramps [m/s^3]', (0.01, 1000.0)),
    'traction_fraction': ('share of the S-CVT traction limit the ramps may use', (0.01, 1.0)),
    'command_timeout': ('no cmd_vel this long: ramp to a stop [s]', (0.01, 10.0)),
    'deadband': ('normalised command below which it counts as zero', (0.0, 0.5)),
    'mode_margin': ('normalised lead the other component needs for a mode change',
                    (0.0, 1.0)),
    'mode_hold': ('the lead must hold this long [s]', (0.0, 10.0)),
    'position_gain': ('wheel-rotation feedback on the ramped reference [1/s]; 0: none',
                      (0.0, 50.0)),
    'max_correction': ('feedback correction at most this share of the top wheel speed',
                       (0.01, 1.0)),
    'max_lag': ('reference - measured wheel rotation at most [rad]', (0.001, 100.0)),
    'position_tolerance': ('residual wheel rotation left at the end of a motion [rad]',
                           (1e-4, 10.0)),
    'closing_time': ('the residual is closed at most this long [s]', (0.0, 10.0)),
    'switch_timeout': ('a switch not confirmed this long after the request fails [s]',
                       (0.1, 60.0)),
}
_SHARED = ('switch_speed', 'switch_settle', 'resend_after', 'motor_timeout',
           'motor_speed_filter_time', 'feed_grace')


def ramp_step(v: float, a: float, target: float, a_max: float, j_max: float, dt: float):
    """
    Take one step ``dt`` of the jerk-limited ramp of ``v`` (acceleration ``a``) towards ``target``.

    Returns (v, a, jerk) at its end. The acceleration moves by at most ``j_max`` dt
    towards the largest one (at most ``a_max``) from which braking at ``j_max`` still
    ends on the target with zero acceleration, so the ramp lands without overshoot.
    """
    if dt <= 0.0:
        return v, a, 0.0
    dv = target - v
    if dv == 0.0 and a == 0.0:
        return v, 0.0, 0.0
    s = 1.0 if dv > 0.0 else -1.0
    room = abs(dv) - 0.5 * s * a * dt       # what is left after this step at a
    cap = (j_max * (math.sqrt(0.25 * dt * dt + 2.0 * room / j_max) - 0.5 * dt)
           if room > 0.0 else 0.0)
    a_new = a + max(-j_max * dt, min(j_max * dt, s * min(a_max, cap) - a))
    v_new = v + 0.5 * (a + a_new) * dt
    if (target - v_new) * dv <= 0.0:       # on (or past) the target: there, at rest
        return target, 0.0, -a / dt
    return v_new, a_new, (a_new - a) / dt


def follower_config(values: Mapping) -> FollowerConfig:
    """
    Return the FollowerConfig of the node's parameter values.

    The names are ``cmd_vel.<name>`` for the follower's own, the runner's names for the
    shared ones.
    """
    return FollowerConfig(**{k: float(values[f'cmd_vel.{k}']) for k in FOLLOWER_PARAMETERS},
                          **{k: float(values[k]) for k in _SHARED})


@dataclass(frozen=True)
class FollowerOutput:
    """One step of the follower: the variator reference and what it does."""

    state: FollowerState
    track: bool                # True: track theta_d (MODE_TRACK); False: regulate theta = 0
    theta_d: float             # [rad] (0 when not tracking)
    theta_dot_d: float         # [rad/s]
    theta_ddot_d: float        # [rad/s^2]
    mode: Optional[Mode]       # the mode the wheels turn in (None: none engaged)
    wheel_speed: float         # wheel speed sent [rad/s] (right wheel in pivot mode)
    wheel_accel: float         # of the ramp [rad/s^2]
    motor_speed: float         # the one used (measured, filtered; or predicted) [rad/s]
    linear: float              # body speed of the ramp [m/s] (0 in pivot mode)
    yaw_rate: float            # yaw rate of the ramp [rad/s] (0 in drive mode)
    residual: float            # reference - measured wheel rotation [rad]
    switch_request: Optional[SwitchRequest] = None   # ask the sequencer now
    reason: str = ''           # what the follower does and why, for a human


@dataclass
class _Motion:
    """From the wheels leaving rest in ``mode`` to rest again."""

    mode: Mode
    reference: float            # integral of the ramped wheel speed [rad]
    rest_since: Optional[float] = None   # the ramp at 0 with nothing asked since [s]
    residual: float = 0.0


class VelocityFollower(MotorSpeedInput):
    def __init__(self, params, config: FollowerConfig | None = None,
                 predictor: MotorSpeedPredictor | None = None):
        self._omega: Optional[float] = None
        self._omega_stamp: Optional[float] = None
        self._cmd: Optional[tuple] = None          # (v, w), clipped
        self._cmd_time: Optional[float] = None
        self._seq: Optional[tuple] = None          # (SeqState, detail)
        self._switch = SwitchHandshake((), 1.0)    # resend_after: reconfigure
        self._period: Optional[SwitchPeriod] = None
        self._requests = 0
        self._requested_at = math.inf              # the current request's first [s]
        self._released = True                      # the command was zero or stale since
        self._pref: Optional[Mode] = None          # the preferred mode
        self._lead_since: Optional[float] = None   # the other component leads since
        self._still_since: Optional[float] = None  # output shafts slow since [s]
        self._closed_since: Optional[float] = None  # the motion ended, a switch wanted, since [s]
        self._ws = self._wa = 0.0                  # ramped wheel speed [rad/s], its accel
        self._motion: Optional[_Motion] = None
        self._left = 0.0                           # residual the last motion left [rad]
        self._wheels_seen: Optional[float] = None
        self._gear = self._rot = None              # WheelRotation at the gear ratio
        self._last_now: Optional[float] = None
        self._last: Optional[FollowerOutput] = None
        self.reconfigure(params, config, predictor)

    def reconfigure(self, params, config: FollowerConfig | None = None,
                    predictor: MotorSpeedPredictor | None = None) -> None:
        """Set new parameters; only while :attr:`stopped` (RuntimeError otherwise)."""
        if self._motion is not None or (self._period is not None and self._period.pending):
            raise RuntimeError('VelocityFollower: reconfigure while moving or switching')
        config = FollowerConfig() if config is None else config
        if not isinstance(config, FollowerConfig):
            raise TypeError(f'config must be a FollowerConfig, got {type(config).__name__}')
        self.params, self.config = params, config
        self._pred = predictor or MotorSpeedPredictor(params)
        vp = params.vehicle
        self._alpha = {m: min(config.max_acceleration, traction_acceleration_limit(
            params, config.traction_fraction, m)) / vp.wheel_radius for m in Mode}
        self._jerk = config.max_jerk / vp.wheel_radius
        self._top = {Mode.DRIVE: config.max_speed / vp.wheel_radius,
                     Mode.PIVOT: abs(vehicle.pivot_wheel_angle(config.max_yaw_rate, vp))}
        if self._gear != vp.wheel_gear_ratio:
            self._gear, self._rot = vp.wheel_gear_ratio, WheelRotation(vp.wheel_gear_ratio)
        self._switch.resend_after = float(config.resend_after)

    # state ---------------------------------------------------------------------------
    def acceleration_limit(self, mode: Mode) -> float:
        """Return the ramps' rim acceleration in ``mode`` [m/s^2]."""
        return self._alpha[Mode(mode)] * self.params.vehicle.wheel_radius

    def command_fresh(self, now: float) -> bool:
        return self._cmd_time is not None and now - self._cmd_time <= self.config.command_timeout

    @property
    def stopped(self) -> bool:
        """At rest at neutral, no switch pending and no motion asked (at the last step)."""
        last, now = self._last, self._last_now
        asked = now is not None and self.command_fresh(now) and not self._is_zero(*self._cmd)
        return (self._motion is None and not asked
                and not (self._period is not None and self._period.pending)
                and (last is None or last.state in (FollowerState.IDLE, FollowerState.HOLD)))

    def clear(self) -> None:
        """
        Forget the command and the motion: a mission takes the wheels over.

        The planner steps the follower again once the mission has ended, from rest.
        """
        self._cmd = self._cmd_time = self._motion = self._pref = self._lead_since = None
        self._still_since = self._closed_since = self._last_now = None
        self._ws = self._wa = 0.0

    # inputs --------------------------------------------------------------------------
    def command(self, now: float, linear_x: float, angular_z: float,
                extra=()) -> Optional[str]:
        """
        Take a velocity command: linear.x [m/s], angular.z [rad/s].

        ``extra``: the other components (linear.y, linear.z, angular.x, angular.y), which
        MOSTS cannot follow but which must be finite too. Returns the reason when refused.
        """
        vals = (linear_x, angular_z, *extra)
        if not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                   and math.isfinite(x) for x in vals):
            return (f'cmd_vel (linear.x {linear_x!r}, angular.z {angular_z!r}'
                    + (f', others {tuple(extra)!r}' if extra else '')
                    + ') refused: every component must be finite')
        if not (isinstance(now, (int, float)) and math.isfinite(now)):
            return f'cmd_vel at time {now!r} refused (must be finite)'
        c = self.config
        self._cmd = (max(-c.max_speed, min(c.max_speed, float(linear_x))),
                     max(-c.max_yaw_rate, min(c.max_yaw_rate, float(angular_z))))
        self._cmd_time = float(now)
        return None

    def observe_wheels(self, stamp: float, left_output_speed: float,
                       right_output_speed: float) -> Optional[str]:
        """Measured output-shaft speeds [rad/s] at their own stamp [s]."""
        reason = self._rot.observe_speeds(stamp, left_output_speed, right_output_speed)
        if reason is None:
            self._wheels_seen = float(stamp)
        return reason

    def observe_wheel_positions(self, now: float, left: float, right: float) -> Optional[str]:
        """Measured (unwrapped) wheel angles [rad]; preferred over integrating speeds."""
        reason = self._rot.observe_positions(left, right)
        if reason is None and math.isfinite(now):
            self._wheels_seen = float(now)
        return reason

    def observe_sequencer(self, now: float, state, detail: str = '') -> Optional[str]:
        """Take the pivot sequencer's latched state (SeqState or its number)."""
        reason = self._switch.observe(now, state, detail)
        if reason is None:
            self._seq = (SeqState(state), str(detail))
            p = self._period
            if p is not None and p.confirmed and self._seq[0] == p.goal:
                self._period = None          # the state shows it: the request is done
        return reason

    def switch_result(self, request_index: int, success: bool,
                      message: str = '') -> Optional[str]:
        """Take the switch_mode result of the follower's switch request ``request_index``."""
        p = self._period
        if p is None or p.segment_index != request_index:
            return f'switch result for request {request_index} ignored: not the current one'
        return self._switch.result(request_index, bool(success), message)

    # the step ------------------------------------------------------------------------
    def step(self, now: float) -> FollowerOutput:
        if not (isinstance(now, (int, float)) and math.isfinite(now)):
            raise ValueError(f'step: now must be finite, got {now!r}')
        # the time since the last step, however long: a starved caller makes the ramps
        # coarse, never slower (a stop takes its time on the clock, not in steps)
        dt = 0.0 if self._last_now is None else max(0.0, now - self._last_now)
        self._last_now = now
        fresh = self.command_fresh(now)
        v, w = self._cmd if fresh else (0.0, 0.0)
        zero = self._is_zero(v, w)
        if zero:
            self._released = True
            self._lead_since = None
        target, state, reason, request = self._decide(now, fresh, zero, v, w)
        # the rotation feedback follows a live command only: a stop for a command gone
        # quiet, a stale feed or a lost mode only slows the wheels down
        engaged = self._engaged()
        close = (fresh and state != FollowerState.HOLD and engaged is not None
                 and (self._motion is None or self._motion.mode == engaged))
        out = self._advance(now, dt, target, state, reason, request, close)
        self._last = out
        return out

    def _decide(self, now, fresh, zero, v, w):
        """(target wheel speed, state, reason, switch request) of this step."""
        c, p = self.config, self._period
        moving = self._motion is not None
        if p is not None and p.pending and now - self._requested_at > c.switch_timeout:
            p.failure = (f'not confirmed within switch_timeout {c.switch_timeout:g} s')
        if p is not None and p.failure is not None and self._released:
            self._period = p = None                    # released: a new command may retry
        if self._omega is None or now - self._omega_stamp > c.motor_timeout + c.feed_grace:
            return 0.0, FollowerState.HOLD, (
                'no motor speed (motor/state)' if self._omega is None else
                f'motor speed (motor/state) stale for {now - self._omega_stamp:.2f} s'), None
        if p is not None and p.pending:
            return (0.0, FollowerState.SWITCHING, f'switching to {p.target.upper()}',
                    self._switch.resend(now, p))
        if p is not None and p.failure is not None:
            return 0.0, FollowerState.HOLD, (f'switch to {p.target.upper()} failed: '
                                             f'{p.failure}; release cmd_vel to retry'), None
        engaged = self._engaged()
        if engaged is None:
            if self._seq is None:
                return (0.0, FollowerState.HOLD,
                        'pivot_sequencer/state unknown (is the pivot_sequencer running?)', None)
            seq, detail = self._seq
            reason = f'pivot sequencer {seq.name}' + (f' ({detail})' if detail else '')
            if seq == SeqState.FAULT and not zero and self._released and not moving:
                self._pref = self._dominant(v, w)
                return (0.0, FollowerState.SWITCHING,
                        f'{reason}: retry to {self._pref.upper()}',
                        self._request(now, self._pref))
            return 0.0, FollowerState.HOLD, reason, None
        if zero and not moving:
            self._pref = engaged
        if not zero:
            self._update_preference(now, v, w, engaged)
        if moving and self._motion.mode != engaged:
            return 0.0, FollowerState.STOPPING, (f'{self._motion.mode.upper()} no longer '
                                                 'engaged: stopping'), None
        if self._pref != engaged:
            request = self._try_request(now)
            if request is not None:
                return (0.0, FollowerState.SWITCHING, f'switching to {self._pref.upper()}',
                        request)
            return (0.0, FollowerState.STOPPING, f'to {self._pref.upper()}: wheels to rest first',
                    None)
        if zero:
            reason = ('zero command' if fresh else
                      f'no cmd_vel for more than command_timeout {c.command_timeout:g} s')
            if self._left and not moving:
                reason += (f'; {self._left:+.3f} rad of wheel rotation left after '
                           f'closing_time {c.closing_time:g} s')
            return 0.0, FollowerState.STOPPING if moving else FollowerState.IDLE, reason, None
        dropped = w if engaged == Mode.DRIVE else v
        reason = engaged.upper() + (
            f': {"angular.z" if engaged == Mode.DRIVE else "linear.x"} {dropped:+.2f} '
            'dropped (no arcs)' if dropped != 0.0 else '')
        return self._wheel_target(engaged, v, w), FollowerState.FOLLOWING, reason, None

    def _is_zero(self, v: float, w: float) -> bool:
        c = self.config
        return abs(v) / c.max_speed < c.deadband and abs(w) / c.max_yaw_rate < c.deadband

    def _engaged(self) -> Optional[Mode]:
        """
        Return the mode the sequencer has engaged, else None.

        While its state still says switching, that is a confirmed switch's target.
        """
        if self._seq is None:
            return None
        state, p = self._seq[0], self._period
        if state in _SWITCHING and p is not None and p.confirmed:
            return p.target
        return _MODE_OF.get(state)

    def _dominant(self, v: float, w: float) -> Mode:
        c = self.config
        return Mode.PIVOT if abs(w) / c.max_yaw_rate > abs(v) / c.max_speed else Mode.DRIVE

    def _update_preference(self, now: float, v: float, w: float, engaged: Mode) -> None:
        c = self.config
        if self._pref is None:
            self._pref = engaged
        nv, nw = abs(v) / c.max_speed, abs(w) / c.max_yaw_rate
        lead = nw - nv if self._pref == Mode.DRIVE else nv - nw
        if lead <= c.mode_margin:
            self._lead_since = None
            return
        if self._lead_since is None:
            self._lead_since = now
        if now - self._lead_since >= c.mode_hold - 1e-9:
            self._pref = Mode.PIVOT if self._pref == Mode.DRIVE else Mode.DRIVE
            self._lead_since = None

    def _try_request(self, now: float) -> Optional[SwitchRequest]:
        """
        Return the switch request once the motion has ended and the wheels are slow.

        The request comes once the output shafts have turned slower than switch_speed for
        switch_settle, or at the latest closing_time after the motion ended (the sequencer
        waits for wheels that still creep, up to its stop_timeout).
        """
        c = self.config
        if self._motion is not None:
            self._still_since = self._closed_since = None
            return None
        self._closed_since = now if self._closed_since is None else self._closed_since
        if self._rot.output_speed >= c.switch_speed:
            self._still_since = None
        elif self._still_since is None:
            self._still_since = now
        settled = (self._still_since is not None
                   and now - self._still_since >= c.switch_settle - 1e-9)
        if not (settled or now - self._closed_since >= c.closing_time):
            return None
        return self._request(now, self._pref)

    def _request(self, now: float, target: Mode) -> SwitchRequest:
        self._requests += 1
        p = SwitchPeriod(self._requests, target)
        self._switch.periods = {p.segment_index: p}
        self._period, self._requested_at = p, now
        self._released = False
        self._still_since = self._closed_since = None
        return self._switch.request(now, p)

    def _wheel_target(self, mode: Mode, v: float, w: float) -> float:
        vp = self.params.vehicle
        if mode == Mode.DRIVE:
            return v / vp.wheel_radius
        return vehicle.pivot_wheel_angle(w, vp)     # right wheel speed of yaw rate w

    # the ramp and the rotation feedback ----------------------------------------------
    def _advance(self, now, dt, target, state, reason, request, close) -> FollowerOutput:
        c, motion = self.config, self._motion
        mode = motion.mode if motion is not None else self._engaged()
        if mode is None:
            target = 0.0
        if motion is None and target != 0.0:
            motion = self._motion = _Motion(mode, self._rot.measured(mode))
            self._left = 0.0
        old = self._ws
        if motion is None:
            ws = accel = jerk = 0.0
        else:
            ws, accel, jerk = ramp_step(old, self._wa, target, self._alpha[mode], self._jerk, dt)
        self._ws, self._wa = ws, accel
        sent = ws
        if motion is not None:
            sent = ws + self._correction(now, dt, motion, old, ws, close)
            if ws == 0.0 and accel == 0.0 and target == 0.0:
                motion.rest_since = now if motion.rest_since is None else motion.rest_since
                if abs(motion.residual) < c.position_tolerance \
                        or now - motion.rest_since >= c.closing_time - 1e-9:
                    self._motion, sent = None, 0.0    # at rest: what is left stays
                    self._left = (motion.residual if abs(motion.residual)
                                  >= c.position_tolerance else 0.0)
            else:
                motion.rest_since = None
        if state == FollowerState.HOLD and self._motion is not None:
            state = FollowerState.STOPPING
        track = self._motion is not None
        wm = self._motor(now, dt, sent, accel, mode) if self._omega is not None else math.nan
        if track:
            _, dwm, ddwm = self._pred.predict(wm, (sent, accel, jerk), mode)
            th = variator_reference(sent, accel, wm, dwm, self.params, wheel_jerk=jerk,
                                    motor_jerk=ddwm)
        else:
            th = (0.0, 0.0, 0.0)
        vp = self.params.vehicle
        linear = ws * vp.wheel_radius if mode == Mode.DRIVE else 0.0
        yaw = vehicle.pivot_heading_change(ws, vp) if mode == Mode.PIVOT else 0.0
        residual = motion.residual if motion is not None else 0.0
        return FollowerOutput(state, track, *th, mode, sent, accel, wm, linear, yaw, residual,
                              request, reason)

    def _correction(self, now: float, dt: float, motion: _Motion, old: float, ws: float,
                    close: bool) -> float:
        """Return the rotation feedback's wheel-speed correction (the module docstring)."""
        c = self.config
        motion.reference += 0.5 * (old + ws) * dt
        measured = self._rot.measured(motion.mode)
        if not close or c.position_gain <= 0.0 or self._wheels_seen is None \
                or now - self._wheels_seen > c.motor_timeout:
            motion.reference, motion.residual = measured, 0.0   # nothing to compare with
            return 0.0
        e = motion.reference - measured
        if abs(e) > c.max_lag:                 # a blocked wheel does not wind the lag up
            e = math.copysign(c.max_lag, e)
            motion.reference = measured + e
        motion.residual = e
        lim = c.max_correction * self._top[motion.mode]
        return max(-lim, min(lim, c.position_gain * e))

    def _motor(self, now: float, dt: float, ws: float, wa: float, mode) -> float:
        if not self.motor_fresh(now) and mode is not None:   # predicted forward
            self._omega = max(MIN_MOTOR_SPEED, self._omega + dt * self._pred.motor_accel(
                self._omega, ws, wa, mode))
        return self._omega
