"""The real ``ros2`` CLI and ``ros2 launch`` on a colcon install, as a ROS user types them.

The commands are the ros2cli 0.32.2 / launch 3.4.3 / launch_ros 0.26.6 packages that
``scripts/setup-ros2cli.sh`` installs from their unmodified jazzy sources (shared/third_party/
ros2-cli-jazzy); without them this module skips with one line. The environment is the one the
README gives: ``. scripts/ros2-env.sh`` and the colcon install's ``setup.sh`` sourced on top, in a
shell, nothing else (no ``PYTHONPATH``, no ``RFPT_FW_LIB``). The install is the session's one
``colcon build`` (conftest.colcon_install); every command runs in the workspace, in the test
session's ``ROS_DOMAIN_ID``. Processes are started in their own process group and stopped the way
Ctrl-C stops them (SIGINT to the group); the ``ros2`` daemon the commands spawn is stopped at the end.

What a user tripped over, each checked here: the emulator needs the firmware library the install
carries (``ros2 run ... emulator``, ``ros2 run ... run --plant emulator``); ``use_sim_time`` is
settable; ``ros2 param load`` of a node's own file or dump prints no failure; ``joint_name`` is
refused with the reason; a launch whose node dies stops the bench and a bad argument stops it
before anything starts; ``ros2 pkg executables`` lists each executable once; ``ros2 interface
show`` works in that environment.
"""
from __future__ import annotations

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest
import yaml

from helpers import sourced_environment
from rfpt_bridge.bridge_params import BRIDGE_PARAMS
from rfpt_common.packaging import EXECUTABLES
from rfpt_controller.params import CONTROLLER_NODE_PARAMS, CONTROLLER_PARAMS
from rfpt_sim.params import PLANT_PARAMS, SIM_NODE_PARAMS

pytestmark = pytest.mark.ros2cli

ROOT = pathlib.Path(__file__).resolve().parents[1]
ROS2 = pathlib.Path(sys.executable).with_name('ros2')
if not ROS2.exists():
    pytest.skip('the ros2 CLI is not installed (scripts/setup-ros2cli.sh installs it where '
                'shared/third_party/ros2-cli-jazzy is beside the clone)', allow_module_level=True)

#: read-only parameters of each node, from the specs
READ_ONLY = {
    'controller': {s.name for t in (CONTROLLER_PARAMS, CONTROLLER_NODE_PARAMS) for s in t.specs if s.read_only},
    'sim': {s.name for t in (PLANT_PARAMS, SIM_NODE_PARAMS) for s in t.specs if s.read_only},
    'bridge': {s.name for s in BRIDGE_PARAMS.specs if s.read_only},
}


def user_environment(install_base: pathlib.Path, log_dir: pathlib.Path) -> dict:
    """A new shell's environment after ``. install/setup.sh`` only (README): the install built on the
    venv chains its ``local_setup.sh``, so the venv is on PATH and AMENT_PREFIX_PATH too."""
    env = sourced_environment(install_base / 'setup.sh')
    env['ROS_LOG_DIR'] = str(log_dir)
    return env


class Started:
    """A command running in its own process group, its output in a file."""

    def __init__(self, argv, env, cwd, log: pathlib.Path):
        self.argv, self.log_path = argv, log
        with open(log, 'w', encoding='utf-8') as out:
            self.proc = subprocess.Popen(argv, env=env, cwd=cwd, stdout=out, stderr=subprocess.STDOUT,
                                         start_new_session=True)

    def output(self) -> str:
        return self.log_path.read_text(encoding='utf-8', errors='replace')

    def wait_for(self, text: str, timeout_s: float = 60.0) -> str:
        """Wait until ``text`` is in the output; fail with the output if the process ends first."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            out = self.output()
            if text in out:
                return out
            if self.proc.poll() is not None:
                raise AssertionError(f'{self.argv} exited {self.proc.returncode} before {text!r}:\n{out[-3000:]}')
            time.sleep(0.1)
        raise AssertionError(f'{self.argv}: no {text!r} after {timeout_s} s:\n{self.output()[-3000:]}')

    def wait_for_path(self, path: pathlib.Path, timeout_s: float = 60.0) -> None:
        """Wait until ``path`` exists; fail with the output if the process ends first."""
        end = time.monotonic() + timeout_s
        while not path.exists():
            if self.proc.poll() is not None or time.monotonic() > end:
                raise AssertionError(f'{self.argv}: no {path} (exit {self.proc.returncode}):\n{self.output()[-3000:]}')
            time.sleep(0.1)

    def wait(self, timeout_s: float = 60.0) -> int:
        return self.proc.wait(timeout=timeout_s)

    def ctrl_c(self, timeout_s: float = 30.0) -> int:
        """What Ctrl-C in its terminal does (SIGINT to the process group); its exit code."""
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
        return self.proc.wait(timeout=timeout_s)

    def stop(self) -> None:
        """Cleanup: Ctrl-C, then SIGKILL to the group of what is left."""
        try:
            self.ctrl_c(timeout_s=20.0)
        except subprocess.TimeoutExpired:
            pass
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait()


class Ros2:
    """``ros2 ...`` in the user's environment, in the workspace."""

    def __init__(self, install, tmp: pathlib.Path):
        self.install, self.tmp = install, tmp
        self.cwd = install.ws
        self.share = install.prefix / 'share' / 'rfpt_testbench'
        self.env = user_environment(install.install_base, tmp / 'ros_log')
        self.started: list[Started] = []

    def __call__(self, *args, timeout_s: float = 90.0, ok: bool = True) -> subprocess.CompletedProcess:
        out = subprocess.run(['ros2', *map(str, args)], env=self.env, cwd=self.cwd, capture_output=True, text=True,
                             timeout=timeout_s)
        if ok:
            assert out.returncode == 0, f'ros2 {" ".join(map(str, args))}: exit {out.returncode}\n{out.stdout}{out.stderr}'
        return out

    def wait_for_node(self, name: str, timeout_s: float = 60.0) -> None:
        """Until ``ros2 node list`` shows ``name`` (the daemon's graph lags a node's start by a moment)."""
        end = time.monotonic() + timeout_s
        while name not in (nodes := self('node', 'list').stdout.split()):
            assert time.monotonic() < end, f'{name} not in ros2 node list after {timeout_s} s: {nodes}'
            time.sleep(0.5)

    def start(self, name: str, *args) -> Started:
        s = Started(['ros2', *map(str, args)], self.env, self.cwd, self.tmp / f'{name}.log')
        self.started.append(s)
        return s

    def close(self) -> None:
        for s in reversed(self.started):
            s.stop()
        self(*'daemon stop'.split(), ok=False, timeout_s=60)


@pytest.fixture(scope='module')
def ros2(colcon_install, tmp_path_factory):
    r = Ros2(colcon_install, tmp_path_factory.mktemp('ros2cli'))
    # a fresh daemon, as in a user's shell where it has been running: the first command that spawns
    # one asks the graph before the daemon has seen it ('Could not determine the type ...')
    r('daemon', 'stop', ok=False)
    r('daemon', 'start')
    yield r
    r.close()


def load_results(text: str) -> dict:
    """``ros2 param load`` output → {name: '' (successful) or the reason it failed}."""
    out = {}
    for line in text.splitlines():
        if line.startswith('Set parameter '):
            name, _, rest = line[len('Set parameter '):].partition(' ')
            out[name] = '' if rest == 'successful' else rest.removeprefix('failed: ')
    return out


def file_parameters(path: pathlib.Path) -> dict:
    """The ``ros__parameters`` of a one-node parameter file."""
    (section,) = yaml.safe_load(path.read_text(encoding='utf-8')).values()
    return section['ros__parameters']


def load_and_check(ros2, node: str, path: pathlib.Path, refused=frozenset()) -> dict:
    """``ros2 param load node path``: one line per parameter of the file; only ``refused`` fail, as read-only."""
    out = ros2('param', 'load', node, path)
    results = load_results(out.stdout + out.stderr)   # failures go to stderr
    assert set(results) == set(file_parameters(path)), (sorted(results), path.name)
    failed = {n: why for n, why in results.items() if why}
    assert set(failed) == set(refused), (node, path.name, failed)
    assert all('read-only' in why for why in failed.values()), failed
    return results


def dump(ros2, node: str, path: pathlib.Path) -> pathlib.Path:
    path.write_text(ros2('param', 'dump', node).stdout, encoding='utf-8')
    return path


def changed_read_only(node_kind: str, file: pathlib.Path, running: pathlib.Path) -> set:
    """Read-only parameters whose value in ``file`` differs from the node's (its dump ``running``)."""
    want, have = file_parameters(file), file_parameters(running)
    return {n for n in READ_ONLY[node_kind] & set(want) if want[n] != have[n]}


# ------------------------------------------------------------------ environment, package, install


def test_the_documented_environment_finds_the_messages_and_each_executable_once(ros2):
    venv = pathlib.Path(sys.prefix)
    assert ros2.env['AMENT_PREFIX_PATH'].split(':') == [str(ros2.install.prefix), str(venv)]
    assert ros2.env['PATH'].split(':')[:2] == [str(ros2.install.prefix / 'bin'), str(venv / 'bin')]
    assert 'string[] name' in ros2('interface', 'show', 'sensor_msgs/msg/JointState').stdout
    assert ros2('pkg', 'prefix', 'rfpt_testbench').stdout.strip() == str(ros2.install.prefix)
    assert ros2('pkg', 'prefix', '--share', 'rfpt_testbench').stdout.strip() == str(ros2.share)
    listed = ros2('pkg', 'executables', 'rfpt_testbench').stdout.split('\n')
    assert sorted(filter(None, listed)) == sorted(f'rfpt_testbench {name}' for name in EXECUTABLES)


def test_ros2_run_emulator_and_run_plant_emulator_find_the_installed_firmware_library(ros2, tmp_path):
    # the install's setup.sh puts its site-packages on PYTHONPATH; nothing points at a library
    assert 'RFPT_FW_LIB' not in ros2.env and ros2.env['PYTHONPATH'] == str(ros2.install.site)
    out = ros2('run', 'rfpt_testbench', 'emulator', '--seconds', '0.3', '--port-file', tmp_path / 'port')
    summary = json.loads(out.stdout.split('rfpt-emulator: summary ', 1)[1].splitlines()[0])
    assert summary['fw_ticks'] > 0 and summary['fw_state'] == 'DISARMED'
    out = ros2('run', 'rfpt_testbench', 'run', '--plant', 'emulator', '--mode', 'realtime', '--seconds', '1', '--json',
               timeout_s=180, ok=False)
    # one JSON line; `ros2 run` adds its own line when the process exits non-zero
    run = json.loads(out.stdout.splitlines()[0])
    assert run['plant'] == 'emulator' and run['domain_id'] == int(ros2.env['ROS_DOMAIN_ID']), out.stderr[-2000:]
    assert run['link']['tlm_frames'] > 0 and run['controller_steps_received'] > 0, out.stderr[-2000:]
    # the library is found and the loop runs; whether 1 s of realtime completes is the host's load: on a
    # starved host the board's watchdog ends the run (exit 3, one line naming the trip; measured at load
    # ~10: WATCHDOG at 0.144 s, 352 of 394 commands stale) and that is the board doing its job
    if run.get('board_fault'):
        assert out.returncode == 3 and 'board fault' in out.stderr, out.stderr[-2000:]
    else:
        assert out.returncode == 0 and run['steps_run'] == 1000, out.stderr[-2000:]


# ------------------------------------------------------------------ ros2 run: sim + controller


class TestRos2RunOfSimAndController:
    """``ros2 run`` of the sim and the controller, one bench for the class: it ends before the launch
    tests start theirs (two nodes named ``/controller`` on a domain latch COMMANDER_AMBIGUOUS)."""

    @pytest.fixture(scope='class')
    def bench(self, ros2):
        """``ros2 run`` of the sim (realtime) and the controller from their installed files, loop closed."""
        config = ros2.share / 'config'
        sim = ros2.start('sim', 'run', 'rfpt_testbench', 'sim', '--ros-args', '--params-file', config / 'sim.yaml',
                         '-p', 'mode:=realtime')
        controller = ros2.start('controller', 'run', 'rfpt_testbench', 'controller', '--ros-args',
                                '--params-file', config / 'controller.yaml')
        sim.wait_for('loop closed', 90)
        yield {'sim': sim, 'controller': controller, 'config': config}
        assert controller.ctrl_c() == 0, controller.output()[-2000:]
        assert sim.ctrl_c() == 0, sim.output()[-2000:]
        assert 'controller stopped' in controller.output() and '"interrupted": true' in sim.output()

    def test_topic_hz_and_echo_see_the_loop_without_a_qos_mismatch(self, ros2, bench):
        hz = ros2.start('hz', 'topic', 'hz', '/joint_states', '--window', '200')
        hz.wait_for('average rate:', 60)
        assert hz.ctrl_c() == signal.SIGINT   # ros2cli's exit code after Ctrl-C (ros2cli/cli.py)
        rate_hz = float(hz.output().split('average rate:', 1)[1].split()[0])
        assert rate_hz > 0   # the rate itself depends on the machine's load: not asserted (docs/TIMING.md)
        command = yaml.safe_load(ros2('topic', 'echo', '--once', '/rfpt/command').stdout.split('---')[0])
        assert command['name'] == ['motor'] and len(command['effort']) == 1
        internals = ros2('topic', 'echo', '--once', '--field', 'name', '/rfpt/internals').stdout
        assert 'e_int' in internals
        for s in (hz, bench['sim'], bench['controller']):
            assert 'incompatible QoS' not in s.output(), s.output()[-1500:]

    @pytest.mark.parametrize('node', ['/controller', '/sim'])
    def test_use_sim_time_is_settable_at_run_time(self, ros2, bench, node):
        assert ros2('param', 'set', node, 'use_sim_time', 'true').stdout.strip() == 'Set parameter successful'
        assert ros2('param', 'get', node, 'use_sim_time').stdout.strip() == 'Boolean value is: True'
        assert ros2('param', 'set', node, 'use_sim_time', 'false').stdout.strip() == 'Set parameter successful'

    def test_param_load_of_the_shipped_files_and_of_the_dumps(self, ros2, bench, tmp_path):
        config = bench['config']
        # a node's own dump: rclpy's parameters (use_sim_time, ...) and every read-only one load too
        running = {node: dump(ros2, f'/{node}', tmp_path / f'{node}.yaml') for node in ('controller', 'sim')}
        for node, dumped in running.items():
            assert 'use_sim_time' in load_and_check(ros2, f'/{node}', dumped)
        # a node's own shipped file: every parameter successful (read-only ones at their value are no-ops);
        # the sim runs with -p mode:=realtime over sim.yaml's lockstep: that read-only one is refused
        assert changed_read_only('controller', config / 'controller.yaml', running['controller']) == set()
        load_and_check(ros2, '/controller', config / 'controller.yaml')
        assert changed_read_only('sim', config / 'sim.yaml', running['sim']) == {'mode'}
        load_and_check(ros2, '/sim', config / 'sim.yaml', refused={'mode'})
        # the paper's file: refused exactly where it changes a read-only structure, each with the reason
        refused = changed_read_only('controller', config / 'paper.yaml', running['controller'])
        assert refused, 'config/paper.yaml changes no read-only parameter of the running controller'
        load_and_check(ros2, '/controller', config / 'paper.yaml', refused=refused)
        load_and_check(ros2, '/controller', config / 'controller.yaml')   # back to the shipped tuning
        assert 'rejected parameter change' not in bench['controller'].output()

    def test_joint_name_is_read_only_and_the_loop_keeps_its_joint(self, ros2, bench):
        out = ros2('param', 'set', '/controller', 'joint_name', 'other')
        assert out.stderr.strip() == 'Setting parameter failed: Trying to set a read-only parameter: joint_name.', out
        assert ros2('param', 'set', '/controller', 'joint_name', 'motor').stdout.strip() == 'Set parameter successful'
        assert ros2('param', 'get', '/controller', 'joint_name').stdout.strip() == 'String value is: motor'
        described = ros2('param', 'describe', '/controller', 'joint_name').stdout
        assert 'Read only: true' in described, described
        command = yaml.safe_load(ros2('topic', 'echo', '--once', '/rfpt/command').stdout.split('---')[0])
        assert command['name'] == ['motor']
        assert "without joint 'other'" not in bench['controller'].output()

    def test_ros2_run_record_with_the_shipped_recorder_file(self, ros2, bench, tmp_path):
        from mcap.reader import make_reader

        mcap = tmp_path / 'bench.mcap'
        ros2('run', 'rfpt_testbench', 'record', '--ros-args', '--params-file', bench['config'] / 'recorder.yaml',
             '-p', f'output_path:={mcap}', '-p', 'duration_s:=3.0', timeout_s=120)
        with open(mcap, 'rb') as f:
            reader = make_reader(f)
            meta = {m.name: m.metadata for m in reader.iter_metadata()}
            topics = {c.topic for c in reader.get_summary().channels.values()}
        assert {'/joint_states', '/rfpt/command', '/rfpt/internals'} <= topics, topics
        # capture_parameters_from 'controller sim bridge': each node's parameters, or the record of why
        # not (on a host at load 20 both nodes' services have answered later than the 3 s recording)
        missing = meta.get('parameters_missing', {})
        for node in ('controller', 'sim', 'bridge'):
            assert f'parameters/{node}' in meta or node in missing, (node, sorted(meta))


# ------------------------------------------------------------------ ros2 launch


def test_launch_refuses_a_bad_argument_before_any_node_starts(ros2):
    out = ros2('launch', 'rfpt_testbench', 'testbench.launch.py', 'mode:=bogus', ok=False, timeout_s=60)
    text = out.stdout + out.stderr
    assert out.returncode == 1 and "Valid options are: ['lockstep', 'realtime']" in text, text
    assert 'process started' not in text
    out = ros2('launch', 'rfpt_testbench', 'testbench.launch.py', 'namespace:=2nd', ok=False, timeout_s=60)
    text = out.stdout + out.stderr
    assert out.returncode == 1 and "launch argument namespace:='2nd'" in text, text
    assert 'process started' not in text


def test_launch_in_a_namespace_ends_cleanly_on_ctrl_c(ros2):
    launch = ros2.start('launch_ns', 'launch', 'rfpt_testbench', 'testbench.launch.py', 'namespace:=/b1',
                        'mode:=lockstep')
    launch.wait_for('RFPT controller up', 90)
    launch.wait_for('plant up', 90)
    # lockstep: the sim steps on each command, its clock on /b1/clock, the controller on sim time (the
    # type given: without it echo asks the daemon's graph, which can lag the launch by a moment)
    ros2.wait_for_node('/b1/controller')
    command = yaml.safe_load(ros2('topic', 'echo', '--once', '/b1/rfpt/command', 'sensor_msgs/msg/JointState')
                             .stdout.split('---')[0])
    assert command['name'] == ['motor']
    nodes = ros2('node', 'list').stdout.split()
    assert {'/b1/controller', '/b1/sim'} <= set(nodes), nodes
    assert ros2('param', 'get', '/b1/controller', 'use_sim_time').stdout.strip() == 'Boolean value is: True'
    assert launch.ctrl_c() == 0
    out = launch.output()
    assert out.count('process has finished cleanly') == 2 and 'controller stopped' in out, out[-3000:]


def children_running(pid: int, executable: str) -> list[int]:
    """PIDs of the children of ``pid`` (from /proc) whose command runs ``lib/rfpt_testbench/<executable>``."""
    found = []
    for stat in pathlib.Path('/proc').glob('[0-9]*/stat'):
        try:
            ppid = int(stat.read_text().rsplit(')', 1)[1].split()[1])
            argv = (stat.parent / 'cmdline').read_bytes().split(b'\0')
        except (OSError, IndexError, ValueError):
            continue
        if ppid == pid and any(a.decode(errors='replace').endswith(f'lib/rfpt_testbench/{executable}') for a in argv):
            found.append(int(stat.parent.name))
    return found


def test_launch_stops_the_bench_when_a_node_dies(ros2):
    launch = ros2.start('launch_dead', 'launch', 'rfpt_testbench', 'testbench.launch.py')
    launch.wait_for('loop closed', 90)
    (sim_pid,) = children_running(launch.proc.pid, 'sim')
    os.kill(sim_pid, signal.SIGKILL)   # a crash: no summary, no goodbye (a child of the launch this test started)
    assert launch.wait(60) is not None
    out = launch.output()
    assert 'process[sim-2] was required: shutting down launched system' in out, out[-3000:]
    assert "sending signal 'SIGINT' to process[controller-1]" in out and 'controller stopped' in out, out[-3000:]


# ------------------------------------------------------------------ ros2 lifecycle: the bridge on the emulator


def lifecycle_state(ros2, node: str, launch) -> str:
    """``ros2 lifecycle get NODE``, asked again once if it hangs: the CLI waits for the node's
    get_state response without a timeout of its own, and with Fast DDS a response sent before the
    CLI's fresh response reader was matched is lost (one hang of 90 s in a CI run at load 1.2, the
    node answering other calls; a known race of the RMW, not of the node). A second hang fails with
    what the graph and the launch showed."""
    for _ in range(3):
        try:
            out = ros2('lifecycle', 'get', node, timeout_s=30.0, ok=False)
        except subprocess.TimeoutExpired:
            continue
        if out.returncode == 0:
            return out.stdout.strip()
        # 'Node not found': the daemon's graph (which `ros2 node list` had shown the node in) lagged
        assert 'Node not found' in out.stderr, f'ros2 lifecycle get {node}: exit {out.returncode}\n{out.stderr}'
        time.sleep(1.0)
    services = ros2('service', 'list', ok=False, timeout_s=30.0).stdout
    pytest.fail(f'ros2 lifecycle get {node}: no answer in three tries; services: {services.split()}\n'
                f'{launch.output()[-3000:]}')


def test_lifecycle_of_the_bridge_on_the_emulator_through_bench_launch(ros2, tmp_path):
    link = tmp_path / 'ttyRFPT'
    emulator = ros2.start('emulator', 'run', 'rfpt_testbench', 'emulator', '--link', link)
    emulator.wait_for_path(link)
    launch = ros2.start('bench_launch', 'launch', 'rfpt_testbench', 'bench.launch.py', f'port:={link}')
    launch.wait_for('MCU DISARMED', 90)
    ros2.wait_for_node('/bridge')
    assert lifecycle_state(ros2, '/bridge', launch) == 'inactive [2]'
    running = dump(ros2, '/bridge', tmp_path / 'bridge.yaml')
    load_and_check(ros2, '/bridge', running)
    shipped = ros2.share / 'config' / 'bridge.yaml'
    # the launch sets port and cpu_dma_latency_us (read-only): the shipped file's values of those are
    # refused, every other one is taken
    refused = changed_read_only('bridge', shipped, running)
    assert refused == {'port', 'cpu_dma_latency_us'}, refused
    load_and_check(ros2, '/bridge', shipped, refused=refused)
    # activation waits arm_timeout_s (0.2 s) for telemetry showing ARMED: on a loaded 2-core host
    # that telemetry has come 2 s late, and the transition failed, correctly, with the reason
    assert ros2('param', 'set', '/bridge', 'arm_timeout_s', '5.0').stdout.strip() == 'Set parameter successful'
    out = ros2('lifecycle', 'set', '/bridge', 'activate')
    assert out.stdout.strip() == 'Transitioning successful', (out.stdout, out.stderr, launch.output()[-3000:])
    assert lifecycle_state(ros2, '/bridge', launch) == 'active [3]'
    state = yaml.safe_load(ros2('topic', 'echo', '--once', '/joint_states').stdout.split('---')[0])
    assert state['name'] == ['motor']
    # once telemetry flows the bridge's stamps are fixed to its clock: refused, with the reason
    out = ros2('param', 'set', '/bridge', 'use_sim_time', 'true')
    assert out.stderr.startswith('Setting parameter failed') and 'fixed once telemetry flows' in out.stderr, out
    assert ros2('lifecycle', 'set', '/bridge', 'deactivate').stdout.strip() == 'Transitioning successful'
    assert ros2('lifecycle', 'set', '/bridge', 'shutdown').stdout.strip() == 'Transitioning successful'
    assert lifecycle_state(ros2, '/bridge', launch) == 'finalized [4]'
    assert launch.ctrl_c() == 0, launch.output()[-3000:]
    assert 'process has finished cleanly' in launch.output()
    assert emulator.ctrl_c() == 0, emulator.output()[-3000:]
    assert 'rfpt-emulator: summary' in emulator.output()
