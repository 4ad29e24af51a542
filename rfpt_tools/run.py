"""``rfpt-run``: the paper's experiment as a closed loop of real ROS 2 nodes over DDS.

Starts the controller node and the plant side (simulator node) as separate processes that talk over
``joint_states`` / ``rfpt/command``, collects the controller's labelled internals over DDS in this
process, and prints the same indices as ``rfpt-experiment`` (in lockstep mode: the same numbers).
Traffic stays on this host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless set) on
``ROS_DOMAIN_ID`` (``--domain-id``, else the environment, else 42).

``--namespace /b1`` puts the whole bench under ``/b1`` (every node started with
:func:`rfpt_common.node_params.bench_ros_args`: ``__ns:=/b1`` and ``/clock:=/b1/clock``), so
several benches run side by side on one domain without mixing. In lockstep every node that consumes
the sim's clock (controller, recorder) runs with ``use_sim_time``; the sim is the clock.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sys
import tempfile
import threading
import time

import numpy as np

from rfpt_common.cliutil import error_exit
from rfpt_common.contract import (COMMAND, INTERNALS, LABEL_COMMAND, LABEL_DELAY_FRACTION, LABEL_ERROR,
                                  RECORD_LOOP_SUB_QOS)
from rfpt_common.node_params import normalize_namespace
from rfpt_common.paramspec import ParamError
from rfpt_controller.indices import tracking_indices
from rfpt_common.native import NativeLibraryError, require_engine
from rfpt_controller.supervisor import AT_LIMIT_MARGIN_PWM, exit_code, supervision_fields
from rfpt_sim.experiment import add_engine_argument, add_experiment_arguments, config_from_args
from rfpt_tools.intruders import EventWatch, intruder_exit, name_clashes
from rfpt_tools.run_bench import (DEFAULT_DOMAIN_ID, Bench, RunOptions, child_error_line, plant_side,  # noqa: F401
                                  ros_environment)


class InternalsCollector:
    """Collects (stamp, e, command) from ``rfpt/internals`` over DDS in a thread of this process.

    ``span_ns``: :meth:`last_value` reads the newest message stamped at most this long after the
    first one (the run's own samples: after the run the plant side is stopped or DISARMED — the
    board then echoes PWM 0, which would drive the delay estimate to 1); None: the newest at all.
    """

    def __init__(self, reliable: bool = True, namespace: str = '', span_ns: int | None = None):
        import rclpy
        from sensor_msgs.msg import JointState

        from rfpt_common.fast_loop import DirectSubscription

        self._rclpy = rclpy
        self._ctx = rclpy.context.Context()
        rclpy.init(context=self._ctx)
        self.node = rclpy.create_node('rfpt_run_collector', namespace=namespace or '/', context=self._ctx)
        # Best effort with a deep history: a reliable reader (acknowledgements) slows the lockstep
        # loop (docs/BENCHMARKS.md, "Measurements behind choices in the code"); rfpt-run reports
        # any sample that is missing (missing_internals).
        qos = INTERNALS.sub_qos if reliable else RECORD_LOOP_SUB_QOS
        self.sub = DirectSubscription(self.node, JointState, INTERNALS.name, qos.profile, raw=True)
        self.stamps: list[int] = []
        self.errors: list[float] = []
        self.commands: list[float] = []
        self._last = None
        self._span_ns = span_ns
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name='collector', daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        import struct

        from rfpt_common.cdr import decode_joint_state

        take = self.sub.take
        stamp_at = struct.Struct('<iI').unpack_from
        f64_at = struct.Struct('<d').unpack_from
        size = off = off_u = None  # fast path: fixed layout while the labels do not change
        while not self._stop.is_set():
            data = take(0.05)
            if data is None:
                continue
            if len(data) != size:
                msg = decode_joint_state(data)
                names = list(msg.name)
                i = names.index(LABEL_ERROR)
                j = names.index(LABEL_COMMAND) if LABEL_COMMAND in names else -1
                size = len(data)
                # position is the last float64 block before the two empty sequences (2 × u32)
                off = size - 8 - 8 * len(msg.position) + 8 * i
                off_u = off + 8 * (j - i)
                if f64_at(data, off)[0] != msg.position[i] or len(msg.velocity) or len(msg.effort) or j < 0:
                    size = None
                self.stamps.append(msg.stamp_ns)
                self.errors.append(float(msg.position[i]))
                self.commands.append(float(msg.position[j]) if j >= 0 else math.nan)
            else:
                sec, nsec = stamp_at(data, 4)
                self.stamps.append(sec * 1_000_000_000 + nsec)
                self.errors.append(f64_at(data, off)[0])
                self.commands.append(f64_at(data, off_u)[0])
            if self._span_ns is None or self.stamps[-1] - self.stamps[0] <= self._span_ns:
                self._last = data

    def count(self) -> int:
        """Messages received so far."""
        return len(self.stamps)

    def last_value(self, label: str) -> float | None:
        """The labelled internal of the newest message within ``span_ns`` (None if none arrived or
        no such label)."""
        from rfpt_common.cdr import decode_joint_state

        if self._last is None:
            return None
        msg = decode_joint_state(self._last)
        names = list(msg.name)
        return float(msg.position[names.index(label)]) if label in names else None

    def close(self) -> None:
        """Stop the thread and the private rclpy context."""
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.sub.destroy()
        self.node.destroy_node()
        self._rclpy.shutdown(context=self._ctx)


def run_closed_loop(cfg, opts: RunOptions | None = None) -> dict:
    """Run the controller and a plant side for ``cfg.seconds``; return indices and loop statistics.

    The pipeline: the bench's processes start (:class:`~rfpt_tools.run_bench.Bench`, the plant side
    of ``opts.plant``), the loop runs to its end while every child is watched, everything stops
    (the bridge DISARMs first), and the result is scored from the controller's internals received
    here. Every child gets SIGTERM from the kernel if this process dies. With ``opts.record`` the
    result has the recorder's counts under ``recording``; with ``opts.trace`` the latency legs under
    ``latency_breakdown_us`` (docs/TIMING.md).

    Raises
    ------
    ValueError
        Impossible options (:meth:`RunOptions.checked`).
    RuntimeError
        A node failed to start or the run did not complete within ``timeout_s``.
    """
    opts = (opts or RunOptions()).checked(cfg.seconds)
    env = ros_environment(opts.domain_id)
    os.environ['ROS_DOMAIN_ID'] = env['ROS_DOMAIN_ID']
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = env['ROS_AUTOMATIC_DISCOVERY_RANGE']
    tmp = tempfile.mkdtemp(prefix='rfpt-run-')
    # on failure the directory stays: the error message points at the node logs in it
    bench = Bench(cfg, opts, tmp)
    side = plant_side(bench)
    # the run's n samples span (n - 1)·δt; what comes after is the stop (plant side DISARMED)
    collector = InternalsCollector(reliable=False, namespace=opts.namespace,
                                   span_ns=int(round((bench.n - 1) * cfg.controller['dt_s'] * 1e9)))
    events = EventWatch(collector.node)   # intruders reported by the nodes (rfpt_tools.intruders)
    completed = False
    try:
        try:
            timing = _run_loop(bench, side, collector, events)
            summary = side.finish()
        except RuntimeError as exc:
            events.raise_if_ambiguous(wait_s=1.0)   # the cause, if a node latched an ambiguity (and failed on it)
            seen = events.intruders()
            if seen:   # a run that failed beside an intruder names it too
                raise RuntimeError(f'{exc}; intruders seen: ' + '; '.join(
                    i.get('message') or i.get('node', '?') for i in seen)) from None
            raise
        completed = True
    finally:
        side.stop(completed)
        bench.stop()
        events.close()
        collector.close()
    fields = side.result_fields(summary)
    # the supervisor's degrades and safe stop, as the controller published them on rfpt/events
    out = _score(bench, collector, [ev for who, ev in events.events() if who.endswith(': supervisor')],
                 ended_early=bool(fields.get('board_fault')))
    out['intruders'] = events.intruders()
    out.update(timing)
    out.update(fields)
    out.update(_trace_fields(bench))
    if opts.record:
        out['recording'] = bench.recording()
    shutil.rmtree(tmp, ignore_errors=True)
    return out


def _run_loop(bench: Bench, side, collector, events) -> dict:
    """Start the processes, wait until the loop's readers matched, run the loop to its end; timing.

    Stops early (RuntimeError) when a child fails, the run overruns ``timeout_s`` or a node reports
    a latched ambiguity (:meth:`~rfpt_tools.intruders.EventWatch.raise_if_ambiguous`).
    """
    opts, t0 = bench.opts, time.monotonic()
    side.start_early()
    if not opts.composed:
        bench.start_controller()
    if opts.record:
        bench.start_recorder()
    if opts.foxglove:
        bench.start_viewer()
    # samples published before the collector (recorder, viewer) matched would be lost: wait for them
    deadline = time.monotonic() + 30.0
    command_readers = bench.joint_state_readers() - 1   # the recorder's and the viewer's
    while collector.node.count_publishers(INTERNALS.name) == 0 or (
            collector.node.count_subscribers(COMMAND.name) < command_readers):
        bench.check_alive()
        if time.monotonic() > deadline:
            raise RuntimeError('controller did not come up within 30 s')
        time.sleep(0.05)
    time.sleep(0.5)
    _refuse_name_clashes(bench, collector)
    t_loop = time.monotonic()
    side.start(collector)
    progress = _Progress(bench, collector, t0) if opts.progress else None
    while side.running(collector):
        time.sleep(0.1)
        bench.check_alive()
        events.raise_if_ambiguous()
        if time.monotonic() - t0 > opts.timeout_s:
            raise RuntimeError(f'run did not finish within {opts.timeout_s:.0f} s; see {bench.plant_log.name}')
        if progress:
            progress.update()
    wall, loop_wall = time.monotonic() - t0, time.monotonic() - t_loop
    # let the last internals arrive (reliable, in flight)
    deadline = time.monotonic() + 2.0
    while collector.count() < bench.n and time.monotonic() < deadline:
        time.sleep(0.02)
    if progress:
        print(file=sys.stderr)
    return {'wall_s': wall, 'loop_wall_s': loop_wall, 'realtime_factor': bench.cfg.seconds / loop_wall}


#: How long a clash of node names may last before rfpt-run refuses to start [s]: the graph still
#: lists a node that stopped a moment ago until its participant's end is announced.
NAME_CLASH_WAIT_S = 5.0


def _refuse_name_clashes(bench: Bench, collector) -> None:
    """No other node may carry an authorized name before the plant side starts.

    Raises
    ------
    RuntimeError
        Another bench or an impersonator on the domain and namespace (its names and counts).
    """
    own = {'controller': 1, 'bridge': 1} if bench.opts.composed else {'controller': 1}
    clashes = name_clashes(collector.node, bench.opts.namespace, own)
    deadline = time.monotonic() + NAME_CLASH_WAIT_S
    while clashes and time.monotonic() < deadline:   # a node that just stopped may still be listed
        time.sleep(0.1)
        clashes = name_clashes(collector.node, bench.opts.namespace, own)
    if clashes:
        raise RuntimeError(f"refused to start the plant side: ROS_DOMAIN_ID {bench.env['ROS_DOMAIN_ID']}, namespace "
                           f"{bench.opts.namespace or '/'}: {', '.join(clashes)}: another bench or an impersonator "
                           '(or one that died within its DDS lease) shares them (docs/BENCH.md §5); use another '
                           '--domain-id or --namespace')


class _Progress:
    """The progress line on stderr, every 2 s."""

    def __init__(self, bench: Bench, collector, t0: float):
        self.bench, self.collector, self.t0, self.last = bench, collector, t0, time.monotonic()

    def update(self) -> None:
        now = time.monotonic()
        if now - self.last < 2.0:
            return
        self.last = now
        cfg, n, done = self.bench.cfg, self.bench.n, self.collector.count()
        print(f'\r[rfpt-run] {self.bench.opts.mode}: {done * cfg.controller["dt_s"]:6.1f} / {cfg.seconds:g} s '
              f'simulated ({100.0 * done / n:5.1f} %), {now - self.t0:5.1f} s wall', end='', file=sys.stderr,
              flush=True)


def _score(bench: Bench, collector, supervisor_events: list, ended_early: bool = False) -> dict:
    """The Table-1 indices of the received internals, the run's identity and supervision fields
    (``ended_early``: a board trip ended the run, so the missing samples are not worth a warning)."""
    cfg, opts, n = bench.cfg, bench.opts, bench.n
    stamps = np.asarray(collector.stamps, dtype=np.int64)
    errors = np.asarray(collector.errors, dtype=float)
    commands = np.asarray(collector.commands[:stamps.size], dtype=float)
    order = np.argsort(stamps, kind='stable')
    stamps, errors, commands = stamps[order], errors[order], commands[order]
    if stamps.size == 0:
        raise RuntimeError('no controller internals received')
    if stamps.size < n and not ended_early:
        why = ('' if opts.mode == 'lockstep' else ' (in realtime mostly steps the controller never made: a joint '
               'state that arrived while it was busy is replaced by the next one)')
        print(f'rfpt-run: warning: {n - stamps.size} of {n} controller samples were not received{why}; '
              'the indices cover the rest', file=sys.stderr)
    # lockstep stamps are sim time from 0; realtime stamps are wall clock from the first tick
    t = (stamps - (0 if opts.mode == 'lockstep' else stamps[0])) * 1e-9
    window = cfg.scoring_window()
    if not np.any((t >= window[0] - 1e-9) & (t < window[1] - 1e-9)):
        if not ended_early:
            print(f'rfpt-run: warning: no controller sample inside the scoring window {window[0]:g}:{window[1]:g} s '
                  f'(the last one received at {t[-1]:.3f} s): no indices', file=sys.stderr)
        out = {'e_max': None, 'mu_e': None, 'sigma_e': None, 'samples': 0}   # stopped before the window
    else:
        out = tracking_indices(t, errors, window)
    out.update({'window_s': list(window), 'plant': opts.plant, 'steps': cfg.controller['steps'],
                'spring': cfg.plant['spring_enabled'], 'mode': opts.mode, 'controller_steps_received': int(stamps.size),
                'missing_internals': int(max(n - stamps.size, 0)), 'domain_id': int(bench.env['ROS_DOMAIN_ID']),
                'namespace': opts.namespace or '/',
                # the controller's final estimate of when its commands act (docs/TIMING.md)
                'command_delay_fraction': collector.last_value(LABEL_DELAY_FRACTION)})
    # share of the scored window's commands with |PWM| at its limit (as rfpt-experiment counts it)
    scored = (t >= window[0]) & (t < window[1])
    at_lim = np.abs(commands[scored]) >= cfg.controller['pwm_limit'] - AT_LIMIT_MARGIN_PWM
    out.update(supervision_fields(supervisor_events, float(at_lim.mean()) if at_lim.size else None))
    if out['safe_stop'] and out['safe_stop']['t_s'] is not None:
        # what the controller commanded after the step that stopped it: PWM 0, latched
        after = t > out['safe_stop']['t_s'] + 1e-9
        out['after_safe_stop'] = {'commands': int(after.sum()),
                                  'max_abs_pwm': float(np.abs(commands[after]).max()) if after.any() else None}
    return out


def _trace_fields(bench: Bench) -> dict:
    """``latency_breakdown_us`` of a traced realtime run (sim or emulator)."""
    opts, logs = bench.opts, bench.logs
    if not opts.trace or opts.mode != 'realtime' or opts.plant == 'serial':
        return {}
    if opts.plant == 'sim':
        from rfpt_common.looptrace import loop_breakdown

        with np.load(os.path.join(logs, 'sim-trace.npz')) as ps, np.load(os.path.join(logs, 'controller-trace.npz')) as cs:
            return {'latency_breakdown_us': loop_breakdown(dict(ps), dict(cs))}
    from rfpt_common.looptrace import bridge_breakdown

    with np.load(os.path.join(logs, 'board-trace.npz')) as gs, np.load(os.path.join(logs, 'bridge-trace.npz')) as bs, \
            np.load(os.path.join(logs, 'controller-trace.npz')) as cs:
        return {'latency_breakdown_us': bridge_breakdown(dict(gs), dict(bs), dict(cs), composed=opts.composed)}


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog='rfpt-run', description=__doc__.splitlines()[0])
    add_experiment_arguments(ap)
    add_engine_argument(ap)
    ap.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep',
                    help='lockstep: deterministic, sim time (default); realtime: 1 kHz wall clock')
    ap.add_argument('--domain-id', type=int, help=f'ROS_DOMAIN_ID (default: environment, else {DEFAULT_DOMAIN_ID})')
    ap.add_argument('--namespace', default='', metavar='NS',
                    help='run the bench under this ROS namespace (e.g. /b1): benches in different namespaces '
                         'share a domain without mixing')
    ap.add_argument('--no-progress', action='store_true', help='no progress line on stderr')
    ap.add_argument('--log-dir', help='where node logs (and the --trace files) go (default: a temp dir)')
    ap.add_argument('--plant', choices=('sim', 'emulator', 'serial'), default='sim',
                    help='sim: simulator node (default); emulator: firmware core on a pseudo-terminal behind the '
                         'serial bridge; serial: the real Teensy on --port (both realtime only)')
    ap.add_argument('--port', help='serial port of the Teensy for --plant serial (/dev/serial/by-id/...)')
    ap.add_argument('--record', metavar='FILE.mcap', help='record every testbench topic to this MCAP file')
    ap.add_argument('--overwrite', action='store_true', help='replace an existing --record file')
    ap.add_argument('--foxglove', nargs='?', const='127.0.0.1:8765', metavar='[HOST:]PORT',
                    help='watch and tune the run live in Foxglove: rfpt-foxglove serves the bench topics and the '
                         'controller\'s and sim\'s parameters on this address (default 127.0.0.1:8765, localhost '
                         'only; docs/FOXGLOVE.md)')
    ap.add_argument('--report', action='store_true',
                    help='with --record: write the report (indices + figures) next to the recording')
    ap.add_argument('--trace', action='store_true',
                    help='realtime (sim or emulator): time-stamp every step in the nodes and print the '
                         'command latency split into its legs (docs/TIMING.md)')
    ap.add_argument('--separate-controller', action='store_true',
                    help='--plant serial|emulator: the controller in its own process, commands over DDS (default: '
                         'in the bridge\'s process, rfpt-bridge-controller, the CMD written from the serial reader)')
    ap.add_argument('--host-latency-ms', type=float, default=0.0, metavar='MS',
                    help='--plant emulator: every byte from the host reaches the emulated board MS later (the '
                         'emulator\'s --delay-ms, direction to_mcu): a host that answers late (default 0)')
    ap.add_argument('--cpu-dma-latency-us', type=int, metavar='US',
                    help='realtime: the Linux PM QoS request (/dev/cpu_dma_latency) the node timing the loop holds '
                         'while it runs; no CPU enters an idle state slower to leave than this (default 0 in '
                         'realtime: the CPUs poll when idle, docs/TIMING.md; -1: leave the system as it is)')
    return ap


def _options(ns) -> RunOptions:
    """The validated run options of the command line.

    Raises
    ------
    ParamError
        A bad value (its name and the valid range).
    """
    if ns.cpu_dma_latency_us is not None:
        from rfpt_common.realtime import CPU_DMA_LATENCY_PARAM

        CPU_DMA_LATENCY_PARAM.coerce(ns.cpu_dma_latency_us)
    if ns.domain_id is not None and not 0 <= ns.domain_id <= 232:
        raise ParamError('domain_id', f'must be in [0, 232], got {ns.domain_id}')
    try:
        normalize_namespace(ns.namespace)
    except ValueError as exc:
        raise ParamError('namespace', str(exc)) from None
    if ns.foxglove is not None:
        from rfpt_record.live_view import parse_address

        try:
            parse_address(ns.foxglove)
        except ValueError as exc:
            raise ParamError('foxglove', str(exc)) from None
    if ns.record:
        from rfpt_common.cliutil import output_path_problem

        problem = output_path_problem(ns.record, ns.overwrite)
        if problem and 'does not exist' not in problem:   # a missing directory is created
            raise ParamError('record', problem)
    return RunOptions(mode=ns.mode, domain_id=ns.domain_id, progress=not ns.no_progress, log_dir=ns.log_dir,
                      record=ns.record, plant=ns.plant, port=ns.port, trace=ns.trace, overwrite=ns.overwrite,
                      namespace=ns.namespace, separate_controller=ns.separate_controller,
                      cpu_dma_latency_us=ns.cpu_dma_latency_us, foxglove=ns.foxglove,
                      host_latency_ms=ns.host_latency_ms)


def main(args=None) -> int:
    """Entry point of ``rfpt-run``."""
    ns = _parser().parse_args(args)
    try:
        cfg = config_from_args(ns)
        require_engine(cfg.engine)
        opts = _options(ns)
    except (ParamError, NativeLibraryError) as exc:
        return error_exit('rfpt-run', exc)
    try:
        if ns.record:
            os.makedirs(os.path.dirname(os.path.abspath(ns.record)), exist_ok=True)
        res = run_closed_loop(cfg, opts)
    except (RuntimeError, ValueError, OSError) as exc:
        return error_exit('rfpt-run', exc, 1)
    except KeyboardInterrupt:
        print('rfpt-run: interrupted', file=sys.stderr)
        return 130
    # every reason is printed; a safe stop or a board trip (3) outranks an intruder (1)
    code = intruder_exit(res)
    if res.get('safe_stop'):
        print(f"rfpt-run: {res['safe_stop']['message']}", file=sys.stderr, flush=True)
        code = max(code, exit_code(res))
    code = max(code, _stop_code(res))
    if ns.json:
        if ns.record and ns.report:
            res['report'] = _report_json(ns)
        print(json.dumps(res), flush=True)
        return code
    print(format_result(res), flush=True)
    if ns.record and ns.report:
        from rfpt_record.report import main as report_main

        print()
        return report_main([ns.record] + (['--window', ns.window] if ns.window else [])
                           + (['--overwrite'] if ns.overwrite else [])) or code
    return code


def _stop_code(res: dict) -> int:
    """Exit code of a completed run: :data:`~rfpt_bridge.board_limits.EXIT_BOARD_FAULT` (and the reason on
    stderr) when the board latched a trip of its own, else 0."""
    fault = res.get('board_fault')
    if not fault:
        return 0
    from rfpt_bridge.board_limits import EXIT_BOARD_FAULT

    print(f"rfpt-run: error: {fault['message']}", file=sys.stderr, flush=True)
    return EXIT_BOARD_FAULT


def format_result(res: dict) -> str:
    """The human summary of a run: indices, then timing, latency legs, link and recording lines."""
    w = res['window_s']
    indices = ('  '.join(f'{k}={res[k]:.5f} rad' for k in ('e_max', 'mu_e', 'sigma_e')) if res['samples']
               else 'not scored (the run stopped before the window)')
    lines = [f"{res['mode']} s={res['steps']} spring={'on' if res['spring'] else 'off'} window {w[0]:g}-{w[1]:g} s: "
             f"{indices}  ({res['steps_run']} steps in {res['wall_s']:.1f} s, {res['realtime_factor']:.2f}x real time)"]
    if res['mode'] == 'realtime' and res.get('miss_ratio') is not None:
        lat = res['latency_us']
        lines.append(f"  {res['plant']}: deadline misses {res['deadline_misses']} ({100 * res['miss_ratio']:.2f} %), "
                     f"latency p50 {lat['p50']:.0f} us, p99 {lat['p99']:.0f} us, max {lat['max']:.0f} us")
        held = res.get('cpu_dma_latency') or {}
        if held.get('requested_us', -1) >= 0:
            lines.append(f"  cpu_dma_latency: {held['requested_us']} us "
                         + ('held' if held['held'] else f"refused ({held['reason']}): idle CPUs wake slower"))
    if res.get('latency_breakdown_us'):
        lines.append('  latency legs p50/p99 [us]: ' + ', '.join(
            f"{k} {v['p50']:.0f}/{v['p99']:.0f}" for k, v in res['latency_breakdown_us'].items() if isinstance(v, dict)))
    if res.get('link'):
        lk = res['link']
        lines.append('  link: ' + ', '.join(f'{k} {v}' for k, v in lk.items() if 'error' in k or k.startswith('gap')))
    if res.get('board_fault'):
        lines.append(f"  board fault: {res['board_fault']['message']}")
    from rfpt_sim.experiment import supervision_lines

    lines += supervision_lines(res)
    if 'recording' in res:
        r = res['recording']
        lines.append(f"  recorded {r['written']} messages to {r['path']} ({r['dropped']} dropped, {r['lost']} lost in "
                     f"transport): " + ', '.join(f'{t} {n}' for t, n in r['counts'].items()))
    return '\n'.join(lines)


def _report_json(ns) -> dict:
    import contextlib
    import io

    from rfpt_record.report import main as report_main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = report_main([ns.record, '--json'] + (['--window', ns.window] if ns.window else []))
    return json.loads(buf.getvalue()) if code == 0 else {'error': f'rfpt-report exit {code}'}


if __name__ == '__main__':
    raise SystemExit(main())
