"""scvt_core.latency: the fixed-bin latency histogram of the nodes' diagnostics."""
import math
import random

import numpy as np
import pytest

from scvt_core.latency import LatencyHistogram


def test_percentiles_match_numpy_within_one_bin():
    rng = random.Random(3)
    xs = [rng.expovariate(1 / 0.8e-3) for _ in range(20000)]
    h = LatencyHistogram(bin_width=1e-5, upper=0.1)
    for x in xs:
        h.add(x)
    assert h.count == len(xs)
    for q in (50.0, 90.0, 99.0, 99.9):
        want = float(np.percentile(xs, q))
        assert want - 1e-9 <= h.percentile(q) <= want + 1e-5 + 1e-9
    assert h.maximum == max(xs)


def test_overflow_negative_and_bad_samples():
    h = LatencyHistogram(bin_width=1e-3, upper=0.01)
    for x in (0.0005, -0.0002, 0.5, math.nan, math.inf):
        h.add(x)
    assert (h.count, h.rejected, h.negative) == (3, 2, 1)
    assert h.percentile(50.0) == pytest.approx(1e-3)      # both small ones in bin 0
    assert h.percentile(100.0) == math.inf                 # 0.5 s is beyond upper
    keys = dict(h.summary_ms('state_age'))
    assert keys['state_age_median_ms'] == '1.000' and keys['state_age_samples'] == '3'
    assert keys['state_age_p99_ms'] == 'inf' and keys['state_age_max_ms'] == '500.000'
    h.reset()
    assert h.count == 0 and math.isnan(h.percentile(99.0))
    assert dict(h.summary_ms('x'))['x_max_ms'] == 'nan'


def test_rejects_bad_construction_and_quantiles():
    for bw, up in ((0.0, 1.0), (1e-3, 1e-4), (math.nan, 1.0), (1e-3, math.inf)):
        with pytest.raises(ValueError):
            LatencyHistogram(bw, up)
    with pytest.raises(ValueError):
        LatencyHistogram().percentile(0.0)
