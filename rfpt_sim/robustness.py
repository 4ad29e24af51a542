"""The robustness campaign: one controller configuration over a seeded box of plausible plants.

A lab's motor, gearbox, spring and supply differ from the calibrated plant; a parameter at twice
its value is an ordinary difference between two benches. The campaign samples plants from a box
around the base plant (:data:`BOX`: every physical parameter between 0.5× and 2.5× its value, the
backlash from 0, the supply 0.8–1.25×): the nominal plant, each parameter alone at both ends of
its range (single-parameter extremes), and a Latin-hypercube sample of combinations. Each plant
runs with the spring off and on, for s = 1 and s = 3 (:func:`campaign_jobs`), as the offline
experiment (:func:`rfpt_sim.experiment.run_experiment`) in parallel processes.

Each run is classified (:func:`classify`): a **runaway** is a run with e_max above
:data:`RUNAWAY_E_MAX_RAD` or the PWM at its limit on more than :data:`RUNAWAY_SATURATION_SHARE` of
the scored window, without a safe stop. A run whose PWM sat at its limit with the encoder still
(:func:`find_stall`) is checked against the plant's own torque balance
(:meth:`rfpt_sim.plant.GearMotorPlant.breakaway_margin_nm`): if the motor's stall torque at full
PWM is below the break-away torque at that state, the plant is **beyond the motor** (no command
can move it); otherwise the controller lost a plant it could have moved.

The supervisor's fields of a run (``safe_stop``, ``degrades``, ``saturation_share``) are read when
the result carries them (:func:`supervision_of`); a run without them had no supervisor (no stops,
no degrades; the saturation share is computed from the run's series). Plain Python and numpy, no
rclpy; ``rfpt-robustness`` (:mod:`rfpt_tools.robustness`) is the command line.
"""
from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from rfpt_controller.trajectory import CosineTrajectory
from rfpt_sim.experiment import ExperimentConfig, parallel_map, result_json, run_experiment
from rfpt_sim.params import PLANT_PARAMS
from rfpt_sim.plant import GearMotorPlant

#: The box: plant parameter → (lowest factor, highest factor, scale) around the base plant's value.
#: 'log': factors drawn uniformly in log(factor) (a scale parameter: ×0.5 is as far as ×2);
#: 'lin': uniformly in the factor (the backlash, from none). Not in the box: the numerics
#: (``substeps``, ``stick_velocity_rad_s``), the board (``pwm_max``, ``pwm_integer``, the encoder),
#: the timing (``command_latency_*``: docs/TIMING.md), the start and the spring's geometry (lever,
#: mount, rest length and zero: its stiffness scales its torque). A parameter whose base value is
#: 0 (``cogging_torque_nm``; ``spring_friction_nm`` on the calibrated plant) has no box around it
#: (:func:`box_for`).
BOX = {
    'supply_voltage_v': (0.8, 1.25, 'log'),
    'resistance_ohm': (0.5, 2.5, 'log'),
    'back_emf_v_s_per_rad': (0.5, 2.5, 'log'),
    'torque_constant_nm_per_a': (0.5, 2.5, 'log'),
    'inertia_kg_m2': (0.5, 2.5, 'log'),
    'viscous_friction_nm_s_per_rad': (0.5, 2.5, 'log'),
    'coulomb_friction_nm': (0.5, 2.5, 'log'),
    'static_friction_nm': (0.5, 2.5, 'log'),
    'load_friction_coefficient': (0.5, 2.5, 'log'),
    'load_static_friction_coefficient': (0.5, 2.5, 'log'),
    'stribeck_velocity_rad_s': (0.5, 2.5, 'log'),
    'dead_zone_pwm': (0.5, 2.5, 'log'),
    'backlash_rad': (0.0, 2.5, 'lin'),
    'gear_stiffness_nm_per_rad': (0.5, 2.5, 'log'),
    'gear_damping_nm_s_per_rad': (0.5, 2.5, 'log'),
    'output_inertia_kg_m2': (0.5, 2.5, 'log'),
    'output_friction_nm': (0.5, 2.5, 'log'),
    'spring_stiffness_n_per_m': (0.5, 2.5, 'log'),
    'coupling_inertia_kg_m2': (0.5, 2.5, 'log'),
    'spring_friction_nm': (0.5, 2.5, 'log'),
}
#: Largest torque constant per back-EMF constant a drawn plant keeps (both output-referred, so
#: k_t/k_e is the gear efficiency, 0.60 on the calibrated plant): a draw above it is clipped to it.
MAX_GEAR_EFFICIENCY = 0.95

#: Runaway: e_max above this [rad] without a safe stop ...
RUNAWAY_E_MAX_RAD = 0.2
#: ... or the PWM at its limit on more than this share of the scored window.
RUNAWAY_SATURATION_SHARE = 0.2
#: A command within this of the limit is at its limit (the PWM is applied as an integer).
AT_LIMIT_MARGIN_PWM = 0.5
#: Stall in a run's series: the PWM at its limit (one sign) and the encoder within
#: :data:`STALL_MOTION_RAD` for at least this long [s].
STALL_TIME_S = 0.5
#: Encoder motion that still counts as standing still [rad] (3 counts of 8384 per revolution).
STALL_MOTION_RAD = 3 * 2.0 * math.pi / 8384
#: A safe stop of any class is checked against the torque balance at its state when the shaft stood
#: still (within :data:`STALL_MOTION_RAD`) for this long before it [s]: a supervisor may stop a
#: stalled shaft for its growing error before its own stall detector speaks.
STOP_STILL_S = 0.1
#: "Tracks": e_max within this many times the nominal plant's e_max (same s and spring).
TRACK_FACTOR = 3.0
#: The paper's protocol for a 40 s run: deformation from 1.5 s, multi-stepping from 12.5 s.
PROTOCOL_SECONDS = 40.0


# ---------------------------------------------------------------------------------- sampling
@dataclass(frozen=True)
class PlantSample:
    """One plant of the campaign: factors on the base plant's values.

    Attributes
    ----------
    index : int
        Position in the sample (0: the nominal plant).
    kind : str
        ``'nominal'``, ``'extreme'`` (one parameter at one end of its range) or ``'lhs'``.
    factors : dict
        Box parameter → factor on its base value (every box parameter, 1.0 where unchanged).
    """

    index: int
    kind: str
    factors: dict

    def changed(self) -> dict:
        """The factors that differ from 1 (what makes this plant other than the base)."""
        return {k: v for k, v in self.factors.items() if v != 1.0}

    def label(self) -> str:
        """``'#12 lhs'``, ``'#3 spring_stiffness_n_per_m x2.5'``."""
        if self.kind == 'extreme':
            (name, f), = self.changed().items() or (('-', 1.0),)
            return f'#{self.index} {name} x{f:g}'
        return f'#{self.index} {self.kind}'


def box_for(base_plant: Mapping[str, Any], names: Sequence[str] | None = None) -> dict:
    """The part of :data:`BOX` (or of ``names`` in it) that has a box around ``base_plant``: value ≠ 0."""
    return {n: BOX[n] for n in (names or BOX) if base_plant[n] != 0.0}


def box_factor(u: float, low: float, high: float, scale: str) -> float:
    """Map u ∈ [0, 1] onto [low, high]: log-uniform (``'log'``) or uniform (``'lin'``).

    .. math:: f = f_{lo} (f_{hi}/f_{lo})^u \\quad\\text{or}\\quad f = f_{lo} + (f_{hi} - f_{lo})\\,u
    """
    if scale == 'log':
        return low * (high / low) ** u
    return low + (high - low) * u


def latin_hypercube(n: int, dims: int, rng: np.random.Generator) -> np.ndarray:
    """n points in [0, 1)^dims, one in each of the n strata of every dimension.

    .. math:: u_{ij} = \\frac{\\pi_j(i) + v_{ij}}{n},\\qquad v_{ij} \\sim U[0, 1)

    with an independent random permutation π_j of 0..n-1 per dimension.
    """
    u = np.empty((n, dims))
    for j in range(dims):
        u[:, j] = (rng.permutation(n) + rng.random(n)) / n
    return u


def sample_plants(n_lhs: int, seed: int, box: Mapping[str, tuple] = BOX, extremes: bool = True) -> list[PlantSample]:
    """The campaign's plants: the nominal one, the single-parameter extremes, ``n_lhs`` LHS draws.

    Parameters
    ----------
    n_lhs : int
        Latin-hypercube draws of all ``box`` parameters at once (seeded by ``seed``).
    box : mapping
        Parameter → (low factor, high factor, scale), by default :data:`BOX`.
    extremes : bool
        Include each parameter alone at its low and its high end (2 per parameter).
    """
    names = list(box)
    ones = dict.fromkeys(names, 1.0)
    plants = [PlantSample(0, 'nominal', dict(ones))]
    if extremes:
        for name in names:
            low, high, _ = box[name]
            for f in (low, high):
                plants.append(PlantSample(len(plants), 'extreme', dict(ones, **{name: f})))
    if n_lhs > 0:
        u = latin_hypercube(n_lhs, len(names), np.random.default_rng(seed))
        for row in u:
            factors = {name: float(box_factor(float(x), *box[name])) for name, x in zip(names, row)}
            plants.append(PlantSample(len(plants), 'lhs', factors))
    return plants


def plant_values(base: Mapping[str, Any], sample: PlantSample, spring: bool) -> dict:
    """The validated plant parameters of ``sample`` on ``base``, spring on or off.

    Two constraints of a physical plant hold after the draw: the static friction is at least the
    Coulomb friction (raised to it), and k_t/k_e at most :data:`MAX_GEAR_EFFICIENCY` (k_t lowered).
    """
    p = dict(base)
    for name, f in sample.factors.items():
        p[name] = base[name] * f
    p['static_friction_nm'] = max(p['static_friction_nm'], p['coulomb_friction_nm'])
    p['torque_constant_nm_per_a'] = min(p['torque_constant_nm_per_a'],
                                        MAX_GEAR_EFFICIENCY * p['back_emf_v_s_per_rad'])
    p['spring_enabled'] = spring
    return PLANT_PARAMS.validate(p)


def protocol_controller(ctrl: Mapping[str, Any], seconds: float, overrides: Mapping[str, Any]) -> dict:
    """The controller parameters of a campaign run of ``seconds``.

    A run shorter than the paper's 40 s keeps the paper's protocol in proportion: deformation and
    multi-stepping start at 1.5/40 and 12.5/40 of the run (unless set explicitly, ``overrides``),
    and the scoring window is its last 15/40 (:func:`rfpt_controller.indices.default_window`).
    """
    c = dict(ctrl)
    if seconds < PROTOCOL_SECONDS:
        scale = seconds / PROTOCOL_SECONDS
        for name in ('deformation_start_step', 'multistep_start_step'):
            if name not in overrides:
                c[name] = int(round(ctrl[name] * scale))
    return c


# ---------------------------------------------------------------------------------- one run
def supervision_of(result: Mapping[str, Any]) -> tuple:
    """``(safe_stop, degrades, supervised)`` of a run result, tolerant of absent fields.

    ``safe_stop`` is None or ``{'reason', 't_s'}``; ``degrades`` a list of ``{'t_s', 'reason',
    'action'}``; ``supervised`` says whether the result carried the fields at all.
    """
    supervised = 'safe_stop' in result or 'degrades' in result
    stop = result.get('safe_stop') or None
    if stop is not None:
        stop = {'reason': str(stop.get('reason', 'unknown')), 't_s': _float(stop.get('t_s', stop.get('time_s')))}
    degrades = [{'t_s': _float(d.get('t_s', d.get('time_s'))), 'reason': str(d.get('reason', '')),
                 'action': str(d.get('action', ''))} for d in (result.get('degrades') or [])]
    return stop, degrades, supervised


def _float(v) -> float | None:
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def saturation_share(series: Mapping[str, np.ndarray], window: Sequence[float], pwm_limit: float) -> float:
    """Share of the scored window's steps with the command at its limit, |u| ≥ u_lim − 0.5."""
    t, u = series['t_s'], series['command_pwm']
    inside = (t >= window[0] - 1e-9) & (t < window[1] - 1e-9)
    n = int(inside.sum())
    return float((np.abs(u[inside]) >= pwm_limit - AT_LIMIT_MARGIN_PWM).sum() / n) if n else 0.0


def find_stall(series: Mapping[str, np.ndarray], pwm_limit: float, dt_s: float,
               stall_time_s: float = STALL_TIME_S, motion_rad: float = STALL_MOTION_RAD) -> dict | None:
    """The first stall of a run: PWM at its limit with one sign, the encoder still, for ``stall_time_s``.

    Returns
    -------
    dict or None
        ``t_s`` (when the stall had lasted ``stall_time_s``), ``direction`` (the PWM's sign),
        ``q_rad`` (the true motor-side position then) and ``q_meas_rad``.
    """
    u, q = series['command_pwm'], series['q_meas_rad']
    n_min = max(int(round(stall_time_s / dt_s)), 1)
    lim = pwm_limit - AT_LIMIT_MARGIN_PWM
    sign = np.where(u >= lim, 1, np.where(u <= -lim, -1, 0))
    # runs of one saturated sign: [start, end)
    edges = np.flatnonzero(np.diff(np.concatenate(([0], sign, [0]))) != 0)
    for a, b in zip(edges[:-1], edges[1:]):
        if sign[a] == 0 or b - a < n_min:
            continue
        win = np.lib.stride_tricks.sliding_window_view(q[a:b], n_min)
        still = np.flatnonzero(win.max(axis=1) - win.min(axis=1) <= motion_rad)
        if still.size:
            k = a + int(still[0]) + n_min - 1
            return {'t_s': float(series['t_s'][k]), 'direction': int(sign[a]),
                    'q_rad': float(series['q_true_rad'][k]), 'q_meas_rad': float(q[k])}
    return None


def stall_at(series: Mapping[str, np.ndarray], t_s: float | None, still_s: float = STOP_STILL_S,
             motion_rad: float = STALL_MOTION_RAD) -> dict | None:
    """The state at a supervisor's safe stop at ``t_s``, if the shaft stood still before it.

    None unless the encoder stayed within ``motion_rad`` over the ``still_s`` before the stop and
    the last command before it was not 0; else the position then and the command's sign (the way
    the controller was pushing), as :func:`find_stall` gives them.
    """
    if t_s is None:
        return None
    t, u, q = series['t_s'], series['command_pwm'], series['q_meas_rad']
    k = min(int(np.searchsorted(t, t_s - 1e-9)), len(t) - 1)
    before = u[max(k - 1, 0)]
    k0 = max(int(np.searchsorted(t, t_s - still_s - 1e-9)), 0)
    if before == 0.0 or k0 >= k or q[k0:k + 1].max() - q[k0:k + 1].min() > motion_rad:
        return None
    return {'t_s': float(t[k]), 'direction': 1 if before > 0 else -1, 'q_rad': float(series['q_true_rad'][k]),
            'q_meas_rad': float(q[k])}


def stall_margin_nm(plant: Mapping[str, Any], stall: Mapping[str, Any]) -> float:
    """The plant's break-away margin at full PWM at a stall's state (≤ 0: beyond the motor)."""
    probe = GearMotorPlant(plant)
    probe.rest_at(stall['q_rad'], stall['direction'])
    return probe.breakaway_margin_nm(stall['direction'])


def voltage_headroom(plant: Mapping[str, Any], ctrl: Mapping[str, Any], points: int = 2000) -> float:
    r"""Supply voltage over the largest voltage the nominal trajectory demands of the plant.

    .. math:: h = \frac{V_s}{\max_t |V(q^N, \dot q^N, \ddot q^N)|}

    over one period of eq 34 (:meth:`rfpt_sim.plant.GearMotorPlant.voltage_demand_v`); h < 1: no
    command makes this motor follow the trajectory exactly everywhere.
    """
    probe = GearMotorPlant(plant)
    traj = CosineTrajectory(ctrl['trajectory_amplitude_rad'], ctrl['trajectory_frequency_hz'])
    period = 2.0 * math.pi / traj.omega_rad_s
    peak = max(abs(probe.voltage_demand_v(*traj.sample(period * i / points))) for i in range(points))
    return plant['supply_voltage_v'] / peak if peak > 0.0 else math.inf


def follower_lag_rad(plant: Mapping[str, Any], ctrl: Mapping[str, Any], dt_s: float = 1e-3) -> float:
    r"""Largest lag behind eq 34 of an ideal follower limited only by the motor's full-voltage speed [rad].

    The follower moves at the speed that closes its lag in one step, clipped to
    :meth:`rfpt_sim.plant.GearMotorPlant.full_voltage_speed_rad_s` at its position; no inertia, no
    static friction, no dead zone, no backlash (only inertia carried out of a faster stretch could
    beat it), so a controller on the real plant lags at least about as much. Its
    largest lag over the second period (the first settles it):

    .. math:: \dot q_f = \mathrm{clip}\left(\dot q^N + \frac{q^N - q_f}{\delta t},\ \pm\omega_{max}(q_f)\right)
    """
    probe = GearMotorPlant(plant)
    traj = CosineTrajectory(ctrl['trajectory_amplitude_rad'], ctrl['trajectory_frequency_hz'])
    period = 2.0 * math.pi / traj.omega_rad_s
    n = int(round(period / dt_s))
    q, lag = traj.sample(0.0)[0], 0.0
    for k in range(2 * n):
        q_n, qd_n, _ = traj.sample(k * dt_s)
        want = qd_n + (q_n - q) / dt_s
        w_max = probe.full_voltage_speed_rad_s(q, 1 if want > 0.0 else -1)
        if k >= n:
            lag = max(lag, abs(q_n - q))
        q += (want if abs(want) <= w_max else math.copysign(w_max, want)) * dt_s
    return lag


def classify(result: Mapping[str, Any], cfg: ExperimentConfig) -> dict:
    """The campaign's verdict on one run (with its series).

    Returns
    -------
    dict
        ``e_max``, ``mu_e``, ``sigma_e``, ``saturation_share``, ``safe_stop``, ``degrades``,
        ``stall`` (None or :func:`find_stall` plus ``margin_nm``), ``headroom``
        (:func:`voltage_headroom`), ``follower_lag_rad`` (:func:`follower_lag_rad`, for a lost run
        with headroom < 1, else None), ``beyond_motor`` (None, or why a lost run's plant is beyond
        the motor: ``'stall'``, a stall the torque balance confirms, or ``'demand'``, even an ideal
        follower at full voltage lags more than the runaway bound), ``runaway`` and ``outcome``:
        ``'tracks'``, ``'degraded'`` (tracked with degrades), ``'safe_stop'`` or ``'runaway'``.
    """
    stop, degrades, supervised = supervision_of(result)
    series = result['series']
    window = result.get('window_s') or cfg.scoring_window()
    lim = cfg.controller['pwm_limit']
    share = result.get('saturation_share')
    share = float(share) if share is not None else saturation_share(series, window, lim)
    stall = find_stall(series, lim, cfg.controller['dt_s'])
    if stall is None and stop is not None:
        stall = stall_at(series, stop['t_s'])
    if stall is not None:
        stall['margin_nm'] = stall_margin_nm(cfg.plant, stall)
    e_max = float(result['e_max'])
    lost = not math.isfinite(e_max) or e_max > RUNAWAY_E_MAX_RAD or share > RUNAWAY_SATURATION_SHARE
    runaway = lost and stop is None
    outcome = 'safe_stop' if stop else ('runaway' if runaway else ('degraded' if degrades else 'tracks'))
    headroom = voltage_headroom(cfg.plant, cfg.controller)
    beyond = lag = None
    if runaway or stop is not None:
        if stall is not None and stall['margin_nm'] <= 0.0:
            beyond = 'stall'
        elif headroom < 1.0:
            lag = follower_lag_rad(cfg.plant, cfg.controller)
            beyond = 'demand' if lag > RUNAWAY_E_MAX_RAD else None
    return {'e_max': e_max, 'mu_e': float(result['mu_e']), 'sigma_e': float(result['sigma_e']),
            'saturation_share': share, 'safe_stop': stop, 'degrades': degrades, 'supervised': supervised,
            'stall': stall, 'headroom': headroom, 'follower_lag_rad': lag, 'beyond_motor': beyond,
            'runaway': runaway, 'outcome': outcome}


@dataclass(frozen=True)
class CampaignJob:
    """One run of the campaign (picklable for the worker processes)."""

    plant: PlantSample
    spring: bool
    steps: int
    cfg: ExperimentConfig
    start: int = 0   # member of the plant's family of starts (rfpt_sim.family.family_configs)


def run_job(job: CampaignJob) -> dict:
    """Run and classify one job; a failure comes back as data (``error``), the campaign goes on."""
    row = {'plant': job.plant.index, 'kind': job.plant.kind, 'spring': job.spring, 'steps': job.steps,
           'start': job.start}
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        res = run_experiment(job.cfg, keep_series=True)
        row.update(classify(res, job.cfg))
        row['supervisor'] = result_json(res).get('supervisor')
    except Exception as exc:  # noqa: BLE001 - reported per run
        row['error'] = f'{type(exc).__name__}: {exc}'
    row['wall_s'] = time.perf_counter() - t0
    row['cpu_s'] = time.process_time() - c0
    return row


def campaign_jobs(base: ExperimentConfig, plants: Sequence[PlantSample], springs: Sequence[bool] = (False, True),
                  steps: Sequence[int] = (1, 3), starts: int = 1) -> list[CampaignJob]:
    """Every plant × spring × s × start as a job on ``base``'s controller configuration and run length.

    ``starts`` > 1: each plant × spring × s runs as a family of starts 1e-9 rad apart
    (:func:`rfpt_sim.family.family_configs`); :func:`pairs_of` judges s = 3 against s = 1 on the
    family's median, every run counts for runaways and stops.
    """
    from rfpt_sim.family import family_configs

    ctrl = protocol_controller(base.controller, base.seconds, base.controller_overrides)
    jobs = []
    for sample in plants:
        for spring in springs:
            plant = plant_values(base.plant, sample, spring)
            for s in steps:
                cfg = ExperimentConfig(controller=dict(ctrl, steps=s), plant=copy.deepcopy(plant),
                                       seconds=base.seconds, window=base.window, engine=base.engine)
                members = family_configs(cfg, size=starts) if starts > 1 else [cfg]
                jobs += [CampaignJob(sample, spring, s, member, i) for i, member in enumerate(members)]
    return jobs


def run_campaign(jobs: Sequence[CampaignJob], processes: int | None = None,
                 on_done: Callable[[int, int], None] | None = None) -> list[dict]:
    """Run every job in parallel processes (:func:`rfpt_sim.experiment.parallel_map`), in job order."""
    return parallel_map(run_job, list(jobs), processes, on_done=on_done)


# ---------------------------------------------------------------------------------- summary
def _quantiles(values: Sequence[float]) -> dict:
    """p50, p95 and max of ``values`` (None each when empty)."""
    if not values:
        return {'p50': None, 'p95': None, 'max': None}
    v = np.sort(np.asarray(values, dtype=float))
    return {'p50': float(np.quantile(v, 0.5)), 'p95': float(np.quantile(v, 0.95)), 'max': float(v[-1])}


@dataclass
class Pair:
    """The s = 1 and s = 3 runs of one plant with the spring off or on."""

    plant: PlantSample
    spring: bool
    s1: dict
    s3: dict

    def kept_by_s1(self) -> bool:
        """s = 1 ran without a stop, an error or a runaway."""
        return 'error' not in self.s1 and self.s1['outcome'] in ('tracks', 'degraded')

    def ratio(self, index: str) -> float | None:
        """s = 3's index over s = 1's, where both ran without a stop (None otherwise)."""
        if not self.kept_by_s1() or 'error' in self.s3 or self.s3['safe_stop']:
            return None
        return self.s3[index] / self.s1[index] if self.s1[index] > 0 else math.inf


#: Outcomes from best to worst: a family of starts has its worst member's.
OUTCOME_ORDER = ('tracks', 'degraded', 'safe_stop', 'runaway')


def merge_starts(rows: Sequence[dict]) -> dict:
    """One plant × spring × s over its family of starts: the medians of ``e_max``, ``mu_e`` and
    ``sigma_e``, the worst member's ``outcome`` (:data:`OUTCOME_ORDER`), the first stop, any runaway,
    the first member's error; a single run as it is."""
    if len(rows) == 1:
        return rows[0]
    errors = [r for r in rows if 'error' in r]
    if errors:
        return dict(errors[0])
    worst = max(rows, key=lambda r: OUTCOME_ORDER.index(r['outcome']))
    merged = dict(worst, starts=len(rows))
    for index in ('e_max', 'mu_e', 'sigma_e'):
        merged[index] = float(np.median([r[index] for r in rows]))
    merged['safe_stop'] = next((r['safe_stop'] for r in rows if r['safe_stop']), None)
    merged['runaway'] = any(r['runaway'] for r in rows)
    return merged


def pairs_of(plants: Sequence[PlantSample], rows: Sequence[dict]) -> list[Pair]:
    """Group the runs into :class:`Pair` s (plant × spring), each side merged over its starts
    (:func:`merge_starts`)."""
    grouped: dict = {}
    for r in rows:
        grouped.setdefault((r['plant'], r['spring'], r['steps']), []).append(r)
    by = {key: merge_starts(members) for key, members in grouped.items()}
    out = []
    for p in plants:
        for spring in (False, True):
            s1, s3 = by.get((p.index, spring, 1)), by.get((p.index, spring, 3))
            if s1 is not None and s3 is not None:
                out.append(Pair(p, spring, s1, s3))
    return out


def _nominal_e_max(pairs: Sequence[Pair]) -> dict:
    """(spring, s) → e_max of the nominal plant (plant 0), where it ran."""
    out = {}
    for p in pairs:
        if p.plant.kind == 'nominal':
            for s, run in ((1, p.s1), (3, p.s3)):
                if 'error' not in run:
                    out[(p.spring, s)] = run['e_max']
    return out


def _tracked_share(pairs: Sequence[Pair], nominal: Mapping, steps: int) -> float | None:
    """Share of plant × spring pairs that s = ``steps`` tracks within :data:`TRACK_FACTOR` × nominal e_max."""
    ok = n = 0
    for p in pairs:
        ref = nominal.get((p.spring, steps))
        if ref is None:
            continue
        run = p.s1 if steps == 1 else p.s3
        n += 1
        ok += ('error' not in run and run['outcome'] in ('tracks', 'degraded') and run['e_max'] <= TRACK_FACTOR * ref)
    return ok / n if n else None


def _counts(rows: Sequence[dict]) -> dict:
    """Runaways (beyond the motor / lost by the controller), safe stops by class, degrades."""
    good = [r for r in rows if 'error' not in r]
    run_away = [r for r in good if r['runaway']]
    stops = [r for r in good if r['safe_stop']]
    by_class: dict = {}
    for r in stops:
        by_class[r['safe_stop']['reason']] = by_class.get(r['safe_stop']['reason'], 0) + 1
    by_reason: dict = {}
    for r in good:
        for d in r['degrades']:
            by_reason[d['reason']] = by_reason.get(d['reason'], 0) + 1
    return {
        'runaways': len(run_away),
        'runaways_beyond_motor': _by_why(run_away),
        'runaways_controller': sum(not r['beyond_motor'] for r in run_away),
        'safe_stops': {'total': len(stops), 'by_class': dict(sorted(by_class.items())),
                       'beyond_motor': _by_why(stops)},
        'degrades': {'runs': sum(bool(r['degrades']) for r in good), 'events': sum(by_reason.values()),
                     'by_reason': dict(sorted(by_reason.items()))},
        'supervised': any(r['supervised'] for r in good),
        'errors': len(rows) - len(good),
    }


def _by_why(rows: Sequence[dict]) -> dict:
    """How many of ``rows`` are beyond the motor: in all, by a confirmed stall, by the voltage demand."""
    return {'total': sum(bool(r['beyond_motor']) for r in rows),
            'stall': sum(r['beyond_motor'] == 'stall' for r in rows),
            'demand': sum(r['beyond_motor'] == 'demand' for r in rows)}


def _s3_against_s1(pairs: Sequence[Pair]) -> dict:
    """Where s = 1 keeps the plant: how often s = 3 does without a stop, and within 1.1× its e_max."""
    kept = [p for p in pairs if p.kept_by_s1()]
    ratios = [p.ratio('e_max') for p in kept]
    no_stop = [r for r in ratios if r is not None]
    lost = [p for p in kept if 'error' not in p.s3 and (p.s3['runaway'] or p.s3['safe_stop'])]
    return {
        's1_kept': len(kept),
        's3_lost_where_s1_kept': {'total': len(lost), 'beyond_motor': sum(bool(p.s3['beyond_motor']) for p in lost)},
        's3_no_stop_share': len(no_stop) / len(kept) if kept else None,
        's3_within_1p1_share': sum(r <= 1.1 for r in no_stop) / len(kept) if kept else None,
        's3_over_1p5': sum(r > 1.5 for r in no_stop),
        's3_over_s1_e_max': _quantiles(no_stop),
        's3_over_s1_mu_e': _quantiles([r for r in (p.ratio('mu_e') for p in kept) if r is not None]),
    }


def _worst(plants: Sequence[PlantSample], rows: Sequence[dict], pairs: Sequence[Pair], top: int) -> tuple:
    """The worst runs (runaways the controller lost first, then stops, then e_max; the worst start of
    each plant × spring × s) and s3/s1 ratios."""
    by_index = {p.index: p for p in plants}

    def badness(r):
        return (r['runaway'] and not r['beyond_motor'], r['runaway'], bool(r['safe_stop']), r['e_max'])

    good = sorted((r for r in rows if 'error' not in r), key=badness, reverse=True)
    seen, firsts = set(), []
    for r in good:   # one run per plant x spring x s: its worst start
        key = (r['plant'], r['spring'], r['steps'])
        if key not in seen:
            seen.add(key)
            firsts.append(r)
    runs = [dict(_run_brief(r), plant=by_index[r['plant']].label(), params=by_index[r['plant']].changed())
            for r in firsts[:top]]
    ratio_pairs = sorted((p for p in pairs if p.ratio('e_max') is not None), key=lambda p: p.ratio('e_max'),
                         reverse=True)
    ratios = [{'plant': p.plant.label(), 'spring': p.spring, 's3_over_s1_e_max': p.ratio('e_max'),
               'e_max_s1': p.s1['e_max'], 'e_max_s3': p.s3['e_max'], 'outcome_s3': p.s3['outcome'],
               'params': p.plant.changed()} for p in ratio_pairs[:top]]
    return runs, ratios


def _run_brief(r: Mapping[str, Any]) -> dict:
    stall = r['stall']
    return {'spring': r['spring'], 'steps': r['steps'], 'start': r.get('start', 0), 'outcome': r['outcome'],
            'e_max': r['e_max'],
            'mu_e': r['mu_e'], 'saturation_share': r['saturation_share'],
            'safe_stop': r['safe_stop']['reason'] if r['safe_stop'] else None, 'degrades': len(r['degrades']),
            'beyond_motor': r['beyond_motor'], 'headroom': r['headroom'], 'follower_lag_rad': r['follower_lag_rad'],
            'stall_t_s': stall['t_s'] if stall else None, 'stall_margin_nm': stall['margin_nm'] if stall else None}


def summarize(plants: Sequence[PlantSample], rows: Sequence[dict], top: int = 5) -> dict:
    """The campaign's verdict: the JSON of ``rfpt-robustness`` (without its run settings).

    Keys: ``plants``, ``runs``, ``runaways`` (with ``runaways_beyond_motor`` and
    ``runaways_controller``), ``safe_stops``, ``degrades``, ``s3_over_s1_e_max`` and
    ``s3_over_s1_mu_e`` (p50, p95, max over the plant × spring pairs where s = 1 ran without a
    stop and s = 3 without a stop), ``s1_kept``, ``s3_no_stop_share``, ``s3_within_1p1_share``,
    ``s3_over_1p5``, ``tracked_within_3x`` (share of plant × spring pairs each s tracks within 3×
    its nominal e_max), ``nominal_e_max``, ``worst`` (runs) and ``worst_ratios`` (pairs).
    """
    pairs = pairs_of(plants, rows)
    nominal = _nominal_e_max(pairs)
    worst, worst_ratios = _worst(plants, rows, pairs, top)
    out = {'plants': len(plants), 'runs': len(rows), **_counts(rows), **_s3_against_s1(pairs),
           'tracked_within_3x': {f's{s}': _tracked_share(pairs, nominal, s) for s in (1, 3)},
           'nominal_e_max': {f"spring_{'on' if sp else 'off'}_s{s}": v for (sp, s), v in sorted(nominal.items())},
           'worst': worst, 'worst_ratios': worst_ratios}
    return out


def _pct(v: float | None) -> str:
    return '-' if v is None else f'{100.0 * v:.1f} %'


def _q(d: Mapping[str, Any]) -> str:
    return ' / '.join('-' if d[k] is None else f'{d[k]:.2f}' for k in ('p50', 'p95', 'max'))


def format_summary(summary: Mapping[str, Any]) -> str:
    """The campaign's table as text."""
    s = summary
    stops = s['safe_stops']
    by_class = ', '.join(f'{k} {v}' for k, v in stops['by_class'].items()) or 'none'
    deg = s['degrades']
    lines = [
        f"robustness campaign: {s['plants']} plants x "
        f"{'spring off/on' if s['runs'] >= 4 * s['plants'] else 'one spring setting'} x s = 1, 3 = {s['runs']} runs"
        + (f" ({s['errors']} failed)" if s['errors'] else '')
        + ('' if s['supervised'] else '; no supervisor in this controller (no stops, no degrades)'),
        f"  runaways                      {s['runaways']}  (beyond the motor: {_why(s['runaways_beyond_motor'])}; "
        f"lost by the controller: {s['runaways_controller']})",
        f"  safe stops                    {stops['total']}  ({by_class}; beyond the motor: {_why(stops['beyond_motor'])})",
        f"  degrades                      {deg['events']} in {deg['runs']} runs"
        + (f" ({', '.join(f'{k} {v}' for k, v in deg['by_reason'].items())})" if deg['by_reason'] else ''),
        f"  s = 1 keeps the plant         {s['s1_kept']} plant x spring pairs; there s = 3 runs without a stop "
        f"{_pct(s['s3_no_stop_share'])}, within 1.1x s = 1's e_max {_pct(s['s3_within_1p1_share'])}, "
        f"above 1.5x {s['s3_over_1p5']}; s = 3 lost {s['s3_lost_where_s1_kept']['total']} of them "
        f"({s['s3_lost_where_s1_kept']['beyond_motor']} stalled or short of voltage: driven into it)",
        f"  s3/s1 e_max p50/p95/max       {_q(s['s3_over_s1_e_max'])}",
        f"  s3/s1 mu_e  p50/p95/max       {_q(s['s3_over_s1_mu_e'])}",
        f"  tracked within 3x nominal     s = 3 {_pct(s['tracked_within_3x']['s3'])}, "
        f"s = 1 {_pct(s['tracked_within_3x']['s1'])} of the plant x spring pairs",
        '  worst runs:']
    for w in s['worst']:
        lines.append(f"    {w['plant']:<42} spring {'on ' if w['spring'] else 'off'} s={w['steps']} {w['outcome']:<9} "
                     f"e_max {w['e_max']:.4g} rad, sat {100 * w['saturation_share']:.1f} %"
                     + (f", stall margin {w['stall_margin_nm']:+.2f} N*m" if w['stall_margin_nm'] is not None else '')
                     + (f" (beyond the motor: {w['beyond_motor']})" if w['beyond_motor'] else '')
                     + f"  {format_factors(w['params'])}")
    lines.append('  largest s3/s1 e_max:')
    for w in s['worst_ratios']:
        lines.append(f"    {w['plant']:<42} spring {'on ' if w['spring'] else 'off'} x{w['s3_over_s1_e_max']:.2f} "
                     f"({w['e_max_s1'] * 1e3:.2f} -> {w['e_max_s3'] * 1e3:.2f} mrad)  {format_factors(w['params'])}")
    return '\n'.join(lines)


def _why(d: Mapping[str, int]) -> str:
    return f"{d['total']} = {d['stall']} stalled + {d['demand']} short of voltage"


def format_factors(params: Mapping[str, float], most: int = 6) -> str:
    """The ``most`` factors farthest from 1 (in log), ``name x2.31``."""
    far = sorted(params.items(), key=lambda kv: -abs(math.log(kv[1])) if kv[1] > 0 else -math.inf)
    text = ' '.join(f'{k} x{v:.2f}' for k, v in far[:most])
    return text + (f' (+{len(far) - most} more)' if len(far) > most else '')
