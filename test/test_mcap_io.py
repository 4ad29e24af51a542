"""MCAP recording core: exact CDR, ros2msg schemas, writer, tolerant readers, faults.

Exactness is checked against three independent implementations: the ``mcap_ros2`` encoder
(byte equality), ``rosbags`` (strict deserializer that rejects a wrong size) and rclpy's
``deserialize_message`` (the ROS 2 C type support). Crash tolerance: files cut at arbitrary
offsets, and a writer process killed with SIGKILL mid-recording.
"""
import array
import errno
import io
import math
import os
import pathlib
import signal
import subprocess
import sys
import textwrap
import time
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap_ros2.writer import Writer as Ros2Writer
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from rfpt_common import cdr, msgdefs
from rfpt_record.mcap_columns import read_joint_state_columns
from rfpt_record.mcap_format import (LEGACY_LOG_TIME_CLOCK, LOG_TIME_CLOCK, RECORDING_METADATA_NAME,
                                     ROSBAG2_METADATA_NAME, qos_profiles_yaml)
from rfpt_record.mcap_reader import RecordingReader, TruncatedRecordingWarning, read_bag, read_metadata
from rfpt_record.mcap_recover import recover_recording
from rfpt_record.mcap_writer import McapRecorder, RecordingError

pytestmark = pytest.mark.unit


REPO = pathlib.Path(__file__).resolve().parents[1]
JS = 'sensor_msgs/msg/JointState'
DIAG = 'diagnostic_msgs/msg/DiagnosticArray'
CLOCK = 'rosgraph_msgs/msg/Clock'
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
INTERNAL_LABELS = (['e_rad', 'e_int_rad_s', 'qdd_des', 'D_1', 'D_2', 'D_3', 'y_hat_2',
                    'y_hat_3', 'qd_S', 'qdd_S', 'Q_pwm', 'trace_P']
                   + [f'theta_{i}' for i in range(11)])


def mcap_ros2_encode(type_name, msg):
    """Reference CDR bytes from the mcap_ros2 encoder, through its public writer API."""
    buf = io.BytesIO()
    writer = Ros2Writer(buf)
    schema = writer.register_msgdef(type_name, msgdefs.full_definition(type_name))
    writer.write_message('/t', schema, msg, log_time=1, publish_time=1)
    writer.finish()
    buf.seek(0)
    (_, _, message), = list(make_reader(buf).iter_messages())
    return message.data


def joint_state(sec=1, nanosec=5, frame_id='', name=('motor',), position=(1.0,),
                velocity=(), effort=(2.0,)):
    return {'header': {'stamp': {'sec': sec, 'nanosec': nanosec}, 'frame_id': frame_id},
            'name': list(name), 'position': list(position), 'velocity': list(velocity),
            'effort': list(effort)}


def diag_array():
    return {'header': {'stamp': {'sec': 7, 'nanosec': 123}, 'frame_id': 'bridge'},
            'status': [
                {'level': 2, 'name': 'rfpt_bridge: link', 'message': 'serial port vanished',
                 'hardware_id': 'teensy40',
                 'values': [{'key': 'crc_errors', 'value': '3'},
                            {'key': 'reopen_backoff_s', 'value': '0.5'}]},
                {'level': 0, 'name': 'x', 'message': '', 'hardware_id': '', 'values': []},
            ]}


# ------------------------------------------------------------------------ definitions

def test_full_definition_layout_matches_rosbag2():
    text = msgdefs.full_definition(JS)
    parts = msgdefs.split_definition(text)
    assert [name for name, _ in parts] == ['', 'std_msgs/Header', 'builtin_interfaces/Time']
    assert parts[0][1].startswith('# This is a message that holds data')
    assert '\n' + '=' * 80 + '\nMSG: std_msgs/Header\n' in text
    assert text.count('=' * 80) == 2
    # DiagnosticArray: sorted dependencies, depth-first, KeyValue resolved in its package
    names = [n for n, _ in msgdefs.split_definition(msgdefs.full_definition(DIAG))]
    assert names == ['', 'diagnostic_msgs/DiagnosticStatus', 'diagnostic_msgs/KeyValue',
                     'std_msgs/Header', 'builtin_interfaces/Time']


@pytest.mark.parametrize('type_name', [JS, DIAG, CLOCK])
def test_installed_and_embedded_definitions_agree_and_parse(type_name):
    text = msgdefs.full_definition(type_name)
    assert text == msgdefs.full_definition(type_name, prefer_installed=False)
    assert msgdefs.type_hash(type_name).startswith('RIHS01_')
    from rosbags.typesys import get_types_from_msg
    types = get_types_from_msg(text, type_name)
    assert type_name in types


def test_type_name_normalization():
    assert msgdefs.normalize_type_name('sensor_msgs/JointState') == JS
    with pytest.raises(ValueError):
        msgdefs.normalize_type_name('JointState')
    with pytest.raises(msgdefs.MessageDefinitionNotFound):
        msgdefs.msg_text('no_such_pkg/msg/Nothing')


# ------------------------------------------------------------------------ exact CDR

@pytest.mark.parametrize('msg', [
    joint_state(),
    joint_state(name=(), position=(), effort=()),
    joint_state(frame_id='base_link', velocity=(0.5,)),
    joint_state(name=['q_N_rad', 'qd_N_rad_s', 'qdd_N_rad_s2'], position=[1.0, -2.0, 3.5],
                effort=()),
    joint_state(sec=-2, nanosec=300_000_000, name=['ab', 'c', 'défg'], position=[],
                velocity=[1.0, 2.0], effort=[]),
    joint_state(name=INTERNAL_LABELS, position=np.linspace(-1, 1, len(INTERNAL_LABELS))),
])
def test_joint_state_bytes_equal_mcap_ros2_and_read_by_rosbags(msg):
    ref_msg = dict(msg, position=list(map(float, msg['position'])))
    data = cdr.encode_joint_state(msg)
    assert data[:4] == b'\x00\x01\x00\x00'
    assert data == mcap_ros2_encode(JS, ref_msg)
    back = TYPESTORE.deserialize_cdr(data, JS)  # strict: rejects a wrong size
    assert back.name == msg['name']
    np.testing.assert_array_equal(back.position, msg['position'])
    np.testing.assert_array_equal(back.velocity, msg['velocity'])
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (
        msg['header']['stamp']['sec'], msg['header']['stamp']['nanosec'])
    ours = cdr.decode_joint_state(data)
    assert ours.name == msg['name'] and ours.header.frame_id == msg['header']['frame_id']
    np.testing.assert_array_equal(ours.effort, msg['effort'])


text_no_nul = st.text(st.characters(blacklist_characters='\x00',
                                    blacklist_categories=('Cs',)), max_size=12)
floats = st.lists(st.floats(allow_nan=False, width=64), max_size=8)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(sec=st.integers(-2 ** 31, 2 ** 31 - 1), nanosec=st.integers(0, 999_999_999),
       frame_id=text_no_nul, name=st.lists(text_no_nul, max_size=6), position=floats,
       velocity=floats, effort=floats)
def test_joint_state_property_equal_to_mcap_ros2(sec, nanosec, frame_id, name, position,
                                                  velocity, effort):
    msg = joint_state(sec, nanosec, frame_id, name, position, velocity, effort)
    data = cdr.encode_joint_state(msg)
    assert data == mcap_ros2_encode(JS, msg)
    assert TYPESTORE.deserialize_cdr(data, JS).name == name
    # numpy and array.array inputs give the same bytes as lists
    as_numpy = dict(msg, position=np.array(position, dtype=float),
                    velocity=array.array('d', velocity), effort=tuple(effort))
    assert cdr.encode_joint_state(as_numpy) == data


def test_flat_stamp_and_nonfinite_values():
    flat = {'stamp_ns': -1_700_000_000, 'name': ['motor'],
            'position': [math.nan, math.inf, -math.inf, 1e308]}
    data = cdr.encode_joint_state(flat)
    back = TYPESTORE.deserialize_cdr(data, JS)
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (-2, 300_000_000)
    assert math.isnan(back.position[0]) and back.position[1] == math.inf
    assert back.position[3] == 1e308



@settings(max_examples=120, deadline=None, derandomize=True)
@given(name=st.lists(st.sampled_from(['a', 'b', 'motor', 'xy']), max_size=3),
       counts=st.lists(st.tuples(st.integers(0, 3), st.integers(0, 3), st.integers(0, 3)), min_size=1, max_size=6),
       stamp=st.integers(0, 2 ** 31 - 1))
def test_repeated_layouts_decode_as_rosbags_reads_them(name, counts, stamp):
    """``decode_joint_state`` reads a layout it has seen from its offsets: a stream of messages
    whose lengths repeat with other names or other array counts decodes as rosbags reads each."""
    for k, (n_p, n_v, n_e) in enumerate(counts * 2):
        values = [float(stamp % 97 + k + i) for i in range(n_p + n_v + n_e)]
        names = name if k % 2 else [x.replace('a', 'b') for x in name]   # same length, other bytes
        msg = joint_state(stamp, k, '', names, values[:n_p], values[n_p:n_p + n_v], values[n_p + n_v:])
        data = cdr.encode_joint_state(msg)
        ref = TYPESTORE.deserialize_cdr(data, JS)
        for buf in (data, data + b'\x00\x00'):   # rmw may hand over alignment padding
            ours = cdr.decode_joint_state(buf)
            assert ours.name == list(ref.name) and ours.header.frame_id == ref.header.frame_id
            assert ours.stamp_ns == stamp * 1_000_000_000 + k
            for field in ('position', 'velocity', 'effort'):
                got = getattr(ours, field)
                assert got.dtype == np.float64
                np.testing.assert_array_equal(got, getattr(ref, field))

@pytest.mark.parametrize('bad', [
    {'name': ['a\x00b']},
    {'name': [3]},
    {'name': 'motor'},
    {'name': [['unhashable']]},
    {'position': ['x']},
    {'position': np.zeros((2, 2))},
    {'stamp_ns': 2 ** 31 * 10 ** 9},
])
def test_encoder_rejects_bad_fields(bad):
    with pytest.raises(cdr.CdrError):
        cdr.encode_joint_state(dict({'name': [], 'position': []}, **bad))


def test_diagnostics_and_clock_bytes_equal_mcap_ros2():
    msg = diag_array()
    data = cdr.encode_diagnostic_array(msg)
    assert data == mcap_ros2_encode(DIAG, msg)
    back = TYPESTORE.deserialize_cdr(data, DIAG)
    assert back.status[0].values[1].value == '0.5' and back.status[0].level == 2
    ours = cdr.decode_diagnostic_array(data)
    assert ours.status[0].message == 'serial port vanished'
    # level given as rclpy gives it (bytes) and key/values as tuples encode the same
    alt = diag_array()
    alt['status'][0]['level'] = b'\x02'
    alt['status'][0]['values'] = [('crc_errors', '3'), ('reopen_backoff_s', '0.5')]
    assert cdr.encode_diagnostic_array(alt) == data
    clock = {'clock': {'sec': 12, 'nanosec': 345}}
    assert cdr.encode_clock(clock) == mcap_ros2_encode(CLOCK, clock)
    assert cdr.encode_clock(12 * 10 ** 9 + 345) == cdr.encode_clock(clock)
    assert cdr.decode_clock(cdr.encode_clock(clock)).stamp_ns == 12 * 10 ** 9 + 345


def test_rclpy_reads_our_bytes_and_its_messages_encode_directly():
    serialization = pytest.importorskip('rclpy.serialization')
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 3, 999
    msg.header.frame_id = 'motor_frame'
    msg.name = ['q_N_rad', 'qd_N_rad_s', 'qdd_N_rad_s2']
    msg.position = [1.0, 2.0, 3.0]
    msg.effort = [-255.0]
    data = cdr.encode_joint_state(msg)  # rclpy message (array.array fields) as input
    assert data == cdr.encode_joint_state(joint_state(3, 999, 'motor_frame', msg.name,
                                                      [1.0, 2.0, 3.0], [], [-255.0]))
    assert serialization.deserialize_message(data, JointState) == msg
    # rmw's own buffer is longer than exact CDR (trailing bytes); ours is what rosbags takes
    assert len(serialization.serialize_message(msg)) >= len(data)
    assert cdr.decode_joint_state(serialization.serialize_message(msg)).name == msg.name

    diag = DiagnosticArray()
    diag.header.stamp.sec = 9
    status = DiagnosticStatus(level=DiagnosticStatus.WARN, name='n', message='m',
                              hardware_id='h')
    status.values = [KeyValue(key='k', value='v')]
    diag.status = [status]
    diag_bytes = cdr.encode_diagnostic_array(diag)
    assert serialization.deserialize_message(diag_bytes, DiagnosticArray) == diag
    TYPESTORE.deserialize_cdr(diag_bytes, DIAG)

    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = 5, 6
    assert serialization.deserialize_message(cdr.encode_clock(clock), Clock) == clock


# ------------------------------------------------------------------------ writer/readers

def write_sample(target, n_steps=500, **kwargs):
    """Record n_steps control steps of the testbench topics; return the recorder."""
    kwargs.setdefault('fsync', False)
    with McapRecorder(target, **kwargs) as rec:
        rec.add_channel('/joint_states', JS)
        rec.add_channel('/rfpt/command', JS)
        rec.add_channel('/rfpt/internals', 'sensor_msgs/JointState')
        rec.add_channel('/diagnostics', DIAG,
                        offered_qos_profiles=qos_profiles_yaml('reliable', depth=10))
        rec.add_channel('/clock', CLOCK)
        rec.add_metadata('run_parameters', {'lambda_s_inv': '15.0', 's': '3'})
        for k in range(n_steps):
            log_ns = 5_000_000_000 + 1_000_000 * k + 250_000
            stamp_ns = 1_000_000 * k
            rec.write('/clock', log_ns, stamp_ns, stamp_ns)
            rec.write('/joint_states', log_ns, stamp_ns,
                      {'stamp_ns': stamp_ns, 'name': ['motor'], 'position': [0.001 * k],
                       'velocity': [], 'effort': [float(k % 256)]})
            rec.write('/rfpt/command', log_ns + 400_000, stamp_ns,
                      {'stamp_ns': stamp_ns, 'name': ['motor'], 'effort': [-float(k)]})
            rec.write('/rfpt/internals', log_ns + 400_000, stamp_ns,
                      {'stamp_ns': stamp_ns, 'name': INTERNAL_LABELS,
                       'position': np.arange(len(INTERNAL_LABELS)) + k})
            if k % 100 == 0:
                rec.write('/diagnostics', log_ns, stamp_ns, diag_array())
    return rec


def test_round_trip_bytesio_counts_times_metadata_and_summary():
    buf = io.BytesIO()
    rec = write_sample(buf, n_steps=500)
    assert rec.stats() == {'/joint_states': 500, '/rfpt/command': 500,
                           '/rfpt/internals': 500, '/diagnostics': 5, '/clock': 500}
    assert rec.closed and rec.failed is None
    data = buf.getvalue()

    # seeking reader: the summary/footer exists and matches
    reader = make_reader(io.BytesIO(data))
    assert reader.get_header().profile == 'ros2'
    summary = reader.get_summary()
    assert summary.statistics.message_count == 2005
    assert summary.statistics.message_start_time == 5_000_250_000
    schemas = {s.name: s for s in summary.schemas.values()}
    assert set(schemas) == {JS, DIAG, CLOCK}
    assert all(s.encoding == 'ros2msg' for s in schemas.values())
    assert schemas[JS].data.decode() == msgdefs.full_definition(JS)
    channels = {c.topic: c for c in summary.channels.values()}
    assert all(c.message_encoding == 'cdr' for c in channels.values())
    assert channels['/joint_states'].metadata['topic_type_hash'] == msgdefs.type_hash(JS)
    assert 'reliability: reliable' in channels['/diagnostics'].metadata['offered_qos_profiles']
    meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert meta['run_parameters'] == {'lambda_s_inv': '15.0', 's': '3'}
    assert meta[RECORDING_METADATA_NAME]['log_time_clock'] == LOG_TIME_CLOCK

    # our stream reader
    with warnings.catch_warnings():
        warnings.simplefilter('error')  # a complete file must not warn
        items = list(read_bag(io.BytesIO(data)))
    assert len(items) == 2005
    js = [(t, lt, pt, m) for t, lt, pt, m in items if t == '/joint_states']
    assert [lt for _, lt, _, _ in js] == [5_000_250_000 + 1_000_000 * k for k in range(500)]
    assert [pt for _, _, pt, _ in js] == [1_000_000 * k for k in range(500)]
    assert js[7][3].position.tolist() == [0.007] and js[7][3].stamp_ns == 7_000_000
    diags = [m for t, _, _, m in items if t == '/diagnostics']
    assert diags[0].status[0].values[0].key == 'crc_errors'
    assert read_metadata(io.BytesIO(data))['run_parameters']['s'] == '3'


def test_rosbags_reads_the_single_mcap_file(tmp_path):
    path = tmp_path / 'run.mcap'
    write_sample(path, n_steps=300)
    with AnyReader([path]) as reader:  # rosbags takes a bare .mcap (no metadata.yaml)
        counts = {c.topic: (c.msgtype, c.msgcount) for c in reader.connections}
        assert counts == {'/joint_states': (JS, 300), '/rfpt/command': (JS, 300),
                          '/rfpt/internals': (JS, 300), '/diagnostics': (DIAG, 3),
                          '/clock': (CLOCK, 300)}
        conns = [c for c in reader.connections if c.topic == '/rfpt/internals']
        stamps = []
        for conn, timestamp, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            k = len(stamps)
            assert timestamp == 5_000_650_000 + 1_000_000 * k  # log_time
            assert list(msg.name) == INTERNAL_LABELS
            np.testing.assert_array_equal(msg.position, np.arange(len(INTERNAL_LABELS)) + k)
            stamps.append(msg.header.stamp.nanosec)
        assert len(stamps) == 300
        for conn, _, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)  # every message of every topic


def test_rosbag2_metadata_record_and_qos_on_every_channel():
    """The ``rosbag2`` record rosbag2 Jazzy's MCAP plugin reads, and QoS YAML per channel."""
    import yaml

    buf = io.BytesIO()
    write_sample(buf, n_steps=50)
    reader = make_reader(io.BytesIO(buf.getvalue()))
    channels = {c.topic: c for c in reader.get_summary().channels.values()}
    for topic, channel in channels.items():
        profiles = yaml.safe_load(channel.metadata['offered_qos_profiles'])
        assert isinstance(profiles, list) and profiles[0]['history'] == 'keep_last', topic
        assert profiles[0]['reliability'] in ('reliable', 'best_effort'), topic
    meta = {m.name: m.metadata for m in reader.iter_metadata()}
    bag = yaml.safe_load(meta[ROSBAG2_METADATA_NAME]['serialized_metadata'])
    assert bag['version'] == 9 and bag['storage_identifier'] == 'mcap'
    assert bag['message_count'] == 50 * 4 + 1
    assert bag['starting_time']['nanoseconds_since_epoch'] == 5_000_250_000
    assert bag['duration']['nanoseconds'] == 5_000_650_000 + 49 * 1_000_000 - 5_000_250_000
    topics = {t['topic_metadata']['name']: t for t in bag['topics_with_message_count']}
    assert set(topics) == set(channels)
    assert topics['/joint_states']['message_count'] == 50
    assert topics['/joint_states']['topic_metadata']['type'] == JS
    assert topics['/joint_states']['topic_metadata']['serialization_format'] == 'cdr'
    assert topics['/diagnostics']['topic_metadata']['offered_qos_profiles'][0]['depth'] == 10
    assert meta[RECORDING_METADATA_NAME]['log_time_clock'] == LOG_TIME_CLOCK


def test_default_log_time_is_epoch_ns():
    buf = io.BytesIO()
    before = time.time_ns()
    with McapRecorder(buf, fsync=False) as rec:
        rec.add_channel('/clock', CLOCK)
        rec.write('/clock', None, None, 5)
    (item,) = list(read_bag(io.BytesIO(buf.getvalue())))
    assert before <= item[1] <= time.time_ns() and item[2] == item[1]


def write_legacy_file(path, n_steps=3000):
    """A recording as written before the rosbag2 layout: log_time on CLOCK_MONOTONIC,
    ``publish_time`` = header stamp, empty ``offered_qos_profiles``, no ``rosbag2`` record."""
    from mcap.writer import Writer

    with open(path, 'wb') as fh:
        writer = Writer(fh)
        writer.start(profile='ros2', library='rfpt_record.mcap_io (old)')
        writer.add_metadata(RECORDING_METADATA_NAME, {'log_time_clock': LEGACY_LOG_TIME_CLOCK,
                                                      'log_time_unit': 'ns'})
        writer.add_metadata('run_parameters', {'mode': 'lockstep', 'seconds': '3.0'})
        schema = writer.register_schema(JS, 'ros2msg', msgdefs.full_definition(JS).encode())
        ids = {topic: writer.register_channel(topic, 'cdr', schema, {'offered_qos_profiles': ''})
               for topic in ('/joint_states', '/rfpt/internals')}
        for k in range(n_steps):
            stamp_ns = 1_000_000 * k
            mono_ns = 2_000_000_000 + stamp_ns + 300_000
            t = k * 1e-3
            e = 0.01 * math.sin(t)
            js = cdr.encode_joint_state({'stamp_ns': stamp_ns, 'name': ['motor'],
                                         'position': [1.0 - e], 'effort': [10.0]})
            internals = cdr.encode_joint_state({'stamp_ns': stamp_ns, 'name': ['e_rad', 'iterations'],
                                                'position': [e, 1.0]})
            writer.add_message(ids['/joint_states'], mono_ns, js, stamp_ns, k)
            writer.add_message(ids['/rfpt/internals'], mono_ns + 1000, internals, stamp_ns, k)
        writer.finish()
    return path


def test_legacy_recording_still_reads_and_reports(tmp_path):
    from rfpt_record.report import load_run, run_indices

    path = write_legacy_file(tmp_path / 'old.mcap')
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        items = list(read_bag(path, ['/joint_states']))
    assert len(items) == 3000 and items[0][1] == 2_000_300_000 and items[5][2] == 5_000_000
    cols = read_joint_state_columns(path, '/rfpt/internals')
    assert np.array_equal(cols['publish_time_ns'], cols['stamp_ns'])
    assert read_metadata(path)[RECORDING_METADATA_NAME]['log_time_clock'] == 'CLOCK_MONOTONIC'
    res = run_indices(load_run(str(path)), window=(1.0, 3.0))
    e = np.abs(0.01 * np.sin(np.arange(1000, 3000) * 1e-3))
    assert res['e_max'] == pytest.approx(e.max()) and res['mu_e'] == pytest.approx(e.mean())
    with AnyReader([path]) as reader:  # rosbags too (empty QoS, no rosbag2 record)
        assert sum(c.msgcount for c in reader.connections) == 6000


def test_joint_state_columns_fill_by_label(tmp_path):
    path = tmp_path / 'cols.mcap'
    write_sample(path, n_steps=200)
    cols = read_joint_state_columns(path, '/rfpt/internals')
    assert cols['names'] == INTERNAL_LABELS and not cols['truncated']
    assert cols['position'].shape == (200, len(INTERNAL_LABELS))
    np.testing.assert_array_equal(cols['position'][:, 0], np.arange(200))
    assert np.isnan(cols['velocity']).all() and np.isnan(cols['effort']).all()
    np.testing.assert_array_equal(cols['stamp_ns'], 1_000_000 * np.arange(200))
    js = read_joint_state_columns(path, '/joint_states')
    assert js['names'] == ['motor'] and js['effort'][3, 0] == 3.0
    assert js['log_time_ns'][0] == 5_000_250_000

    # label sets that change mid-recording, and arrays shorter than the names
    buf = io.BytesIO()
    with McapRecorder(buf, fsync=False) as rec:
        rec.add_channel('/j', JS)
        rec.write('/j', 1, 1, {'name': ['a', 'b'], 'position': [1.0, 2.0]})
        rec.write('/j', 2, 2, {'name': ['b', 'c'], 'position': [3.0, 4.0],
                               'velocity': [5.0, 6.0]})
        rec.write('/j', 3, 3, {'name': ['a', 'b'], 'position': [7.0]})
        rec.write('/j', 4, 4, {'name': [], 'position': [8.0, 9.0]})
    cols = read_joint_state_columns(io.BytesIO(buf.getvalue()), '/j')
    assert cols['names'] == ['a', 'b', 'c', '#0', '#1']
    nan = np.nan
    np.testing.assert_array_equal(cols['position'],
                                  [[1, 2, nan, nan, nan], [nan, 3, 4, nan, nan],
                                   [7, nan, nan, nan, nan], [nan, nan, nan, 8, 9]])
    np.testing.assert_array_equal(cols['velocity'][1], [nan, 5, 6, nan, nan])
    with pytest.raises(ValueError, match='not JointState'):
        read_joint_state_columns(tmp_path / 'cols.mcap', '/clock')


def test_other_message_types_use_the_generic_encoder():
    buf = io.BytesIO()
    with McapRecorder(buf, fsync=False) as rec:
        rec.add_channel('/twist', 'geometry_msgs/msg/TwistStamped')
        rec.write('/twist', 10, 10, {'header': {'stamp': {'sec': 1, 'nanosec': 2},
                                                'frame_id': 'f'},
                                     'twist': {'linear': {'x': np.float64(1.5), 'y': 0.0,
                                                          'z': 0.0},
                                               'angular': {'x': 0.0, 'y': 0.0, 'z': -1.0}}})
    (topic, _, _, msg), = list(read_bag(io.BytesIO(buf.getvalue())))
    assert topic == '/twist' and msg.twist.linear.x == 1.5 and msg.header.frame_id == 'f'
    raw = next(RecordingReader(io.BytesIO(buf.getvalue())).messages()).data
    TYPESTORE.deserialize_cdr(raw, 'geometry_msgs/msg/TwistStamped')


def test_writer_argument_errors_leave_the_file_consistent():
    buf = io.BytesIO()
    rec = McapRecorder(buf, fsync=False)
    rec.add_channel('/j', JS)
    assert rec.add_channel('/j', 'sensor_msgs/JointState') == rec.add_channel('/j', JS)
    with pytest.raises(ValueError):
        rec.add_channel('/j', CLOCK)
    with pytest.raises(ValueError):
        rec.write('/unregistered', 1, 1, {})
    with pytest.raises(TypeError):
        rec.write('/j', 1.5, 1, {'name': []})
    with pytest.raises(ValueError):
        rec.write('/j', -1, 1, {'name': []})
    with pytest.raises(cdr.CdrError):
        rec.write('/j', 1, 1, {'name': ['ok'], 'position': [object()]})
    with pytest.raises(TypeError):
        rec.add_metadata('p', {'gain': 1.0})
    rec.write('/j', 2, 2, {'name': ['ok'], 'position': [1.0]})
    assert rec.stats() == {'/j': 1}
    rec.close()
    rec.close()  # idempotent
    with pytest.raises(ValueError):
        rec.write('/j', 3, 3, {'name': []})
    reader = make_reader(io.BytesIO(buf.getvalue()))
    assert reader.get_summary().statistics.message_count == 1
    assert [m.log_time for _, _, m in reader.iter_messages()] == [2]


def test_periodic_flush_makes_data_readable_while_recording(tmp_path):
    now = [0.0]
    path = tmp_path / 'live.mcap'
    rec = McapRecorder(path, flush_period_s=0.5, clock_s=lambda: now[0])
    rec.add_channel('/j', JS)
    for k in range(100):
        rec.write('/j', k, k, {'name': ['motor'], 'position': [float(k)]})
    before = RecordingReader(path)
    assert sum(1 for _ in before.messages()) == 0 and before.truncated  # still buffered
    now[0] = 0.6  # the period has passed: the next write closes the chunk and flushes
    rec.write('/j', 100, 100, {'name': ['motor'], 'position': [100.0]})
    live = RecordingReader(path)
    assert [m.log_time_ns for m in live.messages()] == list(range(101))
    assert live.truncated and 'without a footer' in live.problem
    rec.write('/j', 101, 101, {'name': ['motor'], 'position': [101.0]})
    now[0] = 1.2
    assert rec.maybe_flush() and not rec.maybe_flush()
    assert sum(1 for _ in RecordingReader(path).messages()) == 102
    assert rec.flush_count == 2
    rec.close()
    done = RecordingReader(path)
    assert sum(1 for _ in done.messages()) == 102 and done.complete and not done.truncated


def test_truncated_at_arbitrary_offsets_reads_every_complete_chunk():
    buf = io.BytesIO()
    with McapRecorder(buf, chunk_size_bytes=2048, fsync=False) as rec:
        rec.add_channel('/j', JS)
        rec.add_metadata('run_parameters', {'s': '3'})
        for i in range(600):  # log_time = i: a chunk holds messages start..end
            rec.write('/j', i, i, {'stamp_ns': i, 'name': ['motor'],
                                   'position': [i * 0.5], 'effort': [1.0]})
    data = buf.getvalue()
    summary = make_reader(io.BytesIO(data)).get_summary()
    chunks = summary.chunk_indexes
    meta_end, = [m.offset + m.length for m in summary.metadata_indexes
                 if m.name == 'run_parameters']
    assert len(chunks) > 20
    ends = [(c.chunk_start_offset + c.chunk_length,
             c.message_end_time - c.message_start_time + 1) for c in chunks]
    rng = np.random.default_rng(20260101)
    offsets = {0, 3, 8, 9, 40, len(data) - 1, len(data) - 8}
    offsets |= {end + d for end, _ in ends for d in (-1, 0, 1)}
    offsets |= set(rng.integers(0, len(data), 60).tolist())
    for offset in sorted(offsets):
        reader = RecordingReader(io.BytesIO(data[:offset]))
        got = [m.log_time_ns for m in reader.messages()]
        expected = sum(n for end, n in ends if end <= offset)
        assert got == list(range(expected)), offset
        assert reader.truncated and reader.problem, offset
        if offset >= meta_end:
            assert reader.metadata['run_parameters'] == {'s': '3'}
        cols = read_joint_state_columns(io.BytesIO(data[:offset]), '/j')
        assert len(cols['stamp_ns']) == expected and cols['truncated']
    with pytest.warns(TruncatedRecordingWarning, match='read up to there'):
        assert len(list(read_bag(io.BytesIO(data[:len(data) // 2])))) > 0
    full = RecordingReader(io.BytesIO(data))
    assert len(list(full.messages())) == 600 and full.complete and not full.truncated
    with pytest.raises(ValueError):
        list(RecordingReader(io.BytesIO(b'not an mcap file')).messages())


CHILD = textwrap.dedent('''
    import sys, time
    sys.path.insert(0, {repo!r})
    from rfpt_record.mcap_writer import McapRecorder
    rec = McapRecorder({path!r}, flush_period_s=0.5)
    for topic in ('/joint_states', '/rfpt/command', '/rfpt/reference', '/rfpt/internals'):
        rec.add_channel(topic, 'sensor_msgs/msg/JointState')
    labels = ['l%d' % i for i in range(30)]
    print('ready', flush=True)
    t0 = time.monotonic()
    k = 0
    while True:
        delay = t0 + 0.001 * k - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        now = time.monotonic_ns()
        stamp = 1000000 * k
        rec.write('/joint_states', now, stamp, {{'stamp_ns': stamp, 'name': ['motor'],
                                                'position': [float(k)], 'effort': [0.0]}})
        rec.write('/rfpt/command', now, stamp, {{'stamp_ns': stamp, 'name': ['motor'],
                                                'effort': [float(k)]}})
        rec.write('/rfpt/reference', now, stamp, {{'stamp_ns': stamp, 'name': labels[:3],
                                                  'position': [float(k)] * 3}})
        rec.write('/rfpt/internals', now, stamp, {{'stamp_ns': stamp, 'name': labels,
                                                  'position': [float(k)] * 30}})
        if k % 50 == 0:
            print(k, flush=True)
        k += 1
''')


def test_sigkill_mid_recording_loses_at_most_about_a_second(tmp_path):
    path = tmp_path / 'killed.mcap'
    proc = subprocess.Popen([sys.executable, '-c', CHILD.format(repo=str(REPO),
                                                                 path=str(path))],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == 'ready'
        start = time.monotonic()
        last_written = -1
        while time.monotonic() - start < 3.0:
            line = proc.stdout.readline()
            if not line:
                break
            last_written = int(line)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert last_written > 1500  # about 3 s at 1 kHz (the pace may slip on a busy machine)

    reader = RecordingReader(path)
    steps = {}
    for item in reader.messages():
        steps.setdefault(item.topic, []).append(item)
    assert reader.truncated and not reader.complete
    js = read_joint_state_columns(path, '/joint_states')
    recovered = js['position'][:, 0]
    # contiguous from step 0, no gaps or duplicates
    np.testing.assert_array_equal(recovered, np.arange(len(recovered)))
    assert len(recovered) >= last_written + 1 - 1000, (len(recovered), last_written)
    # every topic stops within one step of the others (same flush)
    counts = [len(v) for v in steps.values()]
    assert len(steps) == 4 and max(counts) - min(counts) <= 1
    internals = read_joint_state_columns(path, '/rfpt/internals')
    np.testing.assert_array_equal(internals['position'][:, 29],
                                  np.arange(len(internals['position'])))
    span_s = (js['log_time_ns'][-1] - js['log_time_ns'][0]) / 1e9
    assert span_s >= 1.5

    # rosbags (like rosbag2) needs the footer; recover_recording writes a complete copy
    with pytest.raises(Exception):
        with AnyReader([path]):
            pass
    fixed = tmp_path / 'recovered.mcap'
    counts = recover_recording(path, fixed)
    assert counts == {topic: len(items) for topic, items in steps.items()}
    with AnyReader([fixed]) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == counts
    assert read_metadata(fixed)['rfpt_recovery']['source_truncated'] == 'True'


# ------------------------------------------------------------------------ OS errors

def test_unwritable_paths_raise_recording_error(tmp_path):
    with pytest.raises(RecordingError) as info:
        McapRecorder(tmp_path / 'missing_dir' / 'x.mcap')
    assert info.value.errno == errno.ENOENT and 'missing_dir' in str(info.value)
    a_file = tmp_path / 'plain'
    a_file.write_text('x')
    with pytest.raises(RecordingError) as info:
        McapRecorder(a_file / 'x.mcap')
    assert info.value.errno == errno.ENOTDIR
    with pytest.raises(RecordingError) as info:
        McapRecorder(tmp_path)
    assert info.value.errno == errno.EISDIR
    with pytest.raises(RecordingError) as info:
        McapRecorder(a_file)  # exists: never overwritten silently
    assert info.value.errno == errno.EEXIST and a_file.read_text() == 'x'
    McapRecorder(a_file, overwrite=True, fsync=False).close()
    assert make_reader(open(a_file, 'rb')).get_header().profile == 'ros2'


@pytest.mark.skipif(not os.path.exists('/dev/full'), reason='needs /dev/full (Linux)')
def test_disk_full_at_open_raises_enospc():
    with pytest.raises(RecordingError) as info:
        McapRecorder('/dev/full')
    err = info.value
    assert err.errno == errno.ENOSPC and err.path == '/dev/full' and err.action == 'open'
    assert 'ENOSPC' in str(err) and 'No space left on device' in str(err)


@pytest.mark.skipif(not os.path.exists('/dev/full'), reason='needs /dev/full (Linux)')
def test_disk_full_mid_recording_raises_and_latches(tmp_path):
    path = tmp_path / 'full.mcap'
    rec = McapRecorder(path, chunk_size_bytes=4096, flush_period_s=0.05)
    rec.add_channel('/j', JS)
    for k in range(50):
        rec.write('/j', k, k, {'name': ['motor'], 'position': [float(k)]})
    rec.flush()
    # the disk "fills up": the recorder's descriptor now points at /dev/full
    full_fd = os.open('/dev/full', os.O_WRONLY)
    os.dup2(full_fd, rec._stream.fileno())
    os.close(full_fd)
    with pytest.raises(RecordingError) as info:
        for k in range(50, 5000):
            rec.write('/j', k, k, {'name': ['motor'], 'position': [float(k)]})
            time.sleep(0.0001)
    assert info.value.errno == errno.ENOSPC and rec.failed is info.value
    with pytest.raises(RecordingError):  # latched: nothing is silently dropped later
        rec.write('/j', 9999, 9999, {'name': ['motor'], 'position': [0.0]})
    rec.close()  # releases the file; the error was already reported
    assert rec.closed


def test_fsync_thread_is_stopped_on_close(tmp_path):
    import threading
    before = threading.active_count()
    rec = write_sample(tmp_path / 'sync.mcap', n_steps=50, fsync=True, flush_period_s=0.0)
    assert rec.flush_count > 50
    assert threading.active_count() == before
    reader = RecordingReader(tmp_path / 'sync.mcap')
    assert sum(1 for _ in reader.messages()) == 4 * 50 + 1 and reader.complete
