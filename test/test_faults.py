"""Fault injection: hostile stamps, implausible data, foreign joints, lost files, bad input, signals.

The hostile side is written with plain rclpy (not the project's node classes), foreign MCAP writers
(rosbags, mcap_ros2) and byte-level corruption. Each test is one item of issue 12's "Why" list.
"""
import os
import pathlib
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from helpers import stop_process, wait_for  # noqa: E402

from rfpt_controller.controller import RfptController
from rfpt_common.stampguard import ACCEPT, DUPLICATE, JUMP, REORDERED, RESYNC, StampGuard
from rfpt_sim.experiment import ExperimentConfig, run_experiment
from rfpt_sim.plant import GearMotorPlant

PY = sys.executable
MS = 1_000_000


# ---------------------------------------------------------------------------- core (no ROS)
def test_stamp_guard_one_far_future_stamp_costs_one_sample():
    g = StampGuard(max_jump_ns=100 * MS, resync_after_ns=50 * MS)
    assert g.check(0, 0) == ACCEPT
    assert g.check(MS, MS) == ACCEPT
    assert g.check(2_000_000_000 * 10 ** 9, 2 * MS) == JUMP
    # the stream goes on against the last good stamp
    assert [g.check(k * MS, k * MS) for k in range(2, 6)] == [ACCEPT] * 4
    assert g.check(5 * MS, 6 * MS) == DUPLICATE
    assert g.check(4 * MS, 6 * MS) == REORDERED
    assert g.check(-10 ** 12, 6 * MS) == JUMP
    # a paused plant: the stamp lead matches the time that passed here
    assert g.check(505 * MS, 505 * MS) == ACCEPT
    # a new stream (stamps restart) after silence: adopted
    assert g.check(0, 700 * MS) == RESYNC and g.check(MS, 701 * MS) == ACCEPT
    assert g.counts['stamp_jumps'] == 2


def _loop(cfg, bad=None):
    """Offline loop like run_experiment, with ``bad(k, q) -> q`` corrupting the measurement."""
    ctrl = RfptController(cfg.controller)
    plant = GearMotorPlant(cfg.plant)
    n = int(round(cfg.seconds / cfg.controller['dt_s']))
    e, pwms = np.empty(n), np.empty(n)
    for k in range(n):
        q = plant.measured_position_rad()
        pwm = ctrl.step(k * 1e-3, bad(k, q) if bad else q, plant.applied_pwm)
        plant.step(pwm)
        e[k], pwms[k] = ctrl.q_n - q, pwm
    return e, pwms, ctrl


def test_burst_of_implausible_positions_costs_a_short_transient():
    """Why 2: 50 ms of 999 rad (in range) wound the integral up for good; now a short transient."""
    cfg = ExperimentConfig(seconds=6.0)
    cfg.controller.update(deformation_start_step=500, multistep_start_step=1000)
    e_ok, _, _ = _loop(cfg)
    burst = range(3000, 3050)
    e, pwms, ctrl = _loop(cfg, lambda k, q: 999.0 if k in burst else q)
    assert np.all(pwms[3000:3050] == 0.0) and ctrl.bad_samples == 50
    assert ctrl.reanchors == 0
    # at peak speed 50 ms of PWM 0 leave the shaft ~0.3 rad behind; with ~8 % duty headroom it
    # catches up within ~1 s, and from then on tracks as well as without the burst
    assert np.max(np.abs(e[4300:])) <= 1.5 * np.max(np.abs(e_ok[4300:])) + 1e-3
    # another joint's data (a plausible but wrong value far away) is refused the same way
    e2, pwms2, _ = _loop(cfg, lambda k, q: q + 3.0 if k in burst else q)
    assert np.all(pwms2[3000:3050] == 0.0)
    assert np.max(np.abs(e2[4300:])) <= 1.5 * np.max(np.abs(e_ok[4300:])) + 1e-3


def test_outage_at_full_speed_recovers_without_windup():
    """0.3 s without a controller at full speed (PWM 0 from the plant's timeout) leave the shaft
    2.3 rad behind; the saturated catch-up wound e_int up (to 1.8 rad s) and the loop overshot
    by 3.6 rad 2 s later, tracking again only ~3.5 s after the outage. With the anti-windup
    bound (|A_m Λ³ e_int| <= pwm_limit) it tracks within 1.7 s, without an overshoot."""
    cfg = ExperimentConfig(seconds=6.0)
    ctrl, plant = RfptController(cfg.controller), GearMotorPlant(cfg.plant)
    e = np.full(6000, np.nan)
    for k in range(6000):
        q = plant.measured_position_rad()
        if 2500 <= k < 2800:
            plant.step(0.0)
            continue
        plant.step(ctrl.step(k * 1e-3, q, plant.applied_pwm))
        e[k] = ctrl.q_n - q
    assert np.nanmax(np.abs(e[2800:3000])) > 2.0          # the outage did leave it behind
    assert np.nanmax(np.abs(e[2800:])) < 2.4                # no overshoot beyond the outage's lag
    assert np.nanmax(np.abs(e[4500:])) < 0.05               # and 1.7 s later it tracks again


def test_a_bad_first_sample_is_outlived():
    cfg = ExperimentConfig(seconds=3.0)
    e_ok, _, _ = _loop(cfg)
    e, pwms, ctrl = _loop(cfg, lambda k, q: 500.0 if k == 0 else q)
    assert ctrl.reanchors == 1 and np.all(pwms[1:240] == 0.0)
    assert np.max(np.abs(e[1500:])) <= 1.5 * np.max(np.abs(e_ok[1500:])) + 1e-3


def test_guards_do_not_change_good_runs():
    """The plausibility guards never fire on the nominal runs (figures stay to the last digit)."""
    for spring in (False, True):
        cfg = ExperimentConfig(seconds=40.0)
        cfg.plant['spring_enabled'] = spring
        ctrl_probe = []
        orig = RfptController._reject

        def spy(self, reason, _orig=orig):
            ctrl_probe.append(reason)
            return _orig(self, reason)

        RfptController._reject = spy
        try:
            run_experiment(cfg, keep_series=False)
        finally:
            RfptController._reject = orig
        assert ctrl_probe == []


# ---------------------------------------------------------------------------- foreign rclpy side
rclpy = pytest.importorskip('rclpy')

from builtin_interfaces.msg import Time  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402

pytestmark = pytest.mark.ros


BEST_EFFORT = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)


def _time(ns):
    return Time(sec=ns // 10 ** 9, nanosec=ns % 10 ** 9)


def _ns(stamp):
    return stamp.sec * 10 ** 9 + stamp.nanosec


class Foreign:
    """A foreign ROS program: plain rclpy publishers and subscriptions, no project classes."""

    def __init__(self):
        self.ctx = rclpy.context.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node('foreign', context=self.ctx)
        self.ex = rclpy.executors.SingleThreadedExecutor(context=self.ctx)
        self.ex.add_node(self.node)
        self.js = self.node.create_publisher(JointState, 'joint_states', BEST_EFFORT)
        self.cmd = self.node.create_publisher(JointState, 'rfpt/command', BEST_EFFORT)
        self.commands = {}
        self.command_log = []          # (monotonic, stamp_ns, pwm)
        self.states = []               # (monotonic, stamp_ns, position, effort)
        self.diags = []
        self.node.create_subscription(JointState, 'rfpt/command', self._on_cmd, BEST_EFFORT)
        self.node.create_subscription(JointState, 'joint_states', self._on_js, BEST_EFFORT)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 10)

    def _on_cmd(self, msg):
        ns = _ns(msg.header.stamp)
        if len(msg.effort):
            self.commands[ns] = msg.effort[0]
            self.command_log.append((time.monotonic(), ns, msg.effort[0]))

    def _on_js(self, msg):
        if len(msg.position):
            self.states.append((time.monotonic(), _ns(msg.header.stamp), msg.position[0],
                                msg.effort[0] if len(msg.effort) else 0.0))

    def _on_diag(self, msg):
        for st in msg.status:
            if st.name.endswith('controller: loop'):   # '<fully qualified node name>: loop'
                self.diags.append((time.monotonic(), st.level, st.message, {kv.key: kv.value for kv in st.values}))

    def spin(self, seconds, until=None):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.005)
            if until is not None and until():
                return True
        return until is None

    def joint_state(self, stamp_ns, q, applied=0.0, names=('motor',)):
        msg = JointState(name=list(names), position=[float(q)] * len(names) if len(names) != 1 else [float(q)],
                         effort=[float(applied)] * max(len(names), 1))
        msg.header.stamp = _time(stamp_ns)
        return msg

    def ask(self, msg, timeout_s=0.3, retries=10):
        """Publish ``msg`` until its command comes back; return it (None: never answered)."""
        ns = _ns(msg.header.stamp)
        for _ in range(retries):
            self.js.publish(msg)
            if self.spin(timeout_s / retries, lambda: ns in self.commands):
                return self.commands[ns]
        return None

    def trigger(self, service):
        cli = self.node.create_client(Trigger, service)
        assert cli.wait_for_service(timeout_sec=10)
        fut = cli.call_async(Trigger.Request())
        assert self.spin(10, fut.done)
        return fut.result()

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)


@pytest.fixture
def foreign():
    f = Foreign()
    yield f
    f.close()


def _start(module, *ros_args, **kw):
    cmd = [PY, '-m', module] + (['--ros-args', *ros_args] if ros_args else [])
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kw)




def test_far_future_stamp_does_not_wedge_the_controller(foreign):
    """Why 1: one joint state at sec = 2e9 wedged the controller for good; ~/reset did not help."""
    # the foreign program plays the plant side here (the controller takes joint states from it only)
    ctrl = _start('rfpt_controller.controller_node', '-p', 'deformation_start_step:=20', '-p',
                  'multistep_start_step:=40', '-p', 'joint_state_timeout_s:=0.2', '-p', 'diagnostics_period_s:=0.1',
                  '-p', 'authorized_plant:=foreign')
    try:
        assert foreign.spin(30, lambda: foreign.node.count_subscribers('joint_states') >= 2), 'no controller'
        ref = RfptController({'deformation_start_step': 20, 'multistep_start_step': 40})
        plant = GearMotorPlant()
        k = 0

        def good_step():
            nonlocal k
            q, applied = plant.measured_position_rad(), plant.applied_pwm
            pwm = foreign.ask(foreign.joint_state(k * MS, q, applied), 3.0, 30)
            assert pwm == ref.step(k * 1e-3, q, applied), f'step {k}'
            plant.step(pwm)
            k += 1

        for _ in range(30):
            good_step()
        far = 2_000_000_000 * 10 ** 9
        assert foreign.ask(foreign.joint_state(far, plant.measured_position_rad()), 0.1, 2) is None
        # another joint's state and a state without the joint's name are refused, not answered
        assert foreign.ask(foreign.joint_state(k * MS, 999.0, names=("elbow",)), 0.05, 1) is None
        assert foreign.ask(foreign.joint_state(k * MS, 999.0, names=()), 0.05, 1) is None
        # and the samples after them are answered exactly as if they had never come
        for _ in range(30):
            good_step()
        # the wanted joint among others is found by name
        msg = foreign.joint_state(k * MS, 0.0, names=('elbow', 'motor'))
        q = plant.measured_position_rad()
        msg.position, msg.effort = [999.0, q], [0.0, plant.applied_pwm]
        assert foreign.ask(msg) == ref.step(k * 1e-3, q, plant.applied_pwm)
        assert foreign.spin(3, lambda: foreign.diags and int(foreign.diags[-1][3]['stamp_jumps']) >= 1)
        d = foreign.diags[-1][3]
        assert int(d['wrong_joint']) >= 2
        # no command for the joint-state timeout: WARN on /diagnostics, naming what was refused
        foreign.diags.clear()
        assert foreign.spin(3, lambda: any(lv == DiagnosticStatus.WARN and 'no command' in m
                                           for _, lv, m, _ in foreign.diags))
        # ~/reset clears every latch: the stream starts over at any stamp, trajectory time 0
        assert foreign.trigger('/controller/reset').success
        ref.reset()
        plant = GearMotorPlant()
        k, base = 0, 10 ** 15
        q, applied = plant.measured_position_rad(), plant.applied_pwm
        assert foreign.ask(foreign.joint_state(base, q, applied)) == ref.step(0.0, q, applied)
    finally:
        out = stop_process(ctrl)
    assert ctrl.returncode == 0 and 'Traceback' not in out, out
    assert 'controller stopped' in out


def test_live_realtime_loop_outlives_a_far_future_stamp_and_a_burst(foreign):
    """Done-when: a realtime loop fed a far-future joint state, a far-future -255 command and 50 ms
    of 999 rad by a foreign publisher ends normally and tracks within its usual e_max after."""
    from rfpt_tools.run import RunOptions, run_closed_loop

    cfg = ExperimentConfig(seconds=8.0, window=(6.0, 8.0))
    res = {}

    def run():
        try:
            res['out'] = run_closed_loop(cfg, RunOptions(mode='realtime', domain_id=int(os.environ['ROS_DOMAIN_ID']), progress=False))
        except Exception as exc:  # reported below
            res['error'] = exc

    th = threading.Thread(target=run)
    th.start()
    try:
        assert foreign.spin(60, lambda: len(foreign.states) > 0), 'no joint states'
        t0 = foreign.states[0][0]
        foreign.spin(max(0.0, t0 + 1.8 - time.monotonic()))
        far = 2_000_000_000 * 10 ** 9
        foreign.js.publish(foreign.joint_state(far, 0.0))
        cmd = JointState(name=['motor'], effort=[-255.0])
        cmd.header.stamp = _time(far)
        # spread over 20 ms: the sim's loop reader keeps one sample (depth 1), so a burst sent at
        # once can be overwritten by the controller's own command before the sim takes it
        for _ in range(20):
            foreign.cmd.publish(cmd)
            foreign.spin(0.001)
        foreign.spin(max(0.0, t0 + 2.8 - time.monotonic()))
        t_burst = time.monotonic() + 0.05
        while time.monotonic() < t_burst:   # 50 ms of an implausible (in-range) position, plausible stamps
            foreign.js.publish(foreign.joint_state(foreign.states[-1][1] + 300_000, 999.0))
            foreign.spin(0.001)
        t_bad_end = time.monotonic()
        end = time.monotonic() + 60
        while th.is_alive() and time.monotonic() < end:
            foreign.spin(0.05)
    finally:
        th.join(timeout=60)
    assert 'error' not in res, res.get('error')
    out = res['out']
    # the foreign program is no node of the bench: its far-future stamps, the -255 burst and the
    # 999 rad never reach the plant or the controller (dropped by the commander rule, each topic's
    # intruder named once; the stamp checks behind it are tested with an authorized sender above)
    named = {(i['topic'], i['node']) for i in out['intruders']}
    assert {('/rfpt/command', '/foreign'), ('/joint_states', '/foreign')} <= named, out['intruders']
    assert out['refused_commands']['intruder_commands'] >= 20, out
    # the foreign -255 is never held (it was, for the rest of the run): after the bad data the
    # applied PWM saturates at most while the shaft catches up (the burst at speed left it behind)
    applied_after = [(t, eff) for t, _, _, eff in foreign.states if t > t_bad_end]
    longest, run_start = 0.0, None
    for t, eff in applied_after:
        if eff <= -255.0:
            run_start = t if run_start is None else run_start
            longest = max(longest, t - run_start)
        else:
            run_start = None
    assert applied_after and longest < 1.0, longest   # held, it lasted the remaining 5 s
    # tracks within its usual e_max (offline 6 s run, same window: ~0.005 rad; a realtime run on a
    # loaded 2-core host reached 0.69 rad once), ten times below the ~20 rad of the wedged loop
    assert out['e_max'] < 2.0, out


# ---------------------------------------------------------------------------- files
def _bag(path, n=2000, chunk=4096):
    """A recording with many chunks: joint states stamped k ms, position k."""
    from rfpt_common import cdr
    from rfpt_record.mcap_writer import McapRecorder

    with McapRecorder(str(path), chunk_size_bytes=chunk, fsync=False) as rec:
        rec.add_channel('/joint_states', cdr.JOINT_STATE)
        for k in range(n):
            rec.write_cdr('/joint_states', k * MS, k * MS,
                          cdr.encode_joint_state_fields(0, k * MS, '', ['motor'], [float(k)], [], [0.0]))
    return path


def _chunks(path):
    from mcap.reader import make_reader

    with open(path, 'rb') as fh:
        idx = make_reader(fh).get_summary().chunk_indexes
    return sorted((c.chunk_start_offset, c.chunk_start_offset + c.chunk_length) for c in idx)


def _flip(path, offset):
    data = bytearray(path.read_bytes())
    data[offset] ^= 0xFF
    path.write_bytes(bytes(data))


@pytest.mark.parametrize('where', ['data', 'header', 'header-no-summary'])
def test_corrupt_chunk_costs_that_chunk_only_and_names_the_range(tmp_path, where):
    """Why 3: one flipped byte in chunk 5 of 92 lost every chunk after it."""
    from rfpt_record.mcap_columns import read_joint_state_columns
    from rfpt_record.mcap_reader import RecordingReader

    bag = _bag(tmp_path / 'run.mcap')
    chunks = _chunks(bag)
    assert len(chunks) > 20
    start, end = chunks[5]
    _flip(bag, start + 9 + 60 if where == 'data' else start + 8)   # compressed bytes, or the length
    if where == 'header-no-summary':
        data = bag.read_bytes()
        bag.write_bytes(data[:chunks[-1][1]])   # no summary, no footer: found by scanning
    reader = RecordingReader(bag)
    got = [int(np.frombuffer(m.data[-24:-16], '<f8')[0]) for m in reader.messages()]
    assert reader.damaged and reader.lost_ranges[0][0] == start
    # the chunk (and, when its header is damaged, its message indexes up to the next chunk)
    assert reader.lost_ranges[0][1] == (end if where == 'data' else chunks[6][0])
    end = reader.lost_ranges[0][1]
    assert f'bytes {start}-{end}' in reader.problem
    lost = set(range(2000)) - set(got)
    # exactly one chunk's messages are missing, every other chunk reads
    assert 0 < len(lost) < 100 and max(lost) - min(lost) == len(lost) - 1
    assert got == sorted(got)
    cols = read_joint_state_columns(bag, '/joint_states')
    assert cols['stamp_ns'].size == len(got) and 'bytes' in cols['problem']


def _run_bag(path, seconds=2.0, chunk=8192):
    """A recording of an offline run with the topics the tools read (no ROS)."""
    from rfpt_common import cdr
    from rfpt_record.mcap_writer import McapRecorder

    ctrl, plant = RfptController(), GearMotorPlant()
    with McapRecorder(str(path), chunk_size_bytes=chunk, fsync=False) as rec:
        for topic in ('/joint_states', '/rfpt/command', '/rfpt/reference', '/rfpt/internals'):
            rec.add_channel(topic, cdr.JOINT_STATE)
        labels = ctrl.internal_labels()
        for k in range(int(seconds * 1000)):
            q, applied = plant.measured_position_rad(), plant.applied_pwm
            pwm = ctrl.step(k * 1e-3, q, applied)
            t = k * MS
            enc = cdr.encode_joint_state_fields
            rec.write_cdr('/joint_states', t, t, enc(0, t, '', ['motor'], [q], [], [applied]))
            rec.write_cdr('/rfpt/command', t, t, enc(0, t, '', ['motor'], [], [], [pwm]))
            rec.write_cdr('/rfpt/reference', t, t, enc(0, t, '', ['q_N_rad', 'qd_N_rad_s', 'qdd_N_rad_s2'],
                                                       [ctrl.q_n, ctrl.qd_n, ctrl.qdd_n], [], []))
            rec.write_cdr('/rfpt/internals', t, t, enc(0, t, '', labels, ctrl.internal_values(), [], []))
            plant.step(pwm)
    return path


def _tool_runs(cmds, timeout_s=120):
    """Run CLI commands in parallel; return [(rc, stdout + stderr)]."""
    env = dict(os.environ)
    procs = [subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env) for c in cmds]
    out = []
    for p in procs:
        text, _ = p.communicate(timeout=timeout_s)
        out.append((p.returncode, text))
    return out


def test_report_replay_identify_agree_on_what_is_readable(tmp_path):
    """Why 3: rfpt-replay exited 0 with '0 messages' on files rfpt-report rejected."""
    good = _run_bag(tmp_path / 'good.mcap')
    data = good.read_bytes()
    chunks = _chunks(good)
    files = {'good': data}
    bad = bytearray(data)
    bad[chunks[3][0] + 9 + 60] ^= 0xFF
    files['corrupt_chunk'] = bytes(bad)
    files['truncated'] = data[:int(len(data) * 0.6)]
    files['header_only'] = data[:chunks[0][0]]
    files['random_bytes'] = np.random.default_rng(1).bytes(20000)
    files['empty'] = b''
    paths = {}
    for name, blob in files.items():
        paths[name] = tmp_path / f'{name}.mcap'
        paths[name].write_bytes(blob)
    cmds = []
    for name, path in paths.items():
        cmds += [[PY, '-m', 'rfpt_record.report', str(path), '--no-plots', '--json'],
                 [PY, '-m', 'rfpt_record.identify', str(path)],
                 [PY, '-m', 'rfpt_record.replay_node', str(path), '--fast', '--delay', '0', '--linger', '0']]
    results = _tool_runs(cmds)
    for i, name in enumerate(paths):
        rcs = [r[0] for r in results[3 * i:3 * i + 3]]
        texts = [r[1] for r in results[3 * i:3 * i + 3]]
        for text in texts:
            assert 'Traceback' not in text, (name, text)
        want_ok = name in ('good', 'corrupt_chunk', 'truncated')
        assert all((rc == 0) == want_ok for rc in rcs), (name, rcs, texts)
        if name == 'corrupt_chunk':
            start = chunks[3][0]
            assert all(f'bytes {start}-' in t for t in texts), texts


# ---------------------------------------------------------------------------- one line, one exit code
def _tool(name):
    return os.path.join(os.path.dirname(PY), f'rfpt-{name}')


def test_bad_input_table_one_line_no_traceback(tmp_path):
    """Why 4: each of these was a traceback or a hang; now ``tool: error: <reason>`` and exit 2."""
    bag = _run_bag(tmp_path / 'run.mcap', seconds=0.3)
    existing = tmp_path / 'existing.csv'
    existing.write_text('keep me\n')
    rand = tmp_path / 'random.yaml'
    rand.write_bytes(np.random.default_rng(2).bytes(300))
    misspelt = tmp_path / 'misspelt.yaml'
    misspelt.write_text('controller:\n  ros__parameters:\n    lamda_per_s: 20.0\n')
    unknown_list = tmp_path / 'sets.json'
    unknown_list.write_text('[{"lamda_per_s": 20}]')
    cases = [  # (tool, args, needle in the error line)
        ('sweep', ['--list', unknown_list, '--seconds', '1'], "did you mean 'lambda_per_s'"),
        ('sweep', ['--grid', 'steps=1,3', '--grid', 'steps=2'], 'given twice'),
        ('sweep', ['--grid', 'steps=1', '--out', tmp_path / 'missing' / 'sweep'], 'does not exist'),
        ('sweep', ['--grid', 'steps=1', '--out', tmp_path / 'existing'], 'exists'),
        ('experiment', ['--seconds', '1e-9'], 'seconds'),
        ('experiment', ['--seconds', '1e12'], 'seconds'),
        ('experiment', ['--seconds', 'nan'], 'seconds'),
        ('experiment', ['--params-file', rand], 'not valid YAML'),
        ('experiment', ['--params-file', misspelt], "did you mean 'lambda_per_s'"),
        ('experiment', ['--set', 'lamda_per_s=3'], "did you mean 'lambda_per_s'"),
        ('experiment', ['--seconds', '1', '--out', existing], 'exists'),
        ('report', [bag, '--out-dir', existing], 'is a file'),
        ('param', ['get', 'bad node!', 'x'], 'invalid node name'),
        ('record', ['-o', tmp_path / 'r.mcap', '--topics', '/foo:nope/msg/Bar'], 'no message type'),
        ('bench', ['--lockstep-seconds', '-1'], 'lockstep-seconds'),
        ('replay', [bag, '--delay', 'inf'], 'delay'),
        ('run', ['--seconds', '1', '--record', existing], 'exists'),
        ('emulator', ['--link', existing, '--seconds', '0.1'], 'exists'),
        ('controller', ['--ros-args', '-p', 'joint_state_timeout_s:=1e-9'], 'joint_state_timeout_s'),
        ('controller', ['--ros-args', '--params-file', misspelt], "did you mean 'lambda_per_s'"),
        ('sim', ['--ros-args', '-p', 'comand_timeout_s:=0.2'], "did you mean 'command_timeout_s'"),
    ]
    results = _tool_runs([[_tool(t)] + [str(a) for a in args] for t, args, _ in cases], timeout_s=90)
    for (tool, args, needle), (rc, text) in zip(cases, results):
        assert 'Traceback' not in text, (tool, args, text)
        assert rc == 2, (tool, args, rc, text)
        lines = [ln for ln in text.splitlines() if ln.startswith(f'rfpt-{tool}: error:')]
        assert len(lines) == 1 and needle in lines[0], (tool, args, text)
    assert existing.read_text() == 'keep me\n'
    assert not (tmp_path / 'r.mcap').exists()


# ---------------------------------------------------------------------------- processes and signals
def _children(pid):
    """Live (non-zombie) descendants of ``pid`` from /proc."""
    kids, frontier = [], {pid}
    while frontier:
        nxt = set()
        for entry in os.listdir('/proc'):
            if not entry.isdigit():
                continue
            try:
                with open(f'/proc/{entry}/stat') as fh:
                    fields = fh.read().rsplit(')', 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) in frontier and fields[0] != 'Z':
                nxt.add(int(entry))
        kids += nxt
        frontier = nxt
    return kids


def _alive(pid):
    try:
        with open(f'/proc/{pid}/stat') as fh:
            return fh.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except OSError:
        return False


def test_sigkill_of_rfpt_run_leaves_no_process_and_an_intact_recording(tmp_path):
    """Why 3: SIGKILL of rfpt-run left the controller and recorder running (recording the next run)."""
    from rfpt_record.mcap_reader import RecordingReader

    bag = tmp_path / 'run.mcap'
    run = subprocess.Popen([_tool('run'), '--seconds', '30', '--record', str(bag), '--no-progress'],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        def sim_up():
            for p in _children(run.pid):
                try:
                    with open(f'/proc/{p}/cmdline', 'rb') as fh:
                        if b'rfpt_sim.sim_node' in fh.read():
                            return True
                except OSError:
                    pass
            return False

        end = time.monotonic() + 60
        while time.monotonic() < end and not sim_up() and run.poll() is None:
            time.sleep(0.1)
        kids = _children(run.pid)
        assert len(kids) >= 3, run.stdout.read() if run.poll() is not None else kids

        def recorded():   # the tolerant reader reads the flushed part of the growing file
            try:
                return sum(1 for _ in RecordingReader(bag).messages(['/joint_states']))
            except (OSError, ValueError):
                return 0

        while time.monotonic() < end and recorded() < 500 and run.poll() is None:
            time.sleep(0.2)
        run.kill()
        run.wait()
        t_kill = time.monotonic()
        while time.monotonic() - t_kill < 5 and any(_alive(p) for p in kids):
            time.sleep(0.02)
        gone_s = time.monotonic() - t_kill
    finally:
        for p in _children(run.pid):
            os.kill(p, signal.SIGKILL)
    assert not any(_alive(p) for p in kids)
    # the children end on their parent-death signal and close their files: 1.24 s once at load ~9
    assert gone_s < 3.0, f'children outlived rfpt-run by {gone_s:.2f} s'
    reader = RecordingReader(bag)
    counts = {}
    for m in reader.messages():
        counts[m.topic] = counts.get(m.topic, 0) + 1
    assert reader.complete and not reader.truncated, reader.problem
    assert counts.get('/joint_states', 0) > 100, (counts, run.stdout.read())


def test_recorder_refuses_a_second_runs_stamps(tmp_path, foreign):
    """Why 3: a second run on the domain was recorded into the old bag (stamps going backwards)."""
    from rfpt_record.mcap_columns import read_joint_state_columns

    bag = tmp_path / 'run.mcap'
    rec = subprocess.Popen([_tool('record'), '-o', str(bag), '--topics', '/joint_states'],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert foreign.spin(30, lambda: foreign.node.count_subscribers('joint_states') >= 2), 'no recorder'
        foreign.spin(0.3)
        base = 40 * 10 ** 9
        for k in range(200):              # run 1 (stamps from 40 s), a far-future stamp among them
            foreign.js.publish(foreign.joint_state(base + k * MS if k != 100 else 2 * 10 ** 18, 1.0))
            foreign.spin(0.001)
        foreign.spin(0.8)                 # silence, then run 2 starts over at stamp 0
        for k in range(200):
            foreign.js.publish(foreign.joint_state(k * MS, 2.0))
            foreign.spin(0.001)
        rc = rec.wait(timeout=10)
    finally:
        out = stop_process(rec)
    assert rc == 1 and 'second run' in out and 'Traceback' not in out, out
    cols = read_joint_state_columns(bag, '/joint_states')
    assert cols['stamp_ns'].size > 100 and set(cols['position'][:, 0]) == {1.0}


def test_sigstop_of_the_controller_then_sigint_and_sigterm_end_the_nodes_cleanly(tmp_path):
    """SIGSTOP of the controller: the realtime sim holds PWM 0 within its command timeout, and after
    SIGCONT the loop tracks again. Why 4: Ctrl-C on the controller then gave RCLError and rc 1, and
    the sim never wrote its summary_file."""
    summary = tmp_path / 'sim.json'
    sim = _start('rfpt_sim.sim_node', '-p', 'mode:=realtime', '-p', 'wait_for_subscribers:=0', '-p',
                 f'summary_file:={summary}', '-p', 'command_timeout_s:=0.1')
    ctrl = _start('rfpt_controller.controller_node', '-p', 'deformation_start_step:=0')
    # judged on the stamps (a loaded host delays this process's callbacks, not the stamps); the
    # errors come through rfpt-run's collector (raw takes: it keeps up at 1 kHz on a loaded host)
    from rfpt_tools.run import InternalsCollector

    collector = InternalsCollector(reliable=True)
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node('foreign_observer', context=ctx)
    ex = rclpy.executors.SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    applied = []   # (stamp_ns, applied PWM)
    node.create_subscription(JointState, 'joint_states',
                             lambda m: applied.append((_ns(m.header.stamp), m.effort[0])), BEST_EFFORT)

    def spin(seconds, until=lambda: False):
        end = time.monotonic() + seconds
        while time.monotonic() < end and not until():
            ex.spin_once(timeout_sec=0.005)

    try:
        # stopped around t = 5 s, where the trajectory turns (at full speed 0.3 s of PWM 0 leave the
        # shaft ~2.3 rad behind, which takes ~1.5 s to catch up: see the offline outage test)
        spin(40, lambda: collector.count() > 4850)
        assert collector.count() > 4850, 'the loop did not run'
        ctrl.send_signal(signal.SIGSTOP)
        spin(0.5)
        ctrl.send_signal(signal.SIGCONT)
        spin(2.0)
    finally:
        ctrl.send_signal(signal.SIGCONT)
        out_ctrl = stop_process(ctrl, signal.SIGINT)
        out_sim = stop_process(sim, signal.SIGTERM)
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
        collector.close()
    errors = list(zip(collector.stamps, collector.errors))
    stamps = np.array(sorted(s for s, _ in errors))
    gap = int(np.argmax(np.diff(stamps)))
    t_stop, t_cont = stamps[gap], stamps[gap + 1]      # the controller's silence, in stamps
    # (the sim's stamps advance by the ticks it made: a host that starved it too shows less)
    assert t_cont - t_stop > 200 * MS, f'host too loaded: silence of {(t_cont - t_stop) / MS:.0f} ms in stamps'
    # the sim's own timeout zeroed the PWM: every joint state seen from 150 ms into the silence on
    # reports 0 applied (best effort: on a loaded host this process may see few of them)
    stopped = [eff for s, eff in applied if t_stop + 150 * MS < s < t_cont]
    assert all(eff == 0.0 for eff in stopped), stopped[:20]
    # it tracks again (judged on the last 0.5 s: a loaded 2-core host stalls realtime loops at
    # random, which is not what this test is about; the recovery itself is tested offline in
    # test_outage_at_full_speed_recovers_without_windup)
    end = max(s for s, _ in errors)
    late = [abs(e) for s, e in errors if s > max(t_cont + 1000 * MS, end - 500 * MS)]
    assert late and float(np.median(late)) < 0.05, float(np.median(late))
    assert ctrl.returncode == 0 and 'Traceback' not in out_ctrl and 'controller stopped' in out_ctrl, out_ctrl
    assert sim.returncode == 0 and 'Traceback' not in out_sim, out_sim
    import json

    res = json.loads(summary.read_text())
    assert res['interrupted'] and res['steps'] > 1000 and res['command_timeouts'] > 0


def test_known_divergent_structure_is_warned_about(capsys):
    """Why 4: hammerstein_n = 3 (in range) diverged without a word."""
    import argparse

    from rfpt_sim.experiment import add_experiment_arguments, config_from_args

    ap = argparse.ArgumentParser()
    add_experiment_arguments(ap)
    config_from_args(ap.parse_args(['--set', 'hammerstein_n=3']))
    err = capsys.readouterr().err
    assert 'hammerstein_n = 3' in err and 'diverges' in err and 'e_max' in err
    config_from_args(ap.parse_args(['--set', 'hammerstein_n=3', '--steps', '1']))
    config_from_args(ap.parse_args([]))
    assert capsys.readouterr().err == ''


def test_ctrl_c_on_a_tool_is_one_line_and_exit_130(tmp_path):
    """SIGINT on an offline tool (a sweep with worker processes): ``tool: interrupted``, exit 130."""
    # the reference engine: 600 s runs take it minutes (the native engine finished all six within 3 s)
    p = subprocess.Popen([_tool('sweep'), '--grid', 'steps=1,2,3', '--grid', 'lambda_per_s=10,15', '--seconds', '600',
                          '--engine', 'python', '--out', str(tmp_path / 'sweep')],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    # Ctrl-C once the worker pool is up (its workers are the tool's children), not after a fixed
    # sleep: a loaded host may still be importing then
    children = pathlib.Path(f'/proc/{p.pid}/task/{p.pid}/children')

    def pool_up() -> bool:
        try:
            return len(children.read_text().split()) >= 2
        except OSError:
            return p.poll() is not None
    wait_for(pool_up, 60, 'the worker pool')
    time.sleep(0.5)
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=30)
    assert p.returncode == 130 and 'Traceback' not in out and 'rfpt-sweep: interrupted' in out, out
    assert not (tmp_path / 'sweep.csv').exists()
