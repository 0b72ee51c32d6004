"""
The speed filter (conversion.VelocityFilter) on quantised positions at 1 kHz.

Bounded error on ramps, bounded lag on a sine and under acceleration, and no velocity
steps from a position that toggles by one count (a count difference over 5 ms turns each
toggle into 0.077 rad/s for the 14-bit variator sensor). Figures: bench/bench_velocity.py.
"""
import math
import random

from mosts_driver.conversion import CalibrationError, VelocityFilter
import pytest

T = 0.001                                   # 1 kHz telemetry
Q_VARIATOR = 2 * math.pi / 16384            # 0.38 mrad per count
Q_ENCODER = 2 * math.pi / 4000
WINDOW_STEP = Q_VARIATOR / 0.005            # one count over the old 5 ms window


def quantise(x, q):
    return round(x / q) * q


def run(positions, f=None):
    f = f or VelocityFilter()
    return [f.update(k * T, z) for k, z in enumerate(positions)]


def count_difference(positions, window=0.005):
    """Return the estimate the filter replaces: (z_k - z_{k-n}) / (n T) over ``window``."""
    n = int(round(window / T))
    return [(positions[k] - positions[max(0, k - n)]) / (min(k, n) * T) if k else 0.0
            for k in range(len(positions))]


def lag_of_sine(est, amplitude, freq, start):
    """Delay [s] and gain of est against the true rate A w cos(w t) (least squares)."""
    w = 2 * math.pi * freq
    cc = cs = ss = yc = ys = 0.0
    for k in range(start, len(est)):
        c, s = math.cos(w * k * T), math.sin(w * k * T)
        cc, cs, ss, yc, ys = cc + c * c, cs + c * s, ss + s * s, yc + est[k] * c, ys + est[k] * s
    det = cc * ss - cs * cs
    a, b = (yc * ss - ys * cs) / det, (ys * cc - yc * cs) / det
    return math.atan2(b, a) / w, math.hypot(a, b) / (amplitude * w)


@pytest.mark.parametrize('q, speed, bound', [
    (Q_VARIATOR, 0.02, 0.025), (Q_VARIATOR, 0.3, 0.025), (Q_VARIATOR, 2.0, 0.025),
    (Q_ENCODER, 50.0, 0.1), (Q_ENCODER, 400.0, 0.1)])
def test_quantised_ramp_error_is_bounded(q, speed, bound):
    z = [quantise(speed * k * T + 0.37 * q, q) for k in range(3000)]
    est = run(z)[200:]                      # after the start transient
    assert max(abs(v - speed) for v in est) < bound
    assert abs(sum(est) / len(est) - speed) < 0.1 * bound      # no bias


def test_quantised_sine_lag_and_error_are_bounded():
    amp, freq = 0.3, 2.0                    # 3.8 rad/s peak rate
    z = [quantise(amp * math.sin(2 * math.pi * freq * k * T), Q_VARIATOR) for k in range(4000)]
    est = run(z)
    lag, gain = lag_of_sine(est, amp, freq, 500)
    assert 0.0 < lag < 0.010 and gain == pytest.approx(1.0, abs=0.01)
    w = 2 * math.pi * freq
    err = max(abs(est[k] - amp * w * math.cos(w * (k * T - lag))) for k in range(500, 4000))
    assert err < 0.03                       # quantisation noise once the lag is taken out


def test_lag_under_constant_acceleration_is_bounded():
    a = 5.0
    z = [quantise(0.5 * a * (k * T) ** 2, Q_VARIATOR) for k in range(2000)]
    est = run(z)
    lags = [(a * k * T - est[k]) / a for k in range(1000, 2000)]
    mean = sum(lags) / len(lags)
    assert 0.004 < mean < 0.010             # 2 zeta / omega_n = 7.5 ms at 30 Hz, 0.707
    assert max(abs(x - mean) for x in lags) < 0.005


def test_one_count_toggling_gives_no_velocity_steps():
    """
    At rest on a count boundary the sensor toggles by one count.

    The filter moves by less than half of what the count difference shows (one count per
    window).
    """
    rng = random.Random(3)
    z = [quantise(0.5 * Q_VARIATOR + rng.gauss(0.0, 0.2 * Q_VARIATOR), Q_VARIATOR)
         for _ in range(5000)]
    assert len(set(z)) == 2
    old = count_difference(z)
    assert max(abs(v) for v in old[10:]) == pytest.approx(WINDOW_STEP)    # 0.077 rad/s
    new = run(z)[10:]
    assert max(abs(v) for v in new) < 0.5 * WINDOW_STEP
    rms = math.sqrt(sum(v * v for v in new) / len(new))
    assert rms < 0.25 * math.sqrt(sum(v * v for v in old[10:]) / len(old[10:]))
    # the worst pattern: square waves of every period move it less than half a step too
    for period in (2, 8, 32, 64, 128):
        sq = [Q_VARIATOR * ((k // (period // 2)) % 2) for k in range(3000)]
        assert max(abs(v) for v in run(sq)[1000:]) < 0.5 * WINDOW_STEP, period


def test_a_constant_position_settles_to_exactly_zero():
    est = run([5 * Q_VARIATOR] * 500)
    assert all(v == 0.0 for v in est)
    f = VelocityFilter()
    run([0.0] * 10 + [Q_VARIATOR] * 2000, f)      # one step of a count, then still
    assert abs(f.v) < 1e-9


def test_lost_frames_and_gaps():
    speed = 1.0
    f = VelocityFilter(max_gap=0.05)
    out = []
    for k in range(1000):
        if k % 7 == 3:
            continue                        # lost frames: dt of 2 ms now and then
        out.append(f.update(k * T, quantise(speed * k * T, Q_VARIATOR)))
    assert max(abs(v - speed) for v in out[200:]) < 0.025
    # 0.2 s without frames (an MCU stall): restarts at the mean rate across the gap
    v = f.update(1.2, quantise(speed * 1.2, Q_VARIATOR))
    assert v == pytest.approx(speed, abs=0.01)
    assert f.update(1.2, 99.0) == v          # a repeated time stamp changes nothing


def test_gains_and_validation():
    f = VelocityFilter(30.0, 1.0)
    theta = math.exp(-2 * math.pi * 30.0 * T)
    assert f.gains(T) == pytest.approx((1 - theta ** 2, (1 - theta) ** 2))    # double pole
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(CalibrationError, match='velocity_bandwidth'):
            VelocityFilter(bad)
    with pytest.raises(CalibrationError, match='velocity_damping'):
        VelocityFilter(30.0, 0.0)
