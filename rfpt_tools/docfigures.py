"""The measured figures of README and docs/, generated: one command rewrites them, a check finds stale ones.

A figure is a block in a Markdown file between two comments::

    <!-- figure NAME: `python -m rfpt_tools.docfigures --write NAME` regenerates it -->
    ...the rendered table...
    <!-- /figure NAME {"data": ...} -->

A new figure is placed by writing the two comments with ``{"data":null}`` and running ``--write``.
The closing comment holds the measurement as JSON, so the block can be checked without measuring
again: :func:`check` fails when the text between the comments is not what the data renders to (a
hand-edited number), and, for a **deterministic** figure (an offline simulation: the same code gives
the same digits on every machine, ``test/test_no_blas.py``), when one witness run of it, re-run now,
differs from the stored value (the code changed and the figure was not regenerated). A **timing**
figure is measured on a shared machine and carries its noise band and the load it was measured at;
it is checked for integrity only. ``scripts/regen-figures.sh`` rewrites them all.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from rfpt_common.cliutil import error_exit, interruptible

ROOT = Path(__file__).resolve().parents[1]
_BLOCK = re.compile(r'<!-- figure (?P<name>[a-z0-9-]+): [^\n]*-->\n(?P<body>.*?)<!-- /figure (?P=name) (?P<data>\{.*?\}) -->',
                    re.S)


@dataclass(frozen=True)
class Figure:
    """One generated figure.

    Attributes
    ----------
    name : str
        Block name (``[a-z0-9-]+``).
    produce : callable
        ``produce() -> data`` (JSON-able): the measurement.
    render : callable
        ``render(data) -> str``: the Markdown between the comments (ends with a newline).
    witness : callable or None
        ``witness(data) -> str``: '' if a cheap re-run of part of the figure still gives the stored
        digits, else why not (deterministic figures); None for timing figures.
    """

    name: str
    produce: Callable[[], object]
    render: Callable[[object], str]
    witness: Callable[[object], str] | None = None


# ------------------------------------------------------------------------------ offline Table 1
def _table_configs() -> list:
    """``(config label, spring, steps, ExperimentConfig)`` of every row of Table 1."""
    from rfpt_controller.params import CONTROLLER_PARAMS
    from rfpt_sim.experiment import ExperimentConfig

    out = []
    for label, base in (('paper', CONTROLLER_PARAMS.paper_values()), ('project', CONTROLLER_PARAMS.defaults())):
        for spring in (False, True):
            for steps in (1, 3):
                cfg = ExperimentConfig(controller=CONTROLLER_PARAMS.validate({'steps': steps}, base=base))
                cfg.plant['spring_enabled'] = spring
                out.append((label, spring, steps, cfg))
    return out


def _table_rows() -> list:
    """Table 1 offline: each configuration × spring × s as a family of five starts (indices in rad)."""
    from rfpt_controller.indices import paper_summary
    from rfpt_sim.family import run_family

    rows = []
    for label, spring, steps, cfg in _table_configs():
        fam = run_family(cfg)
        rows.append({'config': label, 'spring': spring, 'steps': steps,
                     **{k: fam.values(k) for k in ('e_max', 'mu_e', 'sigma_e')},
                     'paper': paper_summary(spring, steps)})
    return rows


def _median(v: list) -> float:
    """The median of ``v``."""
    import statistics

    return statistics.median(v)


def _render_table(rows: list) -> str:
    """The offline Table 1: family medians (ranges) beside the paper's hardware values, and the s = 3 / s = 1 ratios."""
    lines = ['| config | spring | s | e_max [mrad] | μ_e [mrad] | σ_e [mrad] | paper e_max (mean [min–max]) | paper μ_e |',
             '|---|---|---|---|---|---|---|---|']
    for r in rows:
        cells = [f"{_median(r[k]) * 1e3:.2f} ({min(r[k]) * 1e3:.2f}–{max(r[k]) * 1e3:.2f})"
                 for k in ('e_max', 'mu_e', 'sigma_e')]
        p = r['paper']
        paper = (f"{p['e_max']['mean'] * 1e3:.2f} [{p['e_max']['min'] * 1e3:.2f}–{p['e_max']['max'] * 1e3:.2f}]",
                 f"{p['mu_e']['mean'] * 1e3:.2f}") if p else ('–', '–')
        lines.append(f"| {r['config']} | {'on' if r['spring'] else 'off'} | {r['steps']} | " + ' | '.join(cells)
                     + f' | {paper[0]} | {paper[1]} |')
    ratios = []
    for label in ('paper', 'project'):
        for spring in (False, True):
            s1, s3 = (next(r for r in rows if r['config'] == label and r['spring'] == spring and r['steps'] == s)
                      for s in (1, 3))
            ratios.append(f"{label} spring {'on' if spring else 'off'} ×{_median(s3['e_max']) / _median(s1['e_max']):.2f}")
    lines += ['', 'Ours: median (range) of five 40 s runs whose starts differ by 1e-9 rad, scored over '
              '25–40 s; the paper\'s: its five hardware runs. s = 3 / s = 1 e_max (medians): ' + ', '.join(ratios) + '.', '']
    return '\n'.join(lines)


def _witness_table(rows: list) -> str:
    """Re-run :data:`WITNESS_CELLS` of the table's runs; each must give its stored e_max."""
    from rfpt_sim.family import family_configs, run_scored

    jobs, stored, what = [], [], []
    for (label, spring, steps, cfg), row in zip(_table_configs(), rows):
        for i, member in enumerate(family_configs(cfg)):
            jobs.append(member)
            stored.append(row['e_max'][i])
            what.append(f"{label} spring {'on' if spring else 'off'} s = {steps}, start {i}")
    return _witness_cells(run_scored, jobs, stored, what)


#: Runs a witness re-runs per deterministic figure, spread evenly over it (a 40 s run of the native
#: engine takes about 0.1 s of CPU): a change of the code that moves part of a figure moves one of them.
WITNESS_CELLS = 24


def _spread(n: int, k: int = WITNESS_CELLS) -> list[int]:
    """``k`` indices spread evenly over ``range(n)`` (all of them when ``n <= k``)."""
    if n <= k:
        return list(range(n))
    return sorted({round(i * (n - 1) / (k - 1)) for i in range(k)})


def _witness_cells(runner: Callable, jobs: list, stored: list, what: list) -> str:
    """Re-run a spread of ``jobs`` in parallel: '' if each ``runner(job)['e_max']`` is its stored
    value to the last digit, else which one is not (the first)."""
    from rfpt_sim.experiment import parallel_map

    idx = _spread(len(jobs))
    for i, res in zip(idx, parallel_map(runner, [jobs[i] for i in idx])):
        if float(res['e_max']) != stored[i]:
            return _same(float(res['e_max']), stored[i], what[i])
    return ''


# ------------------------------------------------------------------------------ timing figures
#: Rounds of every timing figure: its noise band is the range over the rounds, measured in the same
#: run, and the load before each round is stored with it.
ROUNDS = 3


def _rounds(measure: Callable[[], dict], n: int = ROUNDS) -> dict:
    """``measure()`` ``n`` times: ``{'rounds': [...], 'load_1min': [...], 'cpus': N}`` (load before each).

    A round whose closed loop failed (``RuntimeError``: a node did not start, the run did not finish
    in its time) is kept as ``{'failed': reason}``: on a machine too loaded for it that is the finding.
    """
    out = {'rounds': [], 'load_1min': [], 'cpus': os.cpu_count()}
    for _ in range(n):
        out['load_1min'].append(round(os.getloadavg()[0], 2))
        try:
            out['rounds'].append(measure())
        except RuntimeError as exc:
            out['rounds'].append({'failed': str(exc)})
    return out


def _get(d, path: str):
    """``d['a']['b']`` for ``'a.b'``; None where a key is missing."""
    for key in path.split('.'):
        if not isinstance(d, dict) or d.get(key) is None:
            return None
        d = d[key]
    return d


def _band(values, fmt: str = '{:.1f}', scale: float = 1.0) -> str:
    """``'median [min–max]'`` of the values (None skipped; one value alone; '–' for none)."""
    v = sorted(x * scale for x in values if x is not None)
    if not v:
        return '–'
    if len(v) == 1:
        return fmt.format(v[0])
    return f'{fmt.format(_median(v))} [{fmt.format(v[0])}–{fmt.format(v[-1])}]'


def _col(rounds: list, path: str) -> list:
    """``_get(r, path)`` of every round."""
    return [_get(r, path) for r in rounds]


def _footer(d: dict, what: str) -> str:
    """The sentence that says how, how often and at what load a timing figure was measured."""
    n = len(d['rounds'])
    failed = [x['failed'] for x in d['rounds'] if 'failed' in x]
    return (f"{what}; {n} round{'s' if n != 1 else ''} at a load of {min(d['load_1min']):.1f}–"
            f"{max(d['load_1min']):.1f} (1-minute average before each round, {d['cpus']} CPUs)"
            + (f"; {len(failed)} of them failed ({failed[0]})" if failed else '')
            + '. Median [min–max] over the rounds: the range is the figure\'s noise band on this machine '
            'at that load.')


def _domain_id() -> int:
    """The ROS domain the figure's runs use: rfpt-run's rule (``ROS_DOMAIN_ID``, else its default)."""
    from rfpt_tools.run_bench import ros_environment

    return int(ros_environment(None)['ROS_DOMAIN_ID'])


def _speed() -> dict:
    """Rounds of ``rfpt-bench --only step --only offline``."""
    from rfpt_tools import bench

    def one() -> dict:
        """One round."""
        out = bench.bench_controller_step()
        out.update(bench.bench_offline())
        return out

    return _rounds(one)


def _same_in(rounds: list, path: str, what: str) -> str:
    """'identical …' if ``path`` is true in every round that has it, 'DIFFERENT …' if false in one."""
    flags = [x for x in _col(rounds, path) if x is not None]
    if not flags:
        return '–'
    return f'{what} identical in every round' if all(flags) else f'{what} DIFFERENT in {flags.count(False)} rounds'


def _render_speed(d: dict) -> str:
    """The controller step and the offline run of both engines beside their peers, median [range] over the rounds."""
    r = d['rounds']

    def b(path, fmt='{:.1f}'):
        return _band(_col(r, path), fmt)

    return '\n'.join([
        '| what | measured | peer in the same run |', '|---|---|---|',
        f"| controller step, native engine (s = 3, project defaults), p50 / p99 | {b('controller_step_us.p50')} / "
        f"{b('controller_step_us.p99')} µs | padasip FilterRLS predict + adapt p50 {b('padasip_step_us.p50')} µs: "
        f"×{b('ratio_controller_vs_padasip', '{:.2f}')} |",
        f"| controller step, Python engine, p50 / p99 | {b('python_controller_step_us.p50')} / "
        f"{b('python_controller_step_us.p99')} µs | the native step: ×{b('ratio_python_vs_native', '{:.1f}')}; "
        f"{_same_in(r, 'engines_same_commands', 'the commands of 20 000 steps')} |",
        f"| our RLS update alone (Python, 11 parameters), p50 | {b('our_rls_update_us.p50')} µs | textbook numpy RLS "
        f"p50 {b('numpy_rls_step_us.p50')} µs |",
        f"| offline 40 s run (spring, s = 3), native engine | {b('offline_rtf', '{:.0f}')}× real time | the plant alone "
        f"{b('plant_only_rtf', '{:.0f}')}× |",
        f"| the same, Python engine | {b('offline_python_rtf', '{:.1f}')}× real time | the plant alone "
        f"{b('plant_only_python_rtf', '{:.0f}')}×; {_same_in(r, 'offline_engines_same_digits', 'the indices of the two engines')} |",
        '', _footer(d, '`rfpt-bench --only step --only offline`'), ''])


def _lockstep() -> dict:
    """Rounds of the 20 s lockstep loop, its offline twin, then one recorded 40 s run."""
    from rfpt_sim.experiment import ExperimentConfig, run_experiment
    from rfpt_tools import bench

    d = _rounds(lambda: bench.bench_lockstep(20.0, _domain_id()))
    cfg = ExperimentConfig(seconds=20.0)
    cfg.plant['spring_enabled'] = True
    d['offline_e_max'] = run_experiment(cfg, keep_series=False)['e_max']
    d['recorded'] = _recorded_run()
    return d


def _recorded_run() -> dict:
    """README command 1's loop: 40 s lockstep, spring, s = 3, every topic recorded; beside the offline run."""
    import tempfile

    from rfpt_sim.experiment import ExperimentConfig, run_experiment
    from rfpt_tools.run import RunOptions, run_closed_loop

    cfg = ExperimentConfig()
    cfg.plant['spring_enabled'] = True
    load = os.getloadavg()[0]
    try:
        with tempfile.TemporaryDirectory() as tmp:   # the time limit is generous: a slow loop is the finding
            res = run_closed_loop(cfg, RunOptions(mode='lockstep', domain_id=_domain_id(), progress=False,
                                                  record=os.path.join(tmp, 'run.mcap'),
                                                  timeout_s=60.0 + 10.0 * cfg.seconds))
    except RuntimeError as exc:
        return {'load_1min': load, 'failed': str(exc)}
    rec = res['recording']
    return {'load_1min': load, 'rtf': res['realtime_factor'], 'loop_wall_s': res['loop_wall_s'],
            'written': rec['written'], 'dropped': rec['dropped'], 'lost': rec['lost'],
            'e_max': res['e_max'], 'offline_e_max': run_experiment(cfg, keep_series=False)['e_max']}


def _render_lockstep(d: dict) -> str:
    """The lockstep loop's speed, its identity with the offline run, and the recorded run."""
    r, rec = d['rounds'], d['recorded']
    same = all(x['lockstep_e_max'] == d['offline_e_max'] for x in r if 'failed' not in x)
    recorded = (f"did not finish: {rec['failed']}" if 'failed' in rec else
                f"{rec['rtf']:.2f}× real time ({rec['loop_wall_s']:.1f} s), {rec['written']} messages written, "
                f"{rec['dropped']} dropped, {rec['lost']} lost; e_max "
                f"{'as offline' if rec['e_max'] == rec['offline_e_max'] else 'DIFFERENT from offline'} "
                f"({rec['e_max'] * 1e3:.2f} mrad)")
    return '\n'.join([
        '| what | measured |', '|---|---|',
        f"| lockstep loop, 20 s simulated (spring, s = 3; controller and simulator processes over DDS), native "
        f"engine | {_band(_col(r, 'lockstep_rtf'), '{:.2f}')}× real time, retries {_band(_col(r, 'lockstep_retries'), '{:.0f}')} |",
        f"| the same, Python engine in both nodes | {_band(_col(r, 'lockstep_python_rtf'), '{:.2f}')}× real time, "
        f"retries {_band(_col(r, 'lockstep_python_retries'), '{:.0f}')}; "
        f"{_same_in(r, 'lockstep_engines_same_digits', 'the indices of the two engines')} |",
        f"| its e_max against `rfpt-experiment --seconds 20 --spring` | "
        f"{'identical to the last digit in every round' if same else 'DIFFERENT'}"
        f"{' that finished' if any('failed' in x for x in r) else ''} ({d['offline_e_max']!r} rad) |",
        f"| 40 s lockstep run with every topic recorded (README command 1's loop) | {recorded} |",
        '', _footer(d, '`rfpt-bench --only lockstep` (the recorded run: once, after the rounds, at load '
                    f"{rec['load_1min']:.1f})"), ''])


def _cold() -> dict:
    """Rounds of ``rfpt-bench --only cold`` with the bare-loop floor."""
    from rfpt_tools import bench

    def one() -> dict:
        """One round."""
        out = bench.bench_cold_step()['cold_step']
        out.update(bench.bench_floor())
        return out

    return _rounds(one)


def _render_cold(d: dict) -> str:
    """The step back to back, after a sleep, after a sleep with the PM QoS request held; the bare loop."""
    r = d['rounds']

    def b(key, q):
        return _band(_col(r, f'{key}.{q}'))

    refused = sorted({x['idle_poll_refused'] for x in r if x.get('idle_poll_refused')})
    held = f"{b('step_after_sleep_idle_poll_us', 'p50')} | {b('step_after_sleep_idle_poll_us', 'p99')}"
    return '\n'.join([
        '| what | p50 [µs] | p99 [µs] |', '|---|---|---|',
        f"| controller step (native engine, s = 3, spring), back to back (peer), before the slept runs | {b('step_hot_us', 'p50')} | "
        f"{b('step_hot_us', 'p99')} |",
        f"| the same, after them | {b('step_hot_again_us', 'p50')} | {b('step_hot_again_us', 'p99')} |",
        f"| **controller step once per 1 ms after a 0.7 ms sleep** | {b('step_after_sleep_us', 'p50')} | "
        f"{b('step_after_sleep_us', 'p99')} |",
        f"| **the same with a PM QoS CPU-latency request of 0 held** | {held} |",
        f"| plant step back to back / after the sleep / after the sleep, held | {b('plant_hot_us', 'p50')} / "
        f"{b('plant_after_sleep_us', 'p50')} / {b('plant_after_sleep_idle_poll_us', 'p50')} | "
        f"{b('plant_hot_us', 'p99')} / {b('plant_after_sleep_us', 'p99')} / {b('plant_after_sleep_idle_poll_us', 'p99')} |",
        f"| bare Python loop on absolute 1 ms deadlines (5 s): wake-up late | {b('bare_loop.wake_late_us', 'p50')} | "
        f"{b('bare_loop.wake_late_us', 'p99')} |",
        '', f"Woken, the step takes ×{_band(_col(r, 'ratio_after_sleep_vs_hot'), '{:.1f}')} the faster back-to-back "
        f"run; with the request held ×{_band(_col(r, 'ratio_after_sleep_idle_poll_vs_hot'), '{:.1f}')}. The bare loop "
        f"had {_band(_col(r, 'bare_loop.miss_ratio'), '{:.2f}', 100)} % of its ticks more than 1 ms late."
        + (f" The request was refused: {'; '.join(refused)}." if refused else ''),
        '', _footer(d, '`rfpt-bench --only cold` and the bare loop of `--only realtime`'), ''])


def _executors() -> dict:
    """Rounds of ``rfpt-bench --only executors``."""
    from rfpt_tools.bench_echo import bench_executors

    return _rounds(lambda: bench_executors(_domain_id()))


def _render_executors(d: dict) -> str:
    """Echo round trip per executor; a flavour that never answered says so."""
    r = d['rounds']
    lines = ['| echo served by | round trip p50 [µs] | p99 [µs] | pings lost of 3000 |', '|---|---|---|---|']
    for key, label in (('single', 'rclpy `SingleThreadedExecutor` (a bare node)'),
                       ('events', 'rclpy `EventsExecutor` (experimental)'),
                       ('direct', 'the loop\'s `DirectSubscription` wait set (`rfpt_common/fast_loop.py`)')):
        if all(p is None for p in _col(r, f'executors_rtt_us.{key}.p50')):
            lines.append(f'| {label} | no answer (given up after 50 pings) in every round | – | – |')
            continue
        lines.append(f"| {label} | {_band(_col(r, f'executors_rtt_us.{key}.p50'), '{:.0f}')} | "
                     f"{_band(_col(r, f'executors_rtt_us.{key}.p99'), '{:.0f}')} | "
                     f"{_band(_col(r, f'executors_rtt_us.{key}.lost'), '{:.0f}')} |")
    return '\n'.join(lines + ['', _footer(d, '`rfpt-bench --only executors` (best effort, depth 1, 3000 pings '
                                           'through an echo process)'), ''])


def _recorder() -> dict:
    """Rounds of ``rfpt-bench --only recorder``."""
    from rfpt_tools.bench_recorder import bench_recorder

    return _rounds(lambda: bench_recorder(_domain_id()))


def _render_recorder(d: dict) -> str:
    """The recorder's throughput and losses."""
    r = d['rounds']
    return '\n'.join([
        '| what | measured |', '|---|---|',
        f"| `rfpt-record` process, 3 topics × 1 kHz for 10 s | {_band(_col(r, 'msgs_per_s'), '{:.0f}')} messages/s "
        f"written; written {_band(_col(r, 'written'), '{:.0f}')} of sent {_band(_col(r, 'sent'), '{:.0f}')}; "
        f"dropped {_band(_col(r, 'drops'), '{:.0f}')}, lost in transport {_band(_col(r, 'lost_in_transport'), '{:.0f}')} |",
        '', _footer(d, '`rfpt-bench --only recorder`'), ''])


#: The realtime layouts of the ``realtime`` figure: key, label, RunOptions fields (all traced).
REALTIME_LAYOUTS = (
    ('sim', 'realtime simulator', {}),
    ('emulator', 'emulated board, controller in the bridge\'s process (default)', {'plant': 'emulator'}),
    ('emulator_no_qos', 'the same without the PM QoS request', {'plant': 'emulator', 'cpu_dma_latency_us': -1}),
    ('emulator_two', 'emulated board, controller in its own process', {'plant': 'emulator',
                                                                        'separate_controller': True}),
)
REALTIME_SECONDS = 20.0


def _realtime_cfg():
    """The ``realtime`` figure's configuration: spring, s = 3, :data:`REALTIME_SECONDS`."""
    from rfpt_sim.experiment import ExperimentConfig

    cfg = ExperimentConfig(seconds=REALTIME_SECONDS)
    cfg.plant['spring_enabled'] = True
    return cfg


def _realtime_row(res: dict) -> dict:
    """What the figure keeps of one traced realtime run."""
    legs = res.get('latency_breakdown_us') or {}
    return {'f': res['command_delay_fraction'], 'e_max': res['e_max'], 'mu_e': res['mu_e'],
            'miss_ratio': res.get('miss_ratio'), 'late_ratio': legs.get('late_ratio'),
            'bridge_p50': res['latency_us']['p50'] if res['plant'] != 'sim' else None,
            'faults': (res.get('link') or {}).get('latched_faults_seen') or '',
            'legs': {k: {'p50': v['p50'], 'p99': v['p99']} for k, v in legs.items() if isinstance(v, dict)}}


def _realtime() -> dict:
    """Traced 20 s realtime runs of every layout, alternating, then the lockstep reference of the same
    configuration: the offline runner, whose indices a lockstep ROS run reproduces to the last digit
    (test/test_nodes.py), without a 20 s DDS run that a loaded host can stretch past its timeout."""
    from rfpt_tools.run import RunOptions, run_closed_loop

    def one() -> dict:
        """One round: every layout once (a run that fails is kept as ``{'failed': reason}``)."""
        out = {}
        for key, _label, kw in REALTIME_LAYOUTS:
            try:
                out[key] = _realtime_row(run_closed_loop(_realtime_cfg(), RunOptions(
                    mode='realtime', domain_id=_domain_id(), progress=False, trace=True, **kw)))
            except RuntimeError as exc:
                out[key] = {'failed': str(exc)}
        return out

    d = _rounds(one)
    from rfpt_sim.experiment import run_experiment

    ls = run_experiment(_realtime_cfg(), keep_series=False)
    d['lockstep'] = {'e_max': ls['e_max'], 'mu_e': ls['mu_e']}
    return d


def _render_realtime(d: dict) -> str:
    """One row per layout (median [range] over the rounds), the lockstep reference and the legs."""
    r, ls = d['rounds'], d['lockstep']
    lines = ['| layout | f̂ | command latency p50 / p99 [µs] | bridge TLM → CMD p50 [µs] | acting after the next '
             'tick | ticks > 1 ms late | e_max [mrad] | e_max / lockstep | μ_e [mrad] | latched faults |',
             '|---|---|---|---|---|---|---|---|---|---|']
    for key, label, _ in REALTIME_LAYOUTS:
        runs = [x[key] for x in r if 'failed' not in x.get(key, {'failed': ''})]
        failed = f'; {len(r) - len(runs)} did not finish' if len(runs) < len(r) else ''

        def b(path, fmt='{:.2f}', scale=1.0):
            return _band([_get(x, path) for x in runs], fmt, scale)

        def pct(path, fmt):
            text = b(path, fmt, 100)
            return text if text == '–' else text + ' %'

        seen = [x['faults'] for x in runs if x['faults'] not in ('', 'none')]
        faults = (f"{'/'.join(sorted(set(seen)))} in {len(seen)} of {len(runs)} runs" if seen else
                  f'none in {len(runs)} runs' if any(x['faults'] for x in runs) else '– (nothing latches)')
        lines.append(f"| {label} | {b('f')} | {b('legs.total.p50', '{:.0f}')} / {b('legs.total.p99', '{:.0f}')} | "
                     f"{b('bridge_p50', '{:.0f}')} | {pct('late_ratio', '{:.1f}')} | {pct('miss_ratio', '{:.2f}')} | "
                     f"{b('e_max', '{:.2f}', 1e3)} | {_band([x['e_max'] / ls['e_max'] for x in runs if x['e_max'] is not None], '{:.2f}')} | "
                     f"{b('mu_e', '{:.3f}', 1e3)} | {faults}{failed} |")
    lines += ['', f"Lockstep reference, same configuration (spring, s = 3, {REALTIME_SECONDS:.0f} s): e_max "
              f"{ls['e_max'] * 1e3:.2f} mrad, μ_e {ls['mu_e'] * 1e3:.3f} mrad.", '',
              _legs_table(r, [k for k, *_ in REALTIME_LAYOUTS[:1]]), _legs_table(r, [k for k, *_ in REALTIME_LAYOUTS[1:]]),
              _footer(d, f"`rfpt-run --mode realtime --spring --steps 3 --seconds {REALTIME_SECONDS:.0f} --trace --json` "
                      '(`--plant emulator`, `--cpu-dma-latency-us -1`, `--separate-controller` for the other layouts), '
                      'the layouts alternating in each round'), '']
    return '\n'.join(lines)


def _legs_table(rounds: list, keys: list) -> str:
    """The latency legs of the layouts ``keys``: p50 / p99 [µs], median over the rounds."""
    legs = []
    for x in rounds:
        for k in keys:
            legs += [leg for leg in x.get(k, {}).get('legs', {}) if leg not in legs]
    legs = [leg for leg in legs if leg != 'total'] + ['total'] * ('total' in legs)   # the sum last
    labels = {k: label for k, label, _ in REALTIME_LAYOUTS}
    lines = ['| leg, p50 / p99 [µs] | ' + ' | '.join(labels[k] for k in keys) + ' |', '|---' * (len(keys) + 1) + '|']
    for leg in legs:
        cells = []
        for k in keys:
            vals = [x.get(k, {}).get('legs', {}).get(leg) for x in rounds]
            vals = [v for v in vals if v]
            cells.append(f"{_median([v['p50'] for v in vals]):.0f} / {_median([v['p99'] for v in vals]):.0f}"
                         if vals else '–')
        lines.append(f"| {'**total**' if leg == 'total' else f'`{leg}`'} | " + ' | '.join(cells) + ' |')
    return '\n'.join(lines) + '\n'


# ------------------------------------------------------------------------------ offline under latency
#: Rows of the ``latency-offline`` figure: label, command_latency_s, command_latency_jitter_s.
LATENCY_ROWS = (('none (lockstep)', 0.0, 0.0), ('0.3 ± 0.1 ms', 3e-4, 1e-4), ('0.6 ms', 6e-4, 0.0),
                ('0.6 ± 0.2 ms', 6e-4, 2e-4), ('1.0 ms', 1e-3, 0.0))
#: Its columns: label, controller parameters over the project defaults.
LATENCY_ROUTES = (('s = 1', {'steps': 1}), ('s = 3 (defaults)', {}),
                  ('s = 3, f̂ not estimated', {'command_delay_estimate': False}),
                  ('s = 3, steps not relaxed', {'virtual_steps_scale_with_delay': False}),
                  ('s = 3, full virtual steps', {'virtual_step_gain': 1.0}))
#: A jittered latency's family differs in the jitter's seed, a constant one's in the start.
JITTER_SEEDS = (1, 2, 3, 4, 5)


def _latency_cfg(latency_s: float, jitter_s: float, spring: bool, over: dict):
    """The project defaults with ``over`` on the nominal plant with a modelled command latency."""
    from rfpt_controller.params import CONTROLLER_PARAMS
    from rfpt_sim.experiment import ExperimentConfig

    cfg = ExperimentConfig(controller=CONTROLLER_PARAMS.validate(over))
    cfg.plant.update(spring_enabled=spring, command_latency_s=latency_s, command_latency_jitter_s=jitter_s)
    return cfg


def _latency_cells() -> tuple[list, list]:
    """The cells ``(label, latency, jitter, spring, route, over)`` of the ``latency-offline`` figure
    and the family members of each."""
    from rfpt_sim.family import family_configs

    cells = [(label, lat, jit, spring, route, over) for label, lat, jit in LATENCY_ROWS for spring in (False, True)
             for route, over in LATENCY_ROUTES]
    return cells, [family_configs(_latency_cfg(lat, jit, spring, over), seeds=JITTER_SEEDS if jit else None)
                   for _l, lat, jit, spring, _r, over in cells]


def _latency_rows() -> list:
    """Every latency × spring × route of the ``latency-offline`` figure as a family (parallel)."""
    from rfpt_sim.experiment import parallel_map
    from rfpt_sim.family import run_scored

    cells, members = _latency_cells()
    flat = parallel_map(run_scored, [m for fam in members for m in fam])
    rows, pos = [], 0
    for (label, _lat, _jit, spring, route, _over), fam in zip(cells, members):
        runs, pos = flat[pos:pos + len(fam)], pos + len(fam)
        rows.append({'latency': label, 'spring': spring, 'route': route,
                     **{k: [float(x[k]) for x in runs] for k in ('e_max', 'mu_e')}})
    return rows


def _render_latency(rows: list) -> str:
    """e_max median [range] / μ_e median per cell, and the s = 3 / s = 1 ratio per row."""
    routes = [r for r, _ in LATENCY_ROUTES]
    lines = ['| latency | spring | ' + ' | '.join(routes) + ' | s = 3 / s = 1 e_max |', '|---' * (len(routes) + 3) + '|']
    for label, *_ in LATENCY_ROWS:
        for spring in (False, True):
            cell = {r['route']: r for r in rows if r['latency'] == label and r['spring'] == spring}
            txt = [f"{_band(cell[k]['e_max'], '{:.2f}', 1e3)} / {_median(cell[k]['mu_e']) * 1e3:.3f}" for k in routes]
            ratio = _median(cell[routes[1]]['e_max']) / _median(cell[routes[0]]['e_max'])
            lines.append(f"| {label} | {'on' if spring else 'off'} | " + ' | '.join(txt) + f' | ×{ratio:.2f} |')
    lines += ['', 'e_max median [min–max] / μ_e median in mrad over five 40 s runs (window 25–40 s) on the nominal '
              'plant with the latency modelled in the plant (`command_latency_s`, `command_latency_jitter_s`): '
              'starts 1e-9 rad apart, or jitter seeds 1–5. Columns: the project defaults with one change each — '
              '`--steps 1`; `--set command_delay_estimate=false` (the forecast and the virtual steps assume no '
              'delay); `--set virtual_steps_scale_with_delay=false`; `--set virtual_step_gain=1`. The last column: '
              's = 3 (defaults) over s = 1, medians.', '']
    return '\n'.join(lines)


def _witness_latency(rows: list) -> str:
    """Re-run :data:`WITNESS_CELLS` of the figure's runs; each must give its stored e_max."""
    from rfpt_sim.family import run_scored

    jobs, stored, what = [], [], []
    for (label, _lat, _jit, spring, route, _over), fam, row in zip(*_latency_cells(), rows):
        jobs += fam
        stored += row['e_max']
        what += [f"{label} spring {'on' if spring else 'off'} {route}, member {i}" for i in range(len(fam))]
    return _witness_cells(run_scored, jobs, stored, what)


def _same(now: float, stored: float, what: str) -> str:
    """'' if a witness re-run gives the stored digits, else why not."""
    return '' if now == stored else f'{what}: e_max {now!r} now, {stored!r} in the figure'


# ------------------------------------------------------------------------------ plant: mechanisms and variants
def _ablation() -> list:
    """``python -m rfpt_sim.ablation``'s rows."""
    from rfpt_sim.ablation import run_ablation

    return run_ablation()


def _render_ablation(rows: list) -> str:
    """The mechanism table of ``rfpt_sim.ablation``."""
    from rfpt_sim.ablation import format_markdown

    return (format_markdown(rows) + '\nOne 40 s run per cell (window 25–40 s), indices in mrad; '
            '`python -m rfpt_sim.ablation` prints the same table.\n')


def _witness_ablation(rows: list) -> str:
    """Re-run the calibrated nominal plant, spring on, project s = 3."""
    from rfpt_common.native import DEFAULT_ENGINE
    from rfpt_sim.ablation import MECHANISMS, mechanism_job

    label = MECHANISMS[0][0]
    stored = next(r for r in rows if r['label'] == label and r['spring'] and r['config'] == 'project s=3')
    return _same(mechanism_job((label, {}, True, 'project s=3', DEFAULT_ENGINE))['e_max'], stored['e_max'], f'{label} spring on')


def _variants() -> list:
    """``python -m rfpt_sim.ablation --variants``' rows."""
    from rfpt_sim.ablation import run_variants

    return run_variants()


def _render_variants(rows: list) -> str:
    """The plant-variant table of ``rfpt_sim.ablation``."""
    from rfpt_sim.ablation import format_variants

    return (format_variants(rows) + '\nThe project defaults, one 40 s run per cell (window 25–40 s); pass = s = 3 '
            'e_max ≤ 0.85× and μe ≤ 1.2× of s = 1. `python -m rfpt_sim.ablation --variants` prints the same table.\n')


def _witness_variant(rows: list, variants: list, controller: dict | None = None) -> str:
    """Re-run :data:`WITNESS_CELLS` of a variant table's cells (``run_variants``' order)."""
    from rfpt_common.native import DEFAULT_ENGINE
    from rfpt_sim.ablation import variant_job

    by = {(r['label'], r['spring'], r['steps']): r['e_max'] for r in rows}
    keys = [(label, over, spring, steps) for label, over in variants for spring in (False, True) for steps in (1, 3)]
    jobs = [(label, over, spring, steps, dict(controller or {}), DEFAULT_ENGINE) for label, over, spring, steps in keys]
    return _witness_cells(variant_job, jobs, [by[(k[0], k[2], k[3])] for k in keys],
                          [f"{k[0]} spring {'on' if k[2] else 'off'} s = {k[3]}" for k in keys])


def _witness_variants(rows: list) -> str:
    """Witness of the ``plant-variants`` figure."""
    from rfpt_sim.ablation import VARIANTS

    return _witness_variant(rows, list(VARIANTS))


#: The random spread of the ``random-plants`` figure: plants, seed.
RANDOM_PLANTS = (20, 3)
#: Its routes: label, controller parameters over the project defaults.
RANDOM_ROUTES = (('r = 0.5 (default)', {}), ('r = 1 (full virtual steps)', {'virtual_step_gain': 1.0}))


def _random_plants() -> dict:
    """:data:`RANDOM_PLANTS` random plants, s = 1 and s = 3, per route of :data:`RANDOM_ROUTES`."""
    from rfpt_sim.ablation import random_variants, run_variants

    variants = random_variants(*RANDOM_PLANTS)
    return {label: [{k: r[k] for k in ('label', 'spring', 'steps', 'e_max', 'mu_e')}
                    for r in run_variants(None, variants, over)] for label, over in RANDOM_ROUTES}


def _render_random(d: dict) -> str:
    """Pass counts and ratio medians / maxima per route."""
    n, seed = RANDOM_PLANTS
    lines = ['| virtual steps | pass, spring off | pass, spring on | e_max s3/s1 median / max | μe s3/s1 median / max |',
             '|---|---|---|---|---|']
    for label, _ in RANDOM_ROUTES:
        by = {(r['label'], r['spring'], r['steps']): r for r in d[label]}
        ratios = {spring: [(by[(p, spring, 3)]['e_max'] / by[(p, spring, 1)]['e_max'],
                            by[(p, spring, 3)]['mu_e'] / by[(p, spring, 1)]['mu_e'])
                           for p in sorted({k[0] for k in by})] for spring in (False, True)}
        passes = {s: sum(e <= 0.85 and m <= 1.2 for e, m in v) for s, v in ratios.items()}
        allr = ratios[False] + ratios[True]
        lines.append(f'| {label} | {passes[False]} / {n} | {passes[True]} / {n} | '
                     f'{_median([e for e, _ in allr]):.2f} / {max(e for e, _ in allr):.2f} | '
                     f'{_median([m for _, m in allr]):.2f} / {max(m for _, m in allr):.2f} |')
    lines += ['', f'{n} plants drawn from `RANDOM_BOX` with seed {seed}, spring off and on, one 40 s run per cell; '
              f'pass = s = 3 e_max ≤ 0.85× and μe ≤ 1.2× of s = 1. `python -m rfpt_sim.ablation --random {n} '
              f'--seed {seed} [--set virtual_step_gain=1]` prints the rows.', '']
    return '\n'.join(lines)


def _witness_random(d: dict) -> str:
    """Witness of the ``random-plants`` figure: a spread of each route's cells."""
    from rfpt_sim.ablation import random_variants

    variants = random_variants(*RANDOM_PLANTS)
    for label, over in RANDOM_ROUTES:
        why = _witness_variant(d[label], variants, over)
        if why:
            return f'{label}: {why}'
    return ''


# ------------------------------------------------------------------------------ supervisor margins
#: The supervisor's statistics of a run against the threshold each is judged on (docs/SAFETY.md).
MARGIN_COLUMNS = (('max_stall_s', 'stall [s]', 'stall_time_s', 1.0),
                  ('max_reverse_s', 'reverse [s]', 'reverse_time_s', 1.0),
                  ('max_saturation_share', 'saturated, 5 s [%]', 'saturation_share_max', 100.0),
                  ('max_stop_window_saturation_share', 'saturated, 15 s [%]', 'saturation_share_max', 100.0),
                  ('max_error_rad', '\\|e\\| after 3 s [mrad]', 'error_degrade_rad', 1e3),
                  ('max_model_error_ratio', 'model error ratio', 'model_error_ratio_max', 1.0),
                  ('max_not_contracting_share', 'not contracting [%]', 'contraction_share_max', 100.0))


def _margin_rows() -> list:
    from rfpt_controller.params import CONTROLLER_PARAMS
    from rfpt_sim.experiment import ExperimentConfig
    from rfpt_sim.family import run_family

    rows = []
    for label, base in (('paper', CONTROLLER_PARAMS.paper_values()), ('project', CONTROLLER_PARAMS.defaults())):
        for spring in (False, True):
            for steps in (1, 3):
                cfg = ExperimentConfig(controller=CONTROLLER_PARAMS.validate({'steps': steps}, base=base))
                cfg.plant['spring_enabled'] = spring
                runs = run_family(cfg).runs
                rows.append({'config': label, 'spring': spring, 'steps': steps,
                             'degrades': sum(len(r['degrades']) for r in runs),
                             'safe_stops': sum(1 for r in runs if r['safe_stop']),
                             'max': {k: max(r['supervisor'][k] for r in runs) for k, *_ in MARGIN_COLUMNS},
                             'first': {k: runs[0]['supervisor'][k] for k, *_ in MARGIN_COLUMNS}})
    return rows


def _render_margins(rows: list) -> str:
    from rfpt_controller.params import CONTROLLER_PARAMS

    head = ' | '.join(name for _, name, _, _ in MARGIN_COLUMNS)
    lines = [f'| config | spring | s | degrades | safe stops | {head} |',
             '|---|---|---|---|---|' + '---|' * len(MARGIN_COLUMNS)]
    for r in rows:
        cells = ' | '.join(f"{r['max'][k] * scale:.3g}" for k, _, _, scale in MARGIN_COLUMNS)
        lines.append(f"| {r['config']} | {'on' if r['spring'] else 'off'} | {r['steps']} | {r['degrades']} | "
                     f"{r['safe_stops']} | {cells} |")
    limits = ' | '.join(f"{CONTROLLER_PARAMS[p].default * scale:.3g}" for _, _, p, scale in MARGIN_COLUMNS)
    lines.append(f'| **threshold** (default) | | | | | {limits} |')
    lines += ['', 'Largest value of each statistic over five 40 s runs whose starts differ by 1e-9 rad, against the '
              'threshold it is judged on; s = 1 runs have no model or iteration statistics.', '']
    return '\n'.join(lines)


def _witness_margins(rows: list) -> str:
    """Re-run the first member of the project's s = 3 spring-on row; its statistics must be the stored ones."""
    from rfpt_controller.params import CONTROLLER_PARAMS
    from rfpt_sim.experiment import ExperimentConfig, run_experiment

    cfg = ExperimentConfig(controller=CONTROLLER_PARAMS.validate({'steps': 3}))
    cfg.plant['spring_enabled'] = True
    now = run_experiment(cfg, keep_series=False)['supervisor']
    stored = next(r for r in rows if r['config'] == 'project' and r['spring'] and r['steps'] == 3)['first']
    diff = [k for k in stored if now[k] != stored[k]]
    return '' if not diff else f"project s=3 spring on: {diff[0]} {now[diff[0]]!r} now, {stored[diff[0]]!r} in the figure"


# ------------------------------------------------------------------------------ robustness campaign
def _robustness() -> dict:
    """``rfpt-robustness`` with its defaults (project configuration, calibrated plant): the summary."""
    from rfpt_tools import robustness as cli

    ns = cli.build_parser().parse_args(['--quiet'])
    base, box = cli.check_options(ns)
    return cli.campaign(ns, base, box)[0]


def _pct(v) -> str:
    return '–' if v is None else f'{100.0 * v:.1f} %'


def _q3(d: dict) -> str:
    return ' / '.join('–' if d[k] is None else f'{d[k]:.2f}' for k in ('p50', 'p95', 'max'))


def _duration(seconds: float) -> str:
    """``'43 s'`` or ``'23 min'``."""
    return f'{seconds:.0f} s' if seconds < 600 else f'{seconds / 60:.0f} min'


def _render_robustness(d: dict) -> str:
    from rfpt_sim.robustness import format_factors

    stops, deg, rb_m = d['safe_stops'], d['degrades'], d['runaways_beyond_motor']
    by_class = ', '.join(f'{k} {v}' for k, v in stops['by_class'].items()) or 'none'
    lines = ['| what | measured |', '|---|---|',
             f"| plants × spring off/on × s = 1, 3 | {d['plants']} (nominal, {d['plants'] - 1 - d['lhs_plants']} "
             f"single-parameter extremes, {d['lhs_plants']} LHS) → {d['runs']} runs |",
             f"| runaways | **{d['runaways']}**: beyond the motor {rb_m['total']} ({rb_m['stall']} stalled, "
             f"{rb_m['demand']} short of voltage), lost by the controller **{d['runaways_controller']}** |",
             f"| safe stops by class | **{stops['total']}** ({by_class}): beyond the motor {stops['beyond_motor']['total']} "
             f"({stops['beyond_motor']['stall']} stalled, {stops['beyond_motor']['demand']} short of voltage), on plants "
             f"the motor could move {stops['total'] - stops['beyond_motor']['total']} |",
             f"| degrades | {deg['events']} in {deg['runs']} runs |",
             f"| plant × spring pairs s = 1 keeps (no stop, no runaway) | {d['s1_kept']} |",
             f"| … of them s = 3 without a stop / within 1.1 × s = 1's e_max / above 1.5 × | "
             f"{_pct(d['s3_no_stop_share'])} / {_pct(d['s3_within_1p1_share'])} / {d['s3_over_1p5']} |",
             f"| … of them s = 3 lost (of which stalled or short of voltage) | "
             f"{d['s3_lost_where_s1_kept']['total']} ({d['s3_lost_where_s1_kept']['beyond_motor']}) |",
             f"| s3/s1 e_max p50 / p95 / max | {_q3(d['s3_over_s1_e_max'])} |",
             f"| s3/s1 μe p50 / p95 / max | {_q3(d['s3_over_s1_mu_e'])} |",
             f"| tracked within 3 × the nominal plant's e_max (all pairs) | s = 3 {_pct(d['tracked_within_3x']['s3'])}, "
             f"s = 1 {_pct(d['tracked_within_3x']['s1'])} |",
             '', '| worst runs | spring | s | outcome | e_max [rad] | PWM at limit | supply / peak demand | '
             'stall margin [N·m] | parameters (farthest from 1) |', '|---|---|---|---|---|---|---|---|---|']
    for w in d['worst']:
        margin = '–' if w['stall_margin_nm'] is None else f"{w['stall_margin_nm']:+.2f}"
        what = f"safe stop ({w['safe_stop']})" if w['safe_stop'] else w['outcome']
        why = {'stall': ', stalled', 'demand': ', short of voltage'}.get(w['beyond_motor'], '')
        lines.append(f"| {w['plant']} | {'on' if w['spring'] else 'off'} | {w['steps']} | {what}{why} | "
                     f"{w['e_max']:.3g} | {100 * w['saturation_share']:.0f} % | {w['headroom']:.2f} | {margin} | "
                     f"{format_factors(w['params'], 4) or '–'} |")
    lines += ['', f"Seed {d['seed']}, {d['seconds']:g} s runs (deformation from {d['deformation_start_s']:g} s, "
              f"multi-stepping from {d['multistep_start_s']:g} s, scored over {d['window_s'][0]:g}–{d['window_s'][1]:g} s); "
              f"{d['runs']} runs took {_duration(d['cpu_s_total'])} of CPU ({d['cpu_s_per_run']:.2f} s per run), "
              f"{_duration(d['wall_s'])} on {d['jobs']} processes at load {d['load_1min']:.1f}.", '']
    return '\n'.join(lines)


def _witness_robustness(d: dict) -> str:
    """Re-run the first of the worst runs; its e_max must be the stored one."""
    from rfpt_sim import robustness as rb
    from rfpt_sim.experiment import ExperimentConfig
    from rfpt_sim.params import PLANT_PARAMS

    w = d['worst'][0]
    box = {n: tuple(v) for n, v in d['box'].items()}
    sample = rb.PlantSample(0, 'witness', dict(dict.fromkeys(box, 1.0), **w['params']))
    job = rb.campaign_jobs(ExperimentConfig(plant=PLANT_PARAMS.defaults(), seconds=d['seconds']), [sample],
                           springs=(w['spring'],), steps=(w['steps'],), starts=w.get('start', 0) + 1)[-1]
    now = rb.run_job(job)['e_max']
    return '' if now == w['e_max'] else f"{w['plant']} spring {w['spring']} s={w['steps']}: e_max {now!r} now, {w['e_max']!r} stored"


FIGURES = {f.name: f for f in (
    Figure('offline-table', _table_rows, _render_table, _witness_table),
    Figure('supervisor-margins', _margin_rows, _render_margins, _witness_margins),
    Figure('robustness', _robustness, _render_robustness, _witness_robustness),
    Figure('latency-offline', _latency_rows, _render_latency, _witness_latency),
    Figure('plant-ablation', _ablation, _render_ablation, _witness_ablation),
    Figure('plant-variants', _variants, _render_variants, _witness_variants),
    Figure('random-plants', _random_plants, _render_random, _witness_random),
    Figure('speed', _speed, _render_speed),
    Figure('lockstep', _lockstep, _render_lockstep),
    Figure('cold', _cold, _render_cold),
    Figure('realtime', _realtime, _render_realtime),
    Figure('executors', _executors, _render_executors),
    Figure('recorder', _recorder, _render_recorder),
)}


# ------------------------------------------------------------------------------ blocks in files
def doc_files() -> list[Path]:
    """README.md and every Markdown file under docs/ and firmware/."""
    return [ROOT / 'README.md'] + sorted((ROOT / 'docs').glob('*.md')) + sorted((ROOT / 'firmware').glob('*.md'))


def blocks(text: str):
    """``(name, body, data, span)`` of every figure block in a Markdown text."""
    for m in _BLOCK.finditer(text):
        yield m.group('name'), m.group('body'), json.loads(m.group('data'))['data'], m.span()


def block_text(name: str, data) -> str:
    """A whole figure block for ``data``."""
    body = FIGURES[name].render(data)
    return (f'<!-- figure {name}: `python -m rfpt_tools.docfigures --write {name}` regenerates it -->\n{body}'
            f'<!-- /figure {name} {json.dumps({"data": data}, separators=(",", ":"))} -->')


def write(names: list[str], report: Callable[[str], None] = lambda line: None) -> list[str]:
    """Measure each named figure once and rewrite its blocks in every doc; the files changed.

    Figure by figure: a long regeneration that is interrupted keeps the figures it finished. A
    figure no doc shows is not measured. ``report`` gets one line per figure as it starts, with
    the wall time of the one before.
    """
    changed = []
    shown = {block for path in doc_files() for block, *_ in blocks(path.read_text(encoding='utf-8'))}
    for name in names:
        if name not in shown:
            report(f'{name}: no doc shows it, not measured (to place it: <!-- figure {name}: --> and '
                   f'<!-- /figure {name} {{"data":null}} --> on two lines of a doc)')
            continue
        report(f'measuring {name} (load {os.getloadavg()[0]:.1f}) ...')
        t0 = time.monotonic()
        data = FIGURES[name].produce()
        report(f'{name}: measured in {time.monotonic() - t0:.0f} s')
        _keep_if_unrenderable(name, data)
        changed += [rel for rel in _replace_blocks(name, lambda _old, data=data: data) if rel not in changed]
    return changed


def _keep_if_unrenderable(name: str, data) -> None:
    """Render ``data`` once before any doc is touched; if that fails, the measurement is kept in a
    JSON file (named in the error) so that a fixed renderer can place it without measuring again."""
    try:
        FIGURES[name].render(data)
    except Exception as exc:
        import tempfile

        fd, path = tempfile.mkstemp(prefix=f'docfigures-{name}-', suffix='.json')
        with os.fdopen(fd, 'w', encoding='utf-8') as fh:
            json.dump({'data': data}, fh)
        raise RuntimeError(f'figure {name!r} measured but not renderable ({exc!r}); its data is in {path}') from exc


def rerender(names: list[str]) -> list[str]:
    """Rewrite the blocks of the named figures from the data they hold (after a change of a renderer,
    nothing measured again); the files changed."""
    changed = []
    for name in names:
        changed += [rel for rel in _replace_blocks(name, lambda old: old) if rel not in changed]
    return changed


def _replace_blocks(name: str, new_data: Callable[[object], object]) -> list[str]:
    """Rewrite every measured block ``name`` in the docs with ``new_data(its data)``; the files changed."""
    changed = []
    for path in doc_files():
        text = path.read_text(encoding='utf-8')
        out, pos = [], 0
        for block, _body, old, (a, b) in blocks(text):
            data = new_data(old) if block == name else None
            if data is not None:
                out += [text[pos:a], block_text(name, data)]
                pos = b
        if pos:
            path.write_text(''.join(out) + text[pos:], encoding='utf-8')
            changed.append(str(path.relative_to(ROOT)))
    return changed


def check(witnesses: bool = True) -> list[str]:
    """Problems of the figure blocks in the docs (empty: all current)."""
    problems, verdicts = [], {}   # one witness run per figure and data, however many docs show it
    for path in doc_files():
        rel = path.relative_to(ROOT)
        for name, body, data, _ in blocks(path.read_text(encoding='utf-8')):
            fig = FIGURES.get(name)
            if fig is None:
                problems.append(f'{rel}: unknown figure {name!r}')
                continue
            if data is None:   # a new block, placed by hand: {"data":null}
                problems.append(f'{rel}: figure {name!r} was never measured; '
                                f'python -m rfpt_tools.docfigures --write {name}')
            elif body != fig.render(data):
                problems.append(f'{rel}: figure {name!r} was edited by hand (its text is not what its data renders)')
            elif witnesses and fig.witness is not None:
                key = (name, json.dumps(data, sort_keys=True))
                why = verdicts[key] = verdicts[key] if key in verdicts else fig.witness(data)
                if why:
                    problems.append(f'{rel}: figure {name!r} is stale ({why}); regenerate it: '
                                    f'python -m rfpt_tools.docfigures --write {name}')
    return problems


@interruptible('docfigures')
def main(args=None) -> int:
    """``--write NAME...`` measures and rewrites figures (``all``: every one); ``--check`` reports stale ones."""
    ap = argparse.ArgumentParser(prog='python -m rfpt_tools.docfigures', description=main.__doc__)
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument('--write', nargs='+', metavar='NAME', help=f"figures to regenerate: {', '.join(FIGURES)} or all")
    g.add_argument('--rerender', nargs='+', metavar='NAME', help='rewrite figures from the data their blocks hold '
                   '(after a change of how a figure is rendered; nothing is measured)')
    g.add_argument('--check', action='store_true', help='exit 1 if a figure was hand-edited or is stale')
    g.add_argument('--list', action='store_true', help='the figures and where they are')
    ns = ap.parse_args(args)
    if ns.list:
        for path in doc_files():
            for name, *_ in blocks(path.read_text(encoding='utf-8')):
                print(f'{name}\t{path.relative_to(ROOT)}')
        return 0
    if ns.check:
        problems = check()
        for p in problems:
            print(f'docfigures: {p}', file=sys.stderr)
        return 1 if problems else 0
    asked = ns.write or ns.rerender
    names = list(FIGURES) if asked == ['all'] else asked
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        return error_exit('docfigures', f"unknown figure {unknown[0]!r}; figures are {', '.join(FIGURES)}")
    report = lambda line: print(f'docfigures: {line}', file=sys.stderr, flush=True)  # noqa: E731
    for path in (write(names, report=report) if ns.write else rerender(names)):
        print(f'docfigures: rewrote {path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
