"""ROS 2 recorder node (``rfpt-record``): every testbench topic into one MCAP file.

Data path (docs/DESIGN.md §6, docs/RECORDING.md)
-------------------------------------------
* **Receive thread**: one wait set over all recorded subscriptions (hidden from the executor, as
  in :mod:`rfpt_common.fast_loop`); each wake-up drains every subscription with
  ``take_message(raw=True)`` (~3 µs; a deserialised JointState take cost ~32 µs here), then sleeps
  ``RECEIVE_BATCH_S`` so one wake-up serves several messages. MCAP ``log_time`` is the sample's DDS
  reception time (rmw ``received_timestamp``, epoch ns), so batching does not blur it, as rosbag2
  Jazzy records it; with ``use_sim_time`` it is the node's ROS clock at the take (as
  ``ros2 bag record --use-sim-time``). It is never earlier than the topic's previous ``log_time``
  (file order = log_time order per topic even when a reliable reader held samples back for a
  retransmission). ``publish_time`` is the publisher's rmw ``source_timestamp``; header stamps stay
  in the messages.
* **Writer thread**: a queue decouples the two, so neither the executor nor the receive thread
  ever waits on the disk. The writer turns the raw bytes into *exact* CDR and appends them with
  :meth:`rfpt_record.mcap_writer.McapRecorder.write_cdr`, in batches every ``WRITE_BATCH_S``; idle
  wake-ups (50 ms) call ``maybe_flush`` so the last data reaches the file when the topics fall silent.
* The executor serves the ``/diagnostics`` timer (counts per topic, publishers discovered and
  matched), the ``rfpt-record: matched <topic>`` lines on stdout (for launchers) and the capture
  of the other nodes' parameters into MCAP metadata. The node has no parameter services of its
  own (fewer endpoints to discover; ``--ros-args -p`` still sets its parameters at start).

Measured (2-core machine, loaded by other jobs): a 40 s lockstep run, 200 121 messages on six
topics at ~8 500 messages/s, 0 dropped, 0 lost, 27 % of one core for the recorder process.

Exact CDR
---------
The bytes rmw hands over are not exact CDR: the alignment padding is whatever the publisher's
buffer held (measured: names left over from earlier messages) and rosbags rejects trailing bytes.
:class:`JointStateCanonicalizer` rewrites a raw JointState into exact CDR without decoding the
floats (header, the cached name block when its non-padding bytes match, and the three float64
arrays copied through with zero padding); ``Clock`` keeps its 8 payload bytes;
``DiagnosticArray`` is decoded and re-encoded with :mod:`rfpt_common.cdr`; any other type is
deserialised by rclpy and encoded by the ``mcap_ros2`` fallback. The canonical bytes equal
:func:`rfpt_common.cdr.encode_joint_state` of the deserialised message (tested).

Counts
------
Per topic: ``received`` (taken from DDS), ``written`` (in the file), ``dropped`` (received but not
written: queue over ``max_queue_messages``, unencodable, or after a write failure), ``lost``
(gaps in the publisher's DDS sequence numbers, i.e. samples DDS never delivered; counted only
while exactly one publisher is matched on the topic, since sequence numbers are per publisher) and
``reordered`` (skipped samples that came later after all: reliable retransmissions, written in
arrival order, so that topic's file order is not its stamp order).
They go on ``/diagnostics`` each ``diagnostics_period_s``, into the file as the
``recorder_summary`` metadata record at close, and to stdout at exit.

Shutdown
--------
SIGINT/SIGTERM (rclpy's handlers) stop the executor; the queue is drained, the summary written and
the file closed with its footer, exit code 0. A file that cannot be created, or a write failure
during the run (ENOSPC, EFBIG, EIO), is reported with the path and errno and exits with code 1;
bad arguments exit with 2.
"""
from __future__ import annotations

import argparse
import errno
import importlib
import importlib.metadata
import json
import os
import platform
import queue
import signal
import struct
import subprocess
import sys
import threading
import time
from typing import Any, Iterable, Mapping

import rclpy
from rcl_interfaces.srv import GetParameters, ListParameters
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.utilities import remove_ros_args

from rfpt_common.node_params import (StartupParamError, bench_ros_args, declare_tables, diagnostic_status_name,
                                         normalize_namespace)
from rfpt_common.paramspec import ParamSpec as P
from rfpt_common.paramspec import ParamTable
from rfpt_common.stampguard import RESYNC, StampGuard

from rfpt_common import cdr
from rfpt_common.contract import (BENCH_TOPICS, BENCH_TOPICS_BY_ROOT_NAME, BEST_EFFORT, DEFAULT_QOS, DIAGNOSTICS,
                                  RECORD_LOOP_SUB_QOS, RECORD_QOS)
from rfpt_record.mcap_format import LOG_TIME_CLOCK, LOG_TIME_CLOCK_ROS, qos_profiles_yaml
from rfpt_record.mcap_writer import McapRecorder, RecordingError

#: The six testbench topics and their types (rfpt_common.contract), by their names in the root namespace.
TOPIC_TYPES = {t.root_name: t.type_name for t in BENCH_TOPICS}
DEFAULT_TOPICS = tuple(TOPIC_TYPES)
#: Topics of the bench that are global by ROS convention (not under the bench's namespace).
GLOBAL_TOPICS = frozenset(t.root_name for t in BENCH_TOPICS if t.is_global)
#: What the recorder subscribes to by default: the bench topics relative (resolved under the
#: recorder's namespace, like the nodes publishing them), ``/diagnostics`` and ``/clock`` absolute
#: (``rfpt-run --namespace NS`` remaps ``/clock`` to ``NS/clock`` for every node of the bench).
DEFAULT_SUBSCRIBE = tuple(t.name for t in BENCH_TOPICS)
#: Topics published best effort at 1 kHz: subscribed best effort with a deep history.
BEST_EFFORT_TOPICS = frozenset(t.root_name for t in BENCH_TOPICS if t.pub_qos.reliability == BEST_EFFORT)


def offered_qos(topic: str) -> str:
    """Version-9 QoS YAML of the publisher of ``topic`` (rclpy's default, reliable depth 10, for others)."""
    qos = BENCH_TOPICS_BY_ROOT_NAME[topic].pub_qos if topic in BENCH_TOPICS_BY_ROOT_NAME else DEFAULT_QOS
    return qos_profiles_yaml(qos.reliability, 'volatile', qos.depth)


#: Parameters of the recorder node (explicit constructor / command-line values win).
RECORDER_PARAMS = ParamTable('Recorder node (rfpt_record.recorder_node)', [
    P('output_path', str, '', '', 'MCAP file to write (required unless given as -o / constructor argument)'),
    P('topics', str, ' '.join(DEFAULT_SUBSCRIBE), '', 'Space-separated topics (relative ones under the '
      "node's namespace); NAME:pkg/msg/Type for others"),
    P('overwrite', bool, False, '', 'Replace an existing file'),
    P('chunk_size_bytes', int, 64 * 1024, 'bytes', 'Uncompressed MCAP chunk size', min=1024, max=64 * 2 ** 20),
    P('flush_period_s', float, 0.25, 's', 'Longest time between flushes (bounds the loss on SIGKILL)',
      min=0.0, max=60.0),
    P('compression', str, 'zstd', '', 'Chunk compression', choices=('zstd', 'lz4', 'none')),
    P('fsync', bool, True, '', 'fsync after each periodic flush (helper thread)'),
    P('max_queue_messages', int, 200_000, 'messages', 'Writer queue bound; beyond it messages are dropped '
      'and counted', min=100, max=10_000_000),
    P('diagnostics_period_s', float, 1.0, 's', 'Period of the /diagnostics counts', min=0.05, max=60.0),
    P('capture_parameters_from', str, 'controller sim', '', 'Space-separated node names whose parameters '
      'are stored as MCAP metadata parameters/<node> when they appear; empty: none'),
    P('duration_s', float, 0.0, 's', 'Stop after this long (0: until SIGINT/SIGTERM)', min=0.0, max=1e7),
])

#: Skipped sequence numbers remembered per topic, so late (retransmitted) samples are not counted lost.
MAX_TRACKED_GAPS = 100_000
#: The receive thread sleeps this long after draining the subscriptions (batches the takes).
RECEIVE_BATCH_S = 0.002
#: The writer thread sleeps this long between batches of queued messages.
WRITE_BATCH_S = 0.005

_STAMP = struct.Struct('<iI').unpack_from
_U32 = struct.Struct('<I').unpack_from
_PACK_U32 = struct.Struct('<I').pack
_ZEROS = b'\x00' * 8
_NS = 1_000_000_000


# ---------------------------------------------------------------------------------- exact CDR
class JointStateCanonicalizer:
    """Turn the raw rmw bytes of a ``sensor_msgs/msg/JointState`` into exact CDR.

    rmw's serialized buffers carry uninitialised alignment padding and sometimes trailing bytes;
    the output has zero padding and ends after the last array (what
    :func:`rfpt_common.cdr.encode_joint_state` writes). The ``frame_id`` + ``name[]`` block is
    rebuilt once per label set and reused while the non-padding bytes of a message's block match
    it (compared under a byte mask as one big integer); the float arrays are copied as bytes.

    Raises
    ------
    rfpt_common.cdr.CdrError
        If the data is not little-endian CDR of a JointState (callers fall back to rclpy).
    """

    def __init__(self):
        self._len = 0          # length of the cached name block (bytes from offset 12)
        self._mask = 0         # 0xff per non-padding byte of that block, as a little-endian int
        self._value = 0        # the canonical block as a little-endian int
        self._block = b''      # the canonical block

    def _parse_names(self, data: bytes) -> int:
        """Parse frame_id + name[] at absolute offset 12; cache the canonical block; return its end."""
        n = len(data)
        pads = []
        (ln,) = _U32(data, 12)
        pos = 16 + ln
        if ln == 0 or pos > n or data[pos - 1] != 0:
            raise cdr.CdrError('bad frame_id string')
        frame_id = data[16:pos - 1].decode('utf-8')
        pad = -(pos - 4) % 4
        pads.append((pos, pad))
        pos += pad
        (count,) = _U32(data, pos)
        pos += 4
        names = []
        for _ in range(count):
            pad = -(pos - 4) % 4
            pads.append((pos, pad))
            pos += pad
            if pos + 4 > n:
                raise cdr.CdrError('name[] runs past the message')
            (ln,) = _U32(data, pos)
            end = pos + 4 + ln
            if ln == 0 or end > n or data[end - 1] != 0:
                raise cdr.CdrError(f'bad name string at {pos}')
            names.append(data[pos + 4:end - 1].decode('utf-8'))
            pos = end
        block = cdr.encode_joint_state_fields(0, 0, frame_id, names, (), (), ())[12:pos]
        if len(block) != pos - 12:  # cannot happen for well-formed input
            raise cdr.CdrError('name block length mismatch')
        mask = bytearray(b'\xff' * len(block))
        for start, length in pads:
            mask[start - 12:start - 12 + length] = b'\x00' * length
        self._len = len(block)
        self._mask = int.from_bytes(mask, 'little')
        self._value = int.from_bytes(block, 'little')
        self._block = block
        return pos

    def __call__(self, data: bytes) -> bytes:
        n = len(data)
        if n < 16 or data[0] != 0 or data[1] != 1:
            raise cdr.CdrError('not little-endian CDR')
        bl = self._len
        try:
            if bl and n >= 12 + bl and (int.from_bytes(data[12:12 + bl], 'little') & self._mask) == self._value:
                pos = 12 + bl
            else:
                pos = self._parse_names(data)
            parts = [cdr.CDR_LE_HEADER, data[4:12], self._block]
            for _ in range(3):
                pad = -(pos - 4) % 4
                parts.append(_ZEROS[:pad])
                pos += pad
                (count,) = _U32(data, pos)
                parts.append(data[pos:pos + 4])
                pos += 4
                if count:
                    pad = -(pos - 4) % 8
                    parts.append(_ZEROS[:pad])
                    pos += pad
                    end = pos + 8 * count
                    if end > n:
                        raise cdr.CdrError(f'float64[{count}] runs past the message')
                    parts.append(data[pos:end])
                    pos = end
        except (struct.error, UnicodeDecodeError) as exc:
            raise cdr.CdrError(f'malformed JointState: {exc}') from None
        return b''.join(parts)


def _exact_clock(data: bytes) -> bytes:
    if len(data) < 12 or data[0] != 0 or data[1] != 1:
        raise cdr.CdrError('not little-endian CDR')
    return cdr.CDR_LE_HEADER + data[4:12]


def _exact_diagnostics(data: bytes) -> bytes:
    if len(data) < 4 or data[1] != 1:
        raise cdr.CdrError('not little-endian CDR')
    return cdr.encode_diagnostic_array(cdr.decode_diagnostic_array(data))


def header_stamp_ns(data: bytes) -> int | None:
    """Header stamp [ns] of raw CDR whose first field is ``std_msgs/Header`` (None if negative)."""
    sec, nanosec = _STAMP(data, 4)
    if sec < 0:
        return None
    return sec * _NS + nanosec


def import_message_type(type_name: str):
    """``pkg/msg/Type`` → the rclpy message class."""
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts):
        raise ValueError(f"type must be pkg/msg/Type, got {type_name!r}")
    try:
        module = importlib.import_module(f'{parts[0]}.{parts[1]}')
        return getattr(module, parts[2])
    except (ImportError, AttributeError, ValueError):
        raise ValueError(f"no message type {type_name!r} (is its package installed?)") from None


def bench_name(topic: str, namespace: str = '/') -> str:
    """The bench-relative name of a topic: ``/b1/joint_states`` under ``/b1`` → ``/joint_states``."""
    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
    if not topic.startswith('/'):
        return '/' + topic
    if ns and topic.startswith(ns + '/'):
        return topic[len(ns):]
    return topic


def parse_topics(items: Iterable[str], namespace: str = '/') -> list[tuple[str, str]]:
    """``['joint_states', '/x:std_msgs/msg/Float64']`` → ``[(topic, type_name), ...]``.

    A relative name (``joint_states``) is resolved by the node under its namespace, an absolute one
    (``/diagnostics``) is taken as it is; a testbench topic's type is known from its bench name
    (:func:`bench_name` with ``namespace``), any other needs ``NAME:pkg/msg/Type``.

    Raises
    ------
    ValueError
        An unknown topic without a type or a duplicate.
    """
    out: list[tuple[str, str]] = []
    seen = set()
    for item in items:
        for word in str(item).replace(',', ' ').split():
            topic, _, type_name = word.partition(':')
            if not type_name:
                base = bench_name(topic, namespace)
                if base not in TOPIC_TYPES:
                    raise ValueError(f"unknown topic {topic!r}: give its type as {topic}:pkg/msg/Type "
                                     f"(known: {' '.join(DEFAULT_SUBSCRIBE)})")
                type_name = TOPIC_TYPES[base]
            if topic in seen:
                raise ValueError(f"topic {topic!r} given twice")
            import_message_type(type_name)   # an unknown type is bad input, found before rclpy starts
            seen.add(topic)
            out.append((topic, type_name))
    if not out:
        raise ValueError('no topics to record')
    return out


def _text(value: Any) -> str:
    """Metadata value text: strings as they are, floats as repr (round-trip), others str()."""
    if isinstance(value, str):
        return value
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return json.dumps([v if isinstance(v, (int, float, str, bool)) or v is None else str(v) for v in value])
    return str(value)


def flatten_metadata(data: Mapping[str, Any], prefix: str = '') -> dict:
    """Nested mapping → ``{'a.b': 'text'}`` with :func:`_text` values."""
    out = {}
    for key, value in data.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            out.update(flatten_metadata(value, name + '.'))
        else:
            out[name] = _text(value)
    return out


def software_versions() -> dict:
    """Package and library versions, git commit of the source tree (if it is a git checkout)."""
    out = {'python': platform.python_version(), 'ros_distro': os.environ.get('ROS_DISTRO', 'jazzy'),
           'rmw_implementation': os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')}
    for key, dist in (('rfpt_testbench', 'rfpt_testbench'), ('rclpy', 'ros-jazzy-rclpy'),
                      ('rmw_fastrtps_cpp', 'ros-rmw-fastrtps-cpp'), ('mcap', 'mcap'), ('numpy', 'numpy')):
        try:
            out[key] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            out[key] = 'unknown'
    src = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    try:
        commit = subprocess.run(['git', '-C', src, 'rev-parse', 'HEAD'], capture_output=True, text=True,
                                timeout=2.0)
        if commit.returncode == 0:
            out['git_commit'] = commit.stdout.strip()
            dirty = subprocess.run(['git', '-C', src, 'status', '--porcelain', '--untracked-files=no'],
                                   capture_output=True, text=True, timeout=2.0)
            out['git_dirty'] = str(bool(dirty.stdout.strip())) if dirty.returncode == 0 else 'unknown'
    except (OSError, subprocess.SubprocessError):
        pass
    return out


class _TopicState:
    __slots__ = ('index', 'topic', 'base', 'type_name', 'msg_type', 'sub', 'handle', 'convert', 'generic',
                 'received', 'written', 'dropped', 'bad', 'lost', 'last_seq', 'first_seq', 'single_publisher',
                 'stamped', 'max_take_delay_ns', 'missing', 'reordered', 'last_log_ns', 'guard')

    def __init__(self, index: int, topic: str, type_name: str, msg_type, base: str = ''):
        self.index, self.topic, self.type_name, self.msg_type = index, topic, type_name, msg_type
        self.base = base or topic  # the bench name ('/joint_states' for '/b1/joint_states')
        self.sub = self.handle = None
        self.received = self.written = self.dropped = self.bad = self.lost = 0
        self.last_seq = self.first_seq = None
        self.max_take_delay_ns = 0
        self.missing: set = set()   # sequence numbers skipped so far (reliable ones may still come)
        self.reordered = 0          # samples that arrived after a later one (retransmitted)
        self.last_log_ns = 0
        self.single_publisher = False
        self.generic = False
        if type_name == cdr.JOINT_STATE:
            self.convert = JointStateCanonicalizer()
        elif type_name == cdr.CLOCK:
            self.convert = _exact_clock
        elif type_name == cdr.DIAGNOSTIC_ARRAY:
            self.convert = _exact_diagnostics
        else:
            self.convert = None
            self.generic = True
        self.stamped = type_name in (cdr.JOINT_STATE, cdr.DIAGNOSTIC_ARRAY)
        # one run per file: a joint-state stream whose stamps restart after a silence is a new run
        self.guard = StampGuard(STREAM_MAX_JUMP_NS, STREAM_RESYNC_NS) if type_name == cdr.JOINT_STATE else None

    def note_gap(self, first: int, end: int) -> None:
        """Sequence numbers ``first .. end-1`` were skipped: lost unless they arrive late."""
        self.lost += end - first
        if len(self.missing) + end - first <= MAX_TRACKED_GAPS:
            self.missing.update(range(first, end))

    def counts(self) -> dict:
        # first_seq > 1: the publisher had sent samples before this subscription matched (or
        # before the recorder started)
        return {'received': self.received, 'written': self.written, 'dropped': self.dropped,
                'lost': self.lost, 'bad': self.bad, 'reordered': self.reordered,
                'stamp_jumps': self.guard.counts['stamp_jumps'] if self.guard else 0,
                'first_seq': -1 if self.first_seq is None else self.first_seq,
                'max_take_delay_ms': round(self.max_take_delay_ns * 1e-6, 3)}


_METADATA = -1
#: A joint-state stamp further than this off its topic's stream is counted (``stamp_jumps``, still
#: written: the file records what was sent) ...
STREAM_MAX_JUMP_NS = 1_000_000_000
#: ... and one off the stream after this much silence on the topic starts a new stream: a second
#: run publishing on the same domain. It is refused (the recording stops, the file is closed intact):
#: one file never mixes two runs' stamps.
STREAM_RESYNC_NS = 500_000_000


class RecorderNode(Node):
    """Records the testbench topics to MCAP (see the module docstring for the data path).

    Parameters
    ----------
    output_path : str or os.PathLike, optional
        The MCAP file; default the ``output_path`` parameter (one of them is required).
    topics : iterable of str, optional
        Topics (``'/x'`` for the six known ones, ``'/x:pkg/msg/Type'`` for others); default the
        ``topics`` parameter (all six).
    metadata : mapping, optional
        Run parameters, stored as the MCAP metadata record ``run_parameters`` (nested mappings
        flattened to dotted keys, floats as ``repr``). ``versions`` and ``recorder`` records are
        always added.
    overwrite : bool, optional
        Replace an existing file (default the ``overwrite`` parameter, False).
    announce_matches : bool
        Print ``rfpt-record: matched <topic> (n publishers)`` on stdout when a topic's first
        publisher matches (``rfpt-record`` does; in-process users get a log line and can call
        :meth:`wait_for_publishers`).
    node_name : str
        Node name (default ``'recorder'``).
    **kwargs
        Passed to :class:`rclpy.node.Node` (e.g. ``context``, ``parameter_overrides``).

    Raises
    ------
    RecordingError
        The file cannot be created (missing directory, permissions, exists, disk full).
    StartupParamError
        A parameter override is invalid.
    ValueError
        Bad topic list or no output path.

    Notes
    -----
    Receiving starts in the constructor (its own thread). Add the node to an executor for the
    ``/diagnostics`` counts and parameter capture. Call :meth:`close` when done (it returns the
    summary); :attr:`finished` is set when ``duration_s`` elapsed or recording failed.
    """

    def __init__(self, output_path=None, topics: Iterable[str] | None = None,
                 metadata: Mapping[str, Any] | None = None, *, overwrite: bool | None = None,
                 announce_matches: bool = False, node_name: str = 'recorder', **kwargs):
        # No parameter services by default: every endpoint of this participant adds discovery work,
        # and discovery traffic coincided with the rare loss of best-effort samples under load.
        kwargs.setdefault('start_parameter_services', False)
        super().__init__(node_name, **kwargs)
        values = declare_tables(self, (RECORDER_PARAMS,))
        self.values = values
        path = os.fspath(output_path) if output_path is not None else values['output_path']
        if not path:
            raise ValueError('no output file: pass -o FILE (or the output_path parameter)')
        topic_list = parse_topics(topics if topics is not None else [values['topics']], self.get_namespace())
        self.finished = threading.Event()
        self.failure: RecordingError | None = None
        self._stop = threading.Event()
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._max_queue = values['max_queue_messages']
        self._closed = False
        self._close_lock = threading.Lock()
        self._summary: dict | None = None
        self._t_start = time.monotonic()
        self._duration_s = values['duration_s']

        self.topics: list[_TopicState] = []
        namespace = self.get_namespace()
        for i, (topic, type_name) in enumerate(topic_list):
            # the name as the graph knows it: expanded under the namespace, remapped (-r /clock:=/b1/clock)
            resolved = self.resolve_topic_name(topic)
            self.topics.append(_TopicState(i, resolved, type_name, import_message_type(type_name),
                                           bench_name(resolved, namespace)))
        # reliable where the live publisher is reliable; best effort (accepts any publisher) otherwise
        self._reliable = {t.topic: t.base in TOPIC_TYPES and t.base not in BEST_EFFORT_TOPICS
                          for t in self.topics}
        self.use_sim_time = bool(self.get_parameter('use_sim_time').value)
        self.recorder = McapRecorder(
            path, chunk_size_bytes=values['chunk_size_bytes'], flush_period_s=values['flush_period_s'],
            compression=values['compression'], fsync=values['fsync'],
            log_time_clock=LOG_TIME_CLOCK_ROS if self.use_sim_time else LOG_TIME_CLOCK,
            overwrite=values['overwrite'] if overwrite is None else bool(overwrite))
        self.path = self.recorder.path
        try:
            for t in self.topics:
                self.recorder.add_channel(t.topic, t.type_name, offered_qos_profiles=offered_qos(t.base))
            self.recorder.add_metadata('versions', software_versions())
            self.recorder.add_metadata('recorder', {
                'node': self.get_fully_qualified_name(), 'namespace': namespace,
                'topics': ' '.join(t.topic for t in self.topics),
                'qos': ' '.join(f"{t.topic}={'reliable' if self._reliable[t.topic] else 'best_effort'}"
                                for t in self.topics) + ' depth=1000',
                'chunk_size_bytes': str(values['chunk_size_bytes']),
                'flush_period_s': repr(values['flush_period_s']), 'compression': values['compression'],
                'command_line': ' '.join(sys.argv)})
            if metadata:
                self.recorder.add_metadata('run_parameters', flatten_metadata(metadata))
        except BaseException:
            self.recorder.close()
            raise

        for t in self.topics:
            qos = (RECORD_QOS if self._reliable[t.topic] else RECORD_LOOP_SUB_QOS).profile
            sub = self.create_subscription(t.msg_type, t.topic, lambda _msg: None, qos, raw=True)
            # served by the receive thread, not the executor (see rfpt_common.fast_loop)
            self._subscriptions.remove(sub)
            for handler in sub.event_handlers:
                self.remove_waitable(handler)
            t.sub, t.handle = sub, sub.handle

        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS.name, DIAGNOSTICS.pub_qos.profile)
        # steady timers: under use_sim_time ROS time stands still until the bench's /clock runs
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.diag_timer = self.create_timer(values['diagnostics_period_s'], self.diagnostics_callback, clock=steady)
        # Two service clients per watched node, created now, before the loop runs: a recording whose
        # clients were created mid-run lost ~0.4 s of best-effort samples (discovery of new endpoints
        # is the suspect; not proven), and AsyncParameterClient would add four more clients per node.
        self._param_clients: dict = {}
        for name in values['capture_parameters_from'].replace(',', ' ').split():
            self._param_clients[name] = {
                'list': self.create_client(ListParameters, f'{name}/list_parameters'),
                'get': self.create_client(GetParameters, f'{name}/get_parameters'),
                'state': 'wait', 'future': None, 'names': []}
        self.param_timer = (self.create_timer(0.25, self.capture_parameters_callback, clock=steady)
                            if self._param_clients else None)

        self._announce = bool(announce_matches)
        self._announced: set = set()
        self.match_timer = self.create_timer(0.05, self.match_callback, clock=steady)
        self._writer = threading.Thread(target=self._write_loop, name='recorder-writer', daemon=True)
        self._receiver = threading.Thread(target=self._receive_loop, name='recorder-receive', daemon=True)
        self._writer.start()
        self._receiver.start()
        self.get_logger().info(f"recording {len(self.topics)} topics to {self.path}: "
                               f"{' '.join(t.topic for t in self.topics)}")

    # ------------------------------------------------------------------ receive thread
    def _receive_loop(self) -> None:
        """Wait on all subscriptions at once; drain each; queue (index, log_time_ns, source_ns, bytes).

        ``log_time`` is the DDS reception time of the sample (rmw ``received_timestamp``, system
        clock, epoch ns), so batching takes (a wake-up per ``RECEIVE_BATCH_S`` instead of one per
        message, which halved the recorder's CPU) does not blur the timing; under ``use_sim_time``
        it is the node's ROS clock at the take (simulated time, rosbag2's choice too).
        """
        ctx = self.context
        entries = [(t.handle, t.msg_type, t) for t in self.topics]
        ws = _rclpy.WaitSet(len(entries), 0, 0, 0, 0, 0, ctx.handle)
        put = self._queue.put
        qsize = self._queue.qsize
        wall = time.time_ns
        # under use_sim_time: the simulated time from the /clock samples this thread takes itself when
        # the clock is recorded (no rclpy clock call from this thread), else the node's ROS clock
        sim_clock = self.get_clock() if self.use_sim_time else None
        clock_topic = next((t for t in self.topics if t.type_name == cdr.CLOCK), None) if sim_clock else None
        sim_now_ns = None
        sleep = time.sleep
        limit = self._max_queue
        stop = self._stop
        try:
            while not stop.is_set() and ctx.ok():
                ws.clear_entities()
                for handle, _, _ in entries:
                    ws.add_subscription(handle)
                ws.wait(100_000_000)
                now_wall = wall()
                if sim_clock is None:
                    now_ros = None
                elif clock_topic is None:
                    now_ros = sim_clock.now().nanoseconds
                else:
                    now_ros = sim_now_ns if sim_now_ns is not None else 0
                for handle, msg_type, t in entries:
                    while True:
                        got = handle.take_message(msg_type, True)
                        if got is None:
                            break
                        t.received += 1
                        info = got[1]
                        if t is clock_topic and len(got[0]) >= 12:
                            # rosgraph_msgs/Clock CDR: 4-byte header, int32 sec, uint32 nanosec
                            sec, nsec = struct.unpack_from('<iI', got[0], 4)
                            sim_now_ns = now_ros = sec * 1_000_000_000 + nsec
                        rx = info.get('received_timestamp') or 0
                        if 0 < rx <= now_wall:
                            log_ns = rx
                            # how long the sample sat in the DDS reader before this take
                            if now_wall - rx > t.max_take_delay_ns:
                                t.max_take_delay_ns = now_wall - rx
                        else:
                            log_ns = now_wall
                        if now_ros is not None:
                            log_ns = now_ros
                        # per topic never earlier than the previous sample: a reliable reader holds a
                        # sample back until the one before it is retransmitted, so reception times can
                        # run backwards in take order, and readers sort by log_time (rosbags does)
                        if log_ns < t.last_log_ns:
                            log_ns = t.last_log_ns
                        t.last_log_ns = log_ns
                        seq = info.get('publication_sequence_number')
                        if seq is not None:
                            last = t.last_seq
                            if last is None:
                                t.first_seq = seq
                                t.last_seq = seq
                            elif seq > last:
                                if seq > last + 1 and self._single_publisher(t):
                                    t.note_gap(last + 1, seq)
                                t.last_seq = seq
                            elif seq in t.missing:  # a reliable retransmission after a loss in transport
                                t.missing.discard(seq)
                                t.lost -= 1
                                t.reordered += 1
                        if self.failure is not None or qsize() >= limit:
                            t.dropped += 1
                            continue
                        put((t.index, log_ns, info.get('source_timestamp') or None, got[0]))
                sleep(RECEIVE_BATCH_S)
        except Exception as exc:  # context shut down under us (SIGINT): stop quietly
            if ctx.ok() and not stop.is_set():
                self.get_logger().error(f'receive loop stopped: {type(exc).__name__}: {exc}')

    def _single_publisher(self, t: _TopicState) -> bool:
        """Is exactly one publisher on the topic (sequence numbers comparable)?

        The flag the executor thread's diagnostics and match callbacks keep current: this runs on the
        receive thread, which makes no rclpy graph calls of its own.
        """
        return t.single_publisher

    # ------------------------------------------------------------------ writer thread
    def _write_loop(self) -> None:
        """Convert to exact CDR and append; flush when idle; on failure count the rest as dropped."""
        get = self._queue.get
        rec = self.recorder
        topics = self.topics
        get_nowait = self._queue.get_nowait
        batch: list = []
        while True:
            if not batch:
                # between batches: sleep instead of a wake-up per message (the queue absorbs it)
                time.sleep(WRITE_BATCH_S)
                try:
                    batch.append(get(timeout=0.05))
                except queue.Empty:
                    if self.failure is None:
                        try:
                            rec.maybe_flush()
                        except RecordingError as exc:
                            self._failed(exc)
                    if self._duration_s > 0 and time.monotonic() - self._t_start >= self._duration_s:
                        self.finished.set()
                    continue
                try:
                    while len(batch) < 10_000:
                        batch.append(get_nowait())
                except queue.Empty:
                    pass
                batch.reverse()
            item = batch.pop()
            if item is None:
                return
            index, log_ns, source_ns, data = item
            if index == _METADATA:
                if self.failure is None:
                    try:
                        rec.add_metadata(log_ns, data)
                    except RecordingError as exc:
                        self._failed(exc)
                continue
            t = topics[index]
            if self.failure is not None:
                t.dropped += 1
                continue
            try:
                header = header_stamp_ns(data) if t.stamped else None
                # the stream's stamps judged on this process's monotonic clock (log_ns is the node
                # clock: epoch, or simulated time under use_sim_time)
                if t.guard is not None and header is not None and \
                        t.guard.check(header, time.monotonic_ns()) is RESYNC:
                    self._failed(RecordingError(self.path, 'record', None, (
                        f'{t.topic}: header stamps restarted ({t.guard.last_stamp_ns * 1e-9:.6f} s after '
                        f'{t.written} samples and a silence): a second run on this ROS domain; not '
                        'appended (record it to a new file)')))
                    t.dropped += 1
                    continue
                stamp = source_ns if source_ns is not None else header
                if t.generic:
                    rec.write(t.topic, log_ns, stamp, deserialize_message(data, t.msg_type))
                else:
                    try:
                        exact = t.convert(data)
                    except cdr.CdrError:  # e.g. big-endian: let rclpy decode it
                        exact = cdr.ENCODERS[t.type_name](deserialize_message(data, t.msg_type))
                    rec.write_cdr(t.topic, log_ns, stamp, exact)
                t.written += 1
            except RecordingError as exc:
                t.dropped += 1
                self._failed(exc)
            except Exception as exc:  # undecodable message: count it, keep recording
                t.dropped += 1
                t.bad += 1
                if t.bad == 1:
                    self.get_logger().error(f'{t.topic}: message not recorded: {type(exc).__name__}: {exc}')
            if self._duration_s > 0 and time.monotonic() - self._t_start >= self._duration_s:
                self.finished.set()

    def _failed(self, exc: RecordingError) -> None:
        if self.failure is None:
            self.failure = exc
            self.get_logger().error(f'{exc}; recording stopped')
            self.finished.set()

    def add_metadata(self, name: str, data: Mapping[str, Any]) -> None:
        """Queue an MCAP metadata record (written in order with the messages)."""
        self._queue.put((_METADATA, name, None, flatten_metadata(data)))

    # ------------------------------------------------------------------ executor callbacks
    def capture_parameters_callback(self) -> None:
        """Fetch the parameters of the watched nodes once they are up; store as metadata."""
        from rclpy.parameter import parameter_value_to_python

        pending = False
        for name, entry in self._param_clients.items():
            state, fut = entry['state'], entry['future']
            if state == 'wait':
                pending = True
                if entry['list'].service_is_ready() and entry['get'].service_is_ready():
                    entry['future'], entry['state'] = entry['list'].call_async(ListParameters.Request()), 'list'
            elif state == 'list' and fut.done():
                pending = True
                res = fut.result()
                if res is None:
                    entry['state'] = 'wait'
                    continue
                entry['names'] = list(res.result.names)
                entry['future'] = entry['get'].call_async(GetParameters.Request(names=entry['names']))
                entry['state'] = 'get'
            elif state == 'get' and fut.done():
                res = fut.result()
                if res is None:
                    entry['state'] = 'wait'
                    pending = True
                    continue
                values = {}
                for pname, pvalue in zip(entry['names'], res.values):
                    try:
                        values[pname] = _text(parameter_value_to_python(pvalue))
                    except Exception:  # unset/unknown type
                        values[pname] = ''
                self.add_metadata(f'parameters/{name}', values)
                entry['state'] = 'done'
                self.get_logger().info(f'stored {len(values)} parameters of {name}')
            elif state in ('list', 'get'):
                pending = True
        if not pending:
            self.param_timer.cancel()

    def matched_publishers(self) -> dict:
        """``{topic: number of publishers matched with this recorder's subscription}``.

        Matched (not merely discovered) is what counts: a publisher's samples reach the file from
        its match on, so a launcher should start the loop only once the loop's publishers matched.
        """
        out = {}
        for t in self.topics:
            try:
                out[t.topic] = t.sub.get_publisher_count() if t.sub is not None else 0
            except Exception:
                out[t.topic] = 0
        return out

    def wait_for_publishers(self, topics: Iterable[str] | None = None, timeout_s: float = 10.0) -> bool:
        """Block until each of ``topics`` (default all) has a matched publisher; False on timeout."""
        wanted = list(topics) if topics is not None else [t.topic for t in self.topics]
        deadline = time.monotonic() + timeout_s
        while True:
            matched = self.matched_publishers()
            if all(matched.get(topic, 0) > 0 for topic in wanted):
                return True
            if time.monotonic() >= deadline or not self.context.ok():
                return False
            time.sleep(0.01)

    def match_callback(self) -> None:
        """Log (and print, for launchers reading stdout) each topic's first matched publisher."""
        by_topic = {t.topic: t for t in self.topics}
        for topic, n in self.matched_publishers().items():
            by_topic[topic].single_publisher = n == 1   # read by the receive thread on a sequence gap
            if n > 0 and topic not in self._announced:
                self._announced.add(topic)
                text = f'matched {topic} ({n} publisher{"s" if n > 1 else ""})'
                if self._announce:
                    _say(f'rfpt-record: {text}')
                else:
                    self.get_logger().info(text)
        if len(self._announced) == len(self.topics):
            self.match_timer.cancel()

    def counts(self) -> dict:
        """``{topic: {received, written, dropped, lost, bad}}`` so far."""
        return {t.topic: t.counts() for t in self.topics}

    def diagnostics_callback(self) -> None:
        """Counts per topic on /diagnostics; refresh the single-publisher flags for loss counting."""
        publishers = {}
        for t in self.topics:
            try:
                publishers[t.topic] = self.count_publishers(t.topic)
            except Exception:
                publishers[t.topic] = -1
            t.single_publisher = publishers[t.topic] == 1
        st = DiagnosticStatus(name=diagnostic_status_name(self, 'recording'), hardware_id=f'file:{self.path}')
        dropped = sum(t.dropped for t in self.topics)
        lost = sum(t.lost for t in self.topics)
        written = sum(t.written for t in self.topics)
        if self.failure is not None:
            st.level, st.message = DiagnosticStatus.ERROR, str(self.failure)
        elif dropped or lost:
            st.level, st.message = DiagnosticStatus.WARN, f'{dropped} dropped, {lost} lost'
        else:
            st.level, st.message = DiagnosticStatus.OK, f'recording to {self.path}: {written} messages'
        matched = self.matched_publishers()
        vals = {'path': self.path, 'queue_messages': self._queue.qsize(), 'flushes': self.recorder.flush_count}
        try:
            vals['file_bytes'] = os.path.getsize(self.path)
        except OSError:
            pass
        for t in self.topics:
            for key, value in t.counts().items():
                vals[f'{t.topic} {key}'] = value
            vals[f'{t.topic} publishers'] = publishers[t.topic]  # in the graph
            vals[f'{t.topic} matched'] = matched[t.topic]  # with this subscription: samples reach the file
        st.values = [KeyValue(key=k, value=str(v)) for k, v in vals.items()]
        arr = DiagnosticArray(status=[st])
        arr.header.stamp = self.get_clock().now().to_msg()
        try:
            self.diag_pub.publish(arr)
        except Exception:  # context shutting down
            pass

    # ------------------------------------------------------------------ shutdown
    def close(self) -> dict:
        """Stop receiving, write what is queued plus the summary, finish the file. Idempotent.

        Returns
        -------
        dict
            ``path``, ``counts`` (per topic), ``totals``, ``failed`` (error text or ''),
            ``duration_s`` and ``file_bytes``.
        """
        with self._close_lock:
            if self._summary is not None:
                return self._summary
            self._stop.set()
            self._receiver.join(timeout=5.0)
            for t in self.topics:
                if t.sub is not None:
                    try:
                        t.sub.destroy()
                    except Exception:
                        pass
                    t.sub = None
            self._queue.put(None)
            self._writer.join()
            counts = self.counts()
            totals = {k: sum(c[k] for c in counts.values()) for k in ('received', 'written', 'dropped', 'lost')}
            summary = {'path': self.path, 'counts': counts, 'totals': totals,
                       'failed': str(self.failure) if self.failure else '',
                       'duration_s': time.monotonic() - self._t_start}
            if self.failure is None:
                try:
                    record = {'duration_s': repr(summary['duration_s'])}
                    for topic, c in counts.items():
                        for key, value in c.items():
                            record[f'{topic} {key}'] = str(value)
                    self.recorder.add_metadata('recorder_summary', record)
                except RecordingError as exc:
                    self._failed(exc)
            try:
                self.recorder.close()
            except RecordingError as exc:
                self._failed(exc)
            summary['failed'] = str(self.failure) if self.failure else ''
            try:
                summary['file_bytes'] = os.path.getsize(self.path)
            except OSError:
                summary['file_bytes'] = 0
            self._summary = summary
            return summary


# ---------------------------------------------------------------------------------- command line
def build_arg_parser() -> argparse.ArgumentParser:
    """Options of ``rfpt-record`` (ROS parameters of the same names are the fallback)."""
    ap = argparse.ArgumentParser(
        prog='rfpt-record', description='Record the testbench topics to an MCAP file (docs/DESIGN.md §6).',
        epilog='ROS parameters (--ros-args -p NAME:=VALUE): ' + ', '.join(RECORDER_PARAMS.names()))
    ap.add_argument('-o', '--output', metavar='FILE', help='MCAP file to write')
    ap.add_argument('--topics', nargs='+', metavar='TOPIC',
                    help=f"topics (default all: {' '.join(DEFAULT_SUBSCRIBE)}); NAME:pkg/msg/Type for others")
    ap.add_argument('--overwrite', action='store_true', default=None, help='replace an existing file')
    ap.add_argument('--namespace', default='', metavar='NS',
                    help="the bench's namespace (as rfpt-run --namespace): relative topics, the parameter "
                         "capture and /clock resolve under it")
    ap.add_argument('--duration', type=float, metavar='S', help='stop after S seconds')
    ap.add_argument('--metadata', action='append', default=[], metavar='KEY=VALUE',
                    help='run parameter stored in the run_parameters metadata record; repeatable')
    ap.add_argument('--metadata-json', metavar='FILE', help='JSON object of run parameters (merged first)')
    ap.add_argument('--summary-json', metavar='FILE', help='write the exit summary (counts) as JSON here')
    return ap


def _parse_metadata(ns: argparse.Namespace) -> dict:
    meta: dict = {}
    if ns.metadata_json:
        with open(ns.metadata_json, encoding='utf-8') as fh:
            loaded = json.load(fh)
        if not isinstance(loaded, dict):
            raise ValueError(f'{ns.metadata_json}: expected a JSON object')
        meta.update(loaded)
    for item in ns.metadata:
        key, sep, value = item.partition('=')
        if not sep or not key:
            raise ValueError(f'--metadata expects KEY=VALUE, got {item!r}')
        meta[key] = value
    return meta


def format_summary(summary: dict) -> str:
    """Human-readable exit summary."""
    lines = [f"rfpt-record: {summary['path']}: {summary['totals']['written']} messages written, "
             f"{summary['totals']['dropped']} dropped, {summary['totals']['lost']} lost in "
             f"{summary['duration_s']:.1f} s ({summary.get('file_bytes', 0)} bytes)"]
    for topic, c in summary['counts'].items():
        lines.append(f"  {topic:<18} received {c['received']:>7}  written {c['written']:>7}  "
                     f"dropped {c['dropped']:>5}  lost {c['lost']:>5}")
    return '\n'.join(lines)


def main(args=None) -> int:
    """Entry point of ``record`` / ``rfpt-record``.

    Exit codes: 0 clean (SIGINT/SIGTERM/duration), 1 recording failed (cannot create the file,
    disk full, I/O error), 2 bad arguments or parameters.
    """
    import faulthandler

    # a native crash (seen once: exit -11 in a namespaced lockstep run) leaves its Python stacks in the log
    faulthandler.enable()
    argv = list(sys.argv[1:] if args is None else args)
    ap = build_arg_parser()
    ns = ap.parse_args(remove_ros_args(['rfpt-record'] + argv)[1:])
    from rfpt_common.cliutil import output_path_problem

    problem = output_path_problem(ns.summary_json, ns.overwrite) if ns.summary_json else ''
    if problem:
        print(f'rfpt-record: error: --summary-json: {problem}', file=sys.stderr, flush=True)
        return 2
    try:
        meta = _parse_metadata(ns)
        namespace = normalize_namespace(ns.namespace)
        topics = parse_topics(ns.topics, namespace) if ns.topics else None
    except (OSError, ValueError) as exc:
        print(f'rfpt-record: error: {exc}', file=sys.stderr, flush=True)
        return 2
    bench_args = bench_ros_args(namespace)
    rclpy.init(args=['rfpt-record'] + argv + (['--ros-args'] + bench_args if bench_args else []))
    node = executor = spinner = None
    code = 0
    try:
        overrides = []
        if ns.duration is not None:
            from rclpy.parameter import Parameter
            overrides.append(Parameter('duration_s', value=float(ns.duration)))
        node = RecorderNode(ns.output, [f'{t}:{ty}' for t, ty in topics] if topics else None, meta,
                            overwrite=ns.overwrite, announce_matches=True, parameter_overrides=overrides)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spinner = threading.Thread(target=_spin_quietly, args=(executor,), name='recorder-executor', daemon=True)
        spinner.start()
        _say(f'rfpt-record: recording to {node.path}')
        while rclpy.ok() and not node.finished.wait(0.1):
            pass
    except RecordingError as exc:
        hint = ' (use --overwrite)' if exc.errno == errno.EEXIST else ''
        print(f'rfpt-record: error: {exc}{hint}', file=sys.stderr, flush=True)
        code = 1
    except (StartupParamError, ValueError) as exc:
        print(f'rfpt-record: error: {exc}', file=sys.stderr, flush=True)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        # a second signal while the file is being finished must not cut it short
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                signal.signal(sig, lambda *_: print('rfpt-record: finishing the file ...', file=sys.stderr))
            except ValueError:  # not the main thread
                pass
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
            spinner.join(timeout=2.0)
        if node is not None:
            summary = node.close()
            print(format_summary(summary), flush=True)
            if ns.summary_json:
                try:
                    with open(ns.summary_json, 'w', encoding='utf-8') as fh:
                        json.dump(summary, fh)
                except OSError as exc:
                    print(f'rfpt-record: cannot write {ns.summary_json}: {exc}', file=sys.stderr)
            if summary['failed']:
                print(f"rfpt-record: error: {summary['failed']}", file=sys.stderr, flush=True)
                code = 1
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def _say(line: str) -> None:
    """One whole line to stdout (the executor thread and the main thread both print)."""
    sys.stdout.write(line + '\n')
    sys.stdout.flush()


def _spin_quietly(executor) -> None:
    try:
        executor.spin()
    except (ExternalShutdownException, KeyboardInterrupt):
        pass


if __name__ == '__main__':
    raise SystemExit(main())
