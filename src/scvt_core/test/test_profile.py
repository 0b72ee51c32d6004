"""Wheel-speed profiles: the sine-ramp move and the stop ramp (pure Python)."""
import math

import numpy as np
import pytest

from scvt_core.planning.profile import SineProfile, StopRamp


def test_sine_profile_exact_displacement():
    p = SineProfile(-5.0, 3.0, 0.8)
    s, v, a, j = p.evaluate(3.0)
    assert s == pytest.approx(-5.0) and v == 0.0 and a == pytest.approx(0.0, abs=1e-12)
    s, v, a, _ = p.evaluate(1.5)
    assert v == pytest.approx(-p.peak_speed) and a == 0.0
    t = np.linspace(0, 3, 30001)
    _, vv, aa, _ = p.evaluate(t)
    assert np.trapezoid(vv, t) == pytest.approx(-5.0, rel=1e-6)
    assert np.max(np.abs(aa)) == pytest.approx(p.peak_acceleration, rel=1e-4)


def test_sine_profile_scalar_and_array_paths_agree():
    for p in (SineProfile(3.0, 2.0, 0.5), SineProfile(-1.0, 1.0, 0.5), SineProfile(2.0, 4.0, 2.0)):
        t = np.linspace(-0.1, p.duration + 0.1, 997)
        arr = np.array(p.evaluate(t))
        sca = np.array([p.evaluate(float(x)) for x in t]).T
        assert np.allclose(arr, sca, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize('args', [(1.0, 2.0, 1.5), (1.0, 2.0, 0.0), (math.nan, 2.0, 0.5),
                                  (1.0, math.inf, 0.5)])
def test_sine_profile_refuses_impossible_ramps(args):
    with pytest.raises(ValueError, match='SineProfile'):
        SineProfile(*args)


def test_stop_ramp():
    r = StopRamp.for_limit(20.0, 30.0)
    assert r.evaluate(0.0)[0] == pytest.approx(20.0) and r.evaluate(0.0)[1] == pytest.approx(0.0)
    assert r.evaluate(r.duration)[0] == 0.0
    t = np.linspace(0, r.duration, 1001)
    acc = [r.evaluate(x)[1] for x in t]
    assert min(acc) == pytest.approx(-30.0, rel=1e-3)


def test_stop_ramp_displacement_is_the_integral_of_its_speed():
    r = StopRamp.for_limit(-12.0, 8.0)
    t = np.linspace(0, r.duration, 20001)
    v = np.array([r.evaluate(x)[0] for x in t])
    for k in (5000, 12000, 20000):
        assert r.displacement(t[k]) == pytest.approx(np.trapezoid(v[:k + 1], t[:k + 1]),
                                                     rel=1e-6)
    assert r.displacement(10 * r.duration) == pytest.approx(-0.5 * 12.0 * r.duration)
    with pytest.raises(ValueError):
        StopRamp.for_limit(1.0, 0.0)
