"""Variator planner core: mission -> wheel-speed profile -> variator-angle trajectory.

Pure Python (numpy, no rclpy), so the same plan is computed on line by the
`variator_planner` node and off line by the batch simulator and the plot script.

1. Wheel-speed profile (paper §5.3, Fig. 13b). Each straight run and each pivot turn is
   a rest-to-rest move with sine-shaped acceleration and deceleration::

       ramp up   v = V/2 (1 - cos(pi tau/t_r)),  a = V pi/(2 t_r) sin(pi tau/t_r)
       cruise    v = V
       ramp down mirror image

   so speed and acceleration are continuous (a = 0 at both ends of a ramp). A run with
   a ``time`` takes exactly that long: the ramp time t_r is the mission's
   ``ramp_fraction`` of it, moved as little as needed to respect the rim-speed limit
   (V <= max_speed) and the acceleration limit (peak pi V/(2 t_r) <= a_max), where a_max
   is the smaller of the mission's ``max_acceleration`` and the S-CVT traction limit
   (:func:`traction_acceleration_limit`). A run with only ``max_speed`` is as short as
   those limits allow. Each pivot adds two switch periods (wheels stopped, variator at
   neutral) of ``switch_time`` (default pivot.switch_time), in the plan's timeline.

2. Motor speed (:class:`MotorSpeedPredictor`): the drive motor at a held armature voltage
   (12 V), equivalent inertia J_eq at its shaft (0.01 kg m^2, paper), and the wheel load
   (2.5215 Nm, paper, plus the vehicle's inertia at the wheels, :func:`mode_wheel_inertia`)
   reflected to the
   motor shaft through the ideal transmission (power balance T_m omega_m = P_wheels)::

       J_eq domega_m/dt = K_t (V - K_b omega_m)/R_a - T_f - P_wheels / omega_m
       P_wheels = (|T_L(omega_w)| + J_w alpha_w) omega_w

   (armature inductance neglected: L/R = 0.85 ms). Off line it is integrated by RK4 from
   the no-load speed; on line it is re-started from the MEASURED motor speed every step.

3. Variator angle (computed torque, paper Fig. 14): the ratio that makes the output
   follow the planned wheel speed at the (measured or predicted) motor speed, eq. (1)
   inverted (:func:`scvt_core.model.variator_angle_for_ratio`), with its first two
   time derivatives from the wheel jerk and the predicted motor acceleration::

       rho = G omega_w / omega_m,   theta_d = atan(rho r_o / r_i)

   (G = vehicle.wheel_gear_ratio). In pivot mode the wheel speed is the RIGHT wheel's
   (the left turns the other way): theta > 0 turns counter-clockwise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from . import model, vehicle
from .mission import (Mission, MissionError, PivotSegment, StraightSegment, WaitSegment,
                      load_mission)
from .motor import MotorModel
from .params import MostsParams

__all__ = ['mode_wheel_inertia', 'SineProfile', 'PlanSegment', 'PlanSample', 'Plan',
           'plan_mission', 'MotorSpeedPredictor', 'variator_reference',
           'traction_acceleration_limit',
           'wheel_power', 'StopRamp', 'PLAN_SEGMENT_TYPES', 'DEFAULT_DT', 'MissionRunner',
           'RunnerOutput']

PLAN_SEGMENT_TYPES = ('straight', 'switch_to_pivot', 'pivot', 'switch_to_drive', 'wait')
DEFAULT_DT = 1e-3            # offline prediction step [s] (the plant's RK4 step)
_DURATION_TOL = 1e-3         # mission duration constraint tolerance [s]
_MIN_MOTOR_SPEED = 1.0       # [rad/s] guard of the power-balance division
_FLOAT_TYPE = {float}


# --------------------------------------------------------------------------------------
# Rest-to-rest sine-ramp profile
# --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SineProfile:
    """Displacement ``displacement`` (signed) in ``duration`` with sine-shaped ramps of
    ``ramp_time`` each; peak speed V = |D| / (T - t_r)."""
    displacement: float
    duration: float
    ramp_time: float

    @property
    def peak_speed(self) -> float:
        return abs(self.displacement) / (self.duration - self.ramp_time)

    @property
    def peak_acceleration(self) -> float:
        return math.pi * self.peak_speed / (2.0 * self.ramp_time)

    def evaluate(self, tau):
        """(s, v, a, j) at local time tau (scalar or array), clipped to [0, T]."""
        if np.ndim(tau) == 0:
            return self._evaluate_scalar(float(tau))
        tau = np.clip(np.asarray(tau, dtype=float), 0.0, self.duration)
        T, tr = self.duration, self.ramp_time
        V = self.peak_speed
        sgn = 1.0 if self.displacement >= 0 else -1.0
        w = math.pi / tr
        up = tau < tr
        down = tau > T - tr
        s = np.where(up, 0.5 * V * (tau - np.sin(w * tau) / w), 0.5 * V * tr + V * (tau - tr))
        v = np.where(up, 0.5 * V * (1 - np.cos(w * tau)), V)
        a = np.where(up, 0.5 * V * w * np.sin(w * tau), 0.0)
        j = np.where(up, 0.5 * V * w * w * np.cos(w * tau), 0.0)
        td = T - tau
        s = np.where(down, abs(self.displacement) - 0.5 * V * (td - np.sin(w * td) / w), s)
        v = np.where(down, 0.5 * V * (1 - np.cos(w * td)), v)
        a = np.where(down, -0.5 * V * w * np.sin(w * td), a)
        j = np.where(down, 0.5 * V * w * w * np.cos(w * td), j)
        return (sgn * s, sgn * v, sgn * a, sgn * j)

    def _evaluate_scalar(self, tau: float):
        """The same as :meth:`evaluate` with math on one float (the 1 kHz loop)."""
        T, tr = self.duration, self.ramp_time
        tau = min(max(tau, 0.0), T)
        V = self.peak_speed
        sgn = 1.0 if self.displacement >= 0 else -1.0
        w = math.pi / tr
        if tau > T - tr:
            td = T - tau
            s = abs(self.displacement) - 0.5 * V * (td - math.sin(w * td) / w)
            v = 0.5 * V * (1 - math.cos(w * td))
            a = -0.5 * V * w * math.sin(w * td)
            j = 0.5 * V * w * w * math.cos(w * td)
        elif tau < tr:
            s = 0.5 * V * (tau - math.sin(w * tau) / w)
            v = 0.5 * V * (1 - math.cos(w * tau))
            a = 0.5 * V * w * math.sin(w * tau)
            j = 0.5 * V * w * w * math.cos(w * tau)
        else:
            s, v, a, j = 0.5 * V * tr + V * (tau - tr), V, 0.0, 0.0
        return sgn * s, sgn * v, sgn * a, sgn * j


@dataclass(frozen=True)
class StopRamp:
    """Sine-shaped ramp of the wheel speed from ``speed`` to 0 in ``duration`` (cancel):
    v = v0 (1 + cos(pi tau/T))/2, peak deceleration pi |v0| / (2T)."""
    speed: float
    duration: float

    @classmethod
    def for_limit(cls, speed: float, max_accel: float, min_duration: float = 0.05):
        if not (math.isfinite(speed) and math.isfinite(max_accel) and max_accel > 0):
            raise ValueError('speed and max_accel must be finite, max_accel > 0')
        return cls(speed, max(min_duration, math.pi * abs(speed) / (2.0 * max_accel)))

    def evaluate(self, tau: float):
        """(v, a, j) at local time tau."""
        if tau >= self.duration:
            return 0.0, 0.0, 0.0
        tau = max(0.0, tau)
        w = math.pi / self.duration
        v0 = self.speed
        return (0.5 * v0 * (1 + math.cos(w * tau)), -0.5 * v0 * w * math.sin(w * tau),
                -0.5 * v0 * w * w * math.cos(w * tau))


# --------------------------------------------------------------------------------------
# Load, traction and motor prediction
# --------------------------------------------------------------------------------------

def mode_wheel_inertia(mode: str, vp) -> float:
    """Inertia the wheels see, reflected to one wheel axle, total of both wheels [kg m^2].

    drive: the vehicle's mass, m r_w^2 (:func:`scvt_core.vehicle.wheel_inertia`);
    pivot: its yaw inertia, I_z (2 r_w / b)^2 (the wheels turn the body about its centre:
    yaw rate = 2 r_w omega_w / b).
    """
    if mode == 'pivot':
        iz = getattr(vp, 'yaw_inertia', 0.5 * vp.mass * (0.5 * vp.track_width) ** 2)
        return iz * (2.0 * vp.wheel_radius / vp.track_width) ** 2
    if mode == 'drive':
        return vehicle.wheel_inertia(vp)
    raise ValueError(f"mode must be 'drive' or 'pivot', got {mode!r}")


def wheel_power(wheel_speed, wheel_accel, params: MostsParams, wheel_inertia=None,
                load_model: str = 'paper'):
    """Mechanical power the wheels draw from the S-CVT output [W] (both wheels):
    (|T_L(omega_w)| + J_w alpha_w) omega_w; negative while braking the vehicle.
    ``wheel_inertia`` default: the drive-mode :func:`mode_wheel_inertia`."""
    vp = params.vehicle
    jw = vehicle.wheel_inertia(vp) if wheel_inertia is None else wheel_inertia
    tl = vehicle.load_torque(wheel_speed, vp, load_model)      # opposes motion (< 0 fwd)
    return (-tl + jw * wheel_accel) * wheel_speed


def traction_acceleration_limit(params: MostsParams, traction_fraction: float = 1.0,
                                mode: str = 'drive', load_model: str = 'paper') -> float:
    """Largest rim acceleration [m/s^2] the output-disc contacts carry without slipping.

    Each of the two output discs drives one wheel through the gear G: its contact torque
    is (|T_L| + J_w alpha_w) / (2 G) (J_w: :func:`mode_wheel_inertia`); it must stay below
    ``traction_fraction`` T_max (T_max = r_o mu_s N, :func:`scvt_core.model.traction_limit`).
    """
    vp = params.vehicle
    jw = mode_wheel_inertia(mode, vp)
    t_max = model.traction_limit(params.scvt, params.scvt.output_contact_radius)
    tl = abs(vehicle.load_torque(1e3, vp, load_model))
    alpha = (2.0 * vp.wheel_gear_ratio * traction_fraction * t_max - tl) / jw
    return alpha * vp.wheel_radius


class MotorSpeedPredictor:
    """Computed-torque motor-speed prediction (see the module docstring, item 2)."""

    def __init__(self, params: MostsParams, voltage: float | None = None,
                 load_model: str = 'paper', friction: bool = False):
        """``friction``: include motor.friction_torque (the paper's ideal simulation has
        none; the measured run has ~4 A of it)."""
        self.params = params
        self.motor = MotorModel(params.motor)
        self.voltage = params.motor.rated_voltage if voltage is None else float(voltage)
        self.inertia = {m: mode_wheel_inertia(m, params.vehicle) for m in ('drive', 'pivot')}
        self.load_model = load_model
        self.friction = friction

    def motor_accel(self, motor_speed: float, wheel_speed: float, wheel_accel: float,
                    mode: str = 'drive') -> float:
        """domega_m/dt [rad/s^2] at motor speed ``motor_speed`` while the wheels follow
        (wheel_speed, wheel_accel) in ``mode``."""
        return self._accel(motor_speed, wheel_speed, wheel_accel, self.inertia[mode])

    def _accel(self, motor_speed, wheel_speed, wheel_accel, jw):
        m = self.motor
        # = max(motor_speed, _MIN_MOTOR_SPEED) (NaN kept), without the builtin call
        w = _MIN_MOTOR_SPEED if _MIN_MOTOR_SPEED > motor_speed else motor_speed
        i = m.steady_state_current(self.voltage, motor_speed)
        p = wheel_power(wheel_speed, wheel_accel, self.params, jw, self.load_model)
        tf = m.friction_torque(motor_speed) if self.friction else 0.0   # (0.0 without)
        return (m.torque(i) - tf - p / w) / m.J

    def motor_current(self, motor_speed: float) -> float:
        return self.motor.steady_state_current(self.voltage, motor_speed)

    def predict(self, motor_speed: float, wheel: Sequence[float], mode: str = 'drive',
                h: float = 1e-4):
        """(omega_m, omega_dot_m, omega_ddot_m) re-started from the measured
        ``motor_speed``. ``wheel`` = (speed, accel, jerk) now; the second derivative is
        d/dt f(omega_m, wheel(t)) = df/domega f + df/dwheel wheel' (central differences)."""
        ws, wa, wj = wheel
        jw, f = self.inertia[mode], self._accel       # = motor_accel(..., mode), 3 times
        f0 = f(motor_speed, ws, wa, jw)
        fp = f(motor_speed + f0 * h, ws + wa * h, wa + wj * h, jw)
        fm = f(motor_speed - f0 * h, ws - wa * h, wa - wj * h, jw)
        return motor_speed, f0, (fp - fm) / (2.0 * h)

    def simulate(self, t: np.ndarray, wheel_speed: np.ndarray, wheel_accel: np.ndarray,
                 omega0: float | None = None, pivot=None) -> np.ndarray:
        """RK4 of the motor speed over the grid ``t``; the wheel arrays (and the optional
        boolean ``pivot`` mode array) are sampled at t and at the half steps: shape
        (2N - 1,) on t[0], t[0] + dt/2, t[1], ..."""
        n = len(t)
        if len(wheel_speed) != 2 * n - 1 or len(wheel_accel) != 2 * n - 1:
            raise ValueError('wheel arrays must be sampled at half steps (2N-1 samples)')
        omega = np.empty(n)
        w = self.motor.no_load_speed(self.voltage) if omega0 is None else float(omega0)
        omega[0] = w
        f = self._accel
        ws, wa = wheel_speed.tolist(), wheel_accel.tolist()
        if pivot is None:
            jw = [self.inertia['drive']] * (2 * n - 1)
        else:
            jw = np.where(np.asarray(pivot, bool), self.inertia['pivot'],
                          self.inertia['drive']).tolist()
        for k in range(n - 1):
            dt = t[k + 1] - t[k]
            a, b, c = 2 * k, 2 * k + 1, 2 * k + 2
            k1 = f(w, ws[a], wa[a], jw[a])
            k2 = f(w + 0.5 * dt * k1, ws[b], wa[b], jw[b])
            k3 = f(w + 0.5 * dt * k2, ws[b], wa[b], jw[b])
            k4 = f(w + dt * k3, ws[c], wa[c], jw[c])
            w = w + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            omega[k + 1] = w
        return omega


def variator_reference(wheel_speed: float, wheel_accel: float, motor_speed: float,
                       motor_accel: float, params: MostsParams, wheel_jerk: float = 0.0,
                       motor_jerk: float = 0.0):
    """(theta_d, theta_dot_d, theta_ddot_d) that make the output turn the wheels at
    ``wheel_speed`` while the motor turns at ``motor_speed`` (eq. 1 inverted, and its
    derivatives). ``motor_jerk`` is d^2 omega_m/dt^2. Raises ValueError on a non-finite
    input or a motor speed <= 0 (the ratio is undefined)."""
    vals = (wheel_speed, wheel_accel, motor_speed, motor_accel, wheel_jerk, motor_jerk)
    # fast path (all plain finite floats, tested in C: this runs at 1 kHz), else the full test
    if not ({*map(type, vals)} == _FLOAT_TYPE and all(map(math.isfinite, vals))):
        for v in vals:
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f'variator_reference: non-finite input {vals}')
    if motor_speed <= 0:
        raise ValueError(f'variator_reference: motor speed must be > 0, got {motor_speed}')
    G = params.vehicle.wheel_gear_ratio
    sp = params.scvt
    k = sp.output_contact_radius / sp.input_contact_radius
    wm, dwm, ddwm = motor_speed, motor_accel, motor_jerk
    wm2 = wm ** 2
    rho = G * wheel_speed / wm
    rho_d = G * (wheel_accel / wm - wheel_speed * dwm / wm2)
    rho_dd = G * (wheel_jerk / wm - 2.0 * wheel_accel * dwm / wm2
                  - wheel_speed * ddwm / wm2 + 2.0 * wheel_speed * dwm ** 2 / wm ** 3)
    theta = model.variator_angle_for_ratio(rho, sp)
    q = 1.0 + (k * rho) ** 2
    theta_d = k * rho_d / q
    theta_dd = k * rho_dd / q - 2.0 * k ** 3 * rho * rho_d ** 2 / q ** 2
    return float(theta), float(theta_d), float(theta_dd)


# --------------------------------------------------------------------------------------
# The plan
# --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PlanSegment:
    index: int                 # 0-based index of the expanded segment
    type: str                  # one of PLAN_SEGMENT_TYPES
    label: str
    mission_index: int         # index of the mission entry it comes from
    t_start: float
    duration: float
    mode: str                  # 'drive' | 'pivot': pivot-switch position during it
    profile: SineProfile | None = None   # wheel rotation (right wheel in pivot mode)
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
    segment_type: str
    label: str
    mode: str                  # 'drive' | 'pivot'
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
        """The plan at time t (clipped to [0, duration]); with ``prediction`` also the
        offline motor speed and the variator reference it gives."""
        t = min(max(float(t), 0.0), self.duration)
        seg = self.segment_at(t)
        tau = t - seg.t_start
        vp = self.params.vehicle
        if seg.profile is not None:
            s, v, a, j = seg.profile.evaluate(tau)
        else:
            s = v = a = j = 0.0
        pivot = seg.mode == 'pivot'
        left, right = (-v, v) if pivot else (v, v)
        yaw, x, y, dist = seg.heading_before, seg.x_before, seg.y_before, seg.distance_before
        if seg.type == 'straight':
            d = s * vp.wheel_radius
            x += d * math.cos(yaw)
            y += d * math.sin(yaw)
            dist += abs(d)
        elif seg.type == 'pivot':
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
        """True where the plan is in pivot mode (the pivot turns)."""
        t = np.asarray(t, dtype=float)
        m = np.zeros(t.shape, dtype=bool)
        for seg in self.segments:
            if seg.mode == 'pivot':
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
        """(t, x, y, yaw) of the planned path (for plots)."""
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
                extra = (f', wheel {s.wheel_angle:+.3f} rad, peak {s.peak_wheel_speed:.2f} rad/s'
                         f' ({s.peak_wheel_speed * self.params.vehicle.wheel_radius:.2f} m/s, '
                         f'output {s.peak_wheel_speed * G:.1f} rad/s), ramp '
                         f'{s.profile.ramp_time:.3f} s, peak accel '
                         f'{s.profile.peak_acceleration * self.params.vehicle.wheel_radius:.2f}'
                         ' m/s^2')
            lines.append(f'  [{s.index}] {s.type:15s} {s.label!r:14s} t={s.t_start:7.3f}..'
                         f'{s.t_end:7.3f} s{extra}')
        if self.motor_speed is not None:
            lines.append(f'  motor speed {self.motor_speed.min():.1f}..{self.motor_speed.max():.1f}'
                         f' rad/s; theta_d {math.degrees(self.theta_d.min()):.2f}..'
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


def _segment_profile(seg, entry: str, rim: float, limits, a_lim: float, r_w: float):
    """SineProfile of the reference wheel's rotation for a straight or pivot entry."""
    v_lim = limits.max_speed if seg.max_speed is None else min(limits.max_speed, seg.max_speed)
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
                 omega0: float | None = None) -> Plan:
    """Expand a mission into timed segments, check it against the robot's limits and
    (``predict``) integrate the motor speed and the variator angle off line.

    Raises :class:`MissionError` naming the entry when a timing or a speed cannot be
    met: speed or acceleration limit, traction limit of the output discs, the mission
    duration, the power of the motor (motor speed collapsing) or the variator range.
    """
    if isinstance(mission, str):
        mission = load_mission(mission)
    params = params or MostsParams.default()
    vp, lim = params.vehicle, mission.limits
    r_w = vp.wheel_radius
    a_lim = {}
    for mode in ('drive', 'pivot'):
        a_trac = traction_acceleration_limit(params, lim.traction_fraction, mode)
        if a_trac <= 0:
            raise MissionError('the load torque alone exceeds the traction limit of the '
                               'output discs', 'mission')
        a_lim[mode] = min(lim.max_acceleration, a_trac)
    segs: list = []
    t = dist = yaw = x = y = 0.0

    def add(typ, label, mi, duration, mode, profile=None, distance=0.0, dpsi=0.0):
        nonlocal t, dist, yaw, x, y
        segs.append(PlanSegment(index=len(segs), type=typ, label=label, mission_index=mi,
                                t_start=t, duration=duration, mode=mode, profile=profile,
                                distance=distance, heading_change=dpsi, distance_before=dist,
                                heading_before=yaw, x_before=x, y_before=y))
        t += duration
        if typ == 'straight':
            sgn = -1.0 if profile.displacement < 0 else 1.0
            x += sgn * distance * math.cos(yaw)
            y += sgn * distance * math.sin(yaw)
            dist += distance
        yaw = _wrap(yaw + dpsi)

    for i, seg in enumerate(mission.segments):
        entry = mission.entry_name(i)
        if isinstance(seg, WaitSegment):
            add('wait', seg.label, i, seg.time, 'drive')
        elif isinstance(seg, StraightSegment):
            rim = -seg.distance if seg.reverse else seg.distance
            prof = _segment_profile(seg, entry, rim, lim, a_lim['drive'], r_w)
            add('straight', seg.label, i, prof.duration, 'drive', prof, seg.distance)
        elif isinstance(seg, PivotSegment):
            sw = params.pivot.switch_time if seg.switch_time is None else seg.switch_time
            rim = vehicle.pivot_wheel_angle(seg.angle, vp) * r_w
            prof = _segment_profile(seg, entry, rim, lim, a_lim['pivot'], r_w)
            add('switch_to_pivot', f'{seg.label}: switch to pivot', i, sw, 'drive')
            add('pivot', seg.label, i, prof.duration, 'pivot', prof, 0.0, seg.angle)
            add('switch_to_drive', f'{seg.label}: switch to drive', i, sw, 'pivot')
        else:  # pragma: no cover - parse_mission only makes the three
            raise MissionError(f'unknown segment {seg!r}', entry)
    plan = Plan(mission=mission, params=params, segments=segs, dt=dt)
    if mission.duration is not None and abs(plan.duration - mission.duration) > _DURATION_TOL:
        raise MissionError(f'the segments take {plan.duration:.3f} s but the mission duration '
                           f'is {mission.duration:.3f} s', 'mission')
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
    v, a, _ = ws[::2], wa[::2], None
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


# --------------------------------------------------------------------------------------
# Executing a plan on line (the variator_planner node's core)
# --------------------------------------------------------------------------------------

@dataclass
class RunnerOutput:
    phase: str                 # running | switching | stopping | done | aborted | failed
    track: bool                # True: MODE_TRACK; False: MODE_REGULATE (theta_d = 0)
    theta_d: float
    theta_dot_d: float
    theta_ddot_d: float
    segment_index: int
    segment_type: str          # a PLAN_SEGMENT_TYPES entry, or 'stopping'
    label: str
    progress: float
    distance: float
    elapsed: float
    plan_time: float
    mode: str                  # 'drive' | 'pivot'
    wheel_speed: float
    motor_speed: float         # the one used (measured, filtered; or predicted) [rad/s]
    switch_request: Optional[str] = None   # 'pivot' | 'drive': ask the sequencer now
    finished: bool = False
    success: bool = False
    message: str = ''


class MissionRunner:
    """Runs a :class:`Plan` against a clock and the measured motor speed.

    - The plan clock follows ``now`` (node clock, so sim time works), except that at the
      end of a switch period it waits for the pivot switch to confirm (``switch_result``)
      and fails after ``switch_wait_timeout`` beyond the planned period. The switch is
      requested once the wheels have been settled (below) for ``switch_settle`` without
      a break (at most half the period).
    - theta_d is re-planned every step from the measured motor speed (first-order filter
      ``filter_time``): ratio = G omega_w / omega_m, its derivatives from the predictor's
      omega_m' and omega_m'' at that speed (:class:`MotorSpeedPredictor`).
    - Position feedback (``position_gain`` [1/s]): the plan is a feed-forward; the
      wheel rotation actually made is compared with the plan's, and the wheel-speed
      reference becomes ω_plan + k (φ_plan − φ_meas), the correction limited to
      ``max_correction`` of the segment's peak speed. Delays and tracking lag of the
      graph (not of the plan) would otherwise leave every run short and every pivot
      under-turned. Both are counted from the mission start, in the coordinate the
      segment moves: the drive coordinate (l + r)/2 for straight runs, the pivot
      coordinate (r − l)/2 (the heading, r/(b/2) of it) for turns; each is fixed while the
      other mode drives. So what one turn leaves over (at most its tolerance) the
      next turn takes back, instead of the headings' errors adding up. Measured from the
      wheel positions (:meth:`observe_wheel_positions`) or, while none come, from the
      output-shaft speeds (:meth:`observe_wheels`).
    - A switch is requested only once the measured output shafts turn slower than
      ``switch_speed`` [rad/s] and the run or turn before it is within
      tolerance of its planned end: ``position_tolerance`` [rad of wheel] for a straight
      run, ``heading_tolerance`` [rad of heading] for a turn, whose residual turns the
      whole next run (None: the same wheel rotation as a run) (the residual is still corrected in the
      switch period; the plan clock waits at the end of the period for both). While it
      closes there, the correction is PI: k e + k_i ∫e dt (``closing_integral_gain``
      k_i [1/s^2]; the integral starts with the switch period and runs only while the
      output shafts turn slower than ``switch_speed`` and the correction is within its
      limit), so that a dead band of the drive (the variator angle
      sensor's resolution on the robot: one count 0.38 mrad = ~0.3 rad/s of output
      shaft) cannot leave a residual k e the wheels no longer follow.
    - With the feedback on, wheels more than ``max_position_error`` [rad of wheel] past
      the plan of the run or turn (a runaway the correction cannot take back) stop the
      mission as a cancel does (behind the plan only makes it late; without the
      feedback, position_gain 0, nothing is measured against).
    - ``cancel`` (or a stale motor speed, ``motor_timeout``) ramps the wheel speed to zero
      with a sine-shaped deceleration (``stop_accel`` [m/s^2] at the rim), then regulates
      theta = 0: it never leaves the variator mid-ratio.
    """

    def __init__(self, plan: Plan, motor_timeout: float = 0.2, filter_time: float = 0.02,
                 stop_accel: float | None = None, switch_wait_timeout: float = 3.0,
                 predictor: MotorSpeedPredictor | None = None, switch_settle: float = 0.05,
                 position_gain: float = 0.0, max_correction: float = 0.25,
                 switch_speed: float = math.inf, position_tolerance: float = 0.05,
                 heading_tolerance: float | None = None,
                 closing_integral_gain: float = 0.0, max_position_error: float = math.inf):
        self.plan = plan
        self.p = plan.params
        self.pred = predictor or MotorSpeedPredictor(plan.params)
        self.motor_timeout = motor_timeout
        self.filter_time = filter_time
        a = plan.mission.limits.max_acceleration if stop_accel is None else stop_accel
        self.stop_alpha = a / self.p.vehicle.wheel_radius        # wheel [rad/s^2]
        self.switch_wait_timeout = switch_wait_timeout
        self.switch_settle = switch_settle
        self.t0: Optional[float] = None
        self.held = 0.0
        self.last_now: Optional[float] = None
        self.omega: Optional[float] = None      # filtered measured motor speed
        self.omega_stamp: Optional[float] = None
        self.phase = 'idle'
        self._switch_seg: Optional[int] = None   # segment whose switch was requested
        self._cur_seg: Optional[int] = None      # segment of the last plan step
        self._switch_ok: dict = {}              # segment index -> True/False
        self._switch_msg = ''
        self._waiting_since: Optional[tuple] = None   # (switch segment, since) at its end
        self._still_since: Optional[tuple] = None     # (switch segment, since) wheels settled
        self._stop: Optional[tuple] = None      # (t_start, StopRamp, mode, dist0, seg, reason, ok)
        self._last: Optional[RunnerOutput] = None
        # position feedback
        self.position_gain = float(position_gain)
        self.max_correction = float(max_correction)
        self.switch_speed = float(switch_speed)
        self.position_tolerance = float(position_tolerance)
        # a turn's tolerance as the right wheel's rotation
        self.turn_tolerance = (self.position_tolerance if heading_tolerance is None else
                               abs(vehicle.pivot_wheel_angle(float(heading_tolerance),
                                                             self.p.vehicle)))
        self.closing_integral_gain = float(closing_integral_gain)
        self.max_position_error = float(max_position_error)
        self._closing_int = 0.0                 # integral of the residual while closing [rad s]
        self._pos_seg: Optional[int] = None     # run or turn the feedback belongs to
        # planned (drive, pivot) coordinate at the start of each run or turn [rad]
        self._target_before: dict = {}
        acc = {'drive': 0.0, 'pivot': 0.0}
        for sg in plan.segments:
            if sg.type in ('straight', 'pivot'):
                self._target_before[sg.index] = acc[sg.mode]
                acc[sg.mode] += sg.wheel_angle
        self._coord_int = [0.0, 0.0]            # (drive, pivot) from output speeds [rad]
        self._coord_origin: Optional[tuple] = None  # wheel-position coordinates at start
        self._wheel_stamp: Optional[float] = None
        self._wheel_meas = (0.0, 0.0)           # last (drive, pivot) wheel speeds [rad/s]
        self._wheel_pos: Optional[tuple] = None  # measured wheel angles (left, right) [rad]
        self._seg_meas0 = 0.0                   # measured coordinate at the run's start
        self._out_speed = 0.0                   # largest |output-shaft speed| measured (none yet: 0)
        self.position_error = 0.0               # last phi_plan - phi_meas [rad]
        # at each switch request: (index of the run or turn before it, its planned
        # rotation, the rotation measured in it, the residual phi_plan - phi_meas) [rad]
        self.closed_run: Optional[tuple] = None

    # inputs --------------------------------------------------------------------------
    def observe_motor_speed(self, now: float, speed: float) -> Optional[str]:
        if not (isinstance(speed, (int, float)) and math.isfinite(speed)) or speed <= 0:
            return f'motor speed {speed!r} rejected (must be finite and > 0)'
        if self.omega is None or self.omega_stamp is None:
            self.omega = float(speed)
        else:
            dt = max(0.0, now - self.omega_stamp)
            k = dt / (self.filter_time + dt) if self.filter_time > 0 else 1.0
            self.omega += k * (float(speed) - self.omega)
        self.omega_stamp = now
        return None

    def observe_wheel_positions(self, left: float, right: float) -> None:
        """Measured (unwrapped) wheel angles [rad]; preferred over integrating speeds,
        since a dropped sample then loses nothing."""
        if not (math.isfinite(left) and math.isfinite(right)):
            return
        self._wheel_pos = (float(left), float(right))

    def measured_rotation(self, mode: str) -> float:
        """The drive ('drive') or pivot coordinate made since :meth:`start` [rad]."""
        k = 0 if mode == 'drive' else 1
        if self._wheel_pos is None:
            return self._coord_int[k]
        l, r = self._wheel_pos
        c = (0.5 * (l + r), 0.5 * (r - l))
        if self._coord_origin is None:      # positions from now on, continuing the speeds'
            self._coord_origin = (c[0] - self._coord_int[0], c[1] - self._coord_int[1])
        return c[k] - self._coord_origin[k]

    def observe_wheels(self, stamp: float, left_output_speed: float,
                       right_output_speed: float) -> None:
        """Measured output-shaft speeds [rad/s] at their own stamp [s]."""
        if not (math.isfinite(left_output_speed) and math.isfinite(right_output_speed)
                and math.isfinite(stamp)):
            return
        G = self.p.vehicle.wheel_gear_ratio
        w = (0.5 * (left_output_speed + right_output_speed) / G,
             0.5 * (right_output_speed - left_output_speed) / G)
        if self._wheel_stamp is not None:
            dt = stamp - self._wheel_stamp
            if 0.0 < dt < 0.1:
                for k in (0, 1):
                    self._coord_int[k] += 0.5 * (w[k] + self._wheel_meas[k]) * dt
        self._wheel_stamp = stamp
        self._wheel_meas = w
        self._out_speed = max(abs(left_output_speed), abs(right_output_speed))

    def motor_fresh(self, now: float) -> bool:
        return self.omega_stamp is not None and now - self.omega_stamp <= self.motor_timeout

    def start(self, now: float):
        if not self.motor_fresh(now):
            raise RuntimeError('no fresh motor speed: cannot plan the variator angle')
        self.t0 = now
        self.last_now = now
        self.phase = 'running'
        self._coord_int = [0.0, 0.0]
        self._coord_origin = None

    def switch_result(self, segment_index: int, success: bool, message: str = ''):
        self._switch_ok[segment_index] = bool(success)
        self._switch_msg = message

    def cancel(self, now: float, reason: str = 'cancelled', success: bool = False):
        if self.phase in ('done', 'aborted', 'failed', 'stopping'):
            return
        last = self._last
        v = last.wheel_speed if last else 0.0
        mode = last.mode if last else 'drive'
        dist = last.distance if last else 0.0
        seg = last.segment_index if last else 0
        self._stop = (now, StopRamp.for_limit(v, self.stop_alpha), mode, dist, seg, reason,
                      success)
        self.phase = 'stopping'

    # the step ------------------------------------------------------------------------
    def plan_time(self, now: float) -> float:
        return now - self.t0 - self.held

    def step(self, now: float) -> RunnerOutput:
        if self.t0 is None:
            raise RuntimeError('start() first')
        dt = max(0.0, now - (self.last_now if self.last_now is not None else now))
        self.last_now = now
        if self.phase in ('running', 'switching') and not self.motor_fresh(now):
            self.cancel(now, f'motor speed (motor/state) stale for more than '
                             f'{self.motor_timeout:.2f} s')
            self._stop = self._stop[:6] + (False,)
        if self.phase == 'stopping':
            out = self._step_stop(now, dt)
        elif self.phase in ('done', 'aborted', 'failed'):
            out = self._neutral(now, self._last, self.phase, finished=True)
        else:
            out = self._step_plan(now, dt)
        self._last = out
        return out

    def _motor(self, now: float, dt: float, ws: float, wa: float, mode: str) -> float:
        if self.motor_fresh(now):
            return self.omega
        # no fresh measurement (stopping after a stale motor speed): predict forward
        self.omega = max(_MIN_MOTOR_SPEED,
                         self.omega + dt * self.pred.motor_accel(self.omega, ws, wa, mode))
        return self.omega

    def _reference(self, now, dt, ws, wa, wj, mode):
        wm = self._motor(now, dt, ws, wa, mode)
        _, dwm, ddwm = self.pred.predict(wm, (ws, wa, wj), mode)
        th = variator_reference(ws, wa, wm, dwm, self.p, wheel_jerk=wj, motor_jerk=ddwm)
        return th, wm

    def _step_plan(self, now: float, dt: float) -> RunnerOutput:
        plan = self.plan
        tau = self.plan_time(now)
        # a switch period not yet confirmed (or not yet requested: the wheels may still be
        # settling) holds the plan clock at its end
        cur = self._cur_seg
        if cur is not None and plan.segments[cur].type in ('switch_to_pivot', 'switch_to_drive'):
            sseg = plan.segments[cur]
        elif self._switch_seg is not None:
            sseg = plan.segments[self._switch_seg]
        else:
            sseg = None
        if sseg is not None:
            ok = self._switch_ok.get(sseg.index)
            if ok is False:
                self.phase = 'failed'
                return self._neutral(now, None, 'failed', finished=True, seg=sseg,
                                     message=f'{sseg.label}: {self._switch_msg or "switch failed"}')
            end = sseg.t_end - 1e-9
            if ok is None and tau >= end:
                self.held += tau - end
                tau = end
                # the wait belongs to this switch period: a confirmation that came after
                # the end of the last one must not leave its start time behind
                if self._waiting_since is None or self._waiting_since[0] != sseg.index:
                    self._waiting_since = (sseg.index, now)
                if now - self._waiting_since[1] > self.switch_wait_timeout:
                    self.phase = 'failed'
                    after = f'{self.switch_wait_timeout:.1f} s after the planned period'
                    if self._switch_seg == sseg.index:
                        why = f'no switch confirmation {after}'
                    else:
                        why = (f'switch not requested {after}: the run or turn before it '
                               f'{self.position_error:+.3f} rad short of the plan, output '
                               f'shafts at {self._out_speed:.2f} rad/s')
                    return self._neutral(now, None, 'failed', finished=True, seg=sseg,
                                         message=f'{sseg.label}: {why}')
        seg = plan.segment_at(tau)
        self._cur_seg = seg.index
        request = None
        if seg.type in ('switch_to_pivot', 'switch_to_drive'):
            settle = min(self.switch_settle, 0.5 * seg.duration)
            still = (self._out_speed < self.switch_speed and
                     (self.position_gain <= 0.0 or self._pos_seg is None
                      or abs(self.position_error) < self._tolerance(self._pos_seg)))
            # settled: still for `settle` without a break (one slow reading of a quantised
            # speed while the wheels still turn is not enough: they would coast on past
            # the tolerance after the request)
            if not still or self._still_since is None or self._still_since[0] != seg.index:
                self._still_since = (seg.index, now) if still else None
            settled = still and now - self._still_since[1] >= settle - 1e-9
            if self._switch_seg != seg.index and tau - seg.t_start >= settle and settled:
                self._switch_seg = seg.index
                self._waiting_since = None
                request = 'pivot' if seg.type == 'switch_to_pivot' else 'drive'
                self._record_closed_run()
            self.phase = 'switching' if self._switch_ok.get(seg.index) is None else 'running'
        else:
            self.phase = 'running'
        if tau >= plan.duration:
            # the last run or turn is not held for its residual: the mission's time (and
            # energy) is the plan's, as in the paper
            self.phase = 'done'
            self._record_closed_run()
            last = plan.sample(plan.duration, prediction=False)
            return self._neutral(now, None, 'done', finished=True, seg=plan.segments[-1],
                                 success=True, message='mission complete', smp=last)
        smp = plan.sample(tau, prediction=False)
        ws = self._position_feedback(seg, smp, dt)
        if self._runaway(seg):
            # the wheels ran past the plan (the variator at its stops, slipping contacts)
            # and the correction is not getting them back: stop instead of driving on
            self.cancel(now, f'{seg.label}: wheels {-self.position_error:+.2f} rad of wheel '
                             f'rotation past the plan (more than max_position_error '
                             f'{self.max_position_error:g} rad)')
            self._stop = self._stop[:6] + (False,)
            return self._step_stop(now, dt)
        (th, thd, thdd), wm = self._reference(now, dt, ws, smp.wheel_accel,
                                              smp.wheel_jerk, smp.mode)
        return RunnerOutput(self.phase, True, th, thd, thdd, seg.index, seg.type, seg.label,
                            smp.progress, smp.distance, now - self.t0, tau, smp.mode,
                            ws, wm, request)

    def _record_closed_run(self) -> None:
        """closed_run for the run or turn the feedback is on (at its switch request, or
        the last one at the mission's end)."""
        if self._pos_seg is None:
            return
        prev = self.plan.segments[self._pos_seg]
        made = self.measured_rotation(prev.mode) - self._seg_meas0
        self.closed_run = (prev.index, prev.wheel_angle, made, self.position_error)

    def _runaway(self, seg) -> bool:
        """The wheels more than max_position_error AHEAD of the plan in the direction of
        the run or turn being followed or closed. Behind it is not a runaway: a plant or a
        robot that lags (a starved simulation on the wall clock) makes the mission late,
        not unsafe, and the correction keeps pushing."""
        if self.position_gain <= 0.0:
            return False
        ref = seg if seg.type in ('straight', 'pivot') else (
            self.plan.segments[self._pos_seg] if self._pos_seg is not None else None)
        if ref is None:
            return False
        ahead = -self.position_error if ref.wheel_angle >= 0.0 else self.position_error
        return ahead > self.max_position_error

    def _tolerance(self, seg_index: int) -> float:
        return (self.turn_tolerance if self.plan.segments[seg_index].type == 'pivot'
                else self.position_tolerance)

    def _position_feedback(self, seg, smp, dt: float) -> float:
        """Planned wheel speed plus the correction for the rotation not yet made.

        In a switch period the residual of the run or turn before it is still corrected
        (the plan speed is 0 there) until the switch is requested; after the request
        the wheels are held at neutral."""
        if seg.type not in ('straight', 'pivot'):
            if (self._pos_seg is None or self.position_gain <= 0.0
                    or self._switch_seg == seg.index):
                self._pos_seg = None
                self.position_error = 0.0
                return smp.wheel_speed
            prev = self.plan.segments[self._pos_seg]
            err = (self._target_before[prev.index] + prev.wheel_angle
                   - self.measured_rotation(prev.mode))
            self.position_error = err
            lim = self.max_correction * max(abs(prev.peak_wheel_speed), 1e-6)
            # integrated only while the wheels (nearly) stand: the dead band, not the
            # transient of the run's end, and held while the correction is at its limit
            integral = self._closing_int + (err * dt if self._out_speed < self.switch_speed
                                            else 0.0)
            u = self.position_gain * err + self.closing_integral_gain * integral
            if abs(u) <= lim:
                self._closing_int = integral
            return max(-lim, min(lim, u))
        meas = self.measured_rotation(seg.mode)
        if self._pos_seg != seg.index:          # a new run or turn
            self._pos_seg = seg.index
            self._seg_meas0 = meas
        self._closing_int = 0.0
        err = self._target_before[seg.index] + smp.wheel_angle - meas
        self.position_error = err
        if self.position_gain <= 0.0:
            return smp.wheel_speed
        peak = max(abs(getattr(seg, 'peak_wheel_speed', 0.0)), 1e-6)
        lim = self.max_correction * peak
        corr = max(-lim, min(lim, self.position_gain * err))
        return smp.wheel_speed + corr

    def _step_stop(self, now: float, dt: float) -> RunnerOutput:
        t_s, ramp, mode, dist0, seg_i, reason, ok = self._stop
        tau = now - t_s
        if tau >= ramp.duration:
            self.phase = 'done' if ok else ('aborted' if reason == 'cancelled' else 'failed')
            seg = self.plan.segments[min(seg_i, len(self.plan.segments) - 1)]
            return self._neutral(now, self._last, self.phase, finished=True, seg=seg,
                                 success=ok, message=reason)
        v, a, j = ramp.evaluate(tau)
        (th, thd, thdd), wm = self._reference(now, dt, v, a, j, mode)
        T, v0 = ramp.duration, ramp.speed
        s = 0.5 * v0 * (tau + T / math.pi * math.sin(math.pi * tau / T))
        dist = dist0 + (abs(s) * self.p.vehicle.wheel_radius if mode == 'drive' else 0.0)
        return RunnerOutput('stopping', True, th, thd, thdd, seg_i, 'stopping', reason,
                            min(1.0, tau / T), dist, now - self.t0, self.plan_time(now), mode,
                            v, wm)

    def _neutral(self, now, last, phase, finished, seg=None, success=None, message=None,
                 smp=None) -> RunnerOutput:
        if last is not None:
            seg_i, typ, label, dist, mode = (last.segment_index, last.segment_type, last.label,
                                             last.distance, last.mode)
            success = last.success if success is None else success
            message = last.message if message is None else message
        else:
            seg_i, typ, label, mode = seg.index, seg.type, seg.label, seg.mode
            dist = smp.distance if smp is not None else seg.distance_before
        wm = self.omega if self.omega is not None else math.nan
        return RunnerOutput(phase, False, 0.0, 0.0, 0.0, seg_i, typ, label,
                            1.0 if phase == 'done' else 0.0, dist,
                            now - self.t0, self.plan_time(now), mode, 0.0, wm, None, finished,
                            bool(success), message or '')
