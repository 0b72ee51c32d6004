"""
Differential-drive baseline of the paper (§5.3, Table 3): the benchmark robot.

Pure Python (numpy), no rclpy. Two 150 W motors with Table 2's constants, one per wheel,
each through a reduction gear (6:1 in the paper), the same vehicle, the same load, and
the same wheel-speed trajectory. The motors are voltage-controlled so the wheels follow
the trajectory exactly (inverse dynamics, computed torque):

    body:   m v_dot = (F_l + F_r),  I_z psi_ddot = (F_r - F_l) b/2,  F = T_wheel / r_w
            -> T_l = r_w (m v_dot / 2 - I_z psi_ddot / b),
               T_r = r_w (m v_dot / 2 + I_z psi_ddot / b)
    load:   each wheel carries half of the wheel load (vehicle.load_torque) and of the
            grade torque, opposing its own motion
    motor:  omega_m = G omega_w, T_m = T_wheel / (G eta) + J_r omega_dot_m (+ friction),
            i = T_m / K_t,  e = R_a i + K_b omega_m + L_a di/dt

``vehicle_inertia=False`` drops the body's inertia and keeps only the load torque and the
rotor inertia: the paper's own load model (a constant load torque plus an equivalent
inertia at the motor shaft), which is what its 1389.61 J figure appears to use.

Energy: E = sum over both motors of integral |e i| dt, by scvt_core.energy.integrate_energy
(the same formula as MOSTS). The voltage the motor needs is reported; where it exceeds the
supply (rated voltage) the trajectory could not be followed: ``saturated`` counts samples.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from . import vehicle
from .energy import integrate_energy
from .params import MostsParams

__all__ = ['DiffDriveBaseline', 'DiffDriveResult']


@dataclass
class DiffDriveResult:
    energy: float                 # both motors [J]
    time: np.ndarray              # [s]
    voltage: np.ndarray           # shape (2, N): left, right [V]
    current: np.ndarray           # shape (2, N) [A]
    peak_current: float           # max |i| over both motors [A]
    motor_speed: np.ndarray = None  # shape (2, N) [rad/s]
    energy_per_motor: tuple = (0.0, 0.0)
    saturated: int = 0            # samples where |e| > supply voltage
    gaps: list = field(default_factory=list)


class DiffDriveBaseline:
    """The paper's differential-drive robot following a wheel-speed trajectory."""

    def __init__(self, params: MostsParams | None = None, gear_ratio: float = 6.0,
                 gear_efficiency: float = 1.0, friction: bool = False,
                 load_model: str = 'paper', supply_voltage: float | None = None,
                 vehicle_inertia: bool = True):
        if not (math.isfinite(gear_ratio) and gear_ratio > 0):
            raise ValueError(f'gear_ratio must be finite and > 0, got {gear_ratio!r}')
        if not (0 < gear_efficiency <= 1):
            raise ValueError(f'gear_efficiency must be in (0, 1], got {gear_efficiency!r}')
        if load_model not in vehicle.LOAD_MODELS:
            raise ValueError(f'unknown load model {load_model!r}')
        self.params = params or MostsParams.default()
        self.gear_ratio = float(gear_ratio)
        self.gear_efficiency = float(gear_efficiency)
        self.friction = bool(friction)
        self.load_model = load_model
        self.vehicle_inertia = bool(vehicle_inertia)
        self.supply_voltage = (self.params.motor.rated_voltage if supply_voltage is None
                               else float(supply_voltage))

    def wheel_torques(self, t, wl, wr):
        """Torque each wheel must deliver [Nm], shape (2, N)."""
        vp = self.params.vehicle
        r, b = vp.wheel_radius, vp.track_width
        al, ar = np.gradient(wl, t), np.gradient(wr, t)
        v_dot = 0.5 * r * (al + ar)
        psi_dd = r * (ar - al) / b
        k = 1.0 if self.vehicle_inertia else 0.0
        inertial_l = k * r * (0.5 * vp.mass * v_dot - vp.yaw_inertia * psi_dd / b)
        inertial_r = k * r * (0.5 * vp.mass * v_dot + vp.yaw_inertia * psi_dd / b)
        eps = vehicle.load_smoothing_speed()
        mag = vp.load_torque if self.load_model == 'paper' else vehicle.rolling_torque(vp)
        load_l = 0.5 * mag * np.tanh(wl / eps)
        load_r = 0.5 * mag * np.tanh(wr / eps)
        grade = -0.5 * vehicle.grade_torque(vp)       # resisting: + torque needed
        return np.vstack([inertial_l + load_l + grade, inertial_r + load_r + grade])

    def simulate(self, t, wheel_speed_left, wheel_speed_right) -> DiffDriveResult:
        t = np.asarray(t, dtype=float)
        wl = np.asarray(wheel_speed_left, dtype=float)
        wr = np.asarray(wheel_speed_right, dtype=float)
        if not (t.ndim == 1 and t.shape == wl.shape == wr.shape) or t.size < 3:
            raise ValueError('t, wheel_speed_left and wheel_speed_right: same length >= 3, 1-D')
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(wl)) and np.all(np.isfinite(wr))):
            raise ValueError('non-finite sample in the wheel-speed trajectory')
        if np.any(np.diff(t) <= 0):
            raise ValueError('time stamps must increase strictly')
        mp = self.params.motor
        G = self.gear_ratio
        tw = self.wheel_torques(t, wl, wr)
        wm = G * np.vstack([wl, wr])
        am = np.vstack([np.gradient(wm[0], t), np.gradient(wm[1], t)])
        tm = tw / (G * self.gear_efficiency) + mp.rotor_inertia * am
        if self.friction:
            tm = tm + mp.friction_torque * np.tanh(wm)
        i = tm / mp.torque_constant
        di = np.vstack([np.gradient(i[0], t), np.gradient(i[1], t)])
        e = mp.armature_resistance * i + mp.back_emf_constant * wm + mp.armature_inductance * di
        res = [integrate_energy(t, e[k], i[k], max_gap=max(0.05, 1.01 * float(np.max(np.diff(t)))))
               for k in range(2)]
        return DiffDriveResult(
            energy=res[0].energy + res[1].energy, time=t, voltage=e, current=i,
            peak_current=float(np.max(np.abs(i))), motor_speed=wm,
            energy_per_motor=(res[0].energy, res[1].energy),
            saturated=int(np.sum(np.abs(e) > self.supply_voltage + 1e-9)),
            gaps=res[0].gaps + res[1].gaps)
