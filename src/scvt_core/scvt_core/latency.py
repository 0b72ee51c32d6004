"""
Latency accounting for the nodes' diagnostics: a fixed-bin histogram.

A node adds one latency per control step (the age of the sensor sample a decision used,
the age of a command when the plant applies it) at the cost of one division and one
increment, and reports percentiles per diagnostics period in /diagnostics (then resets),
so a benchmark can read them from the bag without any stamp the messages do not carry.
"""
from __future__ import annotations

from bisect import bisect_left
from itertools import accumulate
import math


class LatencyHistogram:
    """
    Counts of latencies [s] in bins of ``bin_width`` up to ``upper``, one overflow bin.

    Percentiles are the upper edge of the bin they fall in (resolution ``bin_width``);
    those beyond ``upper`` read as ``inf``. Non-finite samples are not counted but
    ``rejected``; negative ones (two clocks a little apart) count in the first bin and
    in ``negative``.
    """

    def __init__(self, bin_width: float = 1e-5, upper: float = 0.1):
        if not (math.isfinite(bin_width) and bin_width > 0 and math.isfinite(upper)
                and upper > bin_width):
            raise ValueError(f'bin_width {bin_width!r} / upper {upper!r}: need '
                             '0 < bin_width < upper, both finite')
        self.bin_width = float(bin_width)
        self._n = int(math.ceil(upper / bin_width))
        self.upper = self._n * self.bin_width
        self.reset()

    def reset(self) -> None:
        self._counts = [0] * (self._n + 1)      # the last one: beyond upper
        self.count = 0
        self.rejected = 0
        self.negative = 0
        self.maximum = -math.inf

    def add(self, latency: float) -> None:
        if latency != latency or latency in (math.inf, -math.inf):
            self.rejected += 1
            return
        if latency < 0.0:
            self.negative += 1
            i = 0
        else:
            i = int(latency / self.bin_width)
            if i > self._n:
                i = self._n
        self._counts[i] += 1
        self.count += 1
        if latency > self.maximum:
            self.maximum = latency

    def percentile(self, q: float) -> float:
        """Return the q-th percentile [s] for 0 < q <= 100; nan without samples."""
        if not 0.0 < q <= 100.0:
            raise ValueError(f'percentile {q!r} outside (0, 100]')
        if self.count == 0:
            return math.nan
        need = q / 100.0 * self.count - 1e-9
        i = bisect_left(list(accumulate(self._counts)), need)    # ~0.2 ms for 10^4 bins
        return math.inf if i >= self._n else (i + 1) * self.bin_width

    def summary_ms(self, prefix: str) -> list:
        """(key, value) pairs for a DiagnosticStatus: median, p99, max [ms] and samples."""
        def ms(x):
            return f'{x * 1e3:.3f}' if math.isfinite(x) else str(x)
        return [(f'{prefix}_median_ms', ms(self.percentile(50.0))),
                (f'{prefix}_p99_ms', ms(self.percentile(99.0))),
                (f'{prefix}_max_ms', ms(self.maximum) if self.count else 'nan'),
                (f'{prefix}_samples', str(self.count))]
