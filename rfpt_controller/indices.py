"""Tracking performance indices of the paper's Table 1."""
from __future__ import annotations

import numpy as np

#: Table 1 of the paper: (spring, steps) -> list of (e_max, mu_e, sigma_e) in rad, five runs each.
PAPER_TABLE_1 = {
    (False, 1): [(0.00423, 0.00046, 0.00042), (0.00487, 0.00050, 0.00049), (0.00497, 0.00050, 0.00049),
                 (0.00528, 0.00055, 0.00052), (0.00584, 0.00058, 0.00061)],
    (False, 3): [(0.00296, 0.00052, 0.00037), (0.00230, 0.00049, 0.00035), (0.00345, 0.00051, 0.00036),
                 (0.00164, 0.00043, 0.00031), (0.00258, 0.00053, 0.00038)],
    (True, 1): [(0.00708, 0.00083, 0.00091), (0.00793, 0.00076, 0.00094), (0.00831, 0.00076, 0.00096),
                (0.00814, 0.00078, 0.00097), (0.00819, 0.00076, 0.00096)],
    (True, 3): [(0.00303, 0.00055, 0.00040), (0.00268, 0.00054, 0.00039), (0.00289, 0.00057, 0.00042),
                (0.00284, 0.00053, 0.00038), (0.00201, 0.00047, 0.00033)],
}


def default_window(seconds: float) -> tuple[float, float]:
    """The paper scores 25 s ≤ t < 40 s of a 40 s run; a shorter run uses its last 15/40."""
    if seconds >= 40.0:
        return 25.0, 40.0
    return seconds * 25.0 / 40.0, seconds


def parse_window(text: str) -> tuple[float, float]:
    """Parse ``T0:T1`` (seconds).

    Raises
    ------
    ValueError
        Not two numbers with T0 < T1.
    """
    try:
        t0, t1 = (float(x) for x in text.split(':'))
    except ValueError:
        raise ValueError(f"window must be T0:T1 in seconds, got {text!r}") from None
    if not (np.isfinite(t0) and np.isfinite(t1) and 0.0 <= t0 < t1):
        raise ValueError(f"window needs 0 <= T0 < T1, got {text!r}")
    return t0, t1


def tracking_indices(t_s: np.ndarray, e_rad: np.ndarray, window: tuple[float, float]) -> dict:
    """Table 1 indices of |e| over ``window[0] <= t < window[1]``.

    .. math:: e_{max} = \\max_i |e_i|,\\quad \\mu_e = \\frac{1}{N}\\sum_i |e_i|,\\quad
              \\sigma_e = \\sqrt{\\frac{1}{N}\\sum_i (|e_i| - \\mu_e)^2}

    Returns
    -------
    dict
        ``e_max``, ``mu_e``, ``sigma_e`` [rad] and ``samples``.

    Raises
    ------
    ValueError
        No sample inside the window.
    """
    t = np.asarray(t_s, dtype=float)
    sel = (t >= window[0] - 1e-9) & (t < window[1] - 1e-9)
    a = np.abs(np.asarray(e_rad, dtype=float)[sel])
    if a.size == 0:
        raise ValueError(f"no samples in window {window[0]}:{window[1]} s")
    mu = float(a.mean())
    return {'e_max': float(a.max()), 'mu_e': mu, 'sigma_e': float(np.sqrt(np.mean((a - mu) ** 2))),
            'samples': int(a.size)}


def paper_summary(spring: bool, steps: int) -> dict | None:
    """Mean, min and max of the paper's five runs for a configuration (None if not in Table 1)."""
    rows = PAPER_TABLE_1.get((bool(spring), int(steps)))
    if rows is None:
        return None
    arr = np.array(rows)
    keys = ('e_max', 'mu_e', 'sigma_e')
    return {k: {'mean': float(arr[:, i].mean()), 'min': float(arr[:, i].min()),
                'max': float(arr[:, i].max())} for i, k in enumerate(keys)}
