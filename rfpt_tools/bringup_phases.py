"""The excitations of ``rfpt-bringup`` and the guard of every phase (no rclpy).

Each phase drives the bench with a small stateful object fed one encoder sample per tick (the
interface of :class:`rfpt_tools.wiring.WiringCheck`): ``update(counts)`` returns the PWM to apply
until the next sample, ``done`` says it has finished. The same objects drive the simulated plant
and the board over the serial link (:mod:`rfpt_tools.bringup_bench`).

* **Dead zone and break-away**: :func:`breakaway_check`, two slow PWM ramps from rest, one each
  way (the wiring check's ramps with a slow rate), stopped at the first counts of motion:

  .. math:: u(t) = \\pm \\dot u\\, t \\quad\\text{until}\\quad |n(t) - n_0| \\ge n_{motion}

  The PWM at the stop is the break-away PWM :math:`u_b^\\pm`: in the plant's model
  (rfpt_sim/plant.py) :math:`k_t V_s (u_b - u_{dz}) / (R (u_{max} - u_{dz})) = \\tau_s`.
* **Friction and inertia**: :func:`friction_program`, an open-loop PWM program
  (:class:`Schedule`) scaled by the measured break-away PWM: constant-PWM plateaus both ways at
  several levels (steady speeds: Coulomb and viscous friction; the step from rest: inertia), each
  followed by a coast at one of four levels about the dead zone and a ramp down to 0 through it
  while the shaft still turns (where the drive starts: the dead zone), kicked low-speed holds
  (the Stribeck region and static friction), steps from rest against the last motion, and
  reversals under drive, sudden and ramped (the output pushed against the motor's leading flank
  during the plateau crosses the play from a known side: backlash).

:class:`PhaseGuard` bounds every phase: a PWM ceiling (commands clipped to it), a travel window
about the position the phase started at, and a time limit; leaving the window or the time ends the
phase with PWM 0 and a reason.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from rfpt_tools.wiring import WiringCheck, WiringLimits

__all__ = ['PhaseLimits', 'PhaseGuard', 'Schedule', 'breakaway_check', 'breakaway_pwm', 'friction_program', 'PROGRAM_FRACTIONS']


@dataclass(frozen=True)
class PhaseLimits:
    """The bounds of one phase.

    Parameters
    ----------
    pwm_ceiling : float
        Largest |PWM| the phase may command [PWM]; the board trips above it (rfpt_tools/bringup_bench.py).
    travel_rad : float
        Travel window: ± this about the position at the start of the phase [rad].
    time_s : float
        Time limit of the phase (bench time) [s].
    """

    pwm_ceiling: float
    travel_rad: float
    time_s: float

    def __post_init__(self):
        for name, ok in (('pwm_ceiling', 0.0 < self.pwm_ceiling <= 254.0),
                         ('travel_rad', 0.0 < self.travel_rad <= 1e3), ('time_s', 0.0 < self.time_s <= 600.0)):
            if not ok:
                raise ValueError(f'{name}: out of range, got {getattr(self, name)!r}')

    def text(self) -> str:
        """``'|PWM| <= 200, travel ±6.28 rad, 20 s'``."""
        return f'|PWM| <= {self.pwm_ceiling:g}, travel ±{self.travel_rad:.3g} rad, {self.time_s:g} s'


class PhaseGuard:
    """The host side of a phase's bounds, one sample per tick.

    Parameters
    ----------
    limits : PhaseLimits
    counts0 : int
        Encoder count at the start of the phase.
    rad_per_count : float
        2π / counts per revolution.
    dt_s : float
        Tick [s].
    """

    def __init__(self, limits: PhaseLimits, counts0: int, rad_per_count: float, dt_s: float):
        self.limits = limits
        self.counts0 = int(counts0)
        self.travel_counts = limits.travel_rad / rad_per_count
        self.max_ticks = int(math.ceil(limits.time_s / dt_s))
        self.reset()

    def reset(self) -> None:
        """No tick seen, no stop."""
        self.k = 0
        self.stop = ''

    def update(self, counts: int) -> str:
        """One sample; returns why the phase must stop ('' to go on), kept in :attr:`stop`."""
        self.k += 1
        if not self.stop and abs(int(counts) - self.counts0) > self.travel_counts:
            self.stop = (f'left the travel window (±{self.limits.travel_rad:.3g} rad about the start of the '
                         'phase): the load moves further than planned')
        elif not self.stop and self.k > self.max_ticks:
            self.stop = f'time limit of {self.limits.time_s:g} s reached'
        return self.stop

    def clip(self, pwm: float) -> float:
        """The command within the ceiling (non-finite: 0)."""
        c = self.limits.pwm_ceiling
        if not math.isfinite(pwm):
            return 0.0
        return c if pwm > c else (-c if pwm < -c else float(pwm))


class Schedule:
    """An open-loop PWM program: one precomputed PWM per tick, then 0 (done).

    Parameters
    ----------
    pwm : sequence of float
        The PWM of each tick.
    """

    def __init__(self, pwm: Sequence[float]):
        self.pwm = [float(u) for u in pwm]
        self.reset()

    def reset(self) -> None:
        """Back to the first tick."""
        self._k = 0
        self.done = not self.pwm

    def update(self, _counts: int) -> float:
        """The PWM of the next tick (the count is not used: open loop)."""
        if self._k >= len(self.pwm):
            self.done = True
            return 0.0
        u = self.pwm[self._k]
        self._k += 1
        return u

    @property
    def duration_s(self) -> float:
        """Length of the program at 1 kHz [s]."""
        return len(self.pwm) * 1e-3


def breakaway_check(pwm_ceiling: float, rate_pwm_s: float = 60.0) -> WiringCheck:
    """The break-away ramps: the wiring check's two ramps at ``rate_pwm_s`` up to ``pwm_ceiling``,
    stopped at 40 counts of motion (:func:`breakaway_pwm` reads the break-away from the recording)."""
    return WiringCheck(WiringLimits(pwm_ceiling=pwm_ceiling, ramp_s=pwm_ceiling / rate_pwm_s, settle_s=0.3,
                                    rest_max_s=3.0, motion_counts=40))


def breakaway_pwm(counts: Sequence[int], applied_pwm: Sequence[float], motion_counts: int = 2) -> list:
    """The break-away PWM of each ramp of a recording: the applied PWM of the first sample at which
    the count has moved ``motion_counts`` from where the ramp started (one value per run of
    non-zero PWM, in order; None for a ramp without motion)."""
    out, k, n = [], 0, len(counts)
    while k < n:
        if applied_pwm[k] == 0.0:
            k += 1
            continue
        base = counts[k - 1] if k else counts[0]
        found = None
        while k < n and applied_pwm[k] != 0.0:
            if found is None and abs(counts[k] - base) >= motion_counts:
                found = float(applied_pwm[k])
            k += 1
        out.append(found)
    return out


#: Plateau levels of the friction program as multiples of the break-away PWM.
PROGRAM_FRACTIONS = (1.15, 1.4, 1.75, 2.2)


def _hold(pwm: float, seconds: float, dt_s: float) -> list:
    return [float(pwm)] * int(round(seconds / dt_s))


def _ramp(a: float, b: float, seconds: float, dt_s: float) -> list:
    n = int(round(seconds / dt_s))
    return [a + (b - a) * (k + 1) / n for k in range(n)]


#: Coast levels after the plateaus as multiples of the break-away PWM (0: the H-bridge off; the others
#: on both sides of where the drive starts, the dead zone, while the shaft still turns).
COAST_FRACTIONS = (0.0, 0.4, 0.55, 0.7)


def friction_program(breakaway_pwm: float, pwm_ceiling: float, dt_s: float = 1e-3) -> Schedule:
    """The open-loop excitation of the friction and inertia phase (module docstring).

    Parameters
    ----------
    breakaway_pwm : float
        The larger |break-away PWM| of the two directions [PWM].
    pwm_ceiling : float
        No level above it [PWM].
    dt_s : float
        Tick [s].
    """
    ub = float(breakaway_pwm)
    top = float(pwm_ceiling)
    pwm: list = []
    for i, frac in enumerate(PROGRAM_FRACTIONS):
        level = min(frac * ub, top)
        for sign in (1.0, -1.0):
            # a plateau, then a coast at one level of COAST_FRACTIONS, then a ramp down to 0 through
            # the dead zone while the shaft still turns (the kink where the drive ends)
            coast = COAST_FRACTIONS[(i + (sign < 0)) % len(COAST_FRACTIONS)] * ub
            pwm += _hold(sign * level, 0.4, dt_s) + _hold(sign * coast, 0.25, dt_s)
            pwm += _ramp(sign * level, 0.0, 0.5, dt_s) + _hold(0.0, 0.3, dt_s)
    for frac in (0.85, 0.7):
        for sign in (1.0, -1.0):
            # kick over the break-away, then hold below it: the low-speed friction
            pwm += _hold(sign * min(1.3 * ub, top), 0.06, dt_s) + _hold(sign * frac * ub, 0.5, dt_s)
            pwm += _hold(0.0, 0.3, dt_s)
    for sign in (1.0, -1.0, 1.0, -1.0):
        # from rest against the last motion: the gear play crossed, then the output met
        pwm += _hold(sign * min(1.3 * ub, top), 0.15, dt_s) + _hold(0.0, 0.3, dt_s)
    for sign, rev_s in ((1.0, 0.0), (-1.0, 0.0), (1.0, 0.3), (-1.0, 0.3)):
        # a reversal under drive (sudden, or slow: a ramp through zero); the output stays pressed
        # against the motor during the plateau, so the play is crossed from a known side
        level = min(1.6 * ub, top)
        pwm += _hold(sign * level, 0.3, dt_s) + (_ramp(sign * level, -sign * level, rev_s, dt_s) if rev_s else [])
        pwm += _hold(-sign * level, 0.25, dt_s) + _hold(0.0, 0.3, dt_s)
    return Schedule(pwm)
