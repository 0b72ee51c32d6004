"""
Estimate the contact forces F_i, F_o of eq. 3 from what the hardware measures.

Pure Python (no rclpy). The equilibrium angle φ = atan(F_i/F_o) (eq. 13) and the
feedback-linearizing control law (eq. 23) need F_i and F_o; the robot has no force
sensors, only the motor's armature current and speed and the encoders of the output
shafts. Torque balances (signs as in :mod:`scvt_core.model`):

Input side (motor shaft = S-CVT input, inertia J_in = motor.equivalent_inertia, the
paper's 0.01 kg m² at the motor shaft):

    T_in = K_t i − T_f(ω_m) − J_in ω̇_m,           F_i = T_in / r_i

(T_f the motor's bearing/brush friction, motor.friction_torque, subtracted unless
``motor_friction=False`` — the simulated plant's ideal case has none.)

Output side: each wheel needs τ_w = (J_w/2) ω̇_w − L(ω_w)/2 − G_r/2 (J_w = m r_w², the
vehicle mass reflected to the wheels, in pivot I_z (2 r_w / b)² with the yaw inertia;
L the load torque of both wheels opposing motion, G_r the grade torque, zero in a
pivot; :mod:`scvt_core.vehicle`); its output shaft carries τ_w / G
(G = wheel_gear_ratio, ω_shaft = G ω_w). In the sphere's output direction

    T_out = Σ_w c_w τ_w / G,   c = (+1, +1) in drive, (left −1, right +1) in pivot,
    F_o = T_out / r_o.

In steady forward drive this gives F_i = F_o tan θ (ideal transmission), i.e. φ = θ.
Accelerations are the filtered derivative of the measured speeds (first-order low-pass
with time constant ``accel_filter_tau``) unless given directly.

Methods: 'measured' takes both balances as they are; 'kinematic' keeps their magnitude
and takes the direction from the measured variator angle (φ = θ while the contacts
stick); 'given' drops the inertia terms (J_in ω̇_m, J_w ω̇_w): F_i = (K_t i − T_f)/r_i and
F_o the load's reaction, the paper's reading of eq. 3 that the simulated plant's
``force_model: paper`` integrates, with its open-loop saddle about φ.
"""
from __future__ import annotations

import math
from typing import NamedTuple, Optional

from .. import model, vehicle
from .. import spin_loss as spin_loss_module
from ..motor import MotorModel
from ..params import MostsParams
from ..sequencer import SWITCH_MODE_DRIVE, SWITCH_MODE_MOVING, SWITCH_MODE_PIVOT

__all__ = ['ForceEstimate', 'ForceEstimator', 'FilteredDerivative']


class ForceEstimate(NamedTuple):
    input_force: float       # F_i [N]
    output_force: float      # F_o [N]
    phi: float               # equilibrium angle [rad]
    input_torque: float      # T_in into the S-CVT [Nm]
    output_torque: float     # T_out of the S-CVT, sphere output direction [Nm]
    motor_accel: float       # [rad/s^2]
    left_accel: float        # output-shaft accelerations [rad/s^2]
    right_accel: float
    pivot: bool


class FilteredDerivative:
    """d/dt of a sampled signal, low-passed: ẏ ← ẏ + (Δx/Δt − ẏ)·Δt/(τ+Δt)."""

    def __init__(self, tau: float):
        if not (math.isfinite(tau) and tau >= 0):
            raise ValueError(f'filter time constant must be finite and >= 0, got {tau!r}')
        self.tau = tau
        self.reset()

    def reset(self) -> None:
        self.t: float | None = None
        self.x = 0.0
        self.value = 0.0

    def update(self, t: float, x: float) -> float:
        if self.t is None:
            self.t, self.x = t, x
            return self.value
        dt = t - self.t
        if dt <= 0.0:      # duplicate or out-of-order sample: keep the estimate
            return self.value
        raw = (x - self.x) / dt
        self.value += (raw - self.value) * dt / (self.tau + dt)
        self.t, self.x = t, x
        return self.value


def _check(name: str, v: float) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ValueError(f'{name} must be a finite number, got {v!r}')
    return float(v)


METHODS = ('measured', 'kinematic', 'given')


class ForceEstimator:
    """
    F_i, F_o from motor current and speed and output-shaft speeds.

    ``input_inertia`` defaults to motor.equivalent_inertia, ``wheel_inertia`` (both
    wheels, at the wheels) to vehicle.wheel_inertia (m r_w²). ``load_model`` is the
    vehicle load model ('paper' constant 2.5215 Nm or 'rolling').
    """

    def __init__(self, params: MostsParams, input_inertia: Optional[float] = None,
                 wheel_inertia: Optional[float] = None, load_model: str = 'paper',
                 accel_filter_tau: float = 0.005, include_grade: bool = True,
                 motor_friction: bool = True, method: str = 'measured',
                 spin_loss: bool = False):
        if method not in METHODS:
            raise ValueError(f'unknown estimator method {method!r} (one of {METHODS})')
        self.method = method
        self.theta: Optional[float] = None      # last measured variator angle [rad]
        self.p = params
        self._motor = MotorModel(params.motor)
        self.motor_friction = bool(motor_friction)
        self.spin_loss = bool(spin_loss)
        self._spin_c = spin_loss_module.spin_constants(params.scvt)
        self.j_in = params.motor.equivalent_inertia if input_inertia is None else input_inertia
        self.j_w = vehicle.wheel_inertia(params.vehicle) if wheel_inertia is None \
            else wheel_inertia
        vp = params.vehicle
        yaw = getattr(vp, 'yaw_inertia', None)
        # both wheels counter-rotating at w: yaw rate 2 r_w w / b, so KE = 1/2 J w^2 with
        self.j_w_pivot = self.j_w if yaw is None else \
            yaw * (2.0 * vp.wheel_radius / vp.track_width) ** 2
        for name, v in (('input_inertia', self.j_in), ('wheel_inertia', self.j_w)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f'{name} must be finite and >= 0, got {v!r}')
        if load_model not in vehicle.LOAD_MODELS:
            raise ValueError(f'unknown load model {load_model!r}')
        self.load_model = load_model
        self.include_grade = include_grade
        self._d_motor = FilteredDerivative(accel_filter_tau)
        self._d_left = FilteredDerivative(accel_filter_tau)
        self._d_right = FilteredDerivative(accel_filter_tau)
        self.reset()

    def reset(self) -> None:
        for d in (self._d_motor, self._d_left, self._d_right):
            d.reset()
        self.motor = None     # (current, speed)
        self.outputs = None   # (left, right)
        self.pivot = False
        self.switch_mode = None   # the pivot switch's reported mode, None: not known

    # -- pure part -----------------------------------------------------------------
    def input_torque(self, motor_current: float, motor_speed: float,
                     motor_accel: float, theta: Optional[float] = None) -> float:
        """
        Return the input-side torque K_t i - T_f - J_in a.

        Less the model's spin loss at ``theta`` when ``spin_loss`` is on (a plant with its losses
        on).
        """
        friction = self._motor.friction_torque(motor_speed, self.motor_friction)
        if self.spin_loss and theta is not None:
            friction += spin_loss_module.input_loss_torque_c(theta, motor_speed, self._spin_c)
        return self._motor.torque(motor_current) - friction - self.j_in * motor_accel

    def output_torque(self, left_speed: float, right_speed: float, left_accel: float,
                      right_accel: float, pivot: bool = False) -> float:
        vp = self.p.vehicle
        g = vp.wheel_gear_ratio
        grade = vehicle.grade_torque(vp) if (self.include_grade and not pivot) else 0.0
        j = self.j_w_pivot if pivot else self.j_w
        total = 0.0
        for c, w, a in ((-1.0 if pivot else 1.0, left_speed, left_accel),
                        (1.0, right_speed, right_accel)):
            ww, aw = w / g, a / g
            tau_w = 0.5 * j * aw - 0.5 * vehicle.load_torque(ww, vp, self.load_model) \
                - 0.5 * grade
            total += c * tau_w / g
        return total

    def forces(self, motor_current: float, motor_speed: float, motor_accel: float,
               left_speed: float, right_speed: float, left_accel: float,
               right_accel: float, pivot: bool = False) -> tuple[float, float]:
        """(F_i, F_o) from measured values and accelerations (no filtering)."""
        sp = self.p.scvt
        t_in = self.input_torque(motor_current, motor_speed, motor_accel)
        t_out = self.output_torque(left_speed, right_speed, left_accel, right_accel, pivot)
        return t_in / sp.input_contact_radius, t_out / sp.output_contact_radius

    # -- stateful part (sampled measurements) --------------------------------------
    def update_motor(self, t: float, current: float, speed: float) -> None:
        """Take a motor/state sample (raises ValueError on non-finite values; nothing kept)."""
        t, current, speed = _check('time', t), _check('armature_current', current), \
            _check('motor speed', speed)
        self._d_motor.update(t, speed)
        self.motor = (current, speed)

    def update_outputs(self, t: float, left_speed: float, right_speed: float,
                       pivot: Optional[bool] = None) -> None:
        """
        Take an output-shaft speed sample.

        ``pivot`` None: inferred from the speeds (counter-rotating clearly more than
        co-rotating), else the last mode kept.
        """
        t, left_speed, right_speed = _check('time', t), _check('left_output_speed', left_speed), \
            _check('right_output_speed', right_speed)
        self._d_left.update(t, left_speed)
        self._d_right.update(t, right_speed)
        self.outputs = (left_speed, right_speed)
        if pivot is None and self.switch_mode in (SWITCH_MODE_DRIVE, SWITCH_MODE_PIVOT):
            self.pivot = self.switch_mode == SWITCH_MODE_PIVOT
        elif pivot is None:
            s, d = abs(left_speed + right_speed), abs(right_speed - left_speed)
            if max(s, d) > 0.5:  # rad/s at the shaft: below, keep the last mode
                if d > 4.0 * s:
                    self.pivot = True
                elif s > 4.0 * d:
                    self.pivot = False
        else:
            self.pivot = bool(pivot)

    def update_switch(self, mode: Optional[int]) -> None:
        """
        Take the pivot switch's reported mode (PivotSwitchState.MODE_*, sequencer.SWITCH_MODE_*).

        DRIVE or PIVOT sets the load's frame, MOVING means the wheels are disengaged (no load
        reaches the sphere); None or any other value is unknown: the frame is inferred from
        the output-shaft speeds.
        """
        known = (SWITCH_MODE_DRIVE, SWITCH_MODE_PIVOT, SWITCH_MODE_MOVING)
        self.switch_mode = mode if mode in known else None
        if self.switch_mode in (SWITCH_MODE_DRIVE, SWITCH_MODE_PIVOT):
            self.pivot = self.switch_mode == SWITCH_MODE_PIVOT

    @property
    def ready(self) -> bool:
        return (self.motor is not None and self.outputs is not None and
                (self.method != 'kinematic' or self.theta is not None))

    def update_angle(self, theta: float) -> None:
        """Take the measured variator angle (needed by the 'kinematic' method)."""
        self.theta = _check('variator angle', theta)

    def estimate(self) -> ForceEstimate:
        if not self.ready:
            raise ValueError('force estimate needs a motor state and an output-shaft state')
        cur, spd = self.motor
        left, right = self.outputs
        am, al, ar = self._d_motor.value, self._d_left.value, self._d_right.value
        sp = self.p.scvt
        if self.method == 'given':
            # The paper's reading of eq. 3 (the plant's force_model 'paper'): F_i the
            # motor's net driving force, F_o the load's reaction, inertia excluded.
            am = al = ar = 0.0
        t_in = self.input_torque(cur, spd, am, self.theta)
        t_out = self.output_torque(left, right, al, ar, self.pivot)
        if self.switch_mode == SWITCH_MODE_MOVING:
            t_out = 0.0                   # the output shaft swings free of the wheels
        fi, fo = t_in / sp.input_contact_radius, t_out / sp.output_contact_radius
        if self.method == 'kinematic':
            # While the contacts stick, the forces they carry obey eq. 2 (T_out/T_in =
            # (r_o/r_i) cot θ, i.e. F_o/F_i = cot θ): the sphere load F_i cos θ − F_o sin θ
            # vanishes and φ = θ. Only the magnitude comes from the measurements; the
            # direction is the measured variator angle. The 'measured' method takes F_i
            # and F_o from two independent, delayed and differentiated signals, whose
            # small angle error the feedback-linearizing term amplifies by
            # (a12/a22)·|F| (about 12 N per rad at the paper's load).
            mag = math.hypot(fi, fo)
            th = self.theta
            fi, fo = mag * math.sin(th), mag * math.cos(th)
        return ForceEstimate(fi, fo, model.equilibrium_angle(fi, fo), t_in, t_out,
                             am, al, ar, self.pivot)
