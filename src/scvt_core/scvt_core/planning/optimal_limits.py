"""
The limits of a least-energy move (pure Python).

They are what :mod:`scvt_core.planning.optimal` constrains and checks, as normalised margins
(>= 0: met, 0: at the limit, < 0: broken by that share of the limit).

Per run or turn (:class:`MoveLimits`, from the mission's limits, config/mosts.yaml and
the optimisation's settings): the rim speed and acceleration of the sine plan
(:func:`~scvt_core.planning.plan.speed_limit`,
:func:`~scvt_core.planning.plan.acceleration_limits`: max_acceleration and the traction
limit T_max = r mu_s N), no reversal, the motor speed band, the usable variator range
and the shift controller's bandwidth (|theta_dot_d|, |theta_ddot_d| of the references
the mission runner gives it, :meth:`~scvt_core.planning.optimal_model.EnergyModel.references`).
"""
from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from .plan import acceleration_limits, speed_limit

__all__ = ['MoveLimits', 'move_limits', 'point_margins', 'check_move', 'LIMIT_NAMES', 'RPM']

RPM = 60.0 / (2.0 * math.pi)
# the limits in the order of point_margins and check_move; the first three are linear
# in the spline's coefficients, the others need the motor speed
LIMIT_NAMES = ('speed', 'acceleration', 'reversal', 'motor speed band (low)',
               'motor speed band (high)', 'variator range', 'variator rate',
               'variator acceleration')
N_LINEAR = 3


@dataclass(frozen=True)
class MoveLimits:
    """
    The limits of one run or turn.

    They are the reference wheel's speed [rad/s] and acceleration [rad/s^2], the motor speed
    band [rad/s], the variator range [rad], rate [rad/s] and acceleration [rad/s^2].
    """

    speed: float
    accel: float
    omega_min: float
    omega_max: float
    theta_lo: float
    theta_hi: float
    rate: float
    theta_accel: float


def move_limits(plan, seg, rate_fraction: float, theta_accel: float) -> MoveLimits:
    """
    Return the :class:`MoveLimits` of plan segment ``seg`` (a run or turn) of ``plan``.

    The rate limit is ``rate_fraction`` of scvt.variator_rate_max, and |theta_ddot_d| <=
    ``theta_accel``.
    """
    p, lim = plan.params, plan.mission.limits
    r_w = p.vehicle.wheel_radius
    entry = plan.mission.segments[seg.mission_index]
    return MoveLimits(
        speed=speed_limit(entry, lim) / r_w,
        accel=acceleration_limits(p, lim)[seg.mode] / r_w,
        omega_min=lim.motor_speed_min_rpm / RPM, omega_max=lim.motor_speed_max_rpm / RPM,
        theta_lo=p.scvt.variator_angle_min * lim.max_variator_fraction,
        theta_hi=p.scvt.variator_angle_max * lim.max_variator_fraction,
        rate=rate_fraction * p.scvt.variator_rate_max, theta_accel=theta_accel)


def point_margins(model, seg, omega, v, a, j, limits: MoveLimits) -> np.ndarray:
    """
    Return the (8, N) margins of the limits (LIMIT_NAMES) at N grid points of a move.

    The inputs are the motor speed ``omega`` and the reference wheel (v, a, j), signed as the
    move.
    """
    L = limits
    v, a = np.asarray(v, dtype=float), np.asarray(a, dtype=float)
    omega = np.asarray(omega, dtype=float)
    sgn = -1.0 if seg.wheel_angle < 0 else 1.0
    th, rate, acc = model.references(seg.mode, omega, v, a, j)
    return np.vstack((
        1.0 - np.abs(v) / L.speed, 1.0 - np.abs(a) / L.accel, sgn * v / L.speed,
        (omega - L.omega_min) / L.omega_min, (L.omega_max - omega) / L.omega_max,
        np.minimum((L.theta_hi - th) / L.theta_hi, (th - L.theta_lo) / -L.theta_lo),
        1.0 - np.abs(rate) / L.rate, 1.0 - np.abs(acc) / L.theta_accel))


def check_move(model, seg, omega, v, a, j, limits: MoveLimits) -> np.ndarray:
    """
    Return the least margin of each limit (LIMIT_NAMES) over the grid points.

    The reversal margin is 1 when the wheel never turns back (it is 0 at both ends of any
    move).
    """
    m = point_margins(model, seg, omega, v, a, j, limits).min(axis=1)
    if m[2] >= 0.0:
        m[2] = 1.0
    return m
