import math

import pytest

from scvt_core import vehicle
from scvt_core.params import load_parameters


@pytest.fixture(scope='module')
def vp():
    return load_parameters().vehicle


def test_twist_round_trip(vp):
    for v, r in ((1.0, 0.0), (0.5, 1.2), (-0.3, -2.0), (0.0, 1.0)):
        wl, wr = vehicle.twist_to_wheel_speeds(v, r, vp)
        v2, r2 = vehicle.wheel_speeds_to_twist(wl, wr, vp)
        assert v2 == pytest.approx(v) and r2 == pytest.approx(r)


def test_pivot_wheel_angle_and_direction(vp):
    a = vehicle.pivot_wheel_angle(math.pi / 2, vp)
    assert a == pytest.approx(0.5 * vp.track_width * math.pi / 2 / vp.wheel_radius)   # 3.93 rad
    # positive (CCW) pivot: right wheel forward, left backward -> +yaw
    left, right = vehicle.wheel_speeds_from_output(4.0, True, vp)
    assert right > 0 > left and left == -right
    v, yaw_rate = vehicle.wheel_speeds_to_twist(left, right, vp)
    assert v == 0 and yaw_rate > 0
    assert vehicle.pivot_heading_change(a, vp) == pytest.approx(math.pi / 2)
    assert vehicle.output_to_wheel_speed(vehicle.wheel_to_output_speed(3.0, vp), vp) == 3.0


def test_integrate_pose_straight_and_circle():
    x, y, yaw = vehicle.integrate_pose(0, 0, 0, 1.0, 0.0, 2.0)
    assert (x, y, yaw) == pytest.approx((2.0, 0.0, 0.0))
    # a full circle in many steps returns to the start
    x = y = yaw = 0.0
    n = 1000
    for _ in range(n):
        x, y, yaw = vehicle.integrate_pose(x, y, yaw, 1.0, 2 * math.pi / 10.0, 10.0 / n)
    assert abs(x) < 1e-9 and abs(y) < 1e-9 and abs(yaw) < 1e-9
    # quarter circle of radius 1 counter-clockwise ends at (1, 1)
    x, y, yaw = vehicle.integrate_pose(0, 0, 0, 1.0, 1.0, math.pi / 2)
    assert (x, y, yaw) == pytest.approx((1.0, 1.0, math.pi / 2))


def test_load_torque_opposes_motion(vp):
    assert vehicle.load_torque(10.0, vp) == pytest.approx(-2.5215, rel=1e-6)
    assert vehicle.load_torque(-10.0, vp) == pytest.approx(2.5215, rel=1e-6)
    assert vehicle.load_torque(0.0, vp) == 0.0
    assert vehicle.load_torque(10.0, vp, 'rolling') == pytest.approx(
        -vp.rolling_resistance * vp.mass * vp.gravity * vp.wheel_radius, rel=1e-6)
    with pytest.raises(ValueError):
        vehicle.load_torque(1.0, vp, 'viscous')


def test_grade_torque_10_degrees(vp):
    climb = vp.__class__(**{**vp.__dict__, 'road_grade': math.radians(10)})
    t = vehicle.grade_torque(climb)
    assert t == pytest.approx(-50 * 9.81 * math.sin(math.radians(10)) * vp.wheel_radius)
    assert vehicle.grade_torque(vp) == 0.0
