"""Recorder, replay, report and identify on real files from a live lockstep run over DDS.

One live run (recorder, controller and sim as processes; an in-process collector on
``/rfpt/internals``) provides the bag; a replay of that bag feeds two more recorder processes, one
killed with SIGKILL half-way, one stopped with SIGINT. The bags are read back with ``rosbags``
(independent reader) and with this package's readers.

Startup race (not in the recorder): the sim publishes its first joint state as soon as it starts,
and a subscriber that matches its publisher after the controller has answered misses the first
best-effort samples (measured on this 2-core machine: 1-3 samples in ~1 of 3 starts when idle, up
to ~2 s of samples when loaded; endpoint matching, not graph discovery, is what counts). The test
therefore waits until the recorder reports (``/diagnostics``: ``<topic> matched``) its
subscriptions matched with the controller's publishers, and starts the sim through a wrapper that
holds step 0 until the controller and the recorder are matched with the sim's publishers. A run
that still misses its first samples is repeated (at most 3 attempts; anything missing later fails).
"""
import functools
import json
import math
import os
import pathlib
import resource
import signal
import subprocess
import sys
import threading
import time
import warnings

import numpy as np
import pytest

from rfpt_sim.params import SIM_NODE_PARAMS


REPO = pathlib.Path(__file__).resolve().parents[1]


@functools.lru_cache(maxsize=None)
def domain_id() -> int:
    """A ROS domain in 100-199 where no other participant shows up within 0.6 s.

    Other test runs on this host pick domains the same way (100 + pid % 100); a foreign sim in our
    domain once put its joint states into our replay check, and participants joining mid-run
    coincided with best-effort losses at the recorder. So probe before using one.
    """
    import rclpy

    base = os.getpid()
    for i in range(8):
        domain = 100 + (base + 37 * i) % 100
        ctx = rclpy.context.Context()
        rclpy.init(context=ctx, domain_id=domain)
        try:
            node = rclpy.create_node('domain_probe', context=ctx)
            time.sleep(0.6)
            others = [n for n, _ in node.get_node_names_and_namespaces() if n != 'domain_probe']
            node.destroy_node()
        finally:
            rclpy.shutdown(context=ctx)
        if not others:
            return domain
    return 100 + base % 100


SIM_SECONDS = 4.0
STEPS = int(round(SIM_SECONDS / 1e-3))
LOOP_TOPICS = ['/joint_states', '/rfpt/command', '/rfpt/reference', '/rfpt/internals', '/clock']
TYPES = {'/joint_states': 'sensor_msgs/msg/JointState', '/rfpt/command': 'sensor_msgs/msg/JointState',
         '/rfpt/reference': 'sensor_msgs/msg/JointState', '/rfpt/internals': 'sensor_msgs/msg/JointState',
         '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray', '/clock': 'rosgraph_msgs/msg/Clock',
         '/rfpt/events': 'diagnostic_msgs/msg/DiagnosticArray'}

pytestmark = [pytest.mark.ros, pytest.mark.timeout(240)]


def child_env():
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id())
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    return env


class Procs:
    """Child processes with logs in a directory; all killed in :meth:`cleanup`."""

    def __init__(self, log_dir):
        self.log_dir = pathlib.Path(log_dir)
        self.procs = {}

    def start(self, name, args, **kwargs):
        out = open(self.log_dir / f'{name}.log', 'wb')
        proc = subprocess.Popen([sys.executable, *args], cwd=REPO, env=child_env(), stdout=out,
                                stderr=subprocess.STDOUT, **kwargs)
        out.close()
        self.procs[name] = proc
        return proc

    def log(self, name):
        return (self.log_dir / f'{name}.log').read_text(errors='replace')

    def wait_log(self, name, text, timeout_s=20.0):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.log(name):
                return
            if self.procs[name].poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f'{name}: no {text!r} within {timeout_s} s:\n{self.log(name)}')

    def stop(self, name, sig=signal.SIGINT, timeout_s=20.0):
        proc = self.procs[name]
        if proc.poll() is None:
            proc.send_signal(sig)
        try:
            return proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            raise AssertionError(f'{name} did not exit within {timeout_s} s after {sig!r}:\n{self.log(name)}')

    def cleanup(self):
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.kill()
        for proc in self.procs.values():
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass


class Collector:
    """In-process raw subscriber on a few topics (own context on this module's domain)."""

    def __init__(self, topics):
        import rclpy
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        from rfpt_common.rclpy_gaps import wait_set
        from rfpt_record.recorder_params import import_message_type

        # deep reader history: a fast replay (~35 000 messages/s) must survive this process
        # being descheduled for a while on a loaded machine (depth 1000 lost a quarter once)
        qos = QoSProfile(depth=20_000, reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST)

        self._rclpy = rclpy
        self.ctx = rclpy.context.Context()
        rclpy.init(context=self.ctx, domain_id=domain_id())
        self.node = rclpy.create_node('test_collector', context=self.ctx)
        self.subs = {}
        for topic in topics:
            self.subs[topic] = self.node.create_subscription(import_message_type(TYPES[topic]), topic, lambda m: None,
                                                             qos, raw=True)
        self.data = {topic: [] for topic in topics}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._ws = wait_set(len(self.subs), self.ctx)
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self):
        from rfpt_common.rclpy_gaps import take

        entries = [(topic, sub.handle, sub.msg_type) for topic, sub in self.subs.items()]
        while not self._stop.is_set():
            self._ws.clear_entities()
            for _, handle, _ in entries:
                self._ws.add_subscription(handle)
            self._ws.wait(50_000_000)
            for topic, handle, msg_type in entries:
                while True:
                    got = take(handle, msg_type, True)
                    if got is None:
                        break
                    with self._lock:
                        self.data[topic].append(got[0])

    def take(self, topic):
        with self._lock:
            out, self.data[topic] = self.data[topic], []
        return out

    def count(self, topic):
        with self._lock:
            return len(self.data[topic])

    def close(self):
        self._stop.set()
        self._thread.join(timeout=5)
        self.node.destroy_node()
        self._rclpy.shutdown(context=self.ctx)


def recorder_statuses(raw_diagnostics):
    """name → {key: value} of the recorders' statuses in raw /diagnostics messages."""
    from rfpt_common import cdr

    out = []
    for data in raw_diagnostics:
        for st in cdr.decode_diagnostic_array(data).status:
            if st.name == '/recorder: recording':
                out.append({kv.key: kv.value for kv in st.values})
    return out


def unique_stamps(path, topic):
    from rfpt_record.mcap_columns import read_joint_state_columns

    return read_joint_state_columns(path, topic)['stamp_ns']


#: The sim starts publishing at once; this wrapper holds its first joint state until the controller and
#: the recorder are matched with its publishers (``rfpt_sim.sim_node`` has no such option yet):
#: joint_states → controller + recorder, /clock → recorder + this module's collector.
GATED_SIM = '''
import sys, time
import rclpy
import rfpt_sim.sim_node as sim_node
_run = sim_node.SimNode.run
def run(self):
    deadline = time.monotonic() + 30.0
    while rclpy.ok() and time.monotonic() < deadline and (
            self.js_pub.get_subscription_count() < 2
            or (self.clock_pub is not None and self.clock_pub.get_subscription_count() < 2)):
        time.sleep(0.005)
    print('gated sim: subscribers matched', flush=True)
    sys.stdin.readline()  # the test says go once the recorder holds every node's parameters
    _run(self)
sim_node.SimNode.run = run
sys.exit(sim_node.main(sys.argv))
'''


def _wait_recorder_drained(collector, timeout_s: float = 15.0) -> None:
    """Until the recorder's diagnostics account for every step on the loop topics (received or lost).

    A sample lost at the very end cannot be counted (no later sequence number shows the gap), so after
    ``timeout_s`` this returns anyway and the caller's loss check decides.
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        statuses = recorder_statuses(collector.take('/diagnostics'))
        if statuses and all(int(statuses[-1].get(f'{t} received', 0)) + int(statuses[-1].get(f'{t} lost', 0))
                            >= STEPS for t in ('/joint_states', '/rfpt/command', '/rfpt/internals')):
            return
        time.sleep(0.05)


def _live_attempt(tmp, attempt, collector):
    """One live lockstep run recorded by a recorder process; returns the artefacts."""
    procs = Procs(tmp / f'live{attempt}')
    procs.log_dir.mkdir()
    bag = tmp / f'run{attempt}.mcap'
    summary = tmp / f'run{attempt}_recorder.json'
    sim_summary = tmp / f'run{attempt}_sim.json'
    try:
        procs.start('recorder', ['-m', 'rfpt_record.recorder_cli', '-o', str(bag), '--summary-json', str(summary),
                                 '--metadata', f'test_attempt={attempt}', '--ros-args', '-p',
                                 'diagnostics_period_s:=0.2'])
        procs.start('controller', ['-m', 'rfpt_controller.controller_node'])
        procs.wait_log('recorder', 'rfpt-record: recording to')
        # the recorder's subscriptions are matched with the controller's publishers (its /diagnostics)
        deadline = time.monotonic() + 30
        diags = []
        while time.monotonic() < deadline:
            diags += collector.take('/diagnostics')
            matched = [st for st in recorder_statuses(diags)
                       if all(st.get(f'{t} matched') == '1' for t in ('/rfpt/command', '/rfpt/reference',
                                                                       '/rfpt/internals'))]
            if matched and collector.subs['/rfpt/internals'].get_publisher_count() > 0:
                break
            time.sleep(0.05)
        else:
            raise AssertionError('recorder/collector never matched the controller:\n' + procs.log('recorder'))
        collector.take('/rfpt/internals')
        t0 = time.monotonic()
        sim = procs.start('sim', ['-c', GATED_SIM, '--ros-args', '-p', f'duration_s:={SIM_SECONDS}',
                                  '-p', f'summary_file:={sim_summary}'], stdin=subprocess.PIPE)
        # events, not sleeps: the sim's subscribers matched, and the recorder stored both nodes' parameters
        procs.wait_log('sim', 'gated sim: subscribers matched', timeout_s=40.0)
        for node in ('controller', 'sim'):
            procs.wait_log('recorder', f'parameters of {node}', timeout_s=40.0)
        sim.stdin.write(b'go\n')
        sim.stdin.close()
        assert sim.wait(timeout=90) == 0, procs.log('sim')
        sim_wall = time.monotonic() - t0
        _wait_recorder_drained(collector)
        assert procs.stop('recorder', signal.SIGINT) == 0, procs.log('recorder')
        procs.stop('controller', signal.SIGINT)
        return {'bag': bag, 'summary': json.loads(summary.read_text()),
                'sim': json.loads(sim_summary.read_text()), 'internals': collector.take('/rfpt/internals'),
                'sim_wall_s': sim_wall, 'recorder_log': procs.log('recorder')}
    finally:
        procs.cleanup()


@pytest.fixture(scope='module')
def live(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('recording_nodes')
    collector = Collector(['/rfpt/internals', '/diagnostics', '/clock'])
    try:
        notes = []
        expected = np.arange(STEPS, dtype=np.int64) * 1_000_000
        for attempt in range(3):
            res = _live_attempt(tmp, attempt, collector)
            missing = {}
            for topic in ('/joint_states', '/rfpt/command', '/rfpt/reference', '/rfpt/internals'):
                stamps = np.unique(unique_stamps(res['bag'], topic))
                stamps = stamps[stamps < 10 ** 15]
                gone = np.setdiff1d(expected, stamps)
                if gone.size:
                    missing[topic] = gone
            lost = {t: c['lost'] for t, c in res['summary']['counts'].items() if c['lost']}
            if not missing and not lost:
                res.update(attempts=attempt + 1, notes=notes, tmp=tmp, collector=collector)
                print(f"live run: attempt {attempt + 1}, sim {res['sim_wall_s']:.2f} s wall; " + '; '.join(notes))
                yield res
                return
            for topic, gone in missing.items():
                # Allowed, and then the run is repeated: (a) the first samples, published before this
                # subscriber matched; (b) samples DDS never delivered (best effort under CPU starvation
                # from other jobs on this 2-core host), which the recorder must have counted as lost.
                # Anything else is a recording bug.
                prefix = int(np.argmin(gone == expected[:gone.size])) if not np.array_equal(
                    gone, expected[:gone.size]) else gone.size
                later = gone.size - prefix
                n_lost = res['summary']['counts'][topic]['lost']
                assert later <= n_lost, (f'{topic}: {later} stamps missing mid-run but only {n_lost} counted lost; '
                                         f"recorder counts {res['summary']['counts']}, sim {res['sim']}")
                notes.append(f'attempt {attempt}: {topic} missing {prefix} at the start (startup race) and '
                             f'{later} mid-run (DDS loss, counted: lost={n_lost})')
            if lost and not missing:
                notes.append(f'attempt {attempt}: DDS lost {lost}')
        pytest.fail('; '.join(notes))
    finally:
        collector.close()


@pytest.fixture(scope='module')
def replayed(live):
    """Replay the live bag (loop topics) into recorders: SIGKILLed half-way, SIGTERMed, over RLIMIT_FSIZE.

    Repeated (at most 3 attempts) when the SIGTERMed recorder reports samples DDS never delivered
    (``lost``; best effort under CPU starvation from other jobs): the comparison needs all of them.
    """
    notes = []
    for attempt in range(3):
        res = _replay_attempt(live, attempt)
        lost = {t: c['lost'] for t, c in res['complete_summary']['counts'].items() if c['lost']}
        if res['killed_lost']:
            lost['killed recorder (all topics)'] = res['killed_lost']
        if not lost:
            res['notes'] = notes
            if notes:
                print('replay: ' + '; '.join(notes))
            return res
        notes.append(f'attempt {attempt}: DDS lost {lost}')
    pytest.fail('; '.join(notes))


def _replay_attempt(live, attempt):
    tmp = live['tmp']
    procs = Procs(tmp / f'replay{attempt}')
    procs.log_dir.mkdir()
    killed, complete, efbig = (tmp / f'killed{attempt}.mcap', tmp / f'replayed{attempt}.mcap',
                               tmp / f'efbig{attempt}.mcap')
    complete_json = tmp / f'replayed{attempt}.json'
    topics = ['--topics', *LOOP_TOPICS]

    def limit_file_size():
        resource.setrlimit(resource.RLIMIT_FSIZE, (150_000, 150_000))

    try:
        procs.start('rec_killed', ['-m', 'rfpt_record.recorder_cli', '-o', str(killed), *topics, '--ros-args',
                                   '-p', 'diagnostics_period_s:=0.2'])
        procs.start('rec_complete', ['-m', 'rfpt_record.recorder_cli', '-o', str(complete), '--summary-json',
                                     str(complete_json), *topics])
        procs.start('rec_efbig', ['-m', 'rfpt_record.recorder_cli', '-o', str(efbig), *topics],
                    preexec_fn=limit_file_size)
        for name in ('rec_killed', 'rec_complete', 'rec_efbig'):
            procs.wait_log(name, 'rfpt-record: recording to')
        time.sleep(1.0)
        collector = live['collector']
        collector.take('/diagnostics')
        replay = procs.start('replay', ['-m', 'rfpt_record.replay_node', str(live['bag']), *topics, '--rate', '0.5',
                                        '--wait-subscribers', '10', '--min-subscribers', '3', '--delay', '0.5'])
        # SIGKILL the first recorder once it has received half of the joint states (its /diagnostics)
        diags = []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and replay.poll() is None:
            diags += collector.take('/diagnostics')
            mine = [st for st in recorder_statuses(diags) if st.get('path') == str(killed)]
            if mine and int(mine[-1]['/joint_states received']) >= STEPS // 2:
                break
            time.sleep(0.02)
        else:
            raise AssertionError('the replay ended before the kill:\n' + procs.log('replay'))
        kill_ns = time.time_ns()  # log_time is epoch ns
        procs.procs['rec_killed'].kill()
        procs.procs['rec_killed'].wait()
        killed_lost = sum(int(v) for k, v in mine[-1].items() if k.endswith(' lost'))
        assert replay.wait(timeout=60) == 0, procs.log('replay')
        time.sleep(0.5)
        assert procs.stop('rec_complete', signal.SIGTERM) == 0, procs.log('rec_complete')  # SIGTERM: clean too
        efbig_rc = procs.stop('rec_efbig', signal.SIGINT)
        return {'killed': killed, 'complete': complete, 'kill_ns': kill_ns, 'efbig': efbig, 'efbig_rc': efbig_rc,
                'efbig_log': procs.log('rec_efbig'), 'replay_log': procs.log('replay'),
                'complete_log': procs.log('rec_complete'), 'complete_summary': json.loads(complete_json.read_text()),
                'killed_lost': killed_lost}
    finally:
        procs.cleanup()


def _messages_by_topic(path, topics=None):
    from rfpt_record.mcap_reader import RecordingReader

    out = {}
    reader = RecordingReader(path)
    for m in reader.messages(topics):
        out.setdefault(m.topic, []).append(m)
    return out, reader


# --------------------------------------------------------------------------------------- live bag
def test_live_bag_read_by_rosbags_types_counts_timestamps(live):
    from rosbags.highlevel import AnyReader

    bag = live['bag']
    assert live['sim']['steps'] == STEPS
    counts = live['summary']['counts']
    for topic in TYPES:
        assert counts[topic]['dropped'] == 0 and counts[topic]['lost'] == 0, (topic, counts[topic])
        assert counts[topic]['written'] == counts[topic]['received'], (topic, counts[topic])
    stamps = {t: [] for t in TYPES}
    log_times = {t: [] for t in TYPES}
    with AnyReader([bag]) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == TYPES
        for conn, timestamp, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            log_times[conn.topic].append(timestamp)
            if conn.topic == '/clock':
                stamps['/clock'].append(msg.clock.sec * 10 ** 9 + msg.clock.nanosec)
            else:
                stamps[conn.topic].append(msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec)
            if conn.topic == '/rfpt/internals' and len(stamps[conn.topic]) == 1:
                assert 'e_rad' in msg.name and len(msg.name) == len(msg.position)
    for topic in TYPES:
        assert len(stamps[topic]) == counts[topic]['written'], topic
        assert np.all(np.diff(log_times[topic]) >= 0), f'{topic}: log_time not monotonic'
    expected = [k * 1_000_000 for k in range(STEPS)]
    # joint states: every step once; /clock: every lockstep_clock_period_s (10 ms) of them; repeats
    # only from the sim's lockstep retries
    clock_period_ns = int(round(SIM_NODE_PARAMS.defaults()['lockstep_clock_period_s'] * 1e9))
    clock_expected = [s for s in expected if s % clock_period_ns == 0]
    for topic, want in (('/joint_states', expected), ('/clock', clock_expected)):
        assert sorted(set(stamps[topic])) == want, topic
        assert len(stamps[topic]) - len(want) <= live['sim']['retries'], topic
    for topic in ('/rfpt/reference', '/rfpt/internals'):
        # reliable: each step once; in stamp order unless DDS retransmitted some (counted 'reordered')
        assert sorted(stamps[topic]) == expected, topic
        assert counts[topic]['reordered'] or stamps[topic] == expected, topic
    # commands answer joint states: every step's stamp; extra ones are re-answers of retried joint
    # states and the controller's PWM-0 commands when joint states stop for 50 ms (stamped with its
    # own clock: at the end of the run, and mid-run when the loaded machine stalls the loop)
    sim_time_cmds = [s for s in stamps['/rfpt/command'] if s < 10 ** 15]
    assert sorted(set(sim_time_cmds)) == expected
    assert len(sim_time_cmds) - STEPS <= live['sim']['retries']
    # log_time is the reception time in epoch ns (as rosbag2 Jazzy): within this test's lifetime
    now = time.time_ns()
    assert now - 600 * 10 ** 9 < log_times['/joint_states'][0] < now
    # publish_time = the publisher's source timestamp: epoch ns, near the reception. A semantic check, not
    # a timing one: the bound tells an epoch stamp from the message's sim-time stamp (~1.7e18 ns apart).
    # Measured: Fast DDS's reception time can lie before the source timestamp of a reliable sample,
    # ~0.7 ms on a quiet host, 14 ms at load 6; the median lag 0.3 ms.
    from rfpt_record.mcap_columns import read_joint_state_columns
    cols = read_joint_state_columns(bag, '/rfpt/internals')
    lag_ns = cols['log_time_ns'] - cols['publish_time_ns']
    assert np.abs(lag_ns).max() < 10 ** 9 and abs(np.median(lag_ns)) < 10 ** 8, (lag_ns.min(), np.median(lag_ns))


def test_sigint_leaves_complete_file_with_summary_and_metadata(live):
    from rfpt_record.mcap_reader import RecordingReader, read_metadata

    reader = RecordingReader(live['bag'])
    n = sum(1 for _ in reader.messages())
    assert reader.complete and not reader.truncated
    assert n == live['summary']['totals']['written']
    meta = read_metadata(live['bag'])
    summary = meta['recorder_summary']
    for topic, c in live['summary']['counts'].items():
        assert summary[f'{topic} written'] == str(c['written'])
        assert summary[f'{topic} dropped'] == '0'
    assert meta['run_parameters'] == {'test_attempt': str(live['attempts'] - 1)}
    assert meta['versions']['rfpt_testbench'] and meta['versions']['rclpy']
    assert meta['recorder']['topics'] == ' '.join(TYPES)
    # rosbag2's own record (what `ros2 bag info` reads) with the counts and offered QoS
    import yaml
    bag = yaml.safe_load(meta['rosbag2']['serialized_metadata'])
    counted = {t['topic_metadata']['name']: t for t in bag['topics_with_message_count']}
    for topic, c in live['summary']['counts'].items():
        assert counted[topic]['message_count'] == c['written']
    assert counted['/joint_states']['topic_metadata']['offered_qos_profiles'][0]['reliability'] == 'best_effort'
    assert counted['/rfpt/internals']['topic_metadata']['offered_qos_profiles'][0]['reliability'] == 'reliable'
    # the recorder fetched the controller's and sim's parameters once data flowed
    assert meta['parameters/controller']['steps'] == '3'
    assert meta['parameters/sim']['spring_enabled'] == 'False'
    assert float(meta['parameters/controller']['lambda_per_s']) == 15.0
    assert 'recording to' in live['recorder_log'] and '0 dropped' in live['recorder_log']


def test_report_indices_equal_live_messages_and_offline_run(live, tmp_path):
    from rfpt_controller.indices import default_window, tracking_indices
    from rfpt_common import cdr
    from rfpt_sim.experiment import ExperimentConfig, run_experiment

    out_dir = tmp_path / 'report'
    proc = subprocess.run([sys.executable, '-m', 'rfpt_record.report', str(live['bag']), '--json',
                           '--out-dir', str(out_dir)], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout)['runs'][0]
    assert res['window_s'] == list(default_window(SIM_SECONDS)) and res['seconds'] == pytest.approx(SIM_SECONDS)
    assert res['steps'] == 3 and res['spring'] is False and res['paper'] is not None
    # the same run's messages, received live by this process
    msgs = [cdr.decode_joint_state(d) for d in live['internals']]
    assert len(msgs) == STEPS
    e_i = msgs[0].name.index('e_rad')
    t = np.array([m.stamp_ns for m in msgs]) * 1e-9
    e = np.array([m.position[e_i] for m in msgs])
    live_idx = tracking_indices(t, e, default_window(SIM_SECONDS))
    offline = run_experiment(ExperimentConfig(seconds=SIM_SECONDS), keep_series=False)
    for key in ('e_max', 'mu_e', 'sigma_e', 'samples'):
        assert res[key] == live_idx[key] == offline[key], key
    # reference minus joint_states position gives the same error samples
    from rfpt_record.report import load_run, run_indices
    run = load_run(str(live['bag']))
    ref = run_indices(run, source='reference')
    for key in ('e_max', 'mu_e', 'sigma_e'):
        assert ref[key] == pytest.approx(res[key], rel=1e-12, abs=1e-15), key
    # figures: five PNGs, non-trivial
    for name in ('position_error.png', 'velocity_acceleration.png', 'deformation.png', 'rls.png', 'command.png'):
        png = out_dir / name
        assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and png.stat().st_size > 20_000, name
    # the text form shows the paper's values beside
    text = subprocess.run([sys.executable, '-m', 'rfpt_record.report', str(live['bag']), '--no-plots'],
                          cwd=REPO, capture_output=True, text=True, timeout=60).stdout
    assert 'paper mean [min-max]' in text and f"{res['e_max']:.5f}" in text


def test_identify_sane_fits_and_reproduces_the_controllers_rls(live):
    proc = subprocess.run([sys.executable, '-m', 'rfpt_record.identify', str(live['bag']), '--n', '1', '2',
                           '--na', '3', '--nb', '3', '--json'], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out['samples'] == STEPS and len(out['results']) == 2
    for r in out['results']:
        assert r['rows'] == STEPS - 4 and r['parameters'] == 3 + r['n'] * 4
        assert 0.0 < r['fit_percent'] < 100.0 and math.isfinite(r['fit_validation_percent'])
        assert 0.0 < r['rms_fit_rad_s2'] < r['y_rms_rad_s2']
    # RLS offline on the recorded data = the controller's online estimate (same regressor and update)
    proc = subprocess.run([sys.executable, '-m', 'rfpt_record.identify', str(live['bag']), '--method', 'rls',
                           '--json'], cwd=REPO, capture_output=True, text=True, timeout=60)
    r = json.loads(proc.stdout)['results'][0]
    assert r['theta_recorded_max_abs_diff'] < 1e-9


# --------------------------------------------------------------------------------------- replay
def test_replay_publishes_the_messages_it_read(live, replayed):
    from rfpt_record.mcap_reader import read_metadata

    original, _ = _messages_by_topic(live['bag'], LOOP_TOPICS)
    again, reader = _messages_by_topic(replayed['complete'], LOOP_TOPICS)
    assert reader.complete  # this recorder was stopped with SIGTERM
    assert 'recorder_summary' in read_metadata(replayed['complete'])
    for topic in LOOP_TOPICS:
        assert [m.data for m in again[topic]] == [m.data for m in original[topic]], topic
    # original timing: the replayed span is the recorded one (within scheduling noise)
    span = (original['/joint_states'][-1].log_time_ns - original['/joint_states'][0].log_time_ns) * 1e-9
    span2 = (again['/joint_states'][-1].log_time_ns - again['/joint_states'][0].log_time_ns) * 1e-9
    # --rate 0.5: never faster than scheduled; slower only by what a loaded machine costs
    assert span / 0.5 * 0.95 - 0.01 < span2 < span / 0.5 * 1.5 + 0.5, (span, span2)
    assert '0 dropped, 0 lost' in replayed['complete_log']


def test_replay_fast_with_clock(live):
    collector = live['collector']
    collector.take('/rfpt/internals')
    collector.take('/clock')
    proc = subprocess.run([sys.executable, '-m', 'rfpt_record.replay_node', str(live['bag']), '--fast',
                           '--topics', '/rfpt/internals', '--wait-subscribers', '10', '--delay', '0.5'],
                          cwd=REPO, env=child_env(), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    deadline = time.monotonic() + 5
    while (collector.count('/rfpt/internals') < STEPS or collector.count('/clock') < STEPS) \
            and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.2)
    got = collector.take('/rfpt/internals')
    clock = collector.take('/clock')
    original, _ = _messages_by_topic(live['bag'], ['/rfpt/internals'])
    want = [m.data for m in original['/rfpt/internals']]
    from rfpt_common import cdr
    clock_ns = [cdr.decode_clock(c).stamp_ns for c in clock]
    assert f'{len(want)} messages' in proc.stdout and f'{STEPS} /clock' in proc.stdout
    # --fast has no flow control; this subscriber's deep history takes the burst, but a sample lost in
    # transport (receiver descheduled on a loaded machine) comes back only after the publisher's next
    # heartbeat (3 s) — measured once: 1 of 8000 missing. What arrives is in order and unchanged.
    assert _is_subsequence(got, want) and len(got) >= 0.99 * len(want)
    expected_clock = [k * 1_000_000 for k in range(STEPS)]
    assert _is_subsequence(clock_ns, expected_clock) and len(clock_ns) >= 0.99 * STEPS


def _is_subsequence(part, whole):
    it = iter(whole)
    return all(any(x == y for y in it) for x in part)


def test_sigkill_leaves_readable_file_missing_at_most_about_a_second(live, replayed):
    from rfpt_record.mcap_reader import TruncatedRecordingWarning, read_bag

    full, _ = _messages_by_topic(replayed['complete'], LOOP_TOPICS)
    part, reader = _messages_by_topic(replayed['killed'], LOOP_TOPICS)
    assert reader.truncated and not reader.complete
    with pytest.warns(TruncatedRecordingWarning):
        assert sum(1 for _ in read_bag(replayed['killed'], ['/clock'])) == len(part['/clock'])
    kill_ns = replayed['kill_ns']
    for topic in LOOP_TOPICS:
        got = [m.data for m in part.get(topic, [])]
        want = [m.data for m in full[topic]]
        assert got == want[:len(got)], f'{topic}: not a contiguous prefix'
        # everything the complete recorder got up to 1 s before the kill is in the killed file
        before = sum(1 for m in full[topic] if m.log_time_ns <= kill_ns - 1_000_000_000)
        # /clock comes every lockstep_clock_period_s (10 ms), the loop topics every 1 ms step
        assert before > (50 if topic == '/clock' else 500), f'{topic}: kill came too early to test anything'
        assert len(got) >= before, (topic, len(got), before)
        assert len(got) < len(want), 'kill came after the end of the replay'
        last = part[topic][-1].log_time_ns
        assert kill_ns - last < 1_000_000_000, topic
    # the report works on the file without a footer and says so
    proc = subprocess.run([sys.executable, '-m', 'rfpt_record.report', str(replayed['killed']), '--no-plots'],
                          cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert 'without a footer' in proc.stderr or 'inside a record' in proc.stderr
    assert 'TRUNCATED' in proc.stdout


def test_write_failure_during_recording_is_an_error_exit(replayed):
    # RLIMIT_FSIZE = 150 kB: the write that crosses it fails with EFBIG
    assert replayed['efbig_rc'] == 1, replayed['efbig_log']
    assert 'EFBIG' in replayed['efbig_log'] and 'File too large' in replayed['efbig_log']
    from rfpt_record.mcap_reader import RecordingReader
    reader = RecordingReader(replayed['efbig'])
    assert sum(1 for _ in reader.messages()) > 0 and reader.truncated


# --------------------------------------------------------------------------------------- errors
@pytest.mark.parametrize('path, text', [('/dev/full', 'ENOSPC'), ('/nonexistent-dir/x.mcap', 'ENOENT')])
def test_unwritable_output_is_a_clear_error(path, text):
    proc = subprocess.run([sys.executable, '-m', 'rfpt_record.recorder_cli', '-o', path], cwd=REPO,
                          env=child_env(), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1
    assert text in proc.stderr and path in proc.stderr


def test_recorder_loads_its_generated_parameter_file(tmp_path):
    """config/recorder.yaml (generated from RECORDER_PARAMS) is what `--params-file` takes."""
    text = (REPO / 'config' / 'recorder.yaml').read_text(encoding='utf-8')
    edited = (text.replace("compression: 'zstd'", "compression: 'lz4'").replace('duration_s: 0.0', 'duration_s: 0.5')
              .replace("capture_parameters_from: 'controller sim bridge'", "capture_parameters_from: ''"))
    assert "compression: 'lz4'" in edited and 'duration_s: 0.5' in edited
    params = tmp_path / 'recorder.yaml'
    params.write_text(edited, encoding='utf-8')
    bag = tmp_path / 'p.mcap'
    proc = subprocess.run([sys.executable, '-m', 'rfpt_record.recorder_cli', '-o', str(bag), '--topics', '/diagnostics',
                           '--ros-args', '--params-file', str(params)], cwd=REPO, env=child_env(),
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    from rfpt_record.mcap_reader import read_metadata
    assert read_metadata(bag)['recorder']['compression'] == 'lz4'


def test_canonicalizer_matches_exact_encoder_on_padded_raw_bytes():
    """rmw-style buffers (garbage padding, trailing bytes) → the exact CDR of the same message."""
    from rfpt_common import cdr
    from rfpt_record.exact_cdr import JointStateCanonicalizer

    rng = np.random.default_rng(7)
    canon = JointStateCanonicalizer()
    for i in range(300):
        k = int(rng.integers(0, 35))
        names = [f'label_{j}' + 'x' * int(rng.integers(0, 3)) for j in range(k)] if i % 7 else ['motor']
        msg = {'header': {'stamp': {'sec': i, 'nanosec': int(rng.integers(0, 10 ** 9))},
                          'frame_id': 'f' * int(rng.integers(0, 4))},
               'name': names, 'position': rng.normal(size=len(names)).tolist(),
               'velocity': [] if i % 2 else rng.normal(size=len(names)).tolist(), 'effort': [1.5] * (i % 3 == 0)}
        exact = cdr.encode_joint_state(msg)
        # rebuild with junk in every padding byte and a few trailing bytes, as rmw hands them over
        noisy = bytearray(exact)
        for pos in _padding_positions(exact):
            noisy[pos] = int(rng.integers(1, 256))
        noisy += bytes(rng.integers(0, 256, size=int(rng.integers(0, 8)), dtype=np.uint8))
        assert canon(bytes(noisy)) == exact, i


def _padding_positions(data):
    """Offsets of the alignment padding bytes of an exact JointState CDR (payload starts at 4)."""
    def u32(p):
        return int.from_bytes(data[p:p + 4], 'little')

    pads = []
    pos = 12
    pos += 4 + u32(pos)  # frame_id
    pad = -(pos - 4) % 4
    pads += range(pos, pos + pad)
    pos += pad
    count = u32(pos)
    pos += 4
    for _ in range(count):
        pad = -(pos - 4) % 4
        pads += range(pos, pos + pad)
        pos += pad
        pos += 4 + u32(pos)
    for _ in range(3):
        pad = -(pos - 4) % 4
        pads += range(pos, pos + pad)
        pos += pad
        count = u32(pos)
        pos += 4
        if count:
            pad = -(pos - 4) % 8
            pads += range(pos, pos + pad)
            pos += pad + 8 * count
    assert pos == len(data)
    return pads


def test_report_and_identify_reject_a_bag_without_loop_data(tmp_path):
    from rfpt_record.mcap_writer import McapRecorder

    path = tmp_path / 'empty.mcap'
    with McapRecorder(path) as rec:
        rec.add_channel('/diagnostics', TYPES['/diagnostics'])
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        for module in ('rfpt_record.report', 'rfpt_record.identify'):
            proc = subprocess.run([sys.executable, '-m', module, str(path)], cwd=REPO, capture_output=True,
                                  text=True, timeout=60)
            assert proc.returncode == 1 and 'error' in proc.stderr, (module, proc.stderr)


def test_recorder_node_in_process_api(tmp_path):
    """The in-process API rfpt-run uses: constructor, wait_for_publishers, close() -> summary."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from rfpt_common.contract import LOOP_SUB_QOS
    LOOP_QOS = LOOP_SUB_QOS.profile
    from rfpt_common import cdr
    from rfpt_record.mcap_columns import read_joint_state_columns
    from rfpt_record.mcap_reader import read_metadata
    from rfpt_record.recorder_node import RecorderNode
    from sensor_msgs.msg import JointState

    ctx = rclpy.context.Context()
    rclpy.init(context=ctx, domain_id=domain_id())
    executor = rec = talker = None
    path = tmp_path / 'inproc.mcap'
    try:
        rec = RecorderNode(path, ['/joint_states'], {'controller': {'steps': 3}, 'seconds': 0.1}, context=ctx,
                           parameter_overrides=[rclpy.parameter.Parameter('capture_parameters_from', value='')])
        talker = rclpy.create_node('talker', context=ctx)
        pub = talker.create_publisher(JointState, '/joint_states', LOOP_QOS)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(rec)
        threading.Thread(target=executor.spin, daemon=True).start()
        assert rec.wait_for_publishers(['/joint_states'], timeout_s=10.0), rec.matched_publishers()
        for k in range(100):
            pub.publish(cdr.encode_joint_state_fields(0, k * 1_000_000, '', ['motor'], [0.01 * k], [], [7.0]))
            time.sleep(0.001)
        deadline = time.monotonic() + 5
        while rec.counts()['/joint_states']['received'] < 100 and time.monotonic() < deadline:
            time.sleep(0.01)
        summary = rec.close()
        assert summary['counts']['/joint_states']['written'] == 100 and summary['failed'] == ''
        assert rec.close() is summary  # idempotent
    finally:
        if executor is not None:
            executor.shutdown()
        for node in (rec, talker):
            if node is not None:
                node.destroy_node()
        rclpy.shutdown(context=ctx)
    cols = read_joint_state_columns(path, '/joint_states')
    assert list(cols['stamp_ns']) == [k * 1_000_000 for k in range(100)]
    assert np.allclose(cols['position'][:, 0], 0.01 * np.arange(100)) and np.all(cols['effort'][:, 0] == 7.0)
    meta = read_metadata(path)
    assert meta['run_parameters'] == {'controller.steps': '3', 'seconds': '0.1'}
    assert meta['recorder_summary']['/joint_states written'] == '100'


def test_outputs_of_earlier_runs_are_kept_without_overwrite(live, tmp_path):
    """A report's figures, a recorder's and an emulator's summary are never replaced silently."""
    out_dir = tmp_path / 'again'
    cmd = [sys.executable, '-m', 'rfpt_record.report', str(live['bag']), '--out-dir', str(out_dir)]
    assert subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=120).returncode == 0
    before = {p.name: p.stat().st_mtime_ns for p in out_dir.iterdir()}
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and 'already holds a report' in proc.stderr and 'Traceback' not in proc.stderr
    assert {p.name: p.stat().st_mtime_ns for p in out_dir.iterdir()} == before
    assert subprocess.run(cmd + ['--overwrite'], cwd=REPO, capture_output=True, text=True,
                          timeout=120).returncode == 0
    kept = tmp_path / 'summary.json'
    kept.write_text('{"mine": 1}')
    for args in (['rfpt_record.recorder_cli', '-o', str(tmp_path / 'x.mcap'), '--summary-json', str(kept)],
                 ['rfpt_bridge.emulator', '--link', str(tmp_path / 'tty'), '--summary-file', str(kept)]):
        proc = subprocess.run([sys.executable, '-m'] + args, cwd=REPO, capture_output=True, text=True, timeout=60)
        assert proc.returncode == 2 and 'exists' in proc.stderr and 'Traceback' not in proc.stderr, proc.stderr
    assert kept.read_text() == '{"mine": 1}'
