"""Pure conversion core: modular deltas, calibration, odometry, slip."""
import math

import pytest
from hypothesis import given, settings, strategies as st

from mosts_driver import protocol as P
from mosts_driver.conversion import (Calibration, CalibrationError, ClockMapper, Geometry,
                                     Odometry, TelemetryConverter, Unwrapper,
                                     VelocityEstimator, kinematic_slip, wrap_delta)

I32 = 2**31


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.integers(-I32, I32 - 1), st.integers(-10**6, 10**6))
def test_wrap_delta_is_exact_across_the_wrap(start, step):
    new = ((start + step + I32) % 2**32) - I32   # what an int32 counter shows
    assert wrap_delta(new, start) == step


def test_unwrapper_crosses_int32_max_without_jump():
    u = Unwrapper()
    c = I32 - 5
    values = []
    for _ in range(20):
        values.append(u.update(((c + I32) % 2**32) - I32))
        c += 1
    assert values == list(range(20))
    u.reseed()                      # MCU reset: counts restart at 0, value continues
    assert u.update(0) == 19 and u.update(3) == 22


def test_calibration_round_trip_and_validation():
    cal = Calibration()
    for v in (0.0, 12.0, -3.5):
        assert abs(cal.motor_voltage(cal.motor_voltage_adc(v)) - v) <= cal.motor_voltage_gain
    for a in (0.0, 40.0, -80.0):
        assert abs(cal.motor_current(cal.motor_current_adc(a)) - a) <= cal.motor_current_gain
    assert cal.motor_current_adc(1e9) == 65535 and cal.motor_current_adc(math.nan) == 0
    th = 0.3
    assert abs(cal.variator_angle(cal.variator_raw(th)) - th) <= cal.variator_radians_per_count
    assert abs(cal.input_angle(cal.input_counts(10.0)) - 10.0) < 1e-12
    with pytest.raises(CalibrationError, match='left_sign'):
        Calibration(left_sign=0.5)
    with pytest.raises(CalibrationError, match='motor_current_gain'):
        Calibration(motor_current_gain=math.nan)
    with pytest.raises(CalibrationError, match='unknown'):
        Calibration.from_flat({'calibration.bogus': 1.0})


def test_geometry_speed_ratio_eq1():
    g = Geometry(input_contact_radius=0.02, output_contact_radius=0.04)
    assert g.speed_ratio(math.pi / 4) == pytest.approx(0.5)
    with pytest.raises(CalibrationError, match='vehicle.wheel_radius'):
        Geometry(wheel_radius=-1.0)


def test_odometry_straight_and_pivot():
    g = Geometry(wheel_radius=0.1, track_width=0.4)
    o = Odometry(g)
    for _ in range(100):
        o.update(0.1, 0.1)          # 10 rad each wheel -> 1 m
    assert (o.x, o.y, o.yaw) == pytest.approx((1.0, 0.0, 0.0), abs=1e-12)
    o.reset()
    # pivot: right forward, left backward by (b/2) dpsi / r for dpsi = pi/2 (CCW)
    w = 0.5 * 0.4 * (math.pi / 2) / 0.1
    for _ in range(50):
        o.update(-w / 50, w / 50)
    assert o.yaw == pytest.approx(math.pi / 2) and math.hypot(o.x, o.y) < 1e-12
    v, yr = o.twist(-1.0, 1.0)
    assert v == 0.0 and yr == pytest.approx(0.5)


def test_odometry_arc_is_exact():
    g = Geometry(wheel_radius=0.1, track_width=0.4)
    o = Odometry(g)
    # constant turn: left 5 rad/s, right 15 rad/s for 1 s in 1000 steps vs one step
    for _ in range(1000):
        o.update(0.005, 0.015)
    o2 = Odometry(g)
    o2.update(5.0, 15.0)
    assert (o.x, o.y, o.yaw) == pytest.approx((o2.x, o2.y, o2.yaw), abs=1e-9)


def test_velocity_estimator_and_clock_mapper():
    ve = VelocityEstimator(0.005)
    for i in range(100):
        w = ve.update(i * 0.001, 3.0 * i * 0.001)
    assert w == pytest.approx(3.0)
    cm = ClockMapper()
    stamps = [cm.map(i * 0.001, 100.0 + i * 0.001 + (0.0005 if i % 3 else 0.0))
              for i in range(50)]
    assert stamps[-1] == pytest.approx(100.049, abs=1e-6)
    assert all(b > a for a, b in zip(stamps, stamps[1:]))


def test_kinematic_slip():
    g = Geometry()
    th, w_in = 0.3, 100.0
    exp = math.tan(th) * w_in
    assert not kinematic_slip(th, w_in, exp, exp, P.PivotMode.DRIVE, g, 1.0, 0.1)
    assert kinematic_slip(th, w_in, 0.5 * exp, exp, P.PivotMode.DRIVE, g, 1.0, 0.1)
    assert not kinematic_slip(th, w_in, -exp, exp, P.PivotMode.PIVOT, g, 1.0, 0.1)
    assert kinematic_slip(th, w_in, exp, exp, P.PivotMode.PIVOT, g, 1.0, 0.1)
    assert not kinematic_slip(th, w_in, 0.0, 0.0, P.PivotMode.MOVING, g, 1.0, 0.1)
    assert not kinematic_slip(math.nan, w_in, 0.0, 0.0, P.PivotMode.DRIVE, g, 1.0, 0.1)


def _telemetry(t_us, c_in, c_l, c_r, vraw=0):
    wrap = lambda c: ((c + I32) % 2**32) - I32  # noqa: E731
    return P.Telemetry(t_us & 0xFFFFFFFF, wrap(c_in), wrap(c_l), wrap(c_r), vraw,
                       32768, 32768, 0, 0, 0, 0)


def test_converter_no_discontinuity_at_encoder_and_clock_wrap():
    cal, g = Calibration(), Geometry()
    conv = TelemetryConverter(cal, g)
    c0 = I32 - 2000                 # all encoders cross 2^31-1 during the run
    t0 = 2**32 - 50_000             # and the MCU clock wraps too
    speed_counts = 40               # counts per ms
    prev = None
    for i in range(200):
        s = conv.convert(_telemetry(t0 + 1000 * i, c0 + speed_counts * i,
                                    c0 + speed_counts * i, c0 + speed_counts * i), 10.0 + i * 1e-3)
        if prev is not None:
            step = s.input_angle - prev.input_angle
            assert step == pytest.approx(2 * math.pi * speed_counts / 4000.0)
            assert s.mcu_time - prev.mcu_time == pytest.approx(1e-3)
        if i > 10:
            assert s.input_speed == pytest.approx(2 * math.pi * 40_000 / 4000.0)
            assert s.left_output_speed == pytest.approx(s.right_output_speed)
        prev = s
    # odometry: both wheels the same -> straight line, distance = r * wheel angle
    wheel = prev.left_output_angle / g.wheel_gear_ratio
    assert prev.x == pytest.approx(g.wheel_radius * wheel) and abs(prev.yaw) < 1e-12


def test_decimator_steady_cadence_and_resync():
    from mosts_driver.conversion import Decimator
    d = Decimator(0.01)
    hits = [i for i in range(1000) if d.due(100.0 + i * 0.001)]
    assert len(hits) == 100 and all(b - a == 10 for a, b in zip(hits, hits[1:]))
    assert d.due(50.0)                 # time base jumped back (> 1 s): restart at once
    assert not d.due(50.005) and d.due(50.0101)


def test_pivot_state_latch_publishes_every_edge_once():
    """The driver decimates pivot_switch/state to 100 Hz; the switch's discrete changes
    and the end stop must still reach the sequencer, even when they last one frame."""
    from mosts_driver.conversion import Decimator, PivotStateLatch
    d, latch = Decimator(0.01), PivotStateLatch()
    published = []
    # 1 kHz frames: swing (mode MOVING, motor on +1), one frame at the stop with the end
    # stop and the motor still on, then the device cuts its motor (end stop held 3 frames)
    frames = ([(2, True, 1, False)] * 25 + [(1, True, 1, True)]
              + [(1, False, 0, True)] * 3 + [(1, False, 0, False)] * 30)
    for i, (mode, on, direction, end_stop) in enumerate(frames):
        latch.observe(mode, on, direction, end_stop)
        if d.due(100.0 + i * 0.001) or latch.due:
            published.append((i, mode, on, latch.take()))
    by_frame = {i: (m, on, es) for i, m, on, es in published}
    assert by_frame[25] == (1, True, True)       # the one frame at the stop, at once
    assert by_frame[26] == (1, False, True)      # motor cut: published at once
    # frames 27-28 still had the flag: the 100 Hz tick at 30 reports it, the next frame
    # the cleared flag
    assert by_frame[30] == (1, False, True) and by_frame[31] == (1, False, False)
    assert sum(1 for *_, es in published if es) == 3     # no 1 kHz flood while held
    assert [i for i, *_ in published] == [0, 10, 20, 25, 26, 30, 31, 40, 50]


def test_pivot_state_latch_keeps_an_end_stop_seen_between_publications():
    from mosts_driver.conversion import PivotStateLatch
    latch = PivotStateLatch()
    latch.observe(1, False, 0, False)
    assert latch.due and latch.take() is False
    latch.observe(1, False, 0, True)           # an end-stop frame ...
    latch.observe(1, False, 0, False)          # ... already cleared in the next one
    assert latch.due and latch.take() is True  # still published, once
    assert latch.due and latch.take() is False  # then its falling edge (the last frame)
    assert not latch.due
