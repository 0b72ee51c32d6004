"""
DC drive motor at an armature voltage (paper Table 2).

Pure Python, no rclpy.

Electrical:  L_a di/dt = e_a - R_a i - K_b omega
Mechanical:  T_m = K_t i   (the shaft dynamics, with the load and the inertia, are the
             plant's: scvt_core.vehicle / scvt_core.plant)

With Table 2's constants the no-load speed at 12 V is V / K_b = 731.7 rad/s = 6990 rpm,
the stall current V / R_a = 102 A and the stall torque K_t V / R_a = 1.68 Nm (the paper
prints 2.03 Nm, which these constants do not give; we keep the constants).

All functions take plain floats (fast inside the RK4 loop) and also work on numpy arrays.
"""
from __future__ import annotations

import math

from .params import load_parameters, MotorParams

__all__ = ['MotorModel', 'RPM_PER_RAD_S', 'rad_s_to_rpm', 'rpm_to_rad_s']

RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)


def rad_s_to_rpm(w):
    return w * RPM_PER_RAD_S


def rpm_to_rad_s(n):
    return n / RPM_PER_RAD_S


class MotorModel:
    """Brushed DC motor with the constants of ``MotorParams``."""

    def __init__(self, motor_params: MotorParams | None = None):
        self.p = motor_params or load_parameters().motor
        p = self.p
        self.K_t = p.torque_constant
        self.K_b = p.back_emf_constant
        self.R_a = p.armature_resistance
        self.L_a = p.armature_inductance
        self.J = p.equivalent_inertia
        self.friction = p.friction_torque

    # -- electrical ---------------------------------------------------------------------
    def current_derivative(self, voltage, current, speed):
        """di/dt [A/s] = (e_a - R_a i - K_b omega) / L_a."""
        return (voltage - self.R_a * current - self.K_b * speed) / self.L_a

    def steady_state_current(self, voltage, speed):
        """Return the current when di/dt = 0 at shaft speed ``speed`` [A]."""
        return (voltage - self.K_b * speed) / self.R_a

    def back_emf(self, speed):
        return self.K_b * speed

    # -- mechanical ---------------------------------------------------------------------
    def torque(self, current):
        """Electromagnetic torque K_t i [Nm] (before friction)."""
        return self.K_t * current

    def current_for_torque(self, torque):
        return torque / self.K_t

    def friction_torque(self, speed, losses: bool = True, speed_eps: float = 1.0):
        """
        Return the bearing/brush friction opposing the motion [Nm].

        Smoothed Coulomb, ``tanh(omega/speed_eps)`` so that RK4 sees no discontinuity at rest.
        """
        if not losses or self.friction == 0.0:
            return 0.0
        return self.friction * math.tanh(speed / speed_eps)

    def no_load_speed(self, voltage=None, friction: bool = False):
        """Steady speed without load [rad/s]: (e_a - R_a T_f / K_t) / K_b; ideal V / K_b."""
        v = self.p.rated_voltage if voltage is None else voltage
        tf = self.friction if friction else 0.0
        return (v - self.R_a * tf / self.K_t) / self.K_b

    def stall_current(self, voltage=None):
        v = self.p.rated_voltage if voltage is None else voltage
        return v / self.R_a

    def stall_torque(self, voltage=None):
        return self.K_t * self.stall_current(voltage)

    def steady_state_speed(self, voltage, load_torque):
        """Speed where K_t i = load with i = (e - K_b w)/R_a [rad/s]."""
        return (voltage - self.R_a * load_torque / self.K_t) / self.K_b

    def electrical_power(self, voltage, current):
        return voltage * current

    def copper_loss(self, current):
        return self.R_a * current * current

    def magnetic_energy(self, current):
        return 0.5 * self.L_a * current * current

    def derivatives(self, voltage, current, speed, load_torque, inertia=None,
                    losses: bool = True):
        """(di/dt, domega/dt) of the motor alone against ``load_torque`` at its shaft."""
        j = self.J if inertia is None else inertia
        di = self.current_derivative(voltage, current, speed)
        dw = (self.K_t * current - self.friction_torque(speed, losses) - load_torque) / j
        return di, dw
