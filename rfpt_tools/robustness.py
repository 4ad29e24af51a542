"""``rfpt-robustness``: the loop over a seeded box of plausible plants, s = 1 against s = 3 (docs/ROBUSTNESS.md).

Examples::

    rfpt-robustness                                   # 200 LHS plants + extremes, 20 s runs
    rfpt-robustness --params-file config/paper.yaml   # the paper's configuration
    rfpt-robustness --plants 11 --no-extremes --seconds 10 --json

Runs every plant with the spring off and on for s = 1 and s = 3 (the core:
:mod:`rfpt_sim.robustness`), prints the table (runaways, safe stops by class, degrades, s3/s1
ratios, worst cases with their parameters), writes ``--csv`` (one row per run) and ``--figure``,
and exits 1 if any run ran away (or failed), 0 otherwise, 2 on bad input.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time

from rfpt_common.cliutil import error_exit, interruptible, output_path_problem
from rfpt_common.paramspec import ParamError
from rfpt_sim import robustness as rb
from rfpt_common.native import NativeLibraryError, require_engine
from rfpt_sim.experiment import add_engine_argument, config_from_args

PROG = 'rfpt-robustness'
#: Default Latin-hypercube draws (plus the nominal plant and 2 extremes per box parameter).
DEFAULT_PLANTS = 200
#: Default run length [s]: the paper's protocol at half length (200 plants in minutes on two cores).
DEFAULT_SECONDS = 20.0
#: Default starts per plant × spring × s: one run of a closed loop this chaotic at the reversals
#: decides nothing (docs/ROBUSTNESS.md); three give a median.
DEFAULT_STARTS = 3


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument('--plants', type=int, default=DEFAULT_PLANTS, metavar='N',
                    help=f'Latin-hypercube plants (default {DEFAULT_PLANTS}); the nominal plant and the '
                         'single-parameter extremes come on top')
    ap.add_argument('--seed', type=int, default=1, metavar='S', help='seed of the sample (default 1)')
    ap.add_argument('--params-file', metavar='FILE', action='append', default=[],
                    help="ROS 2 parameter YAML ('controller' and 'sim' sections): the configuration and "
                         'the base plant; repeatable')
    ap.add_argument('--set', metavar='NAME=VALUE', action='append', default=[],
                    help='any controller or plant parameter of the base configuration; repeatable')
    ap.add_argument('--jobs', type=int, metavar='J', help='parallel processes (default: CPU count)')
    ap.add_argument('--seconds', type=float, default=DEFAULT_SECONDS, metavar='T',
                    help=f'run length (default {DEFAULT_SECONDS:g}); shorter runs keep the protocol in proportion')
    ap.add_argument('--starts', type=int, default=DEFAULT_STARTS, metavar='K',
                    help=f'runs per plant, spring and s, starts 1e-9 rad apart (default {DEFAULT_STARTS}): s = 3 '
                         "is judged against s = 1 on the family's median e_max, every run counts for runaways "
                         'and stops')
    ap.add_argument('--spring', choices=('both', 'on', 'off'), default='both', help='spring settings (default both)')
    ap.add_argument('--no-extremes', action='store_true', help='no single-parameter extremes')
    ap.add_argument('--vary', metavar='NAME,...', help='only these box parameters (default: all of them)')
    ap.add_argument('--top', type=int, default=5, metavar='K', help='worst cases listed (default 5)')
    ap.add_argument('--json', action='store_true', help='print one JSON object instead of the table')
    ap.add_argument('--csv', metavar='FILE', help='write one row per run')
    ap.add_argument('--figure', metavar='FILE', help='write the figure (.png, .svg, .pdf)')
    ap.add_argument('--overwrite', action='store_true', help='replace existing --csv/--figure files')
    ap.add_argument('--quiet', action='store_true', help='no progress bar on stderr')
    add_engine_argument(ap)
    return ap


def _box(vary: str | None, base_plant: dict) -> dict:
    """The box of this campaign: every :data:`rfpt_sim.robustness.BOX` parameter with a non-zero base
    value, or the ``--vary`` ones (each must be in the box and non-zero)."""
    if not vary:
        return rb.box_for(base_plant)
    names = [n.strip() for n in vary.split(',') if n.strip()]
    unknown = [n for n in names if n not in rb.BOX]
    if unknown or not names:
        raise ParamError('vary', f"not a box parameter: {', '.join(unknown) or '(none)'}; "
                                 f"the box: {', '.join(rb.BOX)}")
    zero = [n for n in names if base_plant[n] == 0.0]
    if zero:
        raise ParamError('vary', f"base value 0, no box around it: {', '.join(zero)}")
    return rb.box_for(base_plant, names)


def check_options(ns: argparse.Namespace):
    """Validated (base configuration, box); raises ParamError."""
    if ns.plants < 0:
        raise ParamError('plants', f'must be >= 0, got {ns.plants}')
    if ns.jobs is not None and ns.jobs < 1:
        raise ParamError('jobs', f'must be >= 1, got {ns.jobs}')
    if not 1 <= ns.starts <= 25:
        raise ParamError('starts', f'must be in [1, 25], got {ns.starts}')
    if ns.top < 0:
        raise ParamError('top', f'must be >= 0, got {ns.top}')
    exp = argparse.Namespace(params_file=ns.params_file, set=ns.set, steps=None, spring=None,
                             seconds=ns.seconds, window=None, engine=ns.engine)
    base = config_from_args(exp)
    require_engine(base.engine)
    return base, _box(ns.vary, base.plant)


def progress_bar(t0: float):
    """``on_done(done, total)`` drawing ``[####....] 12/80  eta 40 s`` on stderr."""
    def on_done(done: int, total: int) -> None:
        width = 30
        fill = int(width * done / total)
        eta = (time.monotonic() - t0) / done * (total - done)
        print(f"\r[{'#' * fill}{'.' * (width - fill)}] {done}/{total}  eta {eta:5.0f} s", end='',
              file=sys.stderr, flush=True)
        if done == total:
            print(file=sys.stderr, flush=True)
    return on_done


def campaign(ns: argparse.Namespace, base, box: dict) -> tuple:
    """Sample, run and summarise the campaign of parsed options; ``(summary, plants, rows)``."""
    import os

    plants = rb.sample_plants(ns.plants, ns.seed, box, extremes=not ns.no_extremes)
    springs = {'both': (False, True), 'on': (True,), 'off': (False,)}[ns.spring]
    jobs = rb.campaign_jobs(base, plants, springs, starts=ns.starts)
    t0 = time.monotonic()
    rows = rb.run_campaign(jobs, ns.jobs, on_done=None if ns.quiet else progress_bar(t0))
    wall = time.monotonic() - t0
    summary = rb.summarize(plants, rows, ns.top)
    summary.update(settings(ns, base, box, wall, jobs, rows))
    summary['load_1min'] = os.getloadavg()[0]
    return summary, plants, rows


@interruptible(PROG)
def main(args=None) -> int:
    """Entry point of ``rfpt-robustness``."""
    ns = build_parser().parse_args(args)
    try:
        base, box = check_options(ns)
    except (ParamError, NativeLibraryError, OSError, ValueError) as exc:
        return error_exit(PROG, exc)
    for path in (ns.csv, ns.figure):
        problem = output_path_problem(path, ns.overwrite) if path else ''
        if problem:
            return error_exit(PROG, problem)
    summary, plants, rows = campaign(ns, base, box)
    if ns.csv:
        write_csv(ns.csv, plants, rows)
    if ns.figure:
        write_figure(ns.figure, plants, rows, summary)
    if ns.json:
        print(json.dumps(summary, allow_nan=False, default=_json_default))
    else:
        print(rb.format_summary(summary))
        print(f"  {summary['runs']} runs of {summary['seconds']:g} s in {summary['wall_s']:.0f} s wall "
              f"({summary['jobs']} processes, {summary['cpu_s_per_run']:.2f} CPU s per run, "
              f"load {summary['load_1min']:.1f})")
    return 1 if summary['runaways'] or summary['errors'] else 0


def _json_default(v):
    return None if isinstance(v, float) and not math.isfinite(v) else str(v)


def settings(ns: argparse.Namespace, base, box: dict, wall_s: float, jobs: list, rows: list) -> dict:
    """The run settings that go with the summary in the JSON (and how long the runs took)."""
    import os

    ctrl = jobs[0].cfg.controller if jobs else base.controller
    window = jobs[0].cfg.scoring_window() if jobs else base.scoring_window()
    return {'seed': ns.seed, 'engine': base.engine, 'lhs_plants': ns.plants, 'extremes': not ns.no_extremes,
            'starts': ns.starts,
            'seconds': base.seconds,
            'window_s': list(window), 'deformation_start_s': ctrl['deformation_start_step'] * ctrl['dt_s'],
            'multistep_start_s': ctrl['multistep_start_step'] * ctrl['dt_s'],
            'params_files': ns.params_file, 'sets': ns.set, 'box': {k: list(v) for k, v in box.items()},
            'jobs': ns.jobs or min(len(jobs), os.cpu_count() or 1), 'wall_s': wall_s,
            'cpu_s_per_run': sum(r['cpu_s'] for r in rows) / len(rows) if rows else 0.0,
            'cpu_s_total': sum(r['cpu_s'] for r in rows)}


def write_csv(path: str, plants, rows: list) -> None:
    """One row per run: the plant's factors, the indices and the verdict."""
    names = list(plants[0].factors) if plants else []
    by_index = {p.index: p for p in plants}
    cols = ['plant', 'kind', 'spring', 'steps', 'start', 'outcome', 'runaway', 'beyond_motor', 'headroom', 'e_max',
            'mu_e', 'sigma_e', 'saturation_share', 'safe_stop', 'safe_stop_t_s', 'degrades', 'stall_t_s', 'stall_margin_nm', 'cpu_s',
            'error'] + names
    with open(path, 'w', newline='', encoding='utf-8') as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in rows:
            stop, stall = r.get('safe_stop'), r.get('stall')
            w.writerow([r['plant'], r['kind'], int(r['spring']), r['steps'], r.get('start', 0), r.get('outcome', 'error'),
                        int(r.get('runaway', False)), r.get('beyond_motor') or '', r.get('headroom'), r.get('e_max'),
                        r.get('mu_e'), r.get('sigma_e'), r.get('saturation_share'),
                        stop['reason'] if stop else '', stop['t_s'] if stop else '', len(r.get('degrades', [])),
                        stall['t_s'] if stall else '', stall['margin_nm'] if stall else '', r['cpu_s'],
                        r.get('error', '')] + [by_index[r['plant']].factors.get(n) for n in names])


def write_figure(path: str, plants, rows: list, summary: dict) -> None:
    """s = 3 against s = 1 e_max per plant × spring (log-log), and the saturation shares."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    pairs = rb.pairs_of(plants, [r for r in rows if 'error' not in r])
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.6), constrained_layout=True)
    styles = {'tracks': ('tab:blue', 'o'), 'degraded': ('tab:green', 's'), 'safe_stop': ('tab:orange', 'D'),
              'runaway': ('tab:red', 'x'), 'beyond the motor': ('tab:gray', 'x')}
    for spring, face in ((False, 'none'), (True, None)):
        for outcome, (color, marker) in styles.items():
            sel = [p for p in pairs if p.spring == spring and _shown_as(p.s3) == outcome]
            if sel:
                ax.scatter([p.s1['e_max'] for p in sel], [p.s3['e_max'] for p in sel], s=18, marker=marker,
                           linewidths=1, **({'color': color} if marker == 'x' else {'edgecolors': color, 'facecolors': face}),
                           label=f"s=3 {outcome.replace('_', ' ')}, spring {'on' if spring else 'off'}")
    e = [p.s1['e_max'] for p in pairs] + [p.s3['e_max'] for p in pairs]
    lo, hi = min(e + [1e-3]), max(e + [1.0])
    for f, ls in ((1.0, '-'), (1.1, '--'), (1.5, ':')):
        ax.plot([lo, hi], [f * lo, f * hi], 'k', ls=ls, lw=0.8)
    ax.axhline(rb.RUNAWAY_E_MAX_RAD, color='tab:red', lw=0.8)
    ax.axvline(rb.RUNAWAY_E_MAX_RAD, color='tab:red', lw=0.8)
    ax.set(xscale='log', yscale='log', xlabel='e_max, s = 1 [rad]', ylabel='e_max, s = 3 [rad]',
           title='e_max per plant and spring setting (1, 1.1, 1.5 x; red: runaway bound)')
    ax.title.set_fontsize(9)
    ax.legend(fontsize=7, loc='upper left')
    for spring, color in ((False, 'tab:blue'), (True, 'tab:purple')):
        r = sorted(x for x in (p.ratio('e_max') for p in pairs if p.spring == spring) if x is not None)
        if r:
            bx.step(r, [(i + 1) / len(r) for i in range(len(r))], where='post', color=color,
                    label=f"spring {'on' if spring else 'off'} ({len(r)} pairs)")
    for f, ls in ((1.1, '--'), (1.5, ':')):
        bx.axvline(f, color='k', ls=ls, lw=0.8)
    bx.set(xscale='log', xlabel='e_max(s = 3) / e_max(s = 1), where s = 1 keeps the plant', ylabel='share of pairs',
           title=f"{summary['plants']} plants: {summary['runaways']} runaways "
                 f"({summary['runaways_controller']} lost by the controller), {summary['safe_stops']['total']} safe stops")
    bx.title.set_fontsize(9)
    bx.legend(loc='lower right')
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _shown_as(run: dict) -> str:
    """The figure's class of a run: its outcome, a lost run beyond the motor apart."""
    return 'beyond the motor' if run['beyond_motor'] else run['outcome']


if __name__ == '__main__':
    raise SystemExit(main())
