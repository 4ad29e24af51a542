"""The fit of ``rfpt-bringup``: the plant identified from its designed excitation, with an interval per parameter.

Plain Python (numpy, SciPy), no rclpy. The recordings of the break-away and the friction phases
(:class:`rfpt_tools.bringup_bench.Recording`) go to the least-squares fitter of ``rfpt-fit-plant``
(:func:`rfpt_sim.fit_plant.fit_stage`: the plant of rfpt_sim/plant.py re-simulated driven by the
applied PWM). Only the moves from rest are fitted (:func:`rest_segments`): each starts at ω = 0.
Where the output side sits in the backlash at the start of a move is not seen by the motor-side
encoder (the output's last bounces in the play decide it), so it is profiled out per move
(:func:`best_gap`: the motor's free travel before it meets the output, chosen between the fit's
stages and held within one). The electrical constants (supply voltage, resistance, k_e, k_t) are
taken as configured: with them fixed, the excitation separates the dead zone (the coasts about it
and the ramps down through it), inertia (the steps), Coulomb and viscous friction (the plateaus),
static friction (the break-away) and the backlash (the reversals under drive).

Intervals, 95 %: the cluster-robust (sandwich) covariance of the least-squares estimate with the
moves from rest as clusters,

.. math:: \\operatorname{cov}\\hat\\theta = H^{-1}\\Big(\\sum_s J_s^T r_s r_s^T J_s\\Big) H^{-1}
          \\frac{S}{S - p},\\qquad H = \\sum_s J_s^T J_s

(:math:`J_s` the move's parameter Jacobian by central differences, S moves, p parameters), widened
by a parametric bootstrap (:func:`twin_spread`, :func:`twin_intervals`): the fitted plant as a
simulated twin driven by the same PWM, fitted again the same way. The twins show the fit's bias and
spread near the fitted plant; they do not hold a model error the simulator shares (a friction the
model lacks), and the family check measures how often the intervals hold the truth
(docs/BRINGUP.md).
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from rfpt_sim.params import PLANT_PARAMS

__all__ = ['FIT_NAMES', 'fit_recordings', 'intervals', 'summary_rows', 'format_table']

#: What the bring-up identifies (the electrical constants stay as configured).
FIT_NAMES = ('inertia_kg_m2', 'coulomb_friction_nm', 'static_friction_nm', 'viscous_friction_nm_s_per_rad',
             'dead_zone_pwm', 'backlash_rad')

#: Twin benches of the parametric bootstrap (:func:`twin_spread`) per fit.
TWINS = 3
#: Relative step of the central differences of the intervals.
CI_STEP = 0.02
#: Two-sided 95 % normal quantile.
Z95 = 1.959964


def _runs(recordings: Sequence, q0_rad: float, rad_per_count: float) -> list:
    from rfpt_sim.fit_plant import RunData

    runs = []
    for rec in recordings:
        n = len(rec.counts)
        t = np.arange(1, n + 1) * rec.dt_s
        q = q0_rad + np.asarray(rec.counts, dtype=float) * rad_per_count
        runs.append(RunData(t, q, np.asarray(rec.applied_pwm, dtype=float), name=rec.name,
                            fixed={'initial_position_rad': float(q[0]) if n else q0_rad}))
    return runs


def rest_segments(counts: Sequence[int], applied_pwm: Sequence[float], rest_ticks: int = 30) -> list:
    """Segments from rest to rest: ``(i0, i1)`` with sample i0 the last of a rest (the count unchanged
    and PWM 0 for ``rest_ticks`` samples) before the PWM goes on, i1 the last sample before the next
    such start (or the end). A segment starting at rest starts from a known state: ω = 0."""
    starts, still = [], 0
    for k in range(1, len(counts)):
        still = still + 1 if (counts[k] == counts[k - 1] and applied_pwm[k] == 0.0) else 0
        if still >= rest_ticks and k + 1 < len(counts) and applied_pwm[k + 1] != 0.0:
            starts.append(k)
    return [(a, b) for a, b in zip(starts, starts[1:] + [len(counts) - 1]) if b - a >= 20]


#: Finite-difference steps of the two fit stages (relative to the scaled parameters): a coarse one
#: across the kinks of the non-smooth plant first, a finer one to settle.
DIFF_STEPS = (0.1, 0.05, 0.02, 0.01, 0.005)


#: Free travel of the motor before it meets the output, tried per move when the offsets are
#: profiled (:meth:`MoveProblem.profile`), as fractions of :data:`GAP_SPAN_RAD`.
GAP_GRID = tuple(-0.05 + 1.1 * i / 16 for i in range(17))
#: Widest free travel profiled [rad]: twice the widest play of the search range's start.
GAP_SPAN_RAD = 0.2


def _segment_sse(plant, q0: float, pwm: np.ndarray, q_ref: np.ndarray, delta0_rad: float) -> tuple:
    """One move re-simulated from rest with the output at δ0 = q_m − q_o; (SSE, positions)."""
    from rfpt_sim.fit_plant import simulate_segment

    q, _ = simulate_segment(plant, q0, 0.0, pwm, {'q_out_rad': -delta0_rad, 'omega_out_rad_s': 0.0})
    r = q - q_ref
    return float(np.dot(r, r)), q


def _start_offset(sign: float, half_play_rad: float, gap_rad: float) -> float:
    """δ0 = s β − g within the play (and its mesh deflection, 5 %): the output ``gap_rad`` ahead."""
    lim = 1.05 * half_play_rad
    return min(max(sign * half_play_rad - sign * gap_rad, -lim), lim)


def best_gap(plant, q0: float, pwm: np.ndarray, q_ref: np.ndarray, half_play_rad: float) -> float:
    """The motor's free travel g before it meets the output that re-simulates a move best.

    The motor-side encoder does not see where the output sits in the play after a move from rest
    (its last bounce decides), so the start offset is profiled per move: δ0 = s β − g (s the sign
    of the move's first PWM), the best g of :data:`GAP_GRID`, then the vertex of the parabola through
    it and its neighbours,

    .. math:: g^* = g_b - \\frac{h}{2}\\frac{S_+ - S_-}{S_+ - 2 S_b + S_-}
    """
    nz = np.flatnonzero(pwm)
    sign = 1.0 if not nz.size or pwm[nz[0]] > 0 else -1.0
    grid = [f * GAP_SPAN_RAD for f in GAP_GRID]
    sse = [_segment_sse(plant, q0, pwm, q_ref, _start_offset(sign, half_play_rad, g))[0] for g in grid]
    b = min(range(len(grid)), key=sse.__getitem__)
    best = (grid[b], sse[b])
    if 0 < b < len(grid) - 1 and sse[b + 1] - 2.0 * sse[b] + sse[b - 1] > 0.0:
        h = grid[1] - grid[0]
        g = grid[b] - 0.5 * h * (sse[b + 1] - sse[b - 1]) / (sse[b + 1] - 2.0 * sse[b] + sse[b - 1])
        s_g = _segment_sse(plant, q0, pwm, q_ref, _start_offset(sign, half_play_rad, g))[0]
        best = (g, s_g) if s_g < best[1] else best
    return best[0]


class MoveProblem:
    """The shooting problem of the moves from rest: each move re-simulated from ω = 0 with the
    output a free travel ``gaps[k]`` ahead of the motor (:func:`best_gap`, profiled by
    :meth:`profile` between the fit's stages, held within a stage). Interface of
    :class:`rfpt_sim.fit_plant.ShootingProblem` (``residuals``, ``params``, ``segs``, ``names``)."""

    def __init__(self, inner):
        self._inner = inner
        self.names, self.runs, self.q_ref = inner.names, inner.runs, inner.q_ref
        self.segs, self.n_res, self.evaluations = inner.segs, inner.n_res, 0
        self.gaps = [0.0] * len(self.segs)
        self.signs = []
        for j, i0, i1, _q0, _w in self.segs:
            u = self.runs[j].applied_pwm[i0 + 1:i1 + 1]
            nz = np.flatnonzero(u)
            self.signs.append(1.0 if not nz.size or u[nz[0]] > 0 else -1.0)

    def params(self, theta: np.ndarray) -> dict:
        """The plant configuration with θ."""
        return self._inner.params(theta)

    def _moves(self, theta: np.ndarray):
        plants = self._inner.plants(theta)
        half_play = 0.5 * float(self.params(theta)['backlash_rad'])
        for k, (j, i0, i1, q0, _w) in enumerate(self.segs):
            yield k, plants[j], q0, self.runs[j].applied_pwm[i0 + 1:i1 + 1], self.q_ref[j][i0 + 1:i1 + 1], half_play

    def profile(self, theta: np.ndarray) -> None:
        """Each move's free travel at θ (:func:`best_gap`)."""
        self.gaps = [best_gap(plant, q0, u, q_ref, hp) for _k, plant, q0, u, q_ref, hp in self._moves(theta)]

    def simulate(self, theta: np.ndarray, _omega0=None) -> list:
        """Re-simulated positions of every move (samples i0+1 … i1)."""
        out = []
        for k, plant, q0, u, q_ref, hp in self._moves(theta):
            out.append(_segment_sse(plant, q0, u, q_ref, _start_offset(self.signs[k], hp, self.gaps[k]))[1])
        self.evaluations += 1
        return out

    def residuals(self, theta: np.ndarray, omega0=None) -> np.ndarray:
        """All moves' r_k = q^sim_k − q̃_k [rad], concatenated."""
        sims = self.simulate(theta, omega0)
        return np.concatenate([s - self.q_ref[j][i0 + 1:i1 + 1] for s, (j, i0, i1, _, _) in zip(sims, self.segs)])


def _problem(recordings: Sequence, base: Mapping, names: Sequence[str], q0_rad: float, rad_per_count: float,
             engine: str):
    """The fitter's shooting problem on the rest-to-rest segments (start velocity 0, not fitted)."""
    from rfpt_sim.fit_plant import FitError, ShootingProblem

    runs = _runs(recordings, q0_rad, rad_per_count)
    prob = ShootingProblem(runs, names, base, 1e6, engine)
    prob.segs = [(j, i0, i1, float(prob.q_ref[j][i0]), 0.0) for j, rec in enumerate(recordings)
                 for i0, i1 in rest_segments(rec.counts, rec.applied_pwm)]
    if len(prob.segs) <= len(names):
        raise FitError(f'{len(prob.segs)} moves from rest recorded: too few to fit {len(names)} parameters')
    prob.n_res = sum(i1 - i0 for _, i0, i1, _, _ in prob.segs)
    return MoveProblem(prob)


def fit_recordings(recordings: Sequence, base: Mapping[str, object], q0_rad: float, rad_per_count: float,
                   names: Sequence[str] = FIT_NAMES, engine: str = 'native', twins: int | None = None) -> dict:
    """Fit ``names`` to the phases' recordings (start values and fixed values from ``base``).

    Simulation-error least squares (:func:`rfpt_sim.fit_plant.fit_stage`, the fitter of
    ``rfpt-fit-plant``) over the moves from rest (:func:`rest_segments`), in the two stages of
    :data:`DIFF_STEPS`.

    Returns
    -------
    dict
        ``params`` (name -> value), ``plant`` (complete configuration), ``sigma``, ``intervals``
        (name -> (lo, hi), 95 %), ``rms_error_rad``, ``rms_error_initial_rad``, ``segments``,
        ``evaluations``.
    """
    from rfpt_sim.fit_plant import bounds_for, fit_stage

    base = PLANT_PARAMS.validate(dict(base))
    names = [n for n in names if n != 'backlash_rad' or base['output_inertia_kg_m2'] > 0.0]
    prob = _problem(recordings, base, names, q0_rad, rad_per_count, engine)
    theta = theta_start = np.array([float(base[n]) for n in names])
    box = [bounds_for(n, float(base[n]), None) for n in names]
    lo, hi = np.array([b[0] for b in box]), np.array([b[1] for b in box])
    scale = np.where(theta > 0, np.abs(theta), (hi - lo) / 10.0)
    w0 = np.zeros(len(prob.segs))
    rms0 = None
    for stage, step in enumerate(DIFF_STEPS):
        prob.profile(theta)
        theta, _w, info = fit_stage(prob, theta, w0, lo, hi, scale, False, 40 * len(names), step, None, stage,
                                     0, 0.0, tol=1e-8)
        rms0 = info['rms_start_rad'] if rms0 is None else rms0
    prob.profile(theta)
    res = {'params': {n: float(v) for n, v in zip(names, theta)}, 'plant': prob.params(theta),
           'rms_error_rad': float(np.sqrt(np.mean(np.square(prob.residuals(theta, w0))))),
           'rms_error_initial_rad': rms0, 'segments': len(prob.segs), 'evaluations': prob.evaluations,
           '_trace': {'problem': prob, 'theta': theta, 'omega0': w0}}
    sigma = intervals(res)
    res['sigma'] = sigma
    res['intervals'] = {n: (res['params'][n] - Z95 * s, res['params'][n] + Z95 * s) for n, s in sigma.items()}
    twins = TWINS if twins is None else int(twins)
    if twins:
        res['twins'] = twin_spread(recordings, res['plant'], names, theta_start, (lo, hi, scale),
                                   (q0_rad, rad_per_count), engine, twins)
        res['intervals'] = twin_intervals(res['params'], res['intervals'], res['twins'])
    return res


#: Two-sided 97.5 % quantiles of Student's t by degrees of freedom.
T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262}


def twin_recordings(recordings: Sequence, plant: Mapping, offset_frac: float, engine: str) -> list:
    """The recordings replayed on a simulated twin of the fitted plant: the same applied PWM, one tick
    after the other, from the output sitting ``offset_frac`` × β off the centre of the play."""
    from rfpt_sim.native import make_plant
    from rfpt_tools.bringup_bench import Recording

    twin = make_plant(dict(plant), engine)
    twin.q_out_rad = twin.q_rad - offset_frac * 0.5 * float(plant['backlash_rad'])
    out = []
    for rec in recordings:
        new = Recording(rec.name, rec.dt_s)
        for u in rec.applied_pwm:
            twin.step(u)
            new.add(twin.encoder_counts(), twin.applied_pwm)
        twin.step(0.0)
        out.append(new)
    return out


def twin_spread(recordings: Sequence, plant: Mapping, names: Sequence[str], theta: np.ndarray, box: tuple,
                encoder: tuple, engine: str, twins: int) -> np.ndarray:
    """Parametric bootstrap: the fitted plant θ̂ as a simulated twin of the bench, driven by the same
    PWM (:func:`twin_recordings`, the output started at a different place in the play each time), and
    fitted again as the bench was, from the same start values ``theta`` (every stage of
    :data:`DIFF_STEPS`). Returns the twins' estimates θ̂*_b, one row each: what the fit makes of a
    plant it knows, near the bench's."""
    from rfpt_sim.fit_plant import fit_stage

    lo, hi, scale = box
    q0_rad, rad_per_count = encoder
    ests = []
    for b in range(twins):
        frac = -0.8 + 1.6 * b / max(twins - 1, 1)
        prob = _problem(twin_recordings(recordings, plant, frac, engine), plant, names, q0_rad, rad_per_count, engine)
        th = np.array(theta, dtype=float)
        for stage, step in enumerate(DIFF_STEPS):
            prob.profile(th)
            th, _w, _info = fit_stage(prob, th, np.zeros(len(prob.segs)), lo, hi, scale, False, 40 * len(names),
                                      step, None, stage, 0, 0.0, tol=1e-8)
        ests.append(th)
    return np.array(ests)


def twin_intervals(params: Mapping[str, float], stat: Mapping[str, tuple], ests: np.ndarray) -> dict:
    """95 % intervals widened by what the twins show (:func:`twin_spread`).

    With the twins' deviations :math:`d_b = \\hat\\theta^*_b - \\hat\\theta`, their mean (the fit's bias
    at θ̂) :math:`\\bar d` and spread :math:`s_d`, the interval holds both θ̂ and the bias-corrected
    θ̂ − d̄, each ± the half-width of the prediction interval of one more twin (and at least the
    statistical half-width ``stat``):

    .. math:: [\\min(\\hat\\theta, \\hat\\theta - \\bar d) - w,\\ \\max(\\hat\\theta, \\hat\\theta - \\bar d) + w],
              \\qquad w = \\max\\big(t_{0.975,B-1}\\, s_d \\sqrt{1 + 1/B},\\ w_{stat}\\big)
    """
    out = {}
    n_b = ests.shape[0]
    for i, (name, v) in enumerate(params.items()):
        d = ests[:, i] - v
        mean = float(np.mean(d))
        sd = float(np.std(d, ddof=1)) if n_b > 1 else abs(mean)
        lo_s, hi_s = stat[name]
        w = max(T975.get(n_b - 1, 2.0) * sd * math.sqrt(1.0 + 1.0 / n_b), 0.5 * (hi_s - lo_s))
        c0, c1 = min(v, v - mean), max(v, v - mean)
        out[name] = (c0 - w, c1 + w)
    return out


def _jacobian(prob, theta: np.ndarray, w0: np.ndarray) -> tuple:
    """Residuals and the parameter Jacobian (central differences)."""
    r0 = prob.residuals(theta, w0)
    jac = np.empty((r0.size, theta.size))
    for i, v in enumerate(theta):
        h = CI_STEP * (abs(v) if v != 0.0 else 1e-3)
        up, dn = theta.copy(), theta.copy()
        up[i] += h
        dn[i] = max(v - h, 0.0) if v >= 0.0 else v - h
        jac[:, i] = (prob.residuals(up, w0) - prob.residuals(dn, w0)) / (up[i] - dn[i])
    return r0, jac


def intervals(res: Mapping) -> dict:
    """Standard deviation of each fitted parameter (module docstring), ``name -> sigma``."""
    tr = res['_trace']
    prob, theta, w0 = tr['problem'], np.asarray(tr['theta'], dtype=float), np.asarray(tr['omega0'], dtype=float)
    r0, jac = _jacobian(prob, theta, w0)
    p = theta.size
    hess, meat, row = np.zeros((p, p)), np.zeros((p, p)), 0
    for _j, i0, i1, _q0, _w in prob.segs:
        rows = slice(row, row + i1 - i0)
        row += i1 - i0
        a, r = jac[rows], r0[rows]
        hess += a.T @ a
        g = a.T @ r
        meat += np.outer(g, g)
    n_seg = len(prob.segs)
    h_inv = np.linalg.pinv(hess)
    cov = h_inv @ meat @ h_inv * (n_seg / max(n_seg - p, 1))
    return {n: float(math.sqrt(max(cov[i, i], 0.0))) for i, n in enumerate(prob.names)}


def summary_rows(res: Mapping) -> list:
    """One row per fitted parameter: name, value, interval, the default it replaced, unit."""
    rows = []
    for n, v in res['params'].items():
        lo, hi = res['intervals'][n]
        spec = PLANT_PARAMS[n]
        rows.append({'parameter': n, 'value': v, 'interval': [lo, hi], 'default': spec.default, 'unit': spec.unit})
    return rows


def format_table(rows: Sequence[Mapping]) -> str:
    """The summary table as text."""
    head = f"{'parameter':<32} {'value':>11} {'95 % interval':>25} {'default':>9}  unit"
    lines = [head, '-' * len(head)]
    for r in rows:
        lo, hi = r['interval']
        lines.append(f"{r['parameter']:<32} {r['value']:>11.5g} {f'[{lo:.4g}, {hi:.4g}]':>25} "
                     f"{r['default']:>9.4g}  {r['unit']}")
    return '\n'.join(lines)
