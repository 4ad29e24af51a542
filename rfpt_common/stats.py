"""Small statistics helpers shared by the nodes, the loop trace and the benchmarks (numpy only)."""
from __future__ import annotations

import math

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
