"""The RFPT adaptive deformation G (eq 9)."""
from __future__ import annotations

import math


def deform(qdd_des: float, d_prev: float, response: float, k_c: float, b_c: float, a_c: float) -> float:
    """One fixed-point iteration step, eq 9 (corrected).

    .. math:: \\ddot q^{Def}(t) = \\left(K_c + \\ddot q^{Def}(t-\\delta t)\\right)
              \\left[1 + B_c\\tanh\\left(A_c(\\ddot q^R(t-\\delta t) - \\ddot q^{Des}(t))\\right)\\right] - K_c

    **Erratum (eqs 9, 13):** the paper feeds back :math:`\\dot q^R(t-\\delta t)`; the response of a
    second-order system to the deformed acceleration is its **second** derivative
    :math:`\\ddot q^R(t-\\delta t)` (measured and filtered), which is used here.

    Parameters
    ----------
    qdd_des : float
        Desired acceleration :math:`\\ddot q^{Des}(t)` (eq 4).
    d_prev : float
        Previous deformed value (the previous step's, or the previous virtual iteration's).
    response : float
        Observed (or, for virtual iterations, forecast) response to ``d_prev``.
    k_c, b_c, a_c : float
        Deformation parameters; the fixed point is contractive near the solution when
        :math:`|1 + (K_c + \\ddot q^{Def}) B_c A_c F'| < 1` (eq 13).

    Returns
    -------
    float
        The new deformed value :math:`\\ddot q^{Def}(t)`.
    """
    # eq 9 (corrected): D = (K_c + D_prev)(1 + B_c tanh(A_c (qdd_R - qdd_Des))) - K_c
    return (k_c + d_prev) * (1.0 + b_c * math.tanh(a_c * (response - qdd_des))) - k_c
