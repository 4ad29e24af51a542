"""The processes of one ``rfpt-run``: options, the bench's files and children, and one object per plant side.

:class:`RunOptions` says how the loop runs (everything but the experiment's configuration);
:class:`Bench` owns the run's directory, parameter file, logs, environment and the controller and
recorder children; a plant side (:class:`SimSide`, :class:`BridgeSide` for the emulator and the real
board) starts, watches, stops and summarises what closes the loop. :mod:`rfpt_tools.run` strings
them together.
"""
from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass

from rfpt_common.node_params import bench_ros_args, normalize_namespace
from rfpt_common.paramspec import ros_params_lines, to_ros_params_yaml
from rfpt_controller.params import CONTROLLER_NODE_PARAMS, CONTROLLER_PARAMS
from rfpt_sim.params import PLANT_PARAMS, SIM_NODE_PARAMS
from rfpt_tools.lifecycle_client import LifecycleClient

DEFAULT_DOMAIN_ID = 42
PLANTS = ('sim', 'emulator', 'serial')
#: ``arm_timeout_s`` of the bridge in front of the emulated board [s] (the real board: the default).
EMULATOR_ARM_TIMEOUT_S = 1.0


@dataclass
class RunOptions:
    """How ``rfpt-run`` runs the loop.

    ``plant``: ``'sim'`` (the simulator node), ``'emulator'`` (the firmware core on a pseudo-terminal
    driving the same plant, behind the serial bridge) or ``'serial'`` (the real Teensy on ``port``).
    The last two run on the MCU clock (realtime only) with the controller in the bridge's process
    unless ``separate_controller``. ``record``: an MCAP file for every bench topic (an existing one
    only with ``overwrite``). ``foxglove``: ``[HOST:]PORT`` of an ``rfpt-foxglove`` server started beside
the run (docs/FOXGLOVE.md). ``trace``: per-step time stamps and the latency legs (realtime).
    ``cpu_dma_latency_us``: the PM QoS request of the node timing the loop; None: 0 in realtime, -1
    (nothing) in lockstep. ``host_latency_ms``: (emulator) every byte from the host reaches the
    emulated board this much later (``rfpt-emulator --delay-ms MS --fault-direction to_mcu``): the
    commands of a host that answers late. ``namespace``: the bench's ROS namespace. ``timeout_s``: None scales with
    the run's length.
    """

    mode: str = 'lockstep'
    domain_id: int | None = None
    progress: bool = True
    timeout_s: float | None = None
    log_dir: str | None = None
    record: str | None = None
    plant: str = 'sim'
    port: str | None = None
    trace: bool = False
    overwrite: bool = False
    namespace: str = ''
    separate_controller: bool = False
    cpu_dma_latency_us: int | None = None
    foxglove: str | None = None
    host_latency_ms: float = 0.0

    def checked(self, seconds: float) -> 'RunOptions':
        """A copy with the defaults resolved for a run of ``seconds``.

        Raises
        ------
        ValueError
            An impossible combination (with the reason).
        """
        if self.plant not in PLANTS:
            raise ValueError(f"plant must be sim, emulator or serial, got {self.plant!r}")
        if self.mode not in ('lockstep', 'realtime'):
            raise ValueError(f"mode must be lockstep or realtime, got {self.mode!r}")
        if self.plant != 'sim' and self.mode != 'realtime':
            raise ValueError(f'--plant {self.plant} runs on the MCU clock: use --mode realtime')
        if not (math.isfinite(self.host_latency_ms) and 0.0 <= self.host_latency_ms <= 1000.0):
            raise ValueError(f'--host-latency-ms must be in [0, 1000] ms, got {self.host_latency_ms}')
        if self.host_latency_ms and self.plant != 'emulator':
            raise ValueError('--host-latency-ms delays the bytes to the emulated board: only with --plant emulator')
        if self.plant == 'serial' and not self.port:
            raise ValueError('--plant serial needs --port PATH (e.g. /dev/serial/by-id/usb-Teensyduino_...)')
        if self.record:
            from rfpt_common.cliutil import output_path_problem

            problem = output_path_problem(self.record, self.overwrite)
            if problem:
                raise ValueError(f'--record: {problem}')
        if self.foxglove is not None:
            from rfpt_record.live_view import parse_address

            parse_address(self.foxglove)   # ValueError with the reason
        out = RunOptions(**self.__dict__)
        out.namespace = normalize_namespace(self.namespace)
        if out.cpu_dma_latency_us is None:
            out.cpu_dma_latency_us = 0 if self.mode == 'realtime' else -1
        if out.timeout_s is None:
            out.timeout_s = 60.0 + (4.0 if self.mode == 'lockstep' else 2.0) * seconds
        return out

    @property
    def composed(self) -> bool:
        """The controller runs inside the bridge's process (``rfpt-bridge-controller``)."""
        return self.plant != 'sim' and not self.separate_controller


def ros_environment(domain_id: int | None) -> dict:
    """Environment for the child nodes: localhost discovery, the chosen domain."""
    env = dict(os.environ)
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_DOMAIN_ID', str(DEFAULT_DOMAIN_ID))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return env


def die_with_parent() -> None:
    """``preexec_fn`` of every child: the kernel sends it SIGTERM when rfpt-run dies.

    ``prctl(PR_SET_PDEATHSIG, SIGTERM)``: even a SIGKILLed rfpt-run leaves no controller or
    recorder behind to record the next run on the domain (the children end cleanly on SIGTERM:
    summaries written, the recording closed). If the parent is already gone, exit at once.
    """
    import ctypes

    parent = os.getppid()
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:
        os._exit(1)


def child_error_line(log_path: str) -> str:
    """The child's own account of its failure: the last error line of its log (``''`` if none).

    Lines the nodes print for a failure (``rfpt-emulator: error: ...``, ``[ERROR] [...] [bridge]: ...``,
    the last line of a Python traceback) are picked; the last one found wins.
    """
    try:
        with open(log_path, encoding='utf-8', errors='replace') as fh:
            lines = fh.read().splitlines()[-200:]
    except OSError:
        return ''
    found = ''
    in_traceback = False
    for line in lines:
        text = line.strip()
        if text.startswith('Traceback (most recent call last)'):
            in_traceback = True
            continue
        if in_traceback and text and not line.startswith((' ', '\t')):
            found, in_traceback = text, False   # the exception line that ends the traceback
            continue
        if re.search(r'(^|[\s:\[])(error|ERROR|FATAL)\b', text) and not in_traceback:
            found = text
    return found


def failed(what: str, log_path: str) -> RuntimeError:
    """RuntimeError for a failed child, with its own error line and where its log is."""
    line = child_error_line(log_path)
    return RuntimeError(f'{what}: {line} (log: {log_path})' if line else f'{what}; see {log_path}')


def stop_child(proc: subprocess.Popen | None, timeout_s: float = 5.0) -> None:
    """SIGINT, then SIGKILL after ``timeout_s``: a child this run started."""
    if proc is None or proc.poll() is not None:
        return
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _first_line_with(path: str, prefix: str) -> str:
    """The first line of the file at ``path`` that starts with ``prefix`` (``''``: none yet)."""
    try:
        with open(path, encoding='utf-8', errors='replace') as fh:
            return next((line.strip() for line in fh if line.startswith(prefix)), '')
    except OSError:
        return ''


def read_json(path: str) -> dict | None:
    """A child's JSON summary, or None if it wrote none."""
    try:
        with open(path, encoding='utf-8') as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return None


class Bench:
    """The run's directory, its parameter file, the logs, the environment and the non-plant children.

    Parameters
    ----------
    cfg : rfpt_sim.experiment.ExperimentConfig
    opts : RunOptions
        Checked (:meth:`RunOptions.checked`).
    tmp : str
        The run's private directory (summaries, the parameter file).
    """

    def __init__(self, cfg, opts: RunOptions, tmp: str):
        self.cfg, self.opts, self.tmp = cfg, opts, tmp
        self.logs = opts.log_dir or tmp
        os.makedirs(self.logs, exist_ok=True)
        self.env = ros_environment(opts.domain_id)
        self.n = int(round(cfg.seconds / cfg.controller['dt_s']))
        self.ros_args = bench_ros_args(opts.namespace)
        # lockstep: the sim publishes the clock; its consumers follow it (the sim itself does not)
        self.sim_time = ['-p', 'use_sim_time:=true'] if opts.mode == 'lockstep' else []
        self.files = {k: os.path.join(tmp, f) for k, f in (
            ('sim_summary', 'sim-summary.json'), ('link_summary', 'bridge-summary.json'),
            ('board_summary', 'emulator-summary.json'), ('rec_summary', 'recorder-summary.json'),
            ('params', 'params.yaml'), ('run_meta', 'run-parameters.json'))}
        with open(self.files['params'], 'w', encoding='utf-8') as fh:
            fh.write(self.params_yaml())
        self.ctrl_log = open(os.path.join(self.logs, 'controller.log'), 'w', encoding='utf-8')
        self.plant_log = open(os.path.join(self.logs, 'sim.log'), 'w', encoding='utf-8')
        self.rec_log = os.path.join(self.logs, 'recorder.log')
        self.viewer_log = os.path.join(self.logs, 'foxglove.log')
        self.ctrl = self.rec = self.viewer = None
        self.viewer_address = ''   # HOST:PORT the viewer serves on (its start line), once it serves
        self.ctrl_log_name, self.ctrl_what = self.ctrl_log.name, 'controller'

    def params_yaml(self) -> str:
        """One ROS parameter file with the resolved controller and sim sections."""
        cfg, opts = self.cfg, self.opts
        trace_dir = self.logs if opts.trace else None
        sim_node = dict(SIM_NODE_PARAMS.defaults(), mode=opts.mode, duration_s=cfg.seconds,
                        summary_file=self.files['sim_summary'], wait_for_subscribers=self.joint_state_readers(),
                        cpu_dma_latency_us=opts.cpu_dma_latency_us)
        # the engine of the controller and plant steps (rfpt_common.native.ENGINES): the offline choice
        sim_node['engine'] = cfg.engine
        ctrl_values = dict(CONTROLLER_NODE_PARAMS.defaults(), engine=cfg.engine)
        if trace_dir:
            sim_node['loop_trace_file'] = os.path.join(trace_dir, 'sim-trace.npz')
            ctrl_values['loop_trace_file'] = os.path.join(trace_dir, 'controller-trace.npz')
        return (to_ros_params_yaml('controller', CONTROLLER_PARAMS, cfg.controller)
                + ros_params_lines(CONTROLLER_NODE_PARAMS, ctrl_values)
                + to_ros_params_yaml('sim', PLANT_PARAMS, cfg.plant) + ros_params_lines(SIM_NODE_PARAMS, sim_node))

    def joint_state_readers(self) -> int:
        """Readers of ``joint_states`` the sim waits for: the controller, the recorder, the viewer."""
        return 1 + bool(self.opts.record) + bool(self.opts.foxglove)

    def popen(self, argv: list, log) -> subprocess.Popen:
        """A child with this run's environment, dying with rfpt-run, its output in ``log``."""
        return subprocess.Popen(argv, env=self.env, stdout=log, stderr=subprocess.STDOUT, preexec_fn=die_with_parent)

    def start_controller(self) -> None:
        """The controller node as its own process."""
        self.ctrl = self.popen([sys.executable, '-m', 'rfpt_controller.controller_node', '--ros-args',
                                '--params-file', self.files['params']] + self.ros_args + self.sim_time, self.ctrl_log)

    def start_recorder(self) -> None:
        """``rfpt-record`` on every bench topic, with the run's parameters as metadata."""
        cfg, opts = self.cfg, self.opts
        with open(self.files['run_meta'], 'w', encoding='utf-8') as fh:
            json.dump({'mode': opts.mode, 'seconds': cfg.seconds, 'window_s': list(cfg.scoring_window()),
                       'controller': cfg.controller, 'plant': cfg.plant}, fh)
        argv = ([sys.executable, '-m', 'rfpt_record.recorder_cli', '-o', opts.record]
                + (['--overwrite'] if opts.overwrite else [])
                + ['--metadata-json', self.files['run_meta'], '--summary-json', self.files['rec_summary'],
                   '--namespace', opts.namespace or '/'] + (['--ros-args'] + self.sim_time if self.sim_time else []))
        with open(self.rec_log, 'w', encoding='utf-8') as out:
            self.rec = self.popen(argv, out)

    def start_viewer(self) -> None:
        """``rfpt-foxglove`` on ``opts.foxglove``: the bench's topics and parameters in Foxglove; its start
        line (the address) is printed here once it serves.

        Raises
        ------
        RuntimeError
            It exited (the address cannot be bound: its own error line) or did not serve within 30 s.
        """
        argv = [sys.executable, '-m', 'rfpt_record.foxglove_node', '--foxglove', self.opts.foxglove,
                '--namespace', self.opts.namespace or '/']
        with open(self.viewer_log, 'w', encoding='utf-8') as out:
            self.viewer = self.popen(argv, out)
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:
            line = _first_line_with(self.viewer_log, 'rfpt-foxglove: serving')
            if line:
                print(line, file=sys.stderr, flush=True)
                self.viewer_address = line.split('ws://', 1)[1].split()[0]
                return
            if self.viewer.poll() is not None:
                raise failed(f'rfpt-foxglove exited with {self.viewer.returncode}', self.viewer_log)
            time.sleep(0.05)
        raise RuntimeError(f'rfpt-foxglove did not serve within 30 s; see {self.viewer_log}')

    def check_alive(self) -> None:
        """Raise the failed child's own error if the controller, the recorder or the viewer exited."""
        if self.rec is not None and self.rec.poll() is not None:
            raise failed(f'recorder exited with {self.rec.returncode}', self.rec_log)
        if self.viewer is not None and self.viewer.poll() is not None:
            raise failed(f'rfpt-foxglove exited with {self.viewer.returncode}', self.viewer_log)
        # composed: the controller lives in the bridge's process, which exits 0 when the bridge ends the run
        # (duration_s, or board_fault_end_s after a board trip): the plant side's finish() judges that
        if self.ctrl is not None and self.ctrl.poll() is not None and not (self.opts.composed
                                                                            and self.ctrl.returncode == 0):
            self.ctrl_log.flush()
            self.plant_log.flush()
            raise failed(f'{self.ctrl_what} exited with {self.ctrl.returncode}', self.ctrl_log_name)

    def stop(self) -> None:
        """Stop the controller, the viewer and the recorder (the plant side is stopped before)."""
        stop_child(self.ctrl)
        stop_child(self.viewer)
        if self.rec is not None:
            time.sleep(0.3)  # the last messages in flight
            stop_child(self.rec, timeout_s=30.0)
        self.ctrl_log.close()
        self.plant_log.close()

    def recording(self) -> dict:
        """The recorder's counts for the result (``recording``).

        Raises
        ------
        RuntimeError
            The recorder failed or wrote no summary.
        """
        rsum = read_json(self.files['rec_summary'])
        if self.rec.returncode != 0 or rsum is None:
            raise failed(f'recorder failed (exit {self.rec.returncode})', self.rec_log)
        return {'path': self.opts.record, 'written': rsum['totals']['written'], 'dropped': rsum['totals']['dropped'],
                'lost': rsum['totals']['lost'], 'counts': {t: c['written'] for t, c in rsum['counts'].items()}}


class SimSide:
    """The simulator node closes the loop (lockstep or realtime)."""

    name = 'sim'

    def __init__(self, bench: Bench):
        self.bench = bench
        self.proc = None

    def start_early(self) -> None:
        """Nothing runs before the controller is up."""

    def start(self, collector) -> None:
        """The simulator node: it waits for its subscribers, then steps."""
        b = self.bench
        self.proc = b.popen([sys.executable, '-m', 'rfpt_sim.sim_node', '--ros-args', '--params-file',
                             b.files['params']] + b.ros_args, b.plant_log)

    def running(self, collector) -> bool:
        """The sim exits at ``duration_s``."""
        return self.proc.poll() is None

    def finish(self) -> dict:
        """The sim's summary (steps, misses, latency).

        Raises
        ------
        RuntimeError
            The sim failed or wrote no summary.
        """
        summary = read_json(self.bench.files['sim_summary'])
        if self.proc.returncode != 0 or summary is None:
            self.bench.plant_log.flush()
            raise failed(f'simulator failed (exit {self.proc.returncode})', self.bench.plant_log.name)
        return summary

    def stop(self, completed: bool) -> None:
        """SIGINT the sim if it still runs."""
        stop_child(self.proc)

    def result_fields(self, summary: dict) -> dict:
        """The plant side's part of rfpt-run's result."""
        held = {'cpu_dma_latency': summary.get('cpu_dma_latency')}
        if self.bench.opts.mode != 'realtime':
            return {'steps_run': summary['steps'], 'lockstep_retries': summary['retries'], **held}
        return {'steps_run': summary['steps'], 'deadline_misses': summary['deadline_misses'], **held,
                'miss_ratio': summary['miss_ratio'],
                'latency_us': {k: summary['latency_us'][k] for k in ('p50', 'p99', 'max')},
                'late_commands': summary['late_commands'], 'missing_commands': summary['missing_commands'],
                'command_timeouts': summary['command_timeouts'],
                'refused_commands': {k: summary.get(k, 0) for k in ('stamp_jumps', 'wrong_joint', 'bad_commands',
                                                                        'intruder_commands')}}


class BridgeSide:
    """The serial bridge closes the loop: to the emulated board (pseudo-terminal) or the real Teensy."""

    name = 'bridge'

    def __init__(self, bench: Bench):
        self.bench = bench
        self.proc = self.emu = self.lifecycle = None

    def start_early(self) -> None:
        """In one process with the controller: the bridge (and the board) start first, as the controller."""
        b = self.bench
        if b.opts.composed:
            self._start_processes(controller_params=b.files['params'])
            b.ctrl, b.ctrl_log_name, b.ctrl_what = self.proc, b.plant_log.name, 'bridge + controller process'

    def start(self, collector) -> None:
        """Configure (open the port); once the controller answers its joint states, activate (ARM).

        The MCU watchdog (100 ms without a command) cannot trip before the controller answers.
        """
        if not self.bench.opts.composed:
            self._start_processes()
        self.lifecycle = LifecycleClient(collector.node, 'bridge')
        self.lifecycle.change('configure', timeout_s=30.0, alive=self.proc)
        deadline = time.monotonic() + 30.0
        while collector.count() == 0:
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise failed('the controller never answered the bridge', self.bench.plant_log.name)
            time.sleep(0.01)
        self.lifecycle.change('activate', alive=self.proc)

    def _start_processes(self, controller_params: str = '') -> None:
        """Emulated board (for ``emulator``) and the bridge (with the controller inside, if given)."""
        from rfpt_bridge.processes import start_bridge_process, start_emulator_process

        b = self.bench
        cfg, opts, port, trace_dir = b.cfg, b.opts, b.opts.port, (b.logs if b.opts.trace else '')
        kw = {'env': b.env, 'stdout': b.plant_log, 'stderr': subprocess.STDOUT, 'preexec_fn': die_with_parent}
        if opts.plant == 'emulator':
            port = os.path.join(b.tmp, 'rfpt-tty')
            overrides = {k: v for k, v in cfg.plant.items() if v != PLANT_PARAMS[k].default}
            extra = ['--summary-file', b.files['board_summary'], '--engine', cfg.engine]
            if opts.host_latency_ms:
                extra += ['--delay-ms', repr(float(opts.host_latency_ms)), '--fault-direction', 'to_mcu']
            if trace_dir:
                extra += ['--trace-file', os.path.join(trace_dir, 'board-trace.npz')]
            try:
                self.emu = start_emulator_process(overrides, port, extra, **kw)
            except RuntimeError as exc:
                b.plant_log.flush()
                raise failed(str(exc), b.plant_log.name) from None
        # duration_s: the bridge publishes exactly the run's samples (MCU time) and then DISARMs and
        # stops by itself, so nothing of the stop (the board echoing PWM 0) reaches the controller,
        # the recording or the indices
        params = {'configure_on_start': False, 'summary_file': b.files['link_summary'], 'duration_s': cfg.seconds,
                  'cpu_dma_latency_us': opts.cpu_dma_latency_us, 'initial_position_rad': cfg.plant['initial_position_rad'],
                  'counts_per_rev': cfg.plant['encoder_counts_per_rev']}
        if trace_dir:
            params['loop_trace_file'] = os.path.join(trace_dir, 'bridge-trace.npz')
        if opts.plant == 'emulator':
            # the emulated board shares this host's CPUs: on a loaded host its ARMED telemetry can take
            # longer than the real board's 0.2 s (ARM is resent meanwhile; nothing moves before it)
            params['arm_timeout_s'] = EMULATOR_ARM_TIMEOUT_S
        if not controller_params:
            self.proc = start_bridge_process(port, params, extra_args=b.ros_args, **kw)
            return
        from rfpt_tools.bridge_controller import bridge_controller_command, bridge_section_yaml

        bridge_params = os.path.join(b.tmp, 'bridge-params.yaml')
        with open(bridge_params, 'w', encoding='utf-8') as fh:
            fh.write(bridge_section_yaml(port, params))
        self.proc = b.popen(bridge_controller_command([controller_params, bridge_params], b.ros_args), b.plant_log)

    def running(self, collector) -> bool:
        """Until the bridge stops at ``duration_s`` or the run's samples arrived."""
        return self.proc.poll() is None and collector.count() < self.bench.n

    def finish(self) -> dict:
        """The loop statistics from the bridge's (and the emulator's) exit summaries.

        Raises
        ------
        RuntimeError
            The bridge failed, or wrote no summary.
        """
        if self.proc.poll() not in (None, 0):   # 0: it reached duration_s (the run's length) and stopped
            self.bench.plant_log.flush()
            raise failed(f'bridge exited with {self.proc.returncode}', self.bench.plant_log.name)
        try:   # a run that got all its samples: the bridge stops by itself at duration_s
            self.proc.wait(timeout=3.0)
        except subprocess.TimeoutExpired:
            pass
        return {}

    def stop(self, completed: bool) -> None:
        """DISARM (deactivate) a bridge that still runs, stop it and the emulated board."""
        if self.lifecycle is not None and self.proc is not None and self.proc.poll() is None:
            try:
                self.lifecycle.change('deactivate', alive=self.proc)  # DISARM before the bridge is stopped
            except RuntimeError as exc:
                print(f'rfpt-run: warning: {exc}', file=sys.stderr)
        stop_child(self.proc)
        if self.emu is not None:
            self.emu.terminate()
            try:
                self.emu.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.emu.kill()

    def result_fields(self, summary: dict) -> dict:
        """The run's samples are the joint states the bridge published (it keeps reading telemetry after
        ``duration_s`` until it has stopped); misses and latency from the board and the link."""
        b = self.bench
        link = read_json(b.files['link_summary'])
        if link is None:
            raise RuntimeError('bridge wrote no summary')
        board = read_json(b.files['board_summary']) if self.emu is not None else None
        from rfpt_bridge.board_limits import first_board_fault

        lat = link.get('cmd_latency_us', {})
        return {'steps_run': link['joint_states_published'],
                'deadline_misses': board.get('deadline_misses') if board else None,
                'miss_ratio': board.get('miss_ratio') if board else None,
                'latency_us': {k: lat.get(k) for k in ('p50', 'p99', 'max')}, 'link': link, 'board': board,
                'board_fault': first_board_fault(link),
                'cpu_dma_latency': link.get('cpu_dma_latency'),
                'controller_process': 'bridge' if b.opts.composed else 'separate'}


def plant_side(bench: Bench):
    """The plant side object of ``bench.opts.plant``."""
    return SimSide(bench) if bench.opts.plant == 'sim' else BridgeSide(bench)
