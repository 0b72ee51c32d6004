"""
The plan: a mission expanded into timed segments, checked and predicted (pure Python).

:func:`plan_mission` turns each straight run and each pivot turn of a
:class:`~scvt_core.planning.mission.Mission` into a rest-to-rest
:class:`~scvt_core.planning.profile.SineProfile` of the reference wheel. A run with a
``time`` takes exactly that long: the ramp time t_r is the mission's ``ramp_fraction`` of
it, moved as little as needed to respect the rim-speed limit (V <= max_speed) and the
acceleration limit (peak pi V/(2 t_r) <= a_max), where a_max is the smaller of the
mission's ``max_acceleration`` and the S-CVT traction limit
(:func:`~scvt_core.planning.predictor.traction_acceleration_limit`). A run with only
``max_speed`` is as short as those limits allow. Each pivot adds two switch periods
(wheels stopped, variator at neutral) of ``switch_time`` (default pivot.switch_time), in
the plan's timeline. With ``predict`` the motor speed and the variator angle are
integrated off line (:class:`~scvt_core.planning.predictor.MotorSpeedPredictor`) and the
plan is refused when the motor or the ratio range cannot make it.

A run or turn whose mission entry asks for ``profile: least_energy`` keeps the time of
its sine move and gets the wheel-speed shape of least electrical energy instead
(:class:`~scvt_core.planning.profile.SplineProfile`, computed by
:func:`scvt_core.planning.optimal.optimise_plan` with ``optimal``, an
:class:`~scvt_core.planning.optimal.OptimalConfig`); the plan's ``optimisation`` then holds
what it found. Sine entries are planned exactly as without it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum
import math

import numpy as np

from .mission import (load_mission, Mission, MissionError, PivotSegment, StraightSegment,
                      WaitSegment)
from .predictor import Mode, MotorSpeedPredictor, traction_acceleration_limit, variator_reference
from .profile import ProfileKind, SineProfile, SplineProfile
from .. import model, vehicle
from ..params import MostsParams

__all__ = ['SegmentType', 'PlanSegment', 'PlanSample', 'Plan', 'plan_mission', 'DEFAULT_DT',
           'acceleration_limits', 'speed_limit']

DEFAULT_DT = 1e-3            # offline prediction step [s] (the plant's RK4 step)
_DURATION_TOL = 1e-3         # mission duration constraint tolerance [s]


class SegmentType(StrEnum):
    """Kind of a plan segment (its value is what mission/state and the logs show)."""

    STRAIGHT = 'straight'
    SWITCH_TO_PIVOT = 'switch_to_pivot'
    PIVOT = 'pivot'
    SWITCH_TO_DRIVE = 'switch_to_drive'
    WAIT = 'wait'

    @property
    def is_switch(self) -> bool:
        """Return whether this is a switch period: wheels at rest while the pivot switch swings."""
        return self in (SegmentType.SWITCH_TO_PIVOT, SegmentType.SWITCH_TO_DRIVE)

    @property
    def is_motion(self) -> bool:
        """Return whether this is a straight run or a pivot turn: the wheels follow a profile."""
        return self in (SegmentType.STRAIGHT, SegmentType.PIVOT)

    @property
    def switch_target(self) -> Mode | None:
        """Return the mode a switch period switches to (None for the others)."""
        return {SegmentType.SWITCH_TO_PIVOT: Mode.PIVOT,
                SegmentType.SWITCH_TO_DRIVE: Mode.DRIVE}.get(self)


@dataclass(frozen=True)
class PlanSegment:
    index: int                 # 0-based index of the expanded segment
    type: SegmentType  # noqa: A003 - the segment kind, as a mission entry's `type`
    label: str
    mission_index: int         # index of the mission entry it comes from
    t_start: float
    duration: float
    mode: Mode                 # pivot-switch position during it
    profile: SineProfile | SplineProfile | None = None   # wheel rotation (right wheel in
    #                                                      pivot mode)
    distance: float = 0.0      # path length of base_link [m]
    heading_change: float = 0.0  # [rad], + counter-clockwise
    distance_before: float = 0.0
    heading_before: float = 0.0
    x_before: float = 0.0
    y_before: float = 0.0

    @property
    def t_end(self) -> float:
        return self.t_start + self.duration

    @property
    def wheel_angle(self) -> float:
        return self.profile.displacement if self.profile else 0.0

    @property
    def peak_wheel_speed(self) -> float:
        return self.profile.peak_speed if self.profile else 0.0


@dataclass
class PlanSample:
    t: float
    segment_index: int
    segment_type: SegmentType
    label: str
    mode: Mode
    progress: float            # 0..1 within the segment
    wheel_speed: float         # reference wheel [rad/s] (both in drive, right in pivot)
    wheel_accel: float
    wheel_jerk: float
    wheel_speed_left: float
    wheel_speed_right: float
    wheel_angle: float         # reference wheel rotation within the segment [rad]
    distance: float            # path length so far [m]
    x: float
    y: float
    yaw: float
    motor_speed: float = math.nan   # offline prediction [rad/s]
    motor_accel: float = math.nan
    theta_d: float = math.nan
    theta_dot_d: float = math.nan
    theta_ddot_d: float = math.nan


@dataclass
class Plan:
    mission: Mission
    params: MostsParams
    segments: list
    dt: float = DEFAULT_DT
    # offline prediction on the grid t (filled by plan_mission)
    t: np.ndarray = field(default=None, repr=False)
    motor_speed: np.ndarray = field(default=None, repr=False)
    theta_d: np.ndarray = field(default=None, repr=False)
    # what the least-energy optimisation found (an optimal.OptimalResult), else None
    optimisation: object = field(default=None, repr=False)

    @property
    def duration(self) -> float:
        return self.segments[-1].t_end if self.segments else 0.0

    @property
    def total_distance(self) -> float:
        return sum(s.distance for s in self.segments)

    def segment_at(self, t: float) -> PlanSegment:
        if t <= 0:
            return self.segments[0]
        for s in self.segments:
            if t < s.t_end:
                return s
        return self.segments[-1]

    def wheel(self, t: float):
        """(speed, accel, jerk) of the reference wheel at plan time t."""
        seg = self.segment_at(t)
        if seg.profile is None:
            return 0.0, 0.0, 0.0
        _, v, a, j = seg.profile.evaluate(t - seg.t_start)
        return v, a, j

    def sample(self, t: float, prediction: bool = True) -> PlanSample:
        """
        Return the plan at time t (clipped to [0, duration]).

        With ``prediction`` the sample also holds the offline motor speed and the variator
        reference it gives.
        """
        t = min(max(float(t), 0.0), self.duration)
        seg = self.segment_at(t)
        tau = t - seg.t_start
        vp = self.params.vehicle
        if seg.profile is not None:
            s, v, a, j = seg.profile.evaluate(tau)
        else:
            s = v = a = j = 0.0
        pivot = seg.mode == Mode.PIVOT
        left, right = (-v, v) if pivot else (v, v)
        yaw, x, y, dist = seg.heading_before, seg.x_before, seg.y_before, seg.distance_before
        if seg.type == SegmentType.STRAIGHT:
            d = s * vp.wheel_radius
            x += d * math.cos(yaw)
            y += d * math.sin(yaw)
            dist += abs(d)
        elif seg.type == SegmentType.PIVOT:
            yaw = _wrap(yaw + vehicle.pivot_heading_change(s, vp))
        progress = 1.0 if seg.duration <= 0 else min(1.0, max(0.0, tau / seg.duration))
        smp = PlanSample(t=t, segment_index=seg.index, segment_type=seg.type, label=seg.label,
                         mode=seg.mode, progress=progress, wheel_speed=v, wheel_accel=a,
                         wheel_jerk=j, wheel_speed_left=left, wheel_speed_right=right,
                         wheel_angle=s, distance=dist, x=x, y=y, yaw=yaw)
        if prediction and self.t is not None and len(self.t) > 1:
            wm = float(np.interp(t, self.t, self.motor_speed))
            pred = MotorSpeedPredictor(self.params)
            _, dwm, ddwm = pred.predict(wm, (v, a, j), seg.mode)
            smp.motor_speed, smp.motor_accel = wm, dwm
            smp.theta_d, smp.theta_dot_d, smp.theta_ddot_d = variator_reference(
                v, a, wm, dwm, self.params, wheel_jerk=j, motor_jerk=ddwm)
        return smp

    def pivot_mask(self, t: np.ndarray) -> np.ndarray:
        """Return True where the plan is in pivot mode (the pivot turns)."""
        t = np.asarray(t, dtype=float)
        m = np.zeros(t.shape, dtype=bool)
        for seg in self.segments:
            if seg.mode == Mode.PIVOT:
                m |= (t >= seg.t_start) & (t < seg.t_end)
        return m

    def wheel_arrays(self, t: np.ndarray):
        """(speed, accel, jerk) arrays of the reference wheel on the times ``t``."""
        t = np.asarray(t, dtype=float)
        v, a, j = np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)
        for seg in self.segments:
            if seg.profile is None:
                continue
            m = (t >= seg.t_start) & (t < seg.t_end)
            if np.any(m):
                _, vv, aa, jj = seg.profile.evaluate(t[m] - seg.t_start)
                v[m], a[m], j[m] = vv, aa, jj
        return v, a, j

    def path(self, n: int = 2000):
        """Return (t, x, y, yaw) of the planned path, for plots."""
        ts = np.linspace(0.0, self.duration, n)
        xs, ys, yaws = [], [], []
        for t in ts:
            s = self.sample_kinematics(t)
            xs.append(s[0])
            ys.append(s[1])
            yaws.append(s[2])
        return ts, np.array(xs), np.array(ys), np.array(yaws)

    def sample_kinematics(self, t: float):
        smp = self.sample(t, prediction=False)
        return smp.x, smp.y, smp.yaw, smp.distance

    def summary(self) -> str:
        lines = [f"mission '{self.mission.name}': {len(self.segments)} segments, "
                 f'{self.duration:.3f} s, {self.total_distance:.3f} m']
        G = self.params.vehicle.wheel_gear_ratio
        for s in self.segments:
            extra = ''
            if s.profile is not None:
                shape = (f'ramp {s.profile.ramp_time:.3f} s' if isinstance(s.profile, SineProfile)
                         else 'least-energy shape')
                extra = (f', wheel {s.wheel_angle:+.3f} rad, peak {s.peak_wheel_speed:.2f} rad/s'
                         f' ({s.peak_wheel_speed * self.params.vehicle.wheel_radius:.2f} m/s, '
                         f'output {s.peak_wheel_speed * G:.1f} rad/s), {shape}, peak accel '
                         f'{s.profile.peak_acceleration * self.params.vehicle.wheel_radius:.2f}'
                         ' m/s^2')
            lines.append(f'  [{s.index}] {s.type:15s} {s.label!r:14s} t={s.t_start:7.3f}..'
                         f'{s.t_end:7.3f} s{extra}')
        if self.motor_speed is not None:
            lines.append(f'  motor speed {self.motor_speed.min():.1f}..'
                         f'{self.motor_speed.max():.1f} rad/s; theta_d '
                         f'{math.degrees(self.theta_d.min()):.2f}..'
                         f'{math.degrees(self.theta_d.max()):.2f} deg')
        return '\n'.join(lines)


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def _ramp_for_time(D: float, T: float, a_lim: float, v_lim: float, fraction: float,
                   ramp: float | None, entry: str) -> float:
    """Ramp time t_r for a rest-to-rest move of D [m of rim] in exactly T [s]."""
    # V(t_r) = D/(T - t_r) <= v_lim  <=>  t_r <= T - D/v_lim
    hi = min(0.5 * T, T - D / v_lim)
    if hi <= 0:
        raise MissionError(f'{D:.3f} m in {T:.3f} s needs more than the speed limit '
                           f'{v_lim:.3f} m/s (average alone is {D / T:.3f} m/s)', entry)
    # peak accel pi D / (2 t_r (T - t_r)) <= a_lim  <=>  t_r (T - t_r) >= pi D / (2 a_lim)
    need = math.pi * D / (2.0 * a_lim)
    disc = T * T - 4.0 * need
    if disc < 0:
        t_min = math.sqrt(2.0 * math.pi * D / a_lim)
        raise MissionError(f'{D:.3f} m in {T:.3f} s needs a peak acceleration of '
                           f'{2 * math.pi * D / T ** 2:.3f} m/s^2 > limit {a_lim:.3f} m/s^2 '
                           f'(it needs at least {t_min:.3f} s)', entry)
    lo = 0.5 * (T - math.sqrt(disc))
    if lo > hi + 1e-12:
        raise MissionError(f'{D:.3f} m in {T:.3f} s cannot meet both the speed limit '
                           f'{v_lim:.3f} m/s and the acceleration limit {a_lim:.3f} m/s^2',
                           entry)
    if ramp is not None:
        if not lo - 1e-9 <= ramp <= hi + 1e-9:
            raise MissionError(f'ramp_time {ramp:.3f} s outside the feasible range '
                               f'[{lo:.3f}, {hi:.3f}] s for the speed and acceleration limits',
                               entry)
        return ramp
    return min(max(fraction * T, lo), hi)


def _min_time_profile(D: float, a_lim: float, v_lim: float, ramp: float | None):
    """(T, t_r) of the fastest rest-to-rest move of D under the limits."""
    V = v_lim
    tr = math.pi * V / (2.0 * a_lim) if ramp is None else ramp
    if ramp is not None and math.pi * V / (2.0 * tr) > a_lim:
        V = 2.0 * a_lim * tr / math.pi
    if V * tr > D:                       # no room to reach V: bell-shaped move
        if ramp is None:
            V = math.sqrt(2.0 * a_lim * D / math.pi)
            tr = D / V
        else:
            V = D / tr
    return tr + D / V, tr


def acceleration_limits(params: MostsParams, limits) -> dict:
    """
    Return the rim acceleration limit [m/s^2] of each :class:`Mode`.

    It is the mission's max_acceleration or the traction limit of the output discs, the
    smaller.
    """
    out = {}
    for mode in Mode:
        a_trac = traction_acceleration_limit(params, limits.traction_fraction, mode)
        if a_trac <= 0:
            raise MissionError('the load torque alone exceeds the traction limit of the '
                               'output discs', 'mission')
        out[mode] = min(limits.max_acceleration, a_trac)
    return out


def speed_limit(seg, limits) -> float:
    """
    Return the rim speed limit [m/s] of a straight or pivot entry.

    It is the mission's, or the entry's own max_speed when lower.
    """
    return limits.max_speed if seg.max_speed is None else min(limits.max_speed, seg.max_speed)


def _segment_profile(seg, entry: str, rim: float, limits, a_lim: float, r_w: float):
    """Return the SineProfile of the reference wheel's rotation for a straight or pivot entry."""
    v_lim = speed_limit(seg, limits)
    if seg.max_speed is not None and seg.max_speed > limits.max_speed:
        raise MissionError(f'max_speed {seg.max_speed} m/s exceeds the mission limit '
                           f'{limits.max_speed} m/s', entry)
    D = abs(rim)
    if seg.time is not None:
        tr = _ramp_for_time(D, seg.time, a_lim, v_lim, limits.ramp_fraction, seg.ramp_time,
                            entry)
        T = seg.time
    else:
        T, tr = _min_time_profile(D, a_lim, v_lim, seg.ramp_time)
    return SineProfile(math.copysign(D / r_w, rim), T, tr)


def plan_mission(mission: Mission | str, params: MostsParams | None = None,
                 dt: float = DEFAULT_DT, predict: bool = True,
                 omega0: float | None = None, optimal=None) -> Plan:
    """
    Expand a mission into timed segments and check it against the robot's limits.

    With ``predict`` it also integrates the motor speed and the variator angle off line.
    ``optimal`` (an :class:`~scvt_core.planning.optimal.OptimalConfig`, default its
    defaults) sets how the least_energy entries are optimised; ``omega0`` is also their
    starting motor speed.

    Raises :class:`MissionError` naming the entry when a timing or a speed cannot be
    met: speed or acceleration limit, traction limit of the output discs, the mission
    duration, the power of the motor (motor speed collapsing) or the variator range;
    for a least_energy entry also the motor speed band and the shift controller's
    limits (see :mod:`scvt_core.planning.optimal`).
    """
    if isinstance(mission, str):
        mission = load_mission(mission)
    params = params or MostsParams.default()
    vp, lim = params.vehicle, mission.limits
    r_w = vp.wheel_radius
    a_lim = acceleration_limits(params, lim)
    segs: list = []
    t = dist = yaw = x = y = 0.0

    def add(typ, label, mi, duration, mode, profile=None, distance=0.0, dpsi=0.0):
        nonlocal t, dist, yaw, x, y
        segs.append(PlanSegment(index=len(segs), type=typ, label=label, mission_index=mi,
                                t_start=t, duration=duration, mode=mode, profile=profile,
                                distance=distance, heading_change=dpsi, distance_before=dist,
                                heading_before=yaw, x_before=x, y_before=y))
        t += duration
        if typ == SegmentType.STRAIGHT:
            sgn = -1.0 if profile.displacement < 0 else 1.0
            x += sgn * distance * math.cos(yaw)
            y += sgn * distance * math.sin(yaw)
            dist += distance
        yaw = _wrap(yaw + dpsi)

    for i, seg in enumerate(mission.segments):
        entry = mission.entry_name(i)
        if isinstance(seg, WaitSegment):
            add(SegmentType.WAIT, seg.label, i, seg.time, Mode.DRIVE)
        elif isinstance(seg, StraightSegment):
            rim = -seg.distance if seg.reverse else seg.distance
            prof = _segment_profile(seg, entry, rim, lim, a_lim[Mode.DRIVE], r_w)
            add(SegmentType.STRAIGHT, seg.label, i, prof.duration, Mode.DRIVE, prof,
                seg.distance)
        elif isinstance(seg, PivotSegment):
            sw = params.pivot.switch_time if seg.switch_time is None else seg.switch_time
            rim = vehicle.pivot_wheel_angle(seg.angle, vp) * r_w
            prof = _segment_profile(seg, entry, rim, lim, a_lim[Mode.PIVOT], r_w)
            add(SegmentType.SWITCH_TO_PIVOT, f'{seg.label}: switch to pivot', i, sw, Mode.DRIVE)
            add(SegmentType.PIVOT, seg.label, i, prof.duration, Mode.PIVOT, prof, 0.0, seg.angle)
            add(SegmentType.SWITCH_TO_DRIVE, f'{seg.label}: switch to drive', i, sw, Mode.PIVOT)
        else:  # pragma: no cover - parse_mission only makes the three
            raise MissionError(f'unknown segment {seg!r}', entry)
    plan = Plan(mission=mission, params=params, segments=segs, dt=dt)
    if mission.duration is not None and abs(plan.duration - mission.duration) > _DURATION_TOL:
        raise MissionError(f'the segments take {plan.duration:.3f} s but the mission duration '
                           f'is {mission.duration:.3f} s', 'mission')
    if any(mission.profile_of(s.mission_index) == ProfileKind.LEAST_ENERGY
           for s in segs if s.type.is_motion):
        from .optimal import optimise_plan       # (optimal imports this module)
        plan.segments, plan.optimisation = optimise_plan(plan, optimal, omega0)
    if predict:
        _predict(plan, omega0)
    return plan


def _predict(plan: Plan, omega0: float | None):
    """Offline motor speed and theta_d on a uniform grid; checks motor and ratio range."""
    p = plan.params
    n = max(2, int(math.ceil(plan.duration / plan.dt)) + 1)
    t = np.linspace(0.0, plan.duration, n)
    th = np.linspace(0.0, plan.duration, 2 * n - 1)
    ws, wa, _ = plan.wheel_arrays(th)
    pred = MotorSpeedPredictor(p)
    omega = pred.simulate(t, ws, wa, omega0, plan.pivot_mask(th))
    v = ws[::2]
    no_load = pred.motor.no_load_speed(pred.voltage)
    lim_lo = p.scvt.variator_angle_min * plan.mission.limits.max_variator_fraction
    lim_hi = p.scvt.variator_angle_max * plan.mission.limits.max_variator_fraction
    bad = ~np.isfinite(omega) | (omega < 0.2 * no_load)
    if np.any(bad):
        k = int(np.argmax(bad))
        seg = plan.segment_at(t[k])
        raise MissionError(f'the motor cannot deliver the power: its speed falls to '
                           f'{omega[k]:.1f} rad/s at t = {t[k]:.3f} s (no-load '
                           f'{no_load:.1f} rad/s)', plan.mission.entry_name(seg.mission_index))
    G = p.vehicle.wheel_gear_ratio
    theta = model.variator_angle_for_ratio(G * v / omega, p.scvt)
    out = (theta < lim_lo) | (theta > lim_hi)
    if np.any(out):
        k = int(np.argmax(out))
        seg = plan.segment_at(t[k])
        raise MissionError(f'needs a variator angle of {math.degrees(theta[k]):.1f} deg at '
                           f't = {t[k]:.3f} s, outside the usable range '
                           f'[{math.degrees(lim_lo):.1f}, {math.degrees(lim_hi):.1f}] deg',
                           plan.mission.entry_name(seg.mission_index))
    plan.t, plan.motor_speed, plan.theta_d = t, omega, np.asarray(theta, dtype=float)
