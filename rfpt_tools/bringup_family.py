"""The family check of ``rfpt-bringup``: hidden plants drawn at random, identified, and scored (no rclpy).

``python -m rfpt_tools.bringup_family --plants N --seed S --plant sim`` draws N hidden plants
(:func:`hidden_plant`: inertia, Coulomb and static friction, dead zone and backlash moved at once,
seeds S … S+N-1), runs the bring-up on each (``--plant sim``: the simulated bench), and prints per
plant and parameter the relative error of the fitted value against the truth, whether it is within
the tolerance of :data:`TOLERANCES`, and whether the reported 95 % interval holds the true value.

With ``--rerun`` each plant's closed-loop experiment is run twice through the path of
``rfpt-experiment --params-file`` (:func:`rerun_emax`): once on the hidden plant's parameter file,
once on the fitted one, and the relative difference of their e_max

.. math:: \\epsilon_{e} = e_{max}^{fit} / e_{max}^{hidden} - 1

is scored against :data:`RERUN_TOLERANCE`.

The summary line counts, per parameter, the plants within tolerance and the intervals that hold
the truth. ``--json`` prints one object instead.
"""
from __future__ import annotations

import argparse
import json
import os
import random
import sys
import tempfile
import time
from typing import Mapping, Sequence

__all__ = ['TOLERANCES', 'RERUN_TOLERANCE', 'hidden_plant', 'score_plant', 'rerun_emax', 'run_family',
           'format_family', 'main']

#: Relative tolerance of each identified parameter (the bring-up's target).
TOLERANCES = {'inertia_kg_m2': 0.10, 'coulomb_friction_nm': 0.15, 'static_friction_nm': 0.20,
              'dead_zone_pwm': 0.10, 'backlash_rad': 0.25}
#: Relative tolerance of the fitted plant's closed-loop e_max against the hidden plant's.
RERUN_TOLERANCE = 0.15

#: Nominal values the hidden plants scatter about, and the span of their factors.
_NOMINAL = (('inertia_kg_m2', 0.0225, 0.7, 1.4), ('coulomb_friction_nm', 0.29, 0.7, 1.4),
            ('static_friction_nm', 1.2, 0.7, 1.4), ('dead_zone_pwm', 40.0, 0.7, 1.4),
            ('backlash_rad', 0.05, 0.6, 1.6))


def hidden_plant(seed: int) -> dict:
    """A hidden plant: each parameter of :data:`_NOMINAL` times a factor drawn by ``random.Random(seed)``.

    .. math:: \\theta_i = \\theta_i^{nom}\\, U(a_i, b_i)
    """
    rng = random.Random(seed)
    return {name: nominal * rng.uniform(a, b) for name, nominal, a, b in _NOMINAL}


def bringup_sim(plant: Mapping, engine: str = 'native') -> list:
    """The bring-up's phases on the simulated bench with ``plant`` (rfpt_tools.bringup.run_phases)."""
    from rfpt_tools.bringup import run_phases
    from rfpt_tools.bringup_bench import SimBench

    bench = SimBench(dict(plant), engine)
    bench.phase = ''
    return run_phases(bench, {}, engine)


def score_plant(hidden: Mapping, phases: Sequence[Mapping]) -> dict:
    """Per parameter of ``hidden``: fitted value, interval, relative error, within tolerance, covered."""
    fr = phases[-1]
    if not fr.get('passed') or fr.get('phase') != 'friction':
        return {'passed': False, 'reason': f"{fr.get('phase')}: {fr.get('reason')}", 'params': {}}
    rows = {r['parameter']: r for r in fr['table']}
    out = {}
    for name, truth in hidden.items():
        row = rows[name]
        lo, hi = row['interval']
        # relative error e = θ̂/θ - 1
        err = row['value'] / truth - 1.0
        out[name] = {'truth': truth, 'value': row['value'], 'interval': [lo, hi], 'error': err,
                     'within': abs(err) <= TOLERANCES[name], 'covered': lo <= truth <= hi}
    return {'passed': True, 'params': out, 'rms_error_rad': fr.get('rms_error_rad'), 'plant': fr['plant']}


def rerun_emax(hidden: Mapping, fitted_plant: Mapping, seconds: float = 20.0, spring: bool = False,
               steps: int = 3) -> dict:
    """e_max of the closed loop on the hidden plant and on the fitted one, both through
    ``rfpt-experiment --params-file FILE`` (the same option parser and configuration path).

    The fitted plant is written as ``rfpt-bringup --out`` writes it; the hidden plant as the
    defaults with ``hidden`` on top.
    """
    from rfpt_sim.experiment import add_engine_argument, add_experiment_arguments, config_from_args, run_experiment
    from rfpt_sim.params import PLANT_PARAMS
    from rfpt_tools.fit_plant import write_params_yaml

    out = {}
    with tempfile.TemporaryDirectory(prefix='rfpt-bringup-family-') as tmp:
        for label, plant in (('hidden', PLANT_PARAMS.validate(dict(hidden))), ('fitted', dict(fitted_plant))):
            path = os.path.join(tmp, f'{label}.yaml')
            write_params_yaml(path, plant, [f'{label} plant of the bring-up family check'])
            ap = argparse.ArgumentParser()
            add_experiment_arguments(ap)
            add_engine_argument(ap)
            argv = ['--params-file', path, '--seconds', f'{seconds:g}', '--steps', str(steps),
                    '--spring' if spring else '--no-spring']
            res = run_experiment(config_from_args(ap.parse_args(argv)), keep_series=False)
            out[label] = float(res['e_max'])
    # ε = e_max(fitted) / e_max(hidden) - 1
    out['error'] = out['fitted'] / out['hidden'] - 1.0
    out['within'] = abs(out['error']) <= RERUN_TOLERANCE
    return out


def run_family(plants: int, seed: int = 0, plant: str = 'sim', rerun: bool = False, engine: str = 'native',
               progress=None) -> dict:
    """The family check (module docstring): one entry per hidden plant and a summary."""
    if plant != 'sim':
        raise ValueError(f"plant: the family check runs on the simulated bench ('sim'), got {plant!r}")
    say = progress or (lambda _t: None)
    rows = []
    for s in range(seed, seed + plants):
        hidden = hidden_plant(s)
        t0 = time.monotonic()
        entry = {'seed': s, **score_plant(hidden, bringup_sim(hidden, engine))}
        if rerun and entry['passed']:
            entry['rerun'] = rerun_emax(hidden, entry['plant'])
        entry.pop('plant', None)
        entry['wall_s'] = round(time.monotonic() - t0, 2)
        rows.append(entry)
        say(format_row(entry))
    return {'plants': rows, 'summary': summarise(rows)}


def summarise(rows: Sequence[Mapping]) -> dict:
    """Per parameter: plants within tolerance, intervals covering the truth, worst |error|."""
    ok = [r for r in rows if r['passed']]
    summary = {}
    for name in TOLERANCES:
        errs = [r['params'][name]['error'] for r in ok]
        summary[name] = {'within': sum(r['params'][name]['within'] for r in ok),
                         'covered': sum(r['params'][name]['covered'] for r in ok), 'of': len(rows),
                         'worst_abs_error': max((abs(e) for e in errs), default=float('nan')),
                         'tolerance': TOLERANCES[name]}
    reruns = [r['rerun'] for r in ok if 'rerun' in r]
    if reruns:
        summary['rerun_e_max'] = {'within': sum(x['within'] for x in reruns), 'of': len(rows),
                                  'worst_abs_error': max(abs(x['error']) for x in reruns),
                                  'tolerance': RERUN_TOLERANCE}
    return summary


def format_row(entry: Mapping) -> str:
    """One plant: each parameter's error, ``ok``/``MISS`` against its tolerance, ``in``/``out`` of its interval."""
    if not entry['passed']:
        return f"seed {entry['seed']}: bring-up failed: {entry['reason']}"
    cells = []
    for name, p in entry['params'].items():
        cells.append(f"{name.split('_')[0]} {100 * p['error']:+6.1f} % {'ok  ' if p['within'] else 'MISS'} "
                     f"{'in ' if p['covered'] else 'out'}")
    rr = entry.get('rerun')
    if rr:
        cells.append(f"e_max {100 * rr['error']:+5.1f} % {'ok' if rr['within'] else 'MISS'}")
    rms = entry.get('rms_error_rad') or 0.0
    return f"seed {entry['seed']:>3}: " + ' | '.join(cells) + f" | rms {1e3 * rms:.2f} mrad ({entry['wall_s']:.0f} s)"


def format_family(result: Mapping) -> str:
    """The per-plant lines and the summary (within tolerance / interval covers the truth)."""
    lines = [format_row(r) for r in result['plants']]
    lines.append('parameter                       tol    within  covered  worst |error|')
    for name, s in result['summary'].items():
        cov = f"{s['covered']}/{s['of']}" if 'covered' in s else '-'
        lines.append(f"{name:<30} ±{100 * s['tolerance']:>3.0f} %  {s['within']:>2}/{s['of']:<3}  {cov:>6}   "
                     f"{100 * s['worst_abs_error']:.1f} %")
    return '\n'.join(lines)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='python -m rfpt_tools.bringup_family', description=__doc__.splitlines()[0])
    ap.add_argument('--plants', type=int, default=10, help='hidden plants in the family (default 10)')
    ap.add_argument('--seed', type=int, default=0, help='seed of the first plant (default 0)')
    ap.add_argument('--plant', choices=('sim',), default='sim', help='the bench side (sim)')
    ap.add_argument('--rerun', action='store_true', help='also score the closed-loop e_max re-run')
    ap.add_argument('--engine', choices=('native', 'python'), default='native')
    ap.add_argument('--json', action='store_true', help='print one JSON object')
    return ap


def main(args=None) -> int:
    """Entry point (module docstring). Exit 0 when every plant is within every tolerance and interval."""
    ns = _parser().parse_args(args)
    if not 1 <= ns.plants <= 1000:
        print(f'bringup_family: error: --plants: 1 to 1000, got {ns.plants}', file=sys.stderr)
        return 2
    say = (lambda t: print(t, file=sys.stderr if ns.json else sys.stdout, flush=True))
    res = run_family(ns.plants, ns.seed, ns.plant, ns.rerun, ns.engine, say)
    if ns.json:
        print(json.dumps(res, default=float))
    else:
        print('\n'.join(format_family(res).splitlines()[ns.plants:]))
    s = res['summary']
    good = all(v['within'] == v['of'] and v.get('covered', v['of']) == v['of'] for v in s.values())
    return 0 if good else 1


if __name__ == '__main__':
    raise SystemExit(main())
