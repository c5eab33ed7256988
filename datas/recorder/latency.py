"""Latency histograms of the writer: how long bytes take from the port to the flight file.

The writer thread measures, for every ``/raw/<device>`` chunk (one per read of the port), the
real time from its arrival at the reader to its being written into the flight file
(``write``), and to the fsync of the chunk holding it (``disk``: it would survive a power
cut from then on). A :class:`LatencyHistogram` keeps them in fixed log-spaced bins (bounded
memory, whatever the length of the flight).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["LatencyHistogram", "LatencySummary"]

_LO_S = 1e-5  # 10 us: the first bin's upper edge
_PER_DECADE = 40
_DECADES = 8  # up to 1000 s


@dataclass(frozen=True)
class LatencySummary:
    """Percentiles of a latency histogram, s (each within 3 % of the exact value).

    Attributes
    ----------
    count : int
    p50_s, p95_s, p99_s : float
    max_s : float
        Exact.
    """

    count: int
    p50_s: float
    p95_s: float
    p99_s: float
    max_s: float

    def __str__(self) -> str:
        if not self.count:
            return "no samples"
        return (
            f"p50 {1e3 * self.p50_s:.1f} ms, p95 {1e3 * self.p95_s:.1f} ms, "
            f"p99 {1e3 * self.p99_s:.1f} ms, max {1e3 * self.max_s:.1f} ms (n={self.count})"
        )


class LatencyHistogram:
    """Latencies in log-spaced bins (40 a decade, 10 us to 1000 s).

    Examples
    --------
    >>> h = LatencyHistogram()
    >>> for ms in range(1, 101):
    ...     h.add(ms / 1000)
    >>> s = h.summary()
    >>> s.count, abs(s.p50_s - 0.050) < 0.002, round(s.max_s * 1000)
    (100, True, 100)
    """

    def __init__(self) -> None:
        self._bins = [0] * (_PER_DECADE * _DECADES + 2)
        self.count = 0
        self.max_s = 0.0

    def add(self, seconds: float) -> None:
        s = max(0.0, float(seconds))
        if s <= _LO_S:
            k = 0
        else:
            k = min(len(self._bins) - 1, 1 + int(math.log10(s / _LO_S) * _PER_DECADE))
        self._bins[k] += 1
        self.count += 1
        if s > self.max_s:
            self.max_s = s

    def percentile(self, q: float) -> float:
        """The `q`-th percentile (0-100), s: the geometric middle of its bin."""
        if not self.count:
            return math.nan
        want = q / 100 * self.count
        acc = 0
        for k, n in enumerate(self._bins):
            acc += n
            if acc >= want and n:
                if k == 0:
                    return min(_LO_S, self.max_s)
                lo = _LO_S * 10 ** ((k - 1) / _PER_DECADE)
                hi = _LO_S * 10 ** (k / _PER_DECADE)
                return min(math.sqrt(lo * hi), self.max_s)
        return self.max_s

    def summary(self) -> LatencySummary:
        return LatencySummary(
            self.count,
            self.percentile(50),
            self.percentile(95),
            self.percentile(99),
            self.max_s,
        )
