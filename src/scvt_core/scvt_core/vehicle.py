"""
Vehicle kinematics and load of MOSTS (planar, differential wheels + caster).

Pure Python, no rclpy. SI units, REP-103 (x forward, z up, yaw counter-clockwise +).

Conventions (whole graph):
- wheel speeds omega_left, omega_right [rad/s], + drives forward;
- output-shaft speed = wheel_gear_ratio * wheel speed;
- MODE_DRIVE: both wheels turn the same way, theta > 0 drives forward;
- MODE_PIVOT: the wheels counter-rotate with equal magnitude; theta > 0 gives the left
  wheel backward and the right wheel forward -> counter-clockwise yaw.

The caster is passive: it carries part of the weight and adds no torque beyond what the
load models contain (the paper's constant 2.5215 Nm, or rolling resistance), no slip.
The planar model assumes the wheels roll without slipping on the ground.
"""
from __future__ import annotations

import math

from .params import VehicleParams

__all__ = ['wrap_angle', 'yaw_of_quaternion', 'quaternion_of_yaw', 'wheel_speeds_to_twist',
           'twist_to_wheel_speeds', 'pivot_wheel_angle',
           'pivot_heading_change', 'integrate_pose', 'load_torque', 'grade_torque',
           'rolling_torque', 'wheel_inertia', 'output_to_wheel_speed',
           'wheel_to_output_speed', 'wheel_speeds_from_output', 'LOAD_MODELS',
           'load_smoothing_speed']

LOAD_MODELS = ('paper', 'rolling')
_cos, _sin, _atan2 = math.cos, math.sin, math.atan2


def wrap_angle(a: float) -> float:
    """Return the angle ``a`` wrapped to (-pi, pi] [rad]."""
    return _atan2(_sin(a), _cos(a))


def yaw_of_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Yaw [rad] of an orientation quaternion (REP 103: about +z)."""
    return _atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_of_yaw(yaw: float) -> tuple:
    """(x, y, z, w) of a rotation by ``yaw`` about +z."""
    return 0.0, 0.0, _sin(0.5 * yaw), _cos(0.5 * yaw)


def wheel_speeds_to_twist(omega_left, omega_right, vp: VehicleParams):
    """(v [m/s], yaw_rate [rad/s]) of base_link from the two wheel speeds."""
    r = vp.wheel_radius
    v = 0.5 * r * (omega_left + omega_right)
    yaw_rate = r * (omega_right - omega_left) / vp.track_width
    return v, yaw_rate


def twist_to_wheel_speeds(v, yaw_rate, vp: VehicleParams):
    """(omega_left, omega_right) [rad/s] for a body twist."""
    r = vp.wheel_radius
    half = 0.5 * vp.track_width * yaw_rate
    return (v - half) / r, (v + half) / r


def pivot_wheel_angle(heading_change, vp: VehicleParams):
    """
    Wheel rotation [rad] each wheel needs for a pivot of ``heading_change`` [rad].

    Signed as the RIGHT wheel's rotation: + for a counter-clockwise pivot (right wheel
    forward, left wheel backward by the same amount). Magnitude: (b/2) |dpsi| / r_w.
    """
    return 0.5 * vp.track_width * heading_change / vp.wheel_radius


def pivot_heading_change(right_wheel_angle, vp: VehicleParams):
    """Inverse of :func:`pivot_wheel_angle`."""
    return right_wheel_angle * vp.wheel_radius / (0.5 * vp.track_width)


def integrate_pose(x, y, yaw, v, yaw_rate, dt):
    """Pose after ``dt`` at constant (v, yaw_rate): exact arc (unicycle), yaw wrapped."""
    dpsi = yaw_rate * dt
    yaw1 = yaw + dpsi
    # sin and cos of the new heading once (the plant calls this every step)
    if dpsi == 0.0:
        # straight (the mid heading yaw + dpsi/2 is the new heading: the same sin, cos)
        c1, s1 = _cos(yaw1), _sin(yaw1)
        vdt = v * dt
        x += vdt * c1
        y += vdt * s1
    elif abs(dpsi) < 1e-9:
        mid = yaw + 0.5 * dpsi
        x += v * dt * _cos(mid)
        y += v * dt * _sin(mid)
        c1, s1 = _cos(yaw1), _sin(yaw1)
    else:
        c1, s1 = _cos(yaw1), _sin(yaw1)
        rho = v / yaw_rate
        x += rho * (s1 - _sin(yaw))
        y -= rho * (c1 - _cos(yaw))
    return x, y, _atan2(s1, c1)


def output_to_wheel_speed(omega_output, vp: VehicleParams):
    return omega_output / vp.wheel_gear_ratio


def wheel_to_output_speed(omega_wheel, vp: VehicleParams):
    return omega_wheel * vp.wheel_gear_ratio


def wheel_speeds_from_output(omega_output, pivot: bool, vp: VehicleParams):
    """
    (omega_left, omega_right) of the wheels for S-CVT output speed ``omega_output``.

    Drive: both = omega_output / G. Pivot: right = +omega_output / G, left = -right.
    """
    w = omega_output / vp.wheel_gear_ratio
    return (-w, w) if pivot else (w, w)


_LOAD_SMOOTHING_SPEED = 0.05


def load_smoothing_speed() -> float:
    """
    Return the wheel speed [rad/s] below which the Coulomb load is blended to zero (tanh).

    0.05 rad/s at the wheel = 4 mm/s at 80 mm: keeps RK4 free of a discontinuity at rest
    without changing the mission's energy (< 0.1 %).
    """
    return _LOAD_SMOOTHING_SPEED


def load_torque(wheel_speed, vp: VehicleParams, model: str = 'paper'):
    """
    Resisting torque at the wheels [Nm], total of both wheels, opposing motion.

    'paper': the paper's constant 2.5215 Nm (vehicle.load_torque), Coulomb-like,
    signed against ``wheel_speed`` (smoothed by tanh below ``load_smoothing_speed``).
    'rolling': mu_rr m g cos(grade) r_w instead of the constant.
    The grade term (see :func:`grade_torque`) is separate: it does not depend on motion.
    Returns the torque the load applies (negative for forward motion).
    """
    if model == 'paper':
        mag = vp.load_torque
    elif model == 'rolling':
        mag = rolling_torque(vp)
    else:
        raise ValueError(f'unknown load model {model!r}; expected one of {LOAD_MODELS}')
    return -mag * math.tanh(wheel_speed / _LOAD_SMOOTHING_SPEED)


def rolling_torque(vp: VehicleParams):
    return vp.rolling_resistance * vp.mass * vp.gravity * math.cos(vp.road_grade) * vp.wheel_radius


def grade_torque(vp: VehicleParams):
    """
    Return the torque of gravity along the grade at the wheels [Nm] (total): -m g sin(a) r_w.

    Negative = resists forward motion on a climb.
    """
    return -vp.mass * vp.gravity * math.sin(vp.road_grade) * vp.wheel_radius


def wheel_inertia(vp: VehicleParams):
    """Vehicle mass reflected to the wheel axle, total of both wheels: m r_w^2 [kg m^2]."""
    return vp.mass * vp.wheel_radius ** 2
