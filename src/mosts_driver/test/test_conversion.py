"""Pure conversion core: modular deltas, calibration, odometry, slip."""
import math

from hypothesis import given, settings, strategies as st
from mosts_driver import protocol as P
from mosts_driver.conversion import (Calibration, CalibrationError, ClockMapper,
                                     kinematic_slip, TelemetryConverter, Unwrapper,
                                     wrap_delta)
import pytest
from scvt_core import model
from scvt_core.hardware import Decimator, PivotStateLatch
from scvt_core.params import load_parameters

I32 = 2**31
PARAMS = load_parameters()            # config/mosts.yaml


def _params(**vehicle):
    """Return the physical parameters with some vehicle values changed."""
    return PARAMS.replace(vehicle=vehicle) if vehicle else PARAMS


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


# one count = 1 mrad of output shaft, gear ratio 4: whole counts per frame, so the
# odometry sees exactly constant increments
EXACT = Calibration(output_counts_per_rev=2 * math.pi * 1000.0)


def _frames(counts_left, counts_right):
    """Telemetry frames at 1 kHz with these output-encoder counts."""
    return [P.Telemetry(1000 * i, 0, cl, cr, 0, 32768, 32768, 0, 0, 0, 0)
            for i, (cl, cr) in enumerate(zip(counts_left, counts_right))]


def _run(per_frame_left, per_frame_right, n=1000):
    p = _params(wheel_radius=0.1, track_width=0.4, wheel_gear_ratio=4.0)
    conv = TelemetryConverter(EXACT, p)
    for f in _frames([per_frame_left * i for i in range(n + 1)],
                     [per_frame_right * i for i in range(n + 1)]):
        s = conv.convert(f, 0.0)
    return s


def test_odometry_straight_and_pivot():
    s = _run(10, 10)             # 10 rad of output = 2.5 rad of wheel each -> 0.25 m
    assert (s.x, s.y, s.yaw) == pytest.approx((0.25, 0.0, 0.0), abs=1e-12)
    assert s.linear_velocity == pytest.approx(0.1 * 2.5) and s.yaw_rate == pytest.approx(0.0)
    # pivot: right forward, left backward: dpsi = r (wr - wl) / b = 0.1 * 5 / 0.4 (CCW)
    s = _run(-10, 10)
    assert s.yaw == pytest.approx(1.25) and math.hypot(s.x, s.y) < 1e-12
    assert s.linear_velocity == pytest.approx(0.0, abs=1e-9)
    assert s.yaw_rate == pytest.approx(1.25)


def test_odometry_arc_is_exact():
    """
    Constant turn (wheels 5 and 15 rad/s for 1 s): the pose equals the exact arc.

    The pose of 1000 frames equals the exact arc of the whole increment
    (scvt_core.vehicle.integrate_pose, one step).
    """
    s = _run(20, 60)
    r, b = 0.1, 0.4
    ds, dyaw = r * (5.0 + 15.0) / 2, r * (15.0 - 5.0) / b
    rho = ds / dyaw
    assert (s.x, s.y, s.yaw) == pytest.approx(
        (rho * math.sin(dyaw), rho * (1 - math.cos(dyaw)), dyaw), abs=1e-9)
    assert s.linear_velocity == pytest.approx(ds) and s.yaw_rate == pytest.approx(dyaw)


def test_clock_mapper():
    cm = ClockMapper()
    stamps = [cm.map(i * 0.001, 100.0 + i * 0.001 + (0.0005 if i % 3 else 0.0))
              for i in range(50)]
    assert stamps[-1] == pytest.approx(100.049, abs=1e-6)
    assert all(b > a for a, b in zip(stamps, stamps[1:]))


def test_kinematic_slip():
    g = PARAMS.scvt
    th, w_in = 0.3, 100.0
    exp = model.speed_ratio(th, g) * w_in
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
    cal, g = Calibration(), PARAMS.vehicle
    conv = TelemetryConverter(cal, PARAMS)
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
            assert s.input_speed == pytest.approx(2 * math.pi * 40_000 / 4000.0, rel=1e-9)
            assert s.left_output_speed == pytest.approx(s.right_output_speed)
        prev = s
    # odometry: both wheels the same -> straight line, distance = r * wheel angle
    wheel = prev.left_output_angle / g.wheel_gear_ratio
    assert prev.x == pytest.approx(g.wheel_radius * wheel) and abs(prev.yaw) < 1e-12


def test_converter_hardware_sample_and_mcu_reset():
    """
    Check to_hardware's values and stamp, and the continuity after an MCU reset.

    to_hardware carries the SI values with the given stamp and NaN forces; after an MCU
    reset (counters from 0 again) positions and pose continue without a jump.
    """
    conv = TelemetryConverter(Calibration(), PARAMS)
    c = [40 * i for i in range(100)]
    for f in _frames(c, c):
        s = conv.convert(f, 5.0)
    hw = s.to_hardware(123.5)
    assert hw.stamp == 123.5 and math.isnan(hw.input_force) and math.isnan(hw.traction_margin)
    assert hw.left_wheel_angle == s.left_wheel_angle == pytest.approx(
        s.left_output_angle / PARAMS.vehicle.wheel_gear_ratio)
    assert hw.x == s.x > 0.0 and hw.pivot_direction == 0
    conv.mcu_reset()
    after = [conv.convert(f, 6.0) for f in _frames(c[:10], c[:10])]
    assert after[0].left_output_angle == pytest.approx(s.left_output_angle)
    assert after[0].x == pytest.approx(s.x)
    assert after[-1].left_output_angle > s.left_output_angle


def test_decimator_steady_cadence_and_resync():
    d = Decimator(0.01)
    hits = [i for i in range(1000) if d.due(100.0 + i * 0.001)]
    assert len(hits) == 100 and all(b - a == 10 for a, b in zip(hits, hits[1:]))
    assert d.due(50.0)                 # time base jumped back (> 1 s): restart at once
    assert not d.due(50.005) and d.due(50.0101)


def test_pivot_state_latch_publishes_every_edge_once():
    """
    Check that every pivot-state edge reaches the sequencer once, through the decimation.

    The slow topics are decimated (scvt_core.hardware, which the driver feeds with every
    frame); the switch's discrete changes and the end stop must still reach the
    sequencer, even when they last one frame.
    """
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
    latch = PivotStateLatch()
    latch.observe(1, False, 0, False)
    assert latch.due and latch.take() is False
    latch.observe(1, False, 0, True)           # an end-stop frame ...
    latch.observe(1, False, 0, False)          # ... already cleared in the next one
    assert latch.due and latch.take() is True  # still published, once
    assert latch.due and latch.take() is False  # then its falling edge (the last frame)
    assert not latch.due


def test_clock_mapper_takes_the_smallest_offset_and_a_host_step():
    """A delayed reading raises host - mcu and is ignored; a step beyond max_step is taken."""
    m = ClockMapper(drift=1e-3, max_step=0.1)
    assert m.map(10.0, 110.0) == 110.0
    assert m.map(10.004, 110.010) == pytest.approx(110.004)    # read 6 ms late
    assert m.map(10.008, 110.008) == pytest.approx(110.008)
    assert m.map(10.012, 111.012) == pytest.approx(111.012)    # the host clock stepped 1 s
    assert m.map(10.016, 110.016) == pytest.approx(110.016)    # and back
