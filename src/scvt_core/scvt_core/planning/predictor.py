"""
Load, traction and motor-speed prediction, and the variator reference (pure Python).

Motor speed (:class:`MotorSpeedPredictor`): the drive motor at a held armature voltage
(12 V), equivalent inertia J_eq at its shaft (0.01 kg m^2, paper), and the wheel load
(2.5215 Nm, paper, plus the vehicle's inertia at the wheels, :func:`mode_wheel_inertia`)
reflected to the motor shaft through the ideal transmission (power balance
T_m omega_m = P_wheels)::

    J_eq domega_m/dt = K_t (V - K_b omega_m)/R_a - T_f - P_wheels / omega_m
    P_wheels = (|T_L(omega_w)| + J_w alpha_w) omega_w

(armature inductance neglected: L/R = 0.85 ms). Off line it is integrated by RK4 from
the no-load speed; on line it is re-started from the MEASURED motor speed every step.

Variator angle (computed torque, paper Fig. 14, :func:`variator_reference`): the ratio
that makes the output follow the planned wheel speed at the (measured or predicted)
motor speed, eq. (1) inverted (:func:`scvt_core.model.variator_angle_for_ratio`), with its
first two time derivatives from the wheel jerk and the predicted motor acceleration::

    rho = G omega_w / omega_m,   theta_d = atan(rho r_o / r_i)

(G = vehicle.wheel_gear_ratio). In pivot mode the wheel speed is the RIGHT wheel's
(the left turns the other way): theta > 0 turns counter-clockwise.
"""
from __future__ import annotations

from enum import StrEnum
import math
from typing import Sequence

import numpy as np

from .. import model, vehicle
from ..motor import MotorModel
from ..params import MostsParams

__all__ = ['Mode', 'mode_wheel_inertia', 'wheel_power', 'traction_acceleration_limit',
           'MotorSpeedPredictor', 'variator_reference', 'MIN_MOTOR_SPEED', 'MotorSpeedInput']

MIN_MOTOR_SPEED = 1.0        # [rad/s] guard of the power-balance division
_FLOAT_TYPE = {float}


class Mode(StrEnum):
    """Position of the pivot switch: the wheels driven together or against each other."""

    DRIVE = 'drive'
    PIVOT = 'pivot'


def _mode(mode) -> Mode:
    try:
        return Mode(mode)
    except ValueError:
        raise ValueError(f"mode must be 'drive' or 'pivot', got {mode!r}") from None


def mode_wheel_inertia(mode: Mode, vp) -> float:
    """
    Inertia the wheels see, reflected to one wheel axle, total of both wheels [kg m^2].

    drive: the vehicle's mass, m r_w^2 (:func:`scvt_core.vehicle.wheel_inertia`);
    pivot: its yaw inertia, I_z (2 r_w / b)^2 (the wheels turn the body about its centre:
    yaw rate = 2 r_w omega_w / b).
    """
    if _mode(mode) == Mode.PIVOT:
        iz = getattr(vp, 'yaw_inertia', 0.5 * vp.mass * (0.5 * vp.track_width) ** 2)
        return iz * (2.0 * vp.wheel_radius / vp.track_width) ** 2
    return vehicle.wheel_inertia(vp)


def wheel_power(wheel_speed, wheel_accel, params: MostsParams, wheel_inertia=None,
                load_model: str = 'paper'):
    """
    Return the mechanical power the wheels draw from the S-CVT output [W] (both wheels).

    It is (|T_L(omega_w)| + J_w alpha_w) omega_w; negative while braking the vehicle.
    ``wheel_inertia`` default: the drive-mode :func:`mode_wheel_inertia`.
    """
    vp = params.vehicle
    jw = vehicle.wheel_inertia(vp) if wheel_inertia is None else wheel_inertia
    tl = vehicle.load_torque(wheel_speed, vp, load_model)      # opposes motion (< 0 fwd)
    return (-tl + jw * wheel_accel) * wheel_speed


def traction_acceleration_limit(params: MostsParams, traction_fraction: float = 1.0,
                                mode: Mode = Mode.DRIVE, load_model: str = 'paper') -> float:
    """
    Largest rim acceleration [m/s^2] the output-disc contacts carry without slipping.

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


class MotorSpeedInput:
    """
    The measured motor speed of a mission runner or velocity follower.

    A first-order filter (``config.motor_speed_filter_time``) over the samples, with the
    time of the last one; ``config.motor_timeout`` bounds how old it may be.
    """

    _omega = None                # filtered measured (or predicted) speed [rad/s]
    _omega_stamp = None          # time of the last measured sample [s]

    def observe_motor_speed(self, now: float, speed: float):
        """Take a sample; return None, or the reason a bad one is rejected."""
        if isinstance(speed, bool) or not isinstance(speed, (int, float)) \
                or not math.isfinite(speed) or speed <= 0:
            return f'motor speed {speed!r} rejected (must be finite and > 0)'
        if not (isinstance(now, (int, float)) and math.isfinite(now)):
            return f'motor speed at time {now!r} rejected (must be finite)'
        if self._omega is None or self._omega_stamp is None:
            self._omega = float(speed)
        else:
            dt = max(0.0, now - self._omega_stamp)
            tf = self.config.motor_speed_filter_time
            self._omega += (dt / (tf + dt) if tf > 0 else 1.0) * (float(speed) - self._omega)
        self._omega_stamp = float(now)
        return None

    def motor_fresh(self, now: float) -> bool:
        return (self._omega_stamp is not None
                and now - self._omega_stamp <= self.config.motor_timeout)


class MotorSpeedPredictor:
    """Computed-torque motor-speed prediction (see the module docstring)."""

    def __init__(self, params: MostsParams, voltage: float | None = None,
                 load_model: str = 'paper', friction: bool = False):
        """
        Set up the prediction for ``params`` at ``voltage`` (default the rated voltage).

        ``friction``: include motor.friction_torque (the paper's ideal simulation has none;
        the measured run has ~4 A of it).
        """
        self.params = params
        self.motor = MotorModel(params.motor)
        self.voltage = params.motor.rated_voltage if voltage is None else float(voltage)
        self.inertia = {m: mode_wheel_inertia(m, params.vehicle) for m in Mode}
        self.load_model = load_model
        self.friction = friction

    def _jw(self, mode) -> float:
        try:
            return self.inertia[mode]
        except KeyError:
            raise ValueError(f"mode must be 'drive' or 'pivot', got {mode!r}") from None

    def motor_accel(self, motor_speed: float, wheel_speed: float, wheel_accel: float,
                    mode: Mode = Mode.DRIVE) -> float:
        """
        Return domega_m/dt [rad/s^2] at motor speed ``motor_speed``.

        The wheels follow (wheel_speed, wheel_accel) in ``mode``.
        """
        return self._accel(motor_speed, wheel_speed, wheel_accel, self._jw(mode))

    def _accel(self, motor_speed, wheel_speed, wheel_accel, jw):
        m = self.motor
        # = max(motor_speed, MIN_MOTOR_SPEED) (NaN kept), without the builtin call
        w = MIN_MOTOR_SPEED if MIN_MOTOR_SPEED > motor_speed else motor_speed
        i = m.steady_state_current(self.voltage, motor_speed)
        p = wheel_power(wheel_speed, wheel_accel, self.params, jw, self.load_model)
        tf = m.friction_torque(motor_speed) if self.friction else 0.0   # (0.0 without)
        return (m.torque(i) - tf - p / w) / m.J

    def motor_current(self, motor_speed: float) -> float:
        return self.motor.steady_state_current(self.voltage, motor_speed)

    def predict(self, motor_speed: float, wheel: Sequence[float], mode: Mode = Mode.DRIVE,
                h: float = 1e-4):
        """
        Return (omega_m, omega_dot_m, omega_ddot_m) re-started from the measured ``motor_speed``.

        ``wheel`` = (speed, accel, jerk) now; the second derivative is
        d/dt f(omega_m, wheel(t)) = df/domega f + df/dwheel wheel' (central differences).
        """
        ws, wa, wj = wheel
        jw, f = self._jw(mode), self._accel       # = motor_accel(..., mode), 3 times
        f0 = f(motor_speed, ws, wa, jw)
        fp = f(motor_speed + f0 * h, ws + wa * h, wa + wj * h, jw)
        fm = f(motor_speed - f0 * h, ws - wa * h, wa - wj * h, jw)
        return motor_speed, f0, (fp - fm) / (2.0 * h)

    def simulate(self, t: np.ndarray, wheel_speed: np.ndarray, wheel_accel: np.ndarray,
                 omega0: float | None = None, pivot=None) -> np.ndarray:
        """
        Return the RK4 of the motor speed over the grid ``t``.

        The wheel arrays (and the optional boolean ``pivot`` mode array) are sampled at t and
        at the half steps: shape (2N - 1,) on t[0], t[0] + dt/2, t[1], ...
        """
        n = len(t)
        if len(wheel_speed) != 2 * n - 1 or len(wheel_accel) != 2 * n - 1:
            raise ValueError('wheel arrays must be sampled at half steps (2N-1 samples)')
        omega = np.empty(n)
        w = self.motor.no_load_speed(self.voltage) if omega0 is None else float(omega0)
        omega[0] = w
        f = self._accel
        ws, wa = wheel_speed.tolist(), wheel_accel.tolist()
        if pivot is None:
            jw = [self.inertia[Mode.DRIVE]] * (2 * n - 1)
        else:
            jw = np.where(np.asarray(pivot, bool), self.inertia[Mode.PIVOT],
                          self.inertia[Mode.DRIVE]).tolist()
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
    """
    Return the variator references (theta_d, theta_dot_d, theta_ddot_d).

    They make the output turn the wheels at ``wheel_speed`` while the motor turns at
    ``motor_speed`` (eq. 1 inverted, and its derivatives). ``motor_jerk`` is
    d^2 omega_m/dt^2. Raises ValueError on a non-finite input or a motor speed <= 0 (the
    ratio is undefined).
    """
    vals = (wheel_speed, wheel_accel, motor_speed, motor_accel, wheel_jerk, motor_jerk)
    # fast path (all plain finite floats, tested in C: this runs every step), else the full test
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
