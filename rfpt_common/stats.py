"""Small statistics helpers shared by the nodes, the loop trace and the benchmarks (numpy only)."""
from __future__ import annotations

import math
from typing import Dict

import numpy as np


def percentile_summary(samples, scale: float = 1.0, empty: float = math.nan) -> dict:
    """p50, p99, max, mean and count of ``samples × scale``.

    Parameters
    ----------
    samples : array_like
        The samples (any unit; e.g. latencies in ns with ``scale = 1e-3`` for µs).
    scale : float
        Factor applied to every sample.
    empty : float
        Value of p50/p99/max/mean when there are no samples (``count`` is 0 then).
    """
    a = np.asarray(samples, dtype=float).ravel() * scale
    if a.size == 0:
        return {'p50': empty, 'p99': empty, 'max': empty, 'mean': empty, 'count': 0}
    p50, p99 = np.percentile(a, [50, 99])
    return {'p50': float(p50), 'p99': float(p99), 'max': float(a.max()), 'mean': float(a.mean()),
            'count': int(a.size)}


class LatencyHistogram:
    """Fixed-bin histogram of durations (bounded memory, exact to one bin).

    Parameters
    ----------
    bin_ns : int
        Bin width, ns.
    max_ns : int
        Upper end; longer samples land in the last bin (``max`` keeps the true value).
    """

    def __init__(self, bin_ns: int = 10_000, max_ns: int = 200_000_000) -> None:
        self.bin_ns = bin_ns
        self._bins = [0] * (max_ns // bin_ns + 1)
        self.count = 0
        self.max_ns = 0
        self.sum_ns = 0

    def add(self, ns: int) -> None:
        """Record one duration (negative values count as 0)."""
        if ns < 0:
            ns = 0
        i = ns // self.bin_ns
        bins = self._bins
        bins[i if i < len(bins) else -1] += 1
        self.count += 1
        self.sum_ns += ns
        if ns > self.max_ns:
            self.max_ns = ns

    def percentile_ns(self, q: float) -> float:
        """Upper edge of the bin holding the ``q``-th percentile (0 when empty)."""
        if self.count == 0:
            return 0.0
        target = q / 100.0 * self.count
        acc = 0
        for i, n in enumerate(self._bins):
            acc += n
            if acc >= target and n:
                return float(min((i + 1) * self.bin_ns, max(self.max_ns, self.bin_ns)))
        return float(self.max_ns)

    def summary_us(self) -> Dict[str, float]:
        """``count``, ``p50``, ``p99``, ``max``, ``mean`` in µs."""
        return {'count': self.count, 'p50': self.percentile_ns(50) / 1e3,
                'p99': self.percentile_ns(99) / 1e3, 'max': self.max_ns / 1e3,
                'mean': (self.sum_ns / self.count / 1e3) if self.count else 0.0}
