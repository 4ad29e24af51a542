"""``rfpt-bringup``: first contact with a bench, from a flashed board to a fitted parameter file (no rclpy).

Phases, in order, each with a verdict and a plain-language reason (docs/BRINGUP.md):

1. **link** (emulator, serial): the board answers, its protocol version is the host's, its trip
   limits are in force; telemetry period and command lag measured (0.5 s armed at PWM 0).
2. **wiring**: :class:`rfpt_tools.wiring.WiringCheck` (does the encoder count the way the motor
   turns?). A failed wiring phase ends the bring-up, naming the fault; no later phase runs.
3. **breakaway**: slow PWM ramps both ways from rest; the break-away PWM each way.
4. **friction**: the designed open-loop excitation (rfpt_tools/bringup_phases.py) and the fit of
   inertia, Coulomb, static and viscous friction, dead zone and backlash with a 95 % interval each
   (rfpt_tools/bringup_fit.py).

Every phase has a PWM ceiling, a travel window and a time limit (:data:`PHASE_LIMITS`), sent to the
board as its trip limits over the serial link; whatever ends a phase (Ctrl-C included) leaves PWM
0 and the output names the phase. ``--out`` writes the fitted plant as a ``sim:`` parameter file for
``rfpt-experiment`` / ``rfpt-run --params-file``.

Exit 0: every phase passed; 1: a phase failed (named); 2: bad input; 130: interrupted (phase named).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from typing import Optional

from rfpt_tools.bringup_phases import PhaseLimits, breakaway_check, breakaway_pwm, friction_program
from rfpt_tools.wiring import WiringCheck

PROG = 'rfpt-bringup'

#: The bounds of each phase (the board trips above the ceiling, outside the window).
PHASE_LIMITS = {
    'link': PhaseLimits(pwm_ceiling=1.0, travel_rad=0.5, time_s=3.0),
    'wiring': PhaseLimits(pwm_ceiling=200.0, travel_rad=1.0, time_s=12.0),
    'breakaway': PhaseLimits(pwm_ceiling=200.0, travel_rad=2.0, time_s=15.0),
    'friction': PhaseLimits(pwm_ceiling=230.0, travel_rad=2.0 * math.pi, time_s=40.0),
}


def phase(name: str, passed: bool, reason: str, seconds: float = 0.0, **details) -> dict:
    """One phase's verdict as plain data."""
    return {'phase': name, 'passed': bool(passed), 'reason': reason, 'seconds': round(float(seconds), 3), **details}


def link_verdict(info: dict) -> dict:
    """The link phase's verdict from :meth:`rfpt_tools.bringup_bench.SerialBench.link_check`."""
    tick_ms = info['tick_period_us'] * 1e-3
    problems = []
    if info['protocol_version'] != info['host_protocol_version']:
        problems.append(f"protocol v{info['protocol_version']} (this host speaks v{info['host_protocol_version']}: "
                        'flash the firmware of this release)')
    if not info['limits_in_force']:
        problems.append('the board has no trip limits of its own (firmware before 4.0)')
    if not info['frames']:
        problems.append('no telemetry while armed')
    elif not abs(info['period_mean_ms'] - tick_ms) <= 0.1 * tick_ms:
        problems.append(f"telemetry every {info['period_mean_ms']:.3f} ms on average, the board's tick is {tick_ms:g} ms")
    if info['cmds_late_fraction'] > 0.05:
        problems.append(f"{100 * info['cmds_late_fraction']:.1f} % of the commands acted a tick late or more")
    timing = (f"firmware {info['firmware_version']}, protocol v{info['protocol_version']}, telemetry every "
              f"{info['period_mean_ms']:.3f} ms (max {info['period_max_ms']:.2f} ms), commands late "
              f"{100 * info['cmds_late_fraction']:.1f} %")
    if problems:
        return phase('link', False, '; '.join(problems) + f' ({timing})', 0.5, link=info)
    return phase('link', True, f'the board answers: {timing}; trips in force: {info["board_limits"]}', 0.5, link=info)


def _stopped(name: str, rec) -> Optional[dict]:
    """The failed verdict of a phase its guard or the board stopped (None if neither did)."""
    if rec.fault:
        return phase(name, False, f'the board tripped ({rec.fault}): it holds PWM 0 until the next ARM', rec.seconds)
    if rec.stop:
        return phase(name, False, f'stopped: {rec.stop}; PWM 0', rec.seconds)
    return None


def run_wiring(bench) -> dict:
    """The wiring phase."""
    check = WiringCheck(dt_s=bench.dt_s)
    rec = bench.run('wiring', check, PHASE_LIMITS['wiring'])
    bad = _stopped('wiring', rec)
    if bad:
        return bad
    res = check.result()
    reason = res.reason + (f'; fix: {res.fix}' if res.fix else '') + f'; counts per revolution {res.counts_per_rev}'
    return phase('wiring', res.passed, reason, rec.seconds, verdict=res.verdict, ramps=res.ramps)


def run_breakaway(bench, recordings: list) -> dict:
    """The dead-zone and break-away phase: the break-away PWM each way."""
    lim = PHASE_LIMITS['breakaway']
    rec = bench.run('breakaway', breakaway_check(lim.pwm_ceiling), lim)
    bad = _stopped('breakaway', rec)
    if bad:
        return bad
    found = breakaway_pwm(rec.counts, rec.applied_pwm)
    if len(found) != 2 or None in found:
        return phase('breakaway', False, f'the shaft did not break away both ways below |PWM| {lim.pwm_ceiling:g} '
                     f'(break-away: {found}): the load is stiffer than a free shaft, or the driver is weak', rec.seconds)
    recordings.append(rec)
    up, down = found
    return phase('breakaway', True, f'breaks away from rest at PWM {up:+g} and {down:+g} (dead zone plus static '
                 'friction; the fit separates them)', rec.seconds, breakaway_pwm=[up, down])


def run_friction(bench, recordings: list, breakaway: list, base: dict, engine: str,
                 twins: Optional[int] = None) -> dict:
    """The friction and inertia phase: the designed excitation, then the fit."""
    from rfpt_sim.fit_plant import FitError
    from rfpt_tools.bringup_fit import fit_recordings, summary_rows

    lim = PHASE_LIMITS['friction']
    rec = bench.run('friction', friction_program(max(abs(u) for u in breakaway), lim.pwm_ceiling, bench.dt_s), lim)
    bad = _stopped('friction', rec)
    if bad:
        return bad
    recordings.append(rec)
    try:
        res = fit_recordings(recordings, base, bench.q0_rad, bench.rad_per_count, engine=engine, twins=twins)
    except FitError as exc:
        return phase('friction', False, f'the fit failed: {exc}', rec.seconds)
    rms_counts = res['rms_error_rad'] / bench.rad_per_count
    return phase('friction', True, f"fitted {len(res['params'])} parameters on {res['segments']} moves from rest; "
                 f'the fitted plant re-simulates them to {rms_counts:.1f} counts RMS', rec.seconds,
                 rms_error_rad=res['rms_error_rad'], table=summary_rows(res), plant=res['plant'])


def run_phases(bench, base: dict, engine: str, progress=None, twins: Optional[int] = None) -> list:
    """All phases in order, stopping at the first that fails; the bench ends at PWM 0.

    Raises
    ------
    KeyboardInterrupt
        With ``bench.phase`` naming the phase that was running (the bench at PWM 0).
    """
    say = progress or (lambda _text: None)
    out, recordings = [], []
    steps = (['link'] if bench.kind == 'serial' else []) + ['wiring', 'breakaway', 'friction']
    for i, name in enumerate(steps, 1):
        bench.phase = name
        lim = PHASE_LIMITS[name]
        say(f'[{i}/{len(steps)}] {name} ({lim.text()}) ...')
        t0 = time.monotonic()
        if name == 'link':
            res = link_verdict(bench.link_check(lim))
        elif name == 'wiring':
            res = run_wiring(bench)
        elif name == 'breakaway':
            res = run_breakaway(bench, recordings)
        else:
            res = run_friction(bench, recordings, out[-1]['breakaway_pwm'], base, engine, twins)
        res['wall_s'] = round(time.monotonic() - t0, 3)
        out.append(res)
        say(f"      {'ok' if res['passed'] else 'FAILED'}: {res['reason']}")
        if not res['passed']:
            break
    bench.phase = ''
    return out


# ---------------------------------------------------------------------------- command line
def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    ap.add_argument('--plant', choices=('sim', 'emulator', 'serial'), default='sim',
                    help='the simulated plant, the emulated board (firmware core on a pseudo-terminal), or a board')
    ap.add_argument('--port', help='serial port of the board for --plant serial (/dev/serial/by-id/...)')
    ap.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                    help='sim/emulator: a plant parameter of the bench (e.g. motor_reversed=true); repeatable')
    ap.add_argument('--params-file', action='append', default=[], metavar='FILE',
                    help="sim/emulator: the bench's plant from a 'sim:' parameter file; repeatable")
    ap.add_argument('--out', metavar='FILE.yaml', help="write the fitted plant as a 'sim:' parameter file")
    ap.add_argument('--overwrite', action='store_true', help='replace an existing --out or --report file')
    ap.add_argument('--report', metavar='FILE', help='write a Markdown report with a figure of each phase')
    ap.add_argument('--record', metavar='FILE.mcap', help="record every phase's joint states (MCAP)")
    ap.add_argument('--engine', choices=('native', 'python'), default='native', help='plant of the sim and the fit')
    ap.add_argument('--twins', type=int, default=None, metavar='N',
                    help='simulated twins of the fitted plant that widen the intervals (default 3; 0: the '
                         'statistical interval only, one fit)')
    ap.add_argument('--json', action='store_true', help='print the result as one JSON object')
    ap.add_argument('--quiet', action='store_true', help='no progress lines on stderr')
    return ap


def _bench_plant(ns) -> dict:
    """The plant of a simulated or emulated bench: params files, then ``--set``."""
    from rfpt_common.paramspec import load_ros_params_yaml
    from rfpt_sim.params import PLANT_PARAMS
    from rfpt_tools.wiring import plant_overrides

    plant: dict = {}
    for path in ns.params_file:
        values = load_ros_params_yaml(path, ['sim', 'rfpt_sim'])
        plant.update({k: PLANT_PARAMS[k].coerce(v) for k, v in values.items() if k in PLANT_PARAMS})
    plant.update(plant_overrides(ns.set, False))
    PLANT_PARAMS.validate(plant)
    return plant


def _write_out(path: str, result: list, plant_desc: str) -> None:
    from rfpt_tools.bringup_fit import format_table
    from rfpt_tools.fit_plant import write_params_yaml

    fr = result[-1]
    header = [f'Plant identified by {PROG} ({plant_desc}); fitted with a 95 % interval each:',
              *format_table(fr['table']).splitlines(),
              'Use: rfpt-experiment --params-file THIS; rfpt-run --plant serial --params-file THIS']
    write_params_yaml(path, fr['plant'], header)


def _report(result: list, ns, interrupted: str = '') -> None:
    from rfpt_tools.bringup_fit import format_table

    passed = bool(result) and all(r['passed'] for r in result) and result[-1]['phase'] == 'friction'
    if ns.json:
        print(json.dumps({'passed': passed, 'interrupted_phase': interrupted, 'phases': result,
                          'out': ns.out or ''}, default=float), flush=True)
        return
    for r in result:
        print(f"{r['phase']}: {'ok' if r['passed'] else 'FAILED'}: {r['reason']}")
    if passed:
        print(format_table(result[-1]['table']))
        if ns.out:
            print(f'written: {ns.out} (rfpt-run --params-file {ns.out})')
    sys.stdout.flush()


def _run_bench(ns, plant: dict, say) -> tuple:
    """Build the bench of ``--plant``, run the phases; (result, interrupted phase, bench)."""
    import contextlib
    import tempfile

    with contextlib.ExitStack() as stack:
        if ns.plant == 'sim':
            from rfpt_tools.bringup_bench import SimBench

            bench = SimBench(plant, ns.engine)
        else:
            from rfpt_tools.bringup_bench import SerialBench

            values = {'port': ns.port}
            if ns.plant == 'emulator':
                values = _start_emulator(stack, plant, tempfile.mkdtemp(prefix='rfpt-bringup-'))
            bench = SerialBench(values)
        bench.phase = ''
        try:
            return run_phases(bench, {}, ns.engine, say, ns.twins), '', bench
        except KeyboardInterrupt:
            return [], bench.phase or 'start', bench


def _start_emulator(stack, plant: dict, tmp: str) -> dict:
    """The emulated board on a pseudo-terminal in ``tmp`` (stopped when ``stack`` closes); its bridge values."""
    import shutil

    from rfpt_bridge.board import BoardEmulator

    stack.callback(shutil.rmtree, tmp, True)
    emu = BoardEmulator(plant, link_path=os.path.join(tmp, 'tty'), log=lambda _s: None)
    emu.start()
    stack.callback(emu.fw.close)
    stack.callback(emu.stop)
    return {'port': os.path.join(tmp, 'tty'), 'counts_per_rev': emu.plant.params['encoder_counts_per_rev'],
            'initial_position_rad': emu.plant.params['initial_position_rad']}


def main(args=None) -> int:
    """Entry point of ``rfpt-bringup`` (module docstring)."""
    from rfpt_common.cliutil import error_exit, output_path_problem
    from rfpt_common.paramspec import ParamError

    argv = list(sys.argv[1:] if args is None else args)
    ns = _parser().parse_args(argv)
    try:
        if ns.plant == 'serial' and not ns.port:
            raise ParamError('port', '--plant serial needs --port')
        if ns.plant == 'serial' and (ns.set or ns.params_file):
            raise ParamError('set', '--set and --params-file describe a simulated or emulated bench, not a board')
        if ns.twins is not None and not 0 <= ns.twins <= 20:
            raise ParamError('twins', f'--twins: 0 to 20, got {ns.twins}')
        plant = _bench_plant(ns)
        for opt, path in (('out', ns.out), ('report', ns.report), ('record', ns.record)):
            problem = output_path_problem(path, ns.overwrite) if path else ''
            if problem:
                raise ParamError(opt, problem)
    except (ParamError, ValueError, OSError) as exc:
        return error_exit(PROG, exc)
    say = (lambda _t: None) if ns.quiet else (lambda t: print(f'{PROG}: {t}', file=sys.stderr, flush=True))
    try:
        result, interrupted, bench = _run_bench(ns, plant, say)
    except (RuntimeError, OSError) as exc:
        return error_exit(PROG, exc, 1)
    if interrupted:
        print(f'{PROG}: interrupted in phase {interrupted}: the bench is at PWM 0', file=sys.stderr, flush=True)
        _report(result, ns, interrupted)
        return 130
    passed = all(r['passed'] for r in result)
    if passed and ns.out:
        _write_out(ns.out, result, ns.plant)
    if ns.record:
        from rfpt_tools.bringup_report import write_recording

        from rfpt_record.mcap_writer import RecordingError

        try:
            write_recording(ns.record, bench.recorded, bench.rad_per_count, bench.q0_rad, ns.overwrite)
        except RecordingError as exc:
            return error_exit(PROG, exc, 1)
    if ns.report:
        from rfpt_tools.bringup_report import write_report

        write_report(ns.report, result, bench.recorded, bench.rad_per_count, ' '.join([PROG, *argv]))
    _report(result, ns)
    if not passed:
        print(f"{PROG}: phase {result[-1]['phase']} failed: {result[-1]['reason']}", file=sys.stderr, flush=True)
    return 0 if passed else 1


if __name__ == '__main__':
    raise SystemExit(main())
