"""Nominal trajectory of the paper's experiment (eq 34)."""
from __future__ import annotations

import math


class CosineTrajectory:
    """Nominal trajectory :math:`q^N(t) = A_t \\cos(\\omega_t t)` (eq 34) and its derivatives.

    Parameters
    ----------
    amplitude_rad : float
        :math:`A_t` (paper: 4π rad).
    frequency_hz : float
        :math:`\\omega_t / 2\\pi` (paper: 0.1 Hz).
    """

    def __init__(self, amplitude_rad: float = 4.0 * math.pi, frequency_hz: float = 0.1):
        self.amplitude_rad = float(amplitude_rad)
        self.omega_rad_s = 2.0 * math.pi * float(frequency_hz)

    def sample(self, t_s: float) -> tuple[float, float, float]:
        """Return ``(q_N_rad, qd_N_rad_s, qdd_N_rad_s2)`` at time ``t_s``.

        .. math:: q^N = A_t\\cos\\omega_t t,\\quad \\dot q^N = -A_t\\omega_t\\sin\\omega_t t,
                  \\quad \\ddot q^N = -A_t\\omega_t^2\\cos\\omega_t t
        """
        w = self.omega_rad_s
        c = math.cos(w * t_s)
        s = math.sin(w * t_s)
        a = self.amplitude_rad
        # eq 34 and its time derivatives
        return a * c, -a * w * s, -a * w * w * c
