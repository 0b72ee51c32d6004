"""scvt_core.energy: the energy integral, in bulk and sample by sample, by one rule."""
import math

import numpy as np
import pytest

from scvt_core.energy import EnergyMeter, integrate_energy


def test_meter_equals_the_bulk_integral_with_a_gap_and_bad_samples():
    rng = np.random.default_rng(1)
    t = np.cumsum(np.full(2000, 0.004))
    t[1000:] += 0.3                                   # one gap, not bridged
    e = np.full(t.size, 12.0)
    i = 2.0 + rng.normal(0, 0.3, t.size)
    i[10] = math.nan                                  # dropped by both
    bulk = integrate_energy(t, e, i, max_gap=0.05)
    m = EnergyMeter(max_gap=0.05)
    for k in range(t.size):
        m.add(t[k], e[k], i[k])
    m.add(t[5], 12.0, 100.0)                          # a stamp going back: ignored
    assert m.energy == pytest.approx(bulk.energy, rel=1e-12)
    assert m.gaps == len(bulk.gaps) == 1


def test_meter_refuses_a_bad_gap():
    with pytest.raises(ValueError):
        EnergyMeter(max_gap=0.0)
