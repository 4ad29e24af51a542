"""Offline run of the paper's experiment: controller core + plant in one loop, no ROS.

``rfpt-experiment`` runs the protocol of section 4 (40 s at 1 kHz, deformation from step 1500,
multi-stepping from step 12500, indices over 25-40 s). The ROS closed loop (``rfpt-run``) uses the
same core and plant classes and, in lockstep mode, produces the same indices.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

import numpy as np

from rfpt_common.native import DEFAULT_ENGINE, ENGINES, NativeLibraryError, check_engine, require_engine
from rfpt_controller.native import make_controller
from rfpt_controller.indices import default_window, paper_summary, parse_window, tracking_indices
from rfpt_common.cliutil import closest_name, interruptible, output_path_problem
from rfpt_controller.params import CONTROLLER_NODE_PARAMS, CONTROLLER_PARAMS, divergence_warnings
from rfpt_controller.supervisor import AT_LIMIT_MARGIN_PWM, exit_code, supervision_fields
from rfpt_common.paramspec import ParamError, load_ros_params_yaml

from rfpt_sim.params import PLANT_PARAMS, SIM_NODE_PARAMS

#: Run length limits [s]: shorter has no scoring window worth the name (10 steps at 1 kHz), longer
#: than an hour is a typo (memory for the series grows with it).
MIN_SECONDS = 0.01
MAX_SECONDS = 3600.0
from rfpt_sim.native import make_plant, run_closed_loop as run_native_loop
from rfpt_sim.plant import GearMotorPlant

#: Columns of the time series written by ``--out`` (units in the names).
SERIES_COLUMNS = ('t_s', 'q_N_rad', 'q_meas_rad', 'q_true_rad', 'e_rad', 'qd_N_rad_s', 'qd_S_rad_s',
                  'omega_true_rad_s', 'qdd_N_rad_s2', 'qdd_S_rad_s2', 'qdd_des_rad_s2', 'qdd_def',
                  'command_pwm', 'applied_pwm', 'iterations')


@dataclass
class ExperimentConfig:
    """Everything a run depends on (validated parameter dicts, duration, scoring window)."""

    controller: dict = field(default_factory=CONTROLLER_PARAMS.defaults)
    plant: dict = field(default_factory=PLANT_PARAMS.defaults)
    seconds: float = 40.0
    window: tuple | None = None
    #: controller values given explicitly (params files, ``--set``, ``--steps``): the table applies
    #: them on top of the paper's configuration as well as on top of the project defaults
    controller_overrides: dict = field(default_factory=dict)
    #: 'native' (the compiled core) or 'python' (the reference classes): rfpt_common.native.ENGINES
    engine: str = DEFAULT_ENGINE

    def scoring_window(self) -> tuple[float, float]:
        """The explicit window, or the paper's default for the duration."""
        return self.window if self.window is not None else default_window(self.seconds)


def run_experiment(cfg: ExperimentConfig, keep_series: bool = True) -> dict:
    """Run the closed loop offline for ``cfg.seconds`` and score it.

    The loop is the one of docs/DESIGN.md §4: at step k the controller receives the encoder position and
    the PWM applied during the last interval, and its command is held by the plant for the next
    interval. ``cfg.engine`` picks the controller and plant: ``'native'`` (the compiled core, the whole
    loop in C: :func:`rfpt_sim.native.run_closed_loop`) or ``'python'`` (the reference classes, the
    loop below); both give the same digits and run the same supervisor (the native core calls it
    through its block hook; test/test_native_equivalence.py).

    Returns
    -------
    dict
        ``e_max``, ``mu_e``, ``sigma_e`` [rad], ``window_s``, ``steps_run``, ``wall_s``; the
        supervisor's ``safe_stop`` (None or the event), ``degrades`` (list of events),
        ``saturation_share`` (share of the scored steps with |PWM| at its limit), ``supervisor``
        (how close the run came to each threshold, :meth:`~rfpt_controller.supervisor.Supervisor.stats`)
        and, after a safe stop, ``plant_at_stop`` (:func:`plant_state`); the time series
        (``series``: dict of arrays, see :data:`SERIES_COLUMNS`) when ``keep_series``.

    Raises
    ------
    ParamError
        Periods that differ, a run too short, an unknown engine, or a parameter combination the
        native engine does not implement.
    rfpt_common.native.NativeLibraryError
        The native engine without its library.
    """
    ctrl = make_controller(cfg.controller, cfg.engine)
    plant = make_plant(cfg.plant, cfg.engine)
    dt = cfg.controller['dt_s']
    if abs(cfg.plant['dt_s'] - dt) > 1e-15:
        raise ParamError('dt_s', f"controller ({dt}) and plant ({cfg.plant['dt_s']}) periods differ")
    n = int(round(cfg.seconds / dt))
    if n < 1:
        raise ParamError('seconds', f"run too short: {cfg.seconds} s")
    # time from integer nanosecond stamps, exactly as the ROS nodes compute it from header stamps
    dt_ns = int(round(dt * 1e9))
    t_arr = (np.arange(n, dtype=np.int64) * dt_ns) * 1e-9
    window = cfg.scoring_window()
    # the scored steps k0 <= k < k1 (t = k dt in [t0, t1)), and how many of them the PWM is at its limit
    k0, k1 = int(math.ceil(window[0] / dt - 1e-9)), int(math.ceil(window[1] / dt - 1e-9))
    sat_level = cfg.controller['pwm_limit'] - AT_LIMIT_MARGIN_PWM
    sup = ctrl.supervisor
    t0 = time.perf_counter()
    if cfg.engine == 'native':
        # the plant at the stop, read inside the step that latches it (before its command is applied)
        stop_box = []
        ctrl.on_safe_stop = lambda ev: stop_box.append(plant_state(plant, ev))
        want = tuple(SERIES_COLUMNS) if keep_series else ('command_pwm',)
        try:
            e_arr, cols = run_native_loop(ctrl, plant, n, dt_ns, want)
        finally:
            ctrl.on_safe_stop = None
        u = cols['command_pwm'][k0:min(k1, n)]
        n_sat = int(np.count_nonzero((u >= sat_level) | (u <= -sat_level)))
        stop_state = stop_box[0] if stop_box else None
        if not keep_series:
            cols = None
    else:
        e_arr, cols, n_sat, stop_state = _python_loop(ctrl, plant, n, dt_ns, keep_series, (k0, k1), sat_level)
    wall = time.perf_counter() - t0
    out = tracking_indices(t_arr, e_arr, window)
    out.update({'window_s': list(window), 'steps_run': n, 'wall_s': wall,
                'realtime_factor': cfg.seconds / wall if wall > 0 else math.inf,
                'steps': cfg.controller['steps'], 'spring': cfg.plant['spring_enabled'],
                'rls_guard_resets': ctrl.rls.guard_resets, 'engine': cfg.engine})
    out.update(supervision_fields(sup.events, n_sat / max(min(k1, n) - k0, 1)))
    out['supervisor'] = sup.stats()
    if stop_state is not None:
        out['plant_at_stop'] = stop_state
    if cols is not None:
        out['series'] = cols
    return out


def _python_loop(ctrl, plant, n: int, dt_ns: int, keep_series: bool, scored: tuple, sat_level: float):
    """The offline loop with the reference classes, step by step in Python (what the C loop does).

    Returns the errors, the series (or None), the scored steps with the PWM at its limit and the
    plant's state at a safe stop (or None).
    """
    e_arr = np.empty(n)
    cols = {c: np.empty(n) for c in SERIES_COLUMNS} if keep_series else None
    step_ctrl, step_plant = ctrl.step, plant.step
    measure = plant.measured_position_rad
    edge_velocity = plant.edge_velocity_rad_s
    est = ctrl.estimator
    k0, k1 = scored
    n_sat = 0
    sup = ctrl.supervisor
    stop_state = None
    e_list = [0.0] * n
    for k in range(n):
        t = (k * dt_ns) * 1e-9
        q_meas = measure()
        applied = plant.applied_pwm
        q_true, w_true = plant.q_rad, plant.omega_rad_s
        pwm = step_ctrl(t, q_meas, applied, edge_velocity())
        if k0 <= k < k1 and (pwm >= sat_level or pwm <= -sat_level):
            n_sat += 1
        if stop_state is None and sup.stopped:
            stop_state = plant_state(plant, sup.safe_stop_event())
        step_plant(pwm)
        e_list[k] = ctrl.q_n - q_meas
        if cols is not None:
            row = (t, ctrl.q_n, q_meas, q_true, ctrl.q_n - q_meas, ctrl.qd_n, est.qd_rad_s, w_true,
                   ctrl.qdd_n, est.qdd_rad_s2, ctrl.qdd_des, ctrl.d_prev, pwm, applied, ctrl.iterations)
            for c, v in zip(SERIES_COLUMNS, row):
                cols[c][k] = v
    e_arr[:] = e_list
    return e_arr, cols, n_sat, stop_state


def plant_state(plant: GearMotorPlant, stop) -> dict:
    """The plant at a safe stop: positions, speed and the torque balance of the stop's direction.

    ``breakaway_margin_nm`` (:meth:`GearMotorPlant.breakaway_margin_nm`) ≤ 0 confirms a stall
    physically: full PWM in the saturated direction cannot move the shaft from there.
    """
    sign = int(stop.detail.get('pwm_sign', 0)) if stop is not None else 0
    return {'q_rad': plant.q_rad, 'q_out_rad': plant.q_out_rad, 'omega_rad_s': plant.omega_rad_s,
            'pwm_sign': sign, 'load_torque_nm': plant.static_load_torque_nm(),
            'breakaway_margin_nm': plant.breakaway_margin_nm(sign) if sign else None}


# ---------------------------------------------------------------------------- command line
def add_experiment_arguments(ap: argparse.ArgumentParser) -> None:
    """Options shared by ``rfpt-experiment`` and ``rfpt-run``."""
    ap.add_argument('--steps', type=int, metavar='S', help='iterations per control cycle s (default 3)')
    g = ap.add_mutually_exclusive_group()
    g.add_argument('--spring', dest='spring', action='store_true', default=None, help='spring attached')
    g.add_argument('--no-spring', dest='spring', action='store_false', help='no spring (default)')
    ap.add_argument('--seconds', type=float, default=40.0, metavar='T', help='run length (default 40)')
    ap.add_argument('--window', metavar='T0:T1',
                    help='scoring window in s (default 25:40; shorter runs: their last 15/40)')
    ap.add_argument('--params-file', metavar='FILE', action='append', default=[],
                    help="ROS 2 parameter YAML ('controller' and 'sim' sections); repeatable")
    ap.add_argument('--set', metavar='NAME=VALUE', action='append', default=[],
                    help='any controller or plant parameter; repeatable (see docs/PARAMETERS.md)')
    ap.add_argument('--json', action='store_true', help='print one JSON object')


def add_engine_argument(ap: argparse.ArgumentParser) -> None:
    """``--engine native|python`` of the offline commands (rfpt-experiment, rfpt-sweep, rfpt-fit-plant,
    the ablation and variant tables) and of ``rfpt-run`` (the controller and simulator nodes)."""
    ap.add_argument('--engine', choices=ENGINES, default=DEFAULT_ENGINE,
                    help="controller and plant step: 'native' (the compiled core, default) or 'python' "
                         "(the reference implementation); same digits")


def config_from_args(ns: argparse.Namespace) -> ExperimentConfig:
    """Build a validated :class:`ExperimentConfig` from parsed options.

    Precedence: defaults < ``--params-file`` (in order) < ``--set`` < ``--steps``/``--spring``.

    Raises
    ------
    ParamError
        Unknown parameter or bad value (the message names it and its valid range).
    """
    ctrl_over: dict = {}
    plant_over: dict = {}
    for path in ns.params_file:
        values = load_ros_params_yaml(path, ['controller', 'sim', 'rfpt_controller', 'rfpt_sim'])
        # node wiring (timeouts, joint name, mode, ...) is valid in the file but not used offline;
        # anything else is a misspelling and refused, as with --set
        route_overrides(values, ctrl_over, plant_over, source=path, ignore_unknown=False,
               also_known=CONTROLLER_NODE_PARAMS.names() + SIM_NODE_PARAMS.names())
    sets = {}
    for item in ns.set:
        if '=' not in item:
            raise ParamError(item, 'expected NAME=VALUE')
        name, value = item.split('=', 1)
        sets[name.strip()] = value
    route_overrides(sets, ctrl_over, plant_over, source='--set', ignore_unknown=False)
    if ns.steps is not None:
        ctrl_over['steps'] = ns.steps
    if ns.spring is not None:
        plant_over['spring_enabled'] = ns.spring
    if not (math.isfinite(ns.seconds) and MIN_SECONDS <= ns.seconds <= MAX_SECONDS):
        raise ParamError('seconds', f"must be in [{MIN_SECONDS:g}, {MAX_SECONDS:g}] s, got {ns.seconds}")
    window = None
    if ns.window:
        try:
            window = parse_window(ns.window)
        except ValueError as exc:
            raise ParamError('window', str(exc)) from None
        if window[1] > ns.seconds + 1e-9:
            raise ParamError('window', f"ends at {window[1]} s, after the run ({ns.seconds} s)")
    cfg = ExperimentConfig(controller=CONTROLLER_PARAMS.validate(ctrl_over),
                           plant=PLANT_PARAMS.validate(plant_over), seconds=ns.seconds, window=window,
                           controller_overrides=ctrl_over, engine=check_engine(getattr(ns, 'engine', DEFAULT_ENGINE)))
    for text in divergence_warnings(cfg.controller):
        print(f'warning: {text}', file=sys.stderr)
    return cfg


def route_overrides(values: Mapping[str, Any], ctrl: dict, plant: dict, source: str, ignore_unknown: bool,
                    also_known: Iterable[str] = ()) -> None:
    """Coerce each ``name: value`` into ``ctrl`` (a controller parameter) or ``plant`` (a plant one).

    Raises ParamError naming ``source`` and the closest known name for an unknown name, unless
    ``ignore_unknown`` (or the name is in ``also_known``).
    """
    for name, value in values.items():
        known = name in also_known
        if name in CONTROLLER_PARAMS:
            ctrl[name] = CONTROLLER_PARAMS[name].coerce(value)
            known = True
        if name in PLANT_PARAMS:
            plant[name] = PLANT_PARAMS[name].coerce(value)
            known = True
        if not known and not ignore_unknown:
            hint = closest_name(str(name), CONTROLLER_PARAMS.names() + PLANT_PARAMS.names() + list(also_known))
            raise ParamError(name, f"unknown parameter ({source}){hint}; see docs/PARAMETERS.md")


def result_json(res: Mapping[str, Any]) -> dict:
    """The JSON-able part of a result (no time series)."""
    return {k: v for k, v in res.items() if k != 'series'}


def write_series(path: str, series: Mapping[str, np.ndarray]) -> None:
    """Write the time series as ``.npz`` or ``.csv`` (by extension)."""
    if path.endswith('.npz'):
        np.savez_compressed(path, **series)
        return
    cols = list(series)
    data = np.column_stack([series[c] for c in cols])
    np.savetxt(path, data, delimiter=',', header=','.join(cols), comments='', fmt='%.9g')


def _table_job(args: tuple) -> dict:
    label, ctrl, cfg, spring, steps = args
    c = ExperimentConfig(controller=dict(ctrl, steps=steps),
                         plant=dict(cfg.plant, spring_enabled=spring), seconds=cfg.seconds, window=cfg.window,
                         engine=cfg.engine)
    return dict(result_json(run_experiment(c, keep_series=False)), config=label)


def table_configurations(cfg: ExperimentConfig) -> list[tuple[str, dict]]:
    """The controller configurations of the table: the paper's as published, and the project's.

    Explicit overrides (``--set``, params files) apply to both.
    """
    over = {k: v for k, v in cfg.controller_overrides.items() if k != 'steps'}
    paper = CONTROLLER_PARAMS.validate(over, base=CONTROLLER_PARAMS.paper_values())
    return [('paper', paper), ('project', dict(cfg.controller))]


def ignore_sigint() -> None:
    """Pool workers leave Ctrl-C to the parent (which ends the pool): one line, not a traceback each."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def parallel_map(fn, jobs: list, processes: int | None = None, on_done=None) -> list:
    """``[fn(j) for j in jobs]`` in forked worker processes (one per CPU unless ``processes``).

    ``on_done(done, total)``, if given, is called in this process as each result arrives (in job
    order), e.g. for a progress bar.
    """
    procs = processes or min(len(jobs), os.cpu_count() or 1)
    if procs <= 1:
        out = []
        for j in jobs:
            out.append(fn(j))
            if on_done is not None:
                on_done(len(out), len(jobs))
        return out
    import contextlib
    import multiprocessing as mp
    import signal

    with contextlib.ExitStack() as stack:
        # Ctrl-C held off while the pool forks and until its exit (terminate) is registered: a
        # KeyboardInterrupt inside Pool() left workers waiting for tasks, and the interpreter's exit
        # joined them for ever (seen once on a loaded host)
        held = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            pool = stack.enter_context(mp.get_context('fork').Pool(procs, initializer=ignore_sigint))
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)
        if on_done is None:
            return pool.map(fn, jobs)
        out = []
        for res in pool.imap(fn, jobs, chunksize=1):
            out.append(res)
            on_done(len(out), len(jobs))
        return out


def run_table(cfg: ExperimentConfig, processes: int | None = None) -> list[dict]:
    """s ∈ {1, 3} × spring off/on for the paper's and the project's configuration, in parallel."""
    jobs = [(label, ctrl, cfg, spring, steps) for label, ctrl in table_configurations(cfg)
            for spring in (False, True) for steps in (1, 3)]
    return parallel_map(_table_job, jobs, processes)


def format_table(rows: list[dict]) -> str:
    """Table-1-style text: simulated indices beside the paper's (mean [min-max] of five runs)."""
    head = (f"{'config':<9}{'spring':<8}{'s':>3}  {'e_max':>9} {'mu_e':>9} {'sigma_e':>9}   "
            f"{'paper e_max (mean [min-max])':<32}{'paper mu_e':>11}{'paper sigma_e':>14}  supervisor")
    lines = ['Table 1 (rad), indices over the scoring window; simulation vs. the paper\'s hardware runs',
             "config 'paper': config/paper.yaml (the method as published); 'project': the defaults",
             head, '-' * len(head)]
    for r in rows:
        p = paper_summary(r['spring'], r['steps'])
        paper = (f"{p['e_max']['mean']:.5f} [{p['e_max']['min']:.5f}-{p['e_max']['max']:.5f}]"
                 if p else '-')
        pm = f"{p['mu_e']['mean']:.5f}" if p else '-'
        ps = f"{p['sigma_e']['mean']:.5f}" if p else '-'
        lines.append(f"{r.get('config', ''):<9}{'on' if r['spring'] else 'off':<8}{r['steps']:>3}  "
                     f"{r['e_max']:>9.5f} {r['mu_e']:>9.5f} {r['sigma_e']:>9.5f}   {paper:<32}{pm:>11}{ps:>14}  "
                     f"{supervision_word(r)}")
    by = {(r.get('config', ''), r['spring'], r['steps']): r for r in rows}
    for label in dict.fromkeys(r.get('config', '') for r in rows):
        for spring in (False, True):
            if (label, spring, 1) in by and (label, spring, 3) in by:
                a, b = by[(label, spring, 3)], by[(label, spring, 1)]
                lines.append(f"{label}, spring {'on' if spring else 'off'}: e_max(s=3)/e_max(s=1) = "
                             f"{a['e_max'] / b['e_max']:.3f}, mu_e(s=3)/mu_e(s=1) = {a['mu_e'] / b['mu_e']:.3f}")
    return '\n'.join(lines)


@interruptible('rfpt-experiment')
def main(args=None) -> int:
    """Entry point of ``rfpt-experiment``."""
    ap = argparse.ArgumentParser(prog='rfpt-experiment', description=__doc__.splitlines()[0])
    add_experiment_arguments(ap)
    add_engine_argument(ap)
    ap.add_argument('--out', metavar='FILE', help='write the time series (.csv or .npz)')
    ap.add_argument('--overwrite', action='store_true', help='replace an existing --out file')
    ap.add_argument('--table', action='store_true',
                    help='run s in {1,3} x spring off/on and print a Table-1-style table')
    ns = ap.parse_args(args)
    try:
        cfg = config_from_args(ns)
        require_engine(cfg.engine)
    except (ParamError, NativeLibraryError) as exc:
        print(f"rfpt-experiment: error: {exc}", file=sys.stderr)
        return 2
    problem = output_path_problem(ns.out, ns.overwrite) if ns.out else ''
    if problem:
        print(f"rfpt-experiment: error: {problem}", file=sys.stderr)
        return 2
    if ns.table:
        rows = run_table(cfg)
        if ns.json:
            print(json.dumps({'rows': rows}))
        else:
            print(format_table(rows))
        return max(exit_code(r) for r in rows)
    res = run_experiment(cfg, keep_series=bool(ns.out))
    if ns.out:
        try:
            write_series(ns.out, res['series'])
        except OSError as exc:
            print(f"rfpt-experiment: error: cannot write {ns.out}: {exc.strerror}", file=sys.stderr)
            return 2
    if ns.json:
        print(json.dumps(result_json(res)))
    else:
        w = res['window_s']
        print(f"s={res['steps']} spring={'on' if res['spring'] else 'off'} window {w[0]:g}-{w[1]:g} s: "
              f"e_max={res['e_max']:.5f} rad  mu_e={res['mu_e']:.5f} rad  sigma_e={res['sigma_e']:.5f} rad"
              f"  ({res['steps_run']} steps in {res['wall_s']:.2f} s, {res['realtime_factor']:.0f}x real time)")
        for line in supervision_lines(res):
            print(line)
    return exit_code(res)


def supervision_word(res: Mapping[str, Any]) -> str:
    """``'ok'``, ``'2 degrades'`` or ``'safe stop: stall at 20.31 s'`` (the table's last column)."""
    stop = res.get('safe_stop')
    if stop:
        return f"safe stop: {stop['reason']} at {stop['t_s']:.2f} s"
    n = len(res.get('degrades') or ())
    return f"{n} degrade{'s' if n > 1 else ''}" if n else 'ok'


def supervision_lines(res: Mapping[str, Any]) -> list[str]:
    """The human lines of a run's supervision: each degrade, the safe stop, the saturation share."""
    lines = [f"  {d['message']}" for d in res.get('degrades') or ()]
    if res.get('safe_stop'):
        lines.append(f"  {res['safe_stop']['message']}")
    if lines or (res.get('saturation_share') or 0.0) > 0.0:
        lines.append(f"  PWM at its limit on {100 * (res.get('saturation_share') or 0.0):.1f} % of the scored window")
    return lines


if __name__ == '__main__':
    raise SystemExit(main())
