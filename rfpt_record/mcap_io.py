"""MCAP recording I/O for the testbench: writer, tolerant stream reader, columnar reader.

Plain Python (numpy, ``mcap``, ``mcap_ros2`` for exotic types); no rclpy import, so the
recorder node is a thin wrapper and the report, replay and tests run without ROS.

File layout (see ``docs/RECORDING.md``)
---------------------------------------
* MCAP, profile ``ros2``; one Schema per message type, encoding ``ros2msg``, name
  ``pkg/msg/Type``, data the full definition text (:mod:`rfpt_common.msgdefs`); one Channel
  per topic, message encoding ``cdr``, channel metadata ``offered_qos_profiles`` and
  ``topic_type_hash`` as rosbag2 (Jazzy) writes them.
* Messages are exact little-endian CDR (:mod:`rfpt_common.cdr`), so ``rosbags``,
  ``rclpy.serialization.deserialize_message``, rosbag2 and Foxglove all read them.
* ``log_time`` is the reception time in nanoseconds since the Unix epoch, as rosbag2 (Jazzy)
  writes it: the rmw ``received_timestamp`` (system clock), or the recording node's ROS clock
  when it runs with ``use_sim_time`` (then simulated time, as ``ros2 bag record
  --use-sim-time``). ``publish_time`` is the source timestamp: the rmw ``source_timestamp``
  taken by the publisher (rosbag2's ``send_timestamp``), or, from :meth:`McapRecorder.write`
  callers without one, the header stamp. Header stamps themselves stay in the messages.
  The metadata record ``rfpt_recording`` written at open says which clock ``log_time`` is on
  (``log_time_clock``); recordings made before this layout (``log_time`` on
  ``CLOCK_MONOTONIC``, ``publish_time`` = header stamp) read the same way.
* At close the writer adds the ``rosbag2`` metadata record rosbag2's MCAP storage plugin
  writes (``serialized_metadata``: the bag's metadata, version 9 YAML), so ``ros2 bag info``
  and ``ros2 bag play`` see the same topics, counts and offered QoS as a bag they recorded.
* Small zstd chunks (64 KiB) with message indexes; every ``flush_period_s`` the open chunk
  is closed and written, the file flushed to the OS and (``fsync=True``) fsynced from a
  helper thread, so a recorder killed with SIGKILL loses at most the last
  ``max(flush_period_s, time to fill one chunk)`` of data and the file reads back up to
  there with :class:`RecordingReader` (which never needs the footer).
"""
import errno as errno_module
import importlib.metadata
import io
import operator
import os
import platform
import struct
import threading
import time
import warnings
import zlib
from collections.abc import Mapping
from typing import (IO, Any, BinaryIO, Callable, Dict, Iterable, Iterator, List, NamedTuple,
                    Optional, Tuple, Union)

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.records import (Channel, Chunk, DataEnd, Footer, Header, Message, Metadata,
                          Schema)
from mcap.stream_reader import StreamReader
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, IndexType
from mcap.writer import Writer as _McapWriter

from rfpt_common import cdr, msgdefs

try:
    import zstandard as _zstd
except ImportError:  # pragma: no cover - mcap depends on zstandard
    _zstd = None
try:
    import lz4.frame as _lz4
except ImportError:  # pragma: no cover - optional
    _lz4 = None

PathLike = Union[str, 'os.PathLike[str]']

DEFAULT_CHUNK_SIZE_BYTES = 64 * 1024
DEFAULT_FLUSH_PERIOD_S = 0.5
RECORDING_METADATA_NAME = 'rfpt_recording'
#: Name of the metadata record rosbag2's MCAP storage plugin reads (``serialized_metadata``).
ROSBAG2_METADATA_NAME = 'rosbag2'
#: rosbag2 bag metadata version written (Jazzy).
ROSBAG2_METADATA_VERSION = 9
#: ``log_time`` clock of this writer by default: system time, epoch ns (rmw reception time).
LOG_TIME_CLOCK = 'CLOCK_REALTIME'
#: ``log_time`` clock of a recorder running with ``use_sim_time``.
LOG_TIME_CLOCK_ROS = 'ROS_TIME'
#: ``log_time`` clock of recordings written before the rosbag2 layout (read the same way).
LEGACY_LOG_TIME_CLOCK = 'CLOCK_MONOTONIC'
#: Layout version in the ``rfpt_recording`` record (1: monotonic log_time, no QoS, no rosbag2).
RECORDING_LAYOUT_VERSION = '2'
_U64_MAX = 2 ** 64 - 1
_COMPRESSIONS = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                 'none': CompressionType.NONE}
# fsync is meaningless on these (character devices such as /dev/full, pipes): not an error
_FSYNC_UNSUPPORTED = {errno_module.EINVAL, errno_module.EROFS, errno_module.ENOTSUP,
                      getattr(errno_module, 'EOPNOTSUPP', errno_module.ENOTSUP)}


class RecordingError(Exception):
    """Writing the recording failed; data written after the failure is not in the file.

    Attributes
    ----------
    path : str
        The file being written.
    errno : int or None
        OS error number (e.g. ``errno.ENOSPC``), when the cause is an OS error.
    strerror : str
        Text of the error (``'No space left on device'``).
    action : str
        What the recorder was doing (``'open'``, ``'write'``, ``'flush'``, ``'fsync'``,
        ``'close'``).
    """

    def __init__(self, path: str, action: str, errno: Optional[int], strerror: str):
        self.path = path
        self.action = action
        self.errno = errno
        self.strerror = strerror
        code = f'[Errno {errno} {errno_module.errorcode.get(errno, "?")}] ' if errno else ''
        super().__init__(f'recording to {path!r} failed during {action}: {code}{strerror}')

    @classmethod
    def from_os_error(cls, path: str, action: str, exc: OSError) -> 'RecordingError':
        """Build from an :class:`OSError` (keeps its errno and text)."""
        return cls(path, action, exc.errno, exc.strerror or str(exc))


class TruncatedRecordingWarning(UserWarning):
    """A recording ended without its footer (recorder killed, disk full); read up to there."""


def qos_profiles_yaml(reliability: str = 'best_effort', durability: str = 'volatile',
                      depth: int = 1, history: str = 'keep_last') -> str:
    """Serialize one offered QoS profile as rosbag2 metadata version 9 YAML.

    Parameters
    ----------
    reliability : {'best_effort', 'reliable'}
    durability : {'volatile', 'transient_local'}
    depth : int
        History depth (>= 0).
    history : {'keep_last', 'keep_all'}

    Returns
    -------
    str
        YAML list with one profile (enum names as strings, infinite durations as
        ``RMW_DURATION_INFINITE``), the format rosbag2 Jazzy writes for version 9.

    Raises
    ------
    ValueError
        On an unknown policy name or a negative depth.

    Notes
    -----
    rosbag2 Jazzy detects the format of each profile (integers: version <= 8, enum names:
    version 9), so this text parses with or without the ``rosbag2`` metadata record; a
    pre-Jazzy player expects integers and falls back to its default QoS on a parse failure.
    :class:`McapRecorder` writes :data:`DEFAULT_QOS_PROFILES_YAML` on a channel registered
    without a profile.
    """
    choices = {'reliability': ('best_effort', 'reliable'),
               'durability': ('volatile', 'transient_local'),
               'history': ('keep_last', 'keep_all')}
    values = {'reliability': reliability, 'durability': durability, 'history': history}
    for key, value in values.items():
        if value not in choices[key]:
            raise ValueError(f'{key} must be one of {choices[key]}, got {value!r}')
    depth = operator.index(depth)
    if depth < 0:
        raise ValueError(f'depth must be >= 0, got {depth}')
    infinite = '\n    sec: 9223372036\n    nsec: 854775807'
    return (f'- history: {history}\n  depth: {depth}\n  reliability: {reliability}\n'
            f'  durability: {durability}\n  deadline:{infinite}\n  lifespan:{infinite}\n'
            f'  liveliness: automatic\n  liveliness_lease_duration:{infinite}\n'
            f'  avoid_ros_namespace_conventions: false')


#: Offered QoS written on a channel registered without one (rclpy's default publisher QoS).
DEFAULT_QOS_PROFILES_YAML = qos_profiles_yaml('reliable', 'volatile', 10)


def rosbag2_serialized_metadata(file_name: str, topics: Iterable[Tuple[str, str, str, int]],
                                start_ns: int, end_ns: int, ros_distro: str = 'jazzy') -> str:
    """The ``serialized_metadata`` text of rosbag2's ``rosbag2`` MCAP metadata record.

    The YAML that rosbag2 (Jazzy) ``MCAPStorage::update_metadata`` writes: the bag's
    ``BagMetadata`` at version 9 (storage ``mcap``, one file, no compression mode).

    Parameters
    ----------
    file_name : str
        The ``.mcap`` file name (relative path inside the bag).
    topics : iterable of (str, str, str, int)
        ``(topic, type_name, offered_qos_profiles_yaml, message_count)`` per channel.
    start_ns, end_ns : int
        First and last ``log_time`` [ns] (both 0 for an empty bag).
    ros_distro : str, optional
        ``ros_distro`` field (default ``'jazzy'``).

    Returns
    -------
    str
        YAML text (``version: 9``, ``topics_with_message_count`` with each topic's
        ``offered_qos_profiles`` as a YAML list, ``duration``, ``starting_time``, ...).
    """
    import yaml

    entries = []
    total = 0
    for topic, type_name, qos_text, count in topics:
        profiles = yaml.safe_load(qos_text) if qos_text else []
        entries.append({'topic_metadata': {
            'name': topic, 'type': type_name, 'serialization_format': 'cdr',
            'offered_qos_profiles': profiles or [],
            'type_description_hash': msgdefs.type_hash(type_name) or ''},
            'message_count': int(count)})
        total += int(count)
    duration = {'nanoseconds': int(max(end_ns - start_ns, 0))}
    starting = {'nanoseconds_since_epoch': int(start_ns)}
    meta = {
        'version': ROSBAG2_METADATA_VERSION, 'storage_identifier': 'mcap',
        'duration': duration, 'starting_time': starting, 'message_count': total,
        'topics_with_message_count': entries, 'compression_format': '',
        'compression_mode': '', 'relative_file_paths': [file_name],
        'files': [{'path': file_name, 'starting_time': dict(starting),
                   'duration': dict(duration), 'message_count': total}],
        'custom_data': {}, 'ros_distro': ros_distro}
    return yaml.safe_dump(meta, sort_keys=False)


# --------------------------------------------------------------------------------------
# writer

def _to_plain(value: Any) -> Any:
    """Recursively turn numpy arrays, array.array and message objects into lists/dicts."""
    if isinstance(value, (str, bool, int, float)) or value is None:
        return value
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Mapping):
        return {k: _to_plain(v) for k, v in value.items()}
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    fields = getattr(value, 'get_fields_and_field_types', None)
    if callable(fields):  # an rclpy message instance
        return {name: _to_plain(getattr(value, name)) for name in fields()}
    if isinstance(value, (list, tuple)) or hasattr(value, 'tolist'):
        items = value.tolist() if hasattr(value, 'tolist') else value
        return [_to_plain(v) for v in items]
    return value


def _generic_encoder(type_name: str, definition: str) -> Callable[[Any], bytes]:
    """Encoder from the ``mcap_ros2`` dynamic serializer for types without a hand one."""
    try:
        from mcap_ros2._dynamic import serialize_dynamic
    except ImportError as exc:  # pragma: no cover - depends on the installed version
        raise ValueError(f'no CDR encoder for {type_name}: mcap_ros2 unavailable ({exc})')
    encoders = serialize_dynamic(type_name, definition)
    if type_name not in encoders:
        raise ValueError(f'mcap_ros2 could not build an encoder for {type_name}')
    dynamic = encoders[type_name]

    def encode(msg: Any) -> bytes:
        try:
            return dynamic(_to_plain(msg))
        except Exception as exc:  # mcap_ros2 raises assorted types on bad input
            raise cdr.CdrError(f'cannot encode {type_name}: {exc}') from exc

    return encode


class _Channel:
    __slots__ = ('channel_id', 'topic', 'type_name', 'encoder', 'count', 'qos')

    def __init__(self, channel_id: int, topic: str, type_name: str,
                 encoder: Callable[[Any], bytes], qos: str):
        self.channel_id = channel_id
        self.topic = topic
        self.type_name = type_name
        self.encoder = encoder
        self.count = 0
        self.qos = qos


class _Syncer(threading.Thread):
    """Background ``os.fsync`` so the writer thread never blocks on the disk."""

    def __init__(self, fd: int):
        super().__init__(name='mcap-fsync', daemon=True)
        self._fd = fd
        self._wake = threading.Event()
        self._stopping = False
        self.error: Optional[OSError] = None
        self.supported = True

    def request(self) -> None:
        self._wake.set()

    def sync_now(self) -> None:
        if not self.supported:
            return
        try:
            os.fsync(self._fd)
        except OSError as exc:
            if exc.errno in _FSYNC_UNSUPPORTED:
                self.supported = False
            else:
                raise

    def run(self) -> None:
        while True:
            self._wake.wait()
            self._wake.clear()
            if self._stopping:
                return
            try:
                self.sync_now()
            except OSError as exc:
                self.error = exc
                return

    def stop(self) -> None:
        self._stopping = True
        self._wake.set()
        self.join()


class McapRecorder:
    """Write a ROS 2 MCAP recording, crash-tolerant and fast enough for 4+ topics at 1 kHz.

    Parameters
    ----------
    path : str, os.PathLike or binary file object
        Output file (created; see ``overwrite``), or an already open binary stream such as
        :class:`io.BytesIO` (not closed by :meth:`close`).
    chunk_size_bytes : int, optional
        Uncompressed size at which a chunk is closed and written (default 64 KiB). Small
        chunks bound what a killed recorder loses.
    flush_period_s : float, optional
        At most this long (default 0.5 s) between closing the open chunk and flushing the
        file, checked on every :meth:`write` and on :meth:`maybe_flush` (call it from a
        timer when messages may stop arriving). ``0`` flushes on every write.
    compression : {'zstd', 'lz4', 'none'}, optional
        Chunk compression (default ``'zstd'``; see ``docs/RECORDING.md`` for measurements).
    fsync : bool, optional
        After each periodic flush, ``os.fsync`` the file from a helper thread (default
        True) so the data also survives a power loss; :meth:`close` fsyncs synchronously.
    overwrite : bool, optional
        Replace an existing regular file (default False: :class:`RecordingError` EEXIST).
    clock_s : callable, optional
        Monotonic clock in seconds used for the flush period (default
        :func:`time.monotonic`).
    log_time_clock : str, optional
        What the ``log_time`` values given to :meth:`write` are, stored in the
        ``rfpt_recording`` record: :data:`LOG_TIME_CLOCK` (default, epoch ns of the system
        clock; also what ``None`` times become) or :data:`LOG_TIME_CLOCK_ROS` (a node's ROS
        clock under ``use_sim_time``).
    rosbag2_metadata : bool, optional
        Write the ``rosbag2`` metadata record at :meth:`close` (default True).

    Raises
    ------
    RecordingError
        If the file cannot be created or its header cannot be written (ENOENT, EACCES,
        EISDIR, ENOSPC, ...).
    ValueError
        On an invalid parameter.

    Notes
    -----
    All methods are thread-safe (one internal lock). Once a write fails, the recorder is
    failed: every later :meth:`write` raises the same :class:`RecordingError`, and
    :meth:`close` only releases the file. Do not call :meth:`close` from a signal handler
    (it takes the lock :meth:`write` may hold); let the handler stop the executor and close
    afterwards.
    """

    def __init__(self, path: Union[PathLike, BinaryIO], *,
                 chunk_size_bytes: int = DEFAULT_CHUNK_SIZE_BYTES,
                 flush_period_s: float = DEFAULT_FLUSH_PERIOD_S,
                 compression: str = 'zstd', fsync: bool = True, overwrite: bool = False,
                 clock_s: Callable[[], float] = time.monotonic,
                 log_time_clock: str = LOG_TIME_CLOCK, rosbag2_metadata: bool = True):
        chunk_size_bytes = operator.index(chunk_size_bytes)
        if chunk_size_bytes <= 0:
            raise ValueError(f'chunk_size_bytes must be > 0, got {chunk_size_bytes}')
        flush_period_s = float(flush_period_s)
        if not flush_period_s >= 0.0:  # also rejects NaN
            raise ValueError(f'flush_period_s must be >= 0, got {flush_period_s}')
        if compression not in _COMPRESSIONS:
            raise ValueError(f'compression must be one of {sorted(_COMPRESSIONS)}, '
                             f'got {compression!r}')
        if compression == 'lz4' and _lz4 is None:
            raise ValueError('compression lz4 needs the lz4 package')
        self._lock = threading.Lock()
        self._channels: Dict[str, _Channel] = {}
        self._schema_ids: Dict[str, int] = {}
        self._error: Optional[RecordingError] = None
        self._closed = False
        self._flush_period_s = flush_period_s
        self._clock_s = clock_s
        self._flush_count = 0
        self._syncer: Optional[_Syncer] = None
        self._log_time_clock = str(log_time_clock)
        self._rosbag2_metadata = bool(rosbag2_metadata)
        self._first_log_ns: Optional[int] = None
        self._last_log_ns = 0

        if hasattr(path, 'write'):
            self._path = str(getattr(path, 'name', '<stream>'))
            self._stream: IO[bytes] = path  # type: ignore[assignment]
            self._owns_stream = False
        else:
            self._path = os.fspath(path)
            self._stream = self._open(self._path, overwrite)
            self._owns_stream = True
        try:
            self._writer = _McapWriter(
                self._stream, chunk_size=chunk_size_bytes,
                compression=_COMPRESSIONS[compression], index_types=IndexType.ALL,
                repeat_channels=True, repeat_schemas=True, use_chunking=True,
                use_statistics=True, use_summary_offsets=True, enable_crcs=True)
            self._writer.start(profile='ros2', library=self.library_identifier())
            self._writer.add_metadata(RECORDING_METADATA_NAME,
                                      self._recording_metadata(self._log_time_clock))
            self._stream.flush()
        except OSError as exc:
            self._release()
            raise RecordingError.from_os_error(self._path, 'open', exc) from exc
        if fsync:
            fileno = self._fileno()
            if fileno is not None:
                self._syncer = _Syncer(fileno)
                self._syncer.start()
        self._next_flush_s = self._clock_s() + flush_period_s

    # ----------------------------------------------------------------------------- setup

    @staticmethod
    def _open(path: str, overwrite: bool) -> IO[bytes]:
        mode = 'wb'
        if not overwrite:
            try:
                exists_regular = os.path.isfile(path)
            except OSError:
                exists_regular = False
            if exists_regular:
                raise RecordingError(path, 'open', errno_module.EEXIST,
                                     'file exists (pass overwrite=True to replace it)')
            if not os.path.exists(path):
                mode = 'xb'
        try:
            return open(path, mode)
        except OSError as exc:
            raise RecordingError.from_os_error(path, 'open', exc) from exc

    def _fileno(self) -> Optional[int]:
        try:
            return self._stream.fileno()
        except (AttributeError, OSError, ValueError):
            return None

    @staticmethod
    def library_identifier() -> str:
        """Return the MCAP header ``library`` string of this writer."""
        import mcap
        return f'rfpt_record.mcap_io (mcap-python/{getattr(mcap, "__version__", "?")})'

    @staticmethod
    def _recording_metadata(log_time_clock: str = LOG_TIME_CLOCK) -> Dict[str, str]:
        mono_ns = time.monotonic_ns()
        real_ns = time.time_ns()
        versions = {}
        for key, distribution in (('mcap', 'mcap'), ('mcap_ros2', 'mcap-ros2-support'),
                                  ('numpy', 'numpy')):
            try:
                versions[f'{key}_version'] = importlib.metadata.version(distribution)
            except importlib.metadata.PackageNotFoundError:
                versions[f'{key}_version'] = 'unknown'
        return {
            'layout_version': RECORDING_LAYOUT_VERSION,
            'log_time_clock': log_time_clock,
            'log_time_unit': 'ns',
            'log_time': 'reception time (rosbag2 recv_timestamp)',
            'publish_time': 'source timestamp (rosbag2 send_timestamp); header stamp when '
                            'the writer had no source timestamp, else log_time',
            'start_monotonic_ns': str(mono_ns),
            'start_realtime_ns': str(real_ns),
            'realtime_minus_monotonic_ns': str(real_ns - mono_ns),
            'writer': McapRecorder.library_identifier(),
            'python_version': platform.python_version(),
            'hostname': platform.node(),
            'pid': str(os.getpid()),
            **versions,
        }

    # ---------------------------------------------------------------------------- public

    @property
    def path(self) -> str:
        """Output path (or the stream's name)."""
        return self._path

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._closed

    @property
    def failed(self) -> Optional[RecordingError]:
        """The error that stopped the recording, or None."""
        return self._error

    @property
    def flush_count(self) -> int:
        """Number of flushes done (periodic and explicit)."""
        return self._flush_count

    def add_channel(self, topic: str, type_name: str, *,
                    offered_qos_profiles: Optional[str] = None) -> int:
        """Register a topic (and its type's schema, once per type).

        Parameters
        ----------
        topic : str
            Topic name, e.g. ``'/joint_states'``.
        type_name : str
            ``pkg/msg/Type`` or ``pkg/Type``. JointState, DiagnosticArray and Clock use the
            hand-written encoders of :mod:`rfpt_common.cdr`; other types use the
            ``mcap_ros2`` dynamic encoder built from the schema text.
        offered_qos_profiles : str, optional
            Channel metadata value, e.g. from :func:`qos_profiles_yaml` (default None:
            :data:`DEFAULT_QOS_PROFILES_YAML`; ``''`` writes an empty value).

        Returns
        -------
        int
            The MCAP channel id. Registering the same topic with the same type again
            returns the existing id.

        Raises
        ------
        ValueError
            If the topic is empty, already registered with another type, or the type
            name is invalid.
        msgdefs.MessageDefinitionNotFound
            If no definition text exists for the type.
        RecordingError
            If the recorder has failed.
        """
        if not isinstance(topic, str) or not topic:
            raise ValueError(f'topic must be a non-empty str, got {topic!r}')
        canonical = msgdefs.normalize_type_name(type_name)
        with self._lock:
            self._check_usable()
            existing = self._channels.get(topic)
            if existing is not None:
                if existing.type_name != canonical:
                    raise ValueError(f'topic {topic!r} already registered as '
                                     f'{existing.type_name}, not {canonical}')
                return existing.channel_id
            definition = msgdefs.full_definition(canonical)
            encoder = cdr.ENCODERS.get(canonical) or _generic_encoder(canonical, definition)
            try:
                schema_id = self._schema_ids.get(canonical)
                if schema_id is None:
                    schema_id = self._writer.register_schema(
                        canonical, SchemaEncoding.ROS2, definition.encode('utf-8'))
                    self._schema_ids[canonical] = schema_id
                qos = (DEFAULT_QOS_PROFILES_YAML if offered_qos_profiles is None
                       else str(offered_qos_profiles))
                metadata = {'offered_qos_profiles': qos}
                type_hash = msgdefs.type_hash(canonical)
                if type_hash:
                    metadata['topic_type_hash'] = type_hash
                channel_id = self._writer.register_channel(
                    topic, MessageEncoding.CDR, schema_id, metadata)
            except OSError as exc:
                raise self._fail('add_channel', exc)
            self._channels[topic] = _Channel(channel_id, topic, canonical, encoder, qos)
            return channel_id

    def write(self, topic: str, log_time_ns: Optional[int], publish_time_ns: Optional[int],
              msg: Any) -> None:
        """Encode one message to exact CDR and append it.

        Parameters
        ----------
        topic : str
            A topic registered with :meth:`add_channel`.
        log_time_ns : int or None
            Reception time [ns] on the ``log_time_clock`` (None: :func:`time.time_ns` now).
        publish_time_ns : int or None
            Source timestamp [ns] (rmw ``source_timestamp``; the header stamp when there is
            none; None: ``log_time_ns``).
        msg : mapping or object
            The message fields (see :mod:`rfpt_common.cdr`); an rclpy message works.

        Raises
        ------
        ValueError
            If the topic is not registered, a time is not an integer in [0, 2**64), or the
            recorder is closed.
        cdr.CdrError
            If the message cannot be encoded (nothing is written).
        RecordingError
            If writing or flushing failed (e.g. ENOSPC), now or at an earlier call.
        """
        channel = self._channels.get(topic)
        if channel is None:
            raise ValueError(f'topic {topic!r} is not registered; call add_channel first')
        self._append(channel, log_time_ns, publish_time_ns, channel.encoder(msg))

    def write_cdr(self, topic: str, log_time_ns: Optional[int],
                  publish_time_ns: Optional[int], data: bytes) -> None:
        """Append an already serialized message (must be exact CDR, e.g. read back).

        Parameters
        ----------
        topic : str
            A registered topic.
        log_time_ns, publish_time_ns : int or None
            As in :meth:`write`.
        data : bytes
            CDR with its 4-byte encapsulation header.

        Raises
        ------
        ValueError
            If the topic is not registered, ``data`` has no CDR header, or a time is
            invalid.
        RecordingError
            If writing failed.
        """
        channel = self._channels.get(topic)
        if channel is None:
            raise ValueError(f'topic {topic!r} is not registered; call add_channel first')
        data = bytes(data)
        if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
            raise ValueError(f'data is not CDR (header {data[:4].hex()})')
        self._append(channel, log_time_ns, publish_time_ns, data)

    def add_metadata(self, name: str, data: Mapping) -> None:
        """Write an MCAP Metadata record (run parameters, versions, notes).

        Parameters
        ----------
        name : str
            Record name, e.g. ``'run_parameters'``.
        data : mapping of str to str
            Key/value pairs; non-string values are rejected (format them yourself, e.g.
            ``repr`` for floats so they round-trip exactly).

        Raises
        ------
        TypeError
            If a key or value is not a str.
        RecordingError
            If writing failed.
        """
        if not isinstance(name, str):
            raise TypeError(f'metadata name must be str, got {type(name).__name__}')
        items = dict(data)
        for key, value in items.items():
            if not isinstance(key, str) or not isinstance(value, str):
                raise TypeError(f'metadata {name!r}: key and value must be str, got '
                                f'{key!r}: {value!r}')
        with self._lock:
            self._check_usable()
            try:
                self._writer.add_metadata(name, items)
                self._stream.flush()
            except OSError as exc:
                raise self._fail('add_metadata', exc)

    def flush(self) -> None:
        """Close the open chunk, write it and flush the file; request an fsync.

        Raises
        ------
        RecordingError
            If writing failed.
        """
        with self._lock:
            self._check_usable()
            self._flush_locked()

    def maybe_flush(self) -> bool:
        """Flush if ``flush_period_s`` has passed since the last flush (for a timer).

        Returns
        -------
        bool
            True if it flushed.

        Raises
        ------
        RecordingError
            If writing failed.
        """
        with self._lock:
            self._check_usable()
            if self._clock_s() < self._next_flush_s:
                return False
            self._flush_locked()
            return True

    def stats(self) -> Dict[str, int]:
        """Return the number of messages written per topic (registered topics, incl. 0)."""
        with self._lock:
            return {topic: channel.count for topic, channel in self._channels.items()}

    def close(self) -> None:
        """Finish the file (summary, footer), fsync and close it. Idempotent.

        Raises
        ------
        RecordingError
            If finishing the file failed (the file is still closed; it reads back like a
            killed recording).
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
            error: Optional[RecordingError] = None
            try:
                if self._error is None:
                    if self._rosbag2_metadata:
                        self._writer.add_metadata(ROSBAG2_METADATA_NAME, {
                            'serialized_metadata': self._rosbag2_text()})
                    self._writer.finish()
                    self._stream.flush()
                    if self._syncer is not None:
                        self._syncer.stop()
                        if self._syncer.error is not None:
                            raise self._syncer.error
                        self._syncer.sync_now()
            except OSError as exc:
                error = self._fail('close', exc)
            finally:
                self._release()
            if error is not None:
                raise error

    def __enter__(self) -> 'McapRecorder':
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        self.close()

    # -------------------------------------------------------------------------- internals

    def _rosbag2_text(self) -> str:
        name = os.path.basename(self._path) if self._owns_stream else 'recording.mcap'
        start = self._first_log_ns or 0
        return rosbag2_serialized_metadata(
            name, [(c.topic, c.type_name, c.qos, c.count) for c in self._channels.values()],
            start, self._last_log_ns if self._first_log_ns is not None else 0,
            os.environ.get('ROS_DISTRO', 'jazzy'))

    def _check_usable(self) -> None:
        if self._error is not None:
            raise self._error
        if self._closed:
            raise ValueError(f'recorder for {self._path!r} is closed')
        if self._syncer is not None and self._syncer.error is not None:
            raise self._fail('fsync', self._syncer.error)

    def _fail(self, action: str, exc: OSError) -> RecordingError:
        if self._error is None:
            self._error = RecordingError.from_os_error(self._path, action, exc)
            self._error.__cause__ = exc
        return self._error

    def _append(self, channel: _Channel, log_time_ns: Optional[int],
                publish_time_ns: Optional[int], data: bytes) -> None:
        if log_time_ns is None:
            log_time_ns = time.time_ns()
        else:
            log_time_ns = operator.index(log_time_ns)
        publish_time_ns = (log_time_ns if publish_time_ns is None
                           else operator.index(publish_time_ns))
        if not (0 <= log_time_ns <= _U64_MAX and 0 <= publish_time_ns <= _U64_MAX):
            raise ValueError(f'times must be in [0, 2**64) ns, got log {log_time_ns}, '
                             f'publish {publish_time_ns}')
        with self._lock:
            self._check_usable()
            try:
                self._writer.add_message(channel.channel_id, log_time_ns, data,
                                         publish_time_ns, channel.count & 0xFFFFFFFF)
                channel.count += 1
                if self._first_log_ns is None or log_time_ns < self._first_log_ns:
                    self._first_log_ns = log_time_ns
                if log_time_ns > self._last_log_ns:
                    self._last_log_ns = log_time_ns
                if self._clock_s() >= self._next_flush_s:
                    self._flush_locked()
            except OSError as exc:
                raise self._fail('write', exc)

    def _flush_locked(self) -> None:
        try:
            self._writer.flush()
        except OSError as exc:
            raise self._fail('flush', exc)
        self._flush_count += 1
        self._next_flush_s = self._clock_s() + self._flush_period_s
        if self._syncer is not None:
            self._syncer.request()

    def _release(self) -> None:
        if self._syncer is not None and self._syncer.is_alive():
            self._syncer.stop()
        if self._owns_stream:
            try:
                self._stream.close()
            except OSError:
                pass  # the failure that matters was already reported


# --------------------------------------------------------------------------------------
# reader

class RawMessage(NamedTuple):
    """One message as stored: CDR bytes plus MCAP timing."""

    topic: str
    type_name: str
    log_time_ns: int
    publish_time_ns: int
    sequence: int
    data: bytes


class _Truncated(EndOfFile):
    """Raised by the strict stream when a record ends before its declared length."""

    def __init__(self, offset: int, wanted: int, got: int):
        super().__init__(f'file ends at byte {offset + got} inside a record '
                         f'({got} of {wanted} bytes)')
        self.offset = offset


class _StrictStream:
    """File wrapper whose ``read(n)`` returns exactly n bytes or raises :class:`_Truncated`.

    ``mcap``'s record parsers accept short reads silently (a cut Message or Chunk record
    would come back shortened); this makes every cut record an error at the cut.
    """

    def __init__(self, raw: IO[bytes]):
        self._raw = raw
        self.offset = 0

    def read(self, size: int) -> bytes:
        data = self._raw.read(size)
        if len(data) != size:
            raise _Truncated(self.offset, size, len(data))
        self.offset += size
        return data


_MESSAGE_HEADER = struct.Struct('<HIQQ')
_RECORD_HEADER = struct.Struct('<BQ')
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x03, 0x04, 0x05


_OP_FOOTER, _OP_CHUNK, _OP_CHUNK_INDEX = 0x02, 0x06, 0x08
_CHUNK_FIXED = struct.Struct('<QQQI')   # start time, end time, uncompressed size, crc


class _Resync:
    """Where the next chunk starts after a damaged record: summary chunk index, else a scan."""

    def __init__(self, raw: IO[bytes]):
        self._raw = raw
        self._starts: Optional[List[int]] = None
        self._data: Optional[bytes] = None

    def _file(self) -> bytes:
        if self._data is None:
            pos = self._raw.tell()
            self._raw.seek(0)
            self._data = self._raw.read()
            self._raw.seek(pos)
        return self._data

    def _index(self) -> List[int]:
        """Chunk start offsets from the summary section (empty without a readable one)."""
        if self._starts is None:
            self._starts = []
            data = self._file()
            try:
                foot = len(data) - 8 - 29
                if foot > 8 and data[-8:] == b'\x89MCAP0\r\n' and data[foot] == _OP_FOOTER:
                    summary_start = struct.unpack_from('<Q', data, foot + 9)[0]
                    pos = summary_start
                    while 8 <= pos < foot:
                        op, length = _RECORD_HEADER.unpack_from(data, pos)
                        if op == _OP_CHUNK_INDEX:
                            self._starts.append(struct.unpack_from('<Q', data, pos + 9 + 16)[0])
                        pos += 9 + length
            except struct.error:
                pass
            self._starts.sort()
        return self._starts

    def _is_chunk(self, data: bytes, pos: int) -> bool:
        try:
            op, length = _RECORD_HEADER.unpack_from(data, pos)
            if op != _OP_CHUNK or pos + 9 + length > len(data):
                return False
            body = pos + 9
            (clen,) = struct.unpack_from('<I', data, body + _CHUNK_FIXED.size)
            if clen > 8 or data[body + 24 + 8:body + 24 + 8 + clen].decode() not in ('', 'zstd', 'lz4'):
                return False
            rec_len_at = body + _CHUNK_FIXED.size + 4 + clen
            (rec_len,) = struct.unpack_from('<Q', data, rec_len_at)
            return rec_len_at + 8 + rec_len == body + length
        except (struct.error, UnicodeDecodeError):
            return False

    def next_chunk(self, after: int) -> Optional[int]:
        """Offset of the first chunk record starting after byte ``after`` (None: none)."""
        data = self._file()
        for start in self._index():
            if start > after and self._is_chunk(data, start):
                return start
        pos = after + 1
        while True:
            pos = data.find(b'\x06', pos)
            if pos < 0:
                return None
            if self._is_chunk(data, pos):
                return pos
            pos += 1


class RecordingReader:
    """Single-pass reader of an MCAP recording that tolerates a missing footer.

    Reads records in file order with the non-seeking ``mcap`` stream reader, so a file
    whose writer was killed (no summary, no footer, a record cut in half) reads up to the
    last complete chunk. A corrupt chunk (CRC, decompression, a damaged record header) costs
    that chunk only: reading goes on at the next chunk, found from the summary's chunk index
    when the file has one, else by scanning for the next well-formed chunk record; the bytes
    skipped are in :attr:`lost_ranges`. After (or during) iteration, :attr:`truncated` tells
    whether the file ended early, :attr:`damaged` whether bytes were skipped, and
    :attr:`problem` says how.

    Parameters
    ----------
    source : str, os.PathLike or binary file object
        The MCAP file (a stream is read from its current position and not closed).

    Attributes
    ----------
    truncated : bool
        True when the file ended before its footer (set once iteration reached the end).
    problem : str
        Description of the early end (empty for a complete file).
    complete : bool
        True once the footer has been read.
    lost_ranges : list of (int, int)
        ``[start, end)`` byte ranges skipped as unreadable.
    bytes_read : int
        Bytes consumed up to the last complete record.
    profile : str
        MCAP header profile (``'ros2'``).
    metadata : dict
        ``{name: {key: value}}`` of the Metadata records seen so far.
    topics : dict
        ``{topic: type_name}`` of the channels seen so far.
    """

    def __init__(self, source: Union[PathLike, BinaryIO]):
        self._source = source
        self.truncated = False
        self.problem = ''
        self.complete = False
        self.bytes_read = 0
        self.lost_ranges: List[Tuple[int, int]] = []
        self._lost_why: List[str] = []
        self.profile = ''
        self.metadata: Dict[str, Dict[str, str]] = {}
        self.topics: Dict[str, str] = {}
        self._schemas: Dict[int, Schema] = {}
        self._channels: Dict[int, Channel] = {}

    @property
    def damaged(self) -> bool:
        """True when an unreadable part of the file was skipped (see :attr:`lost_ranges`)."""
        return bool(self.lost_ranges)

    # The channel id -> (topic, schema) view the decoders need.
    def channel_info(self) -> Dict[int, Tuple[Channel, Optional[Schema]]]:
        """Return ``{channel_id: (Channel, Schema or None)}`` seen so far."""
        return {cid: (ch, self._schemas.get(ch.schema_id)) for cid, ch in
                self._channels.items()}

    def _open(self) -> Tuple[IO[bytes], bool]:
        if hasattr(self._source, 'read'):
            return self._source, False  # type: ignore[return-value]
        return open(os.fspath(self._source), 'rb'), True

    def _note_schema(self, schema: Schema) -> None:
        self._schemas[schema.id] = schema

    def _note_channel(self, channel: Channel) -> None:
        self._channels[channel.id] = channel
        schema = self._schemas.get(channel.schema_id)
        self.topics[channel.topic] = schema.name if schema is not None else ''

    def _chunk_messages(self, chunk: Chunk, wanted: Optional[set]) -> List[RawMessage]:
        """Decompress one chunk (CRC checked) and return its messages in order."""
        if chunk.compression == 'zstd':
            if _zstd is None:  # pragma: no cover
                raise McapError('chunk is zstd compressed but zstandard is not installed')
            data = _zstd.ZstdDecompressor().decompress(
                chunk.data, max_output_size=chunk.uncompressed_size)
        elif chunk.compression == 'lz4':
            if _lz4 is None:  # pragma: no cover
                raise McapError('chunk is lz4 compressed but lz4 is not installed')
            data = _lz4.decompress(chunk.data)
        elif chunk.compression == '':
            data = chunk.data
        else:
            raise McapError(f'unsupported chunk compression {chunk.compression!r}')
        if len(data) != chunk.uncompressed_size:
            raise McapError(f'chunk size mismatch: {len(data)} != {chunk.uncompressed_size}')
        if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
            raise McapError('chunk CRC mismatch')
        out: List[RawMessage] = []
        view = memoryview(data)
        pos, end = 0, len(data)
        while pos < end:
            if end - pos < 9:
                raise McapError('chunk ends inside a record header')
            opcode, length = _RECORD_HEADER.unpack_from(data, pos)
            body = pos + 9
            pos = body + length
            if pos > end:
                raise McapError('record runs past the end of its chunk')
            if opcode == _OP_MESSAGE:
                channel_id, sequence, log_time, publish_time = \
                    _MESSAGE_HEADER.unpack_from(data, body)
                channel = self._channels.get(channel_id)
                if channel is None:
                    raise McapError(f'message on unknown channel {channel_id}')
                if wanted is None or channel.topic in wanted:
                    schema = self._schemas.get(channel.schema_id)
                    out.append(RawMessage(channel.topic, schema.name if schema else '',
                                          log_time, publish_time, sequence,
                                          bytes(view[body + 22:pos])))
            elif opcode in (_OP_SCHEMA, _OP_CHANNEL):
                sub = ReadDataStream(io.BytesIO(data[body:pos]))
                if opcode == _OP_SCHEMA:
                    self._note_schema(Schema.read(sub))
                else:
                    self._note_channel(Channel.read(sub))
        return out

    def messages(self, topics: Optional[Iterable[str]] = None) -> Iterator[RawMessage]:
        """Yield the stored messages in file order (= write order for this recorder).

        Parameters
        ----------
        topics : iterable of str, optional
            Only these topics (default: all).

        Yields
        ------
        RawMessage
            ``(topic, type_name, log_time_ns, publish_time_ns, sequence, data)``.

        Raises
        ------
        ValueError
            If the source is not an MCAP file (bad magic).
        OSError
            If the file cannot be opened.
        """
        wanted = None if topics is None else set(topics)
        raw, owned = self._open()
        strict = _StrictStream(raw)
        try:
            try:
                head = strict.read(8)
            except _Truncated:
                self.truncated, self.problem = True, 'file is shorter than the MCAP magic'
                return
            if head != b'\x89MCAP0\r\n':
                raise ValueError(f'{self._source!r} is not an MCAP file (magic {head!r})')
            resync = _Resync(raw)
            while True:
                reader = StreamReader(strict, skip_magic=True, emit_chunks=True)
                records = reader.records
                damage = ''
                while True:
                    self.bytes_read = strict.offset
                    try:
                        record = next(records)
                    except StopIteration:
                        break
                    except _Truncated as exc:
                        if exc.offset == self.bytes_read:
                            damage = f'file ends after {self.bytes_read} bytes without a footer'
                        else:
                            damage = f'{exc} (last complete record ends at {self.bytes_read})'
                        break
                    except (McapError, struct.error, ValueError, UnicodeDecodeError) as exc:
                        damage = (f'unreadable record after byte {self.bytes_read}: '
                                  f'{type(exc).__name__}: {exc}')
                        break
                    if isinstance(record, Chunk):
                        try:
                            chunk_messages = self._chunk_messages(record, wanted)
                        except Exception as exc:  # zstd/lz4 raise their own error types
                            # the record's length was sound: only this chunk is lost
                            self._lose(self.bytes_read, strict.offset, f'{type(exc).__name__}: {exc}')
                            continue
                        yield from chunk_messages
                    elif isinstance(record, Message):
                        channel = self._channels.get(record.channel_id)
                        if channel is not None and (wanted is None or channel.topic in wanted):
                            schema = self._schemas.get(channel.schema_id)
                            yield RawMessage(channel.topic, schema.name if schema else '',
                                             record.log_time, record.publish_time,
                                             record.sequence, record.data)
                    elif isinstance(record, Schema):
                        self._note_schema(record)
                    elif isinstance(record, Channel):
                        self._note_channel(record)
                    elif isinstance(record, Metadata):
                        self.metadata[record.name] = dict(record.metadata)
                    elif isinstance(record, Header):
                        self.profile = record.profile
                    elif isinstance(record, Footer):
                        self.complete = True
                    elif isinstance(record, DataEnd):
                        pass
                if not damage:
                    break
                # a damaged record: go on at the next chunk (summary index, else a scan) if any
                bad_at = self.bytes_read
                nxt = resync.next_chunk(bad_at)
                if nxt is None:
                    self.truncated, self.problem = True, self._with_losses(damage)
                    return
                self._lose(bad_at, nxt, damage)
                raw.seek(nxt)
                strict.offset = nxt
            self.bytes_read = strict.offset
            if self.lost_ranges:
                self.problem = self._with_losses('')
        finally:
            if owned:
                raw.close()

    def _lose(self, start: int, end: int, why: str) -> None:
        self.lost_ranges.append((start, end))
        self._lost_why.append(why)

    def _with_losses(self, tail: str) -> str:
        parts = [f'bytes {a}-{b} unreadable ({why}), skipped' for (a, b), why in
                 zip(self.lost_ranges, self._lost_why)]
        if tail:
            parts.append(tail)
        return '; '.join(parts)

    def decoded(self, topics: Optional[Iterable[str]] = None
                ) -> Iterator[Tuple[str, int, int, Any]]:
        """Yield ``(topic, log_time_ns, publish_time_ns, message)`` with decoded messages.

        JointState, DiagnosticArray and Clock decode with :mod:`rfpt_common.cdr` into
        :class:`types.SimpleNamespace` objects shaped like the ROS messages; other types
        with the ``mcap_ros2`` decoder built from the file's schema; a channel that neither
        can decode yields the raw ``bytes``.

        Parameters
        ----------
        topics : iterable of str, optional
            Only these topics (default: all).

        Raises
        ------
        cdr.CdrError
            If a message of a known type is malformed.
        """
        decoders: Dict[str, Callable[[bytes], Any]] = {}
        for item in self.messages(topics):
            decoder = decoders.get(item.topic)
            if decoder is None:
                decoder = self._decoder_for(item.topic, item.type_name)
                decoders[item.topic] = decoder
            yield item.topic, item.log_time_ns, item.publish_time_ns, decoder(item.data)

    def _decoder_for(self, topic: str, type_name: str) -> Callable[[bytes], Any]:
        hand = cdr.DECODERS.get(type_name)
        generic = None
        for channel, schema in self.channel_info().values():
            if channel.topic == topic and schema is not None:
                try:
                    from mcap_ros2.decoder import DecoderFactory
                    generic = DecoderFactory().decoder_for(channel.message_encoding, schema)
                except Exception:  # a schema mcap_ros2 cannot parse: fall back to bytes
                    generic = None
                break
        if hand is not None:
            def decode(data: bytes) -> Any:
                try:
                    return hand(data)
                except cdr.CdrError:
                    if generic is None:
                        raise
                    return generic(data)  # e.g. big-endian CDR
            return decode
        if generic is not None:
            return generic
        return bytes


def read_bag(path: Union[PathLike, BinaryIO], topics: Optional[Iterable[str]] = None
             ) -> Iterator[Tuple[str, int, int, Any]]:
    """Iterate a recording's decoded messages; warn if the file was truncated.

    Parameters
    ----------
    path : str, os.PathLike or binary file object
        MCAP file (complete, or cut off by a killed recorder).
    topics : iterable of str, optional
        Only these topics (default: all).

    Yields
    ------
    (str, int, int, object)
        ``(topic, log_time_ns, publish_time_ns, message)``; see
        :meth:`RecordingReader.decoded` for the message objects.

    Warns
    -----
    TruncatedRecordingWarning
        At the end, if the file had no footer (its text says where it ended).
    """
    reader = RecordingReader(path)
    yield from reader.decoded(topics)
    if reader.truncated or reader.damaged:
        warnings.warn(f"{path!r}: {reader.problem}; {'read up to there' if reader.truncated else 'read the rest'}",
                      TruncatedRecordingWarning, stacklevel=2)


def read_metadata(path: Union[PathLike, BinaryIO]) -> Dict[str, Dict[str, str]]:
    """Return ``{name: {key: value}}`` of all Metadata records (works without a footer).

    Parameters
    ----------
    path : str, os.PathLike or binary file object
        MCAP file.

    Returns
    -------
    dict
        Metadata records by name (a later record with the same name wins).
    """
    reader = RecordingReader(path)
    for _ in reader.messages(topics=()):
        pass
    return reader.metadata


_U32 = struct.Struct('<I').unpack_from
_STAMP = struct.Struct('<iI').unpack_from


def _joint_state_names(data: bytes) -> Tuple[Tuple[str, ...], int]:
    """(names, payload-absolute end offset) of frame_id + name[] from CDR byte 12."""
    pos = 12
    (n,) = _U32(data, pos)
    pos += 4 + n  # frame_id
    pos += -(pos - 4) % 4
    (count,) = _U32(data, pos)
    pos += 4
    names = []
    for _ in range(count):
        pos += -(pos - 4) % 4
        (n,) = _U32(data, pos)
        if n == 0 or pos + 4 + n > len(data):
            raise cdr.CdrError(f'bad string length {n} at {pos}')
        names.append(bytes(data[pos + 4:pos + 3 + n]).decode('utf-8'))
        pos += 4 + n
    return tuple(names), pos


def read_joint_state_columns(path: Union[PathLike, BinaryIO], topic: str
                             ) -> Dict[str, Any]:
    """Read one JointState topic into columns (fast path for reports and plots).

    Values are placed by label: column ``j`` of ``position``/``velocity``/``effort`` holds
    ``names[j]``; a message whose array is empty (e.g. ``velocity=[]``) or lacks a label
    has NaN there. Labels that appear only in later messages are appended as new columns;
    values beyond a message's names get positional labels ``'#i'``.

    Parameters
    ----------
    path : str, os.PathLike or binary file object
        MCAP file (complete or truncated).
    topic : str
        A ``sensor_msgs/msg/JointState`` topic, e.g. ``'/rfpt/internals'``.

    Returns
    -------
    dict
        ``stamp_ns`` (int64, header stamps), ``log_time_ns`` (int64), ``publish_time_ns``
        (int64), ``sequence`` (int64), ``names`` (list of str), ``position``, ``velocity``,
        ``effort`` (float64, shape ``(n_messages, len(names))``), ``truncated`` (bool),
        ``problem`` (str) and ``type_name`` (str, '' if the topic never appeared).

    Raises
    ------
    ValueError
        If the topic exists with another type.
    cdr.CdrError
        If a message is malformed.
    """
    reader = RecordingReader(path)
    stamps: List[int] = []
    log_times: List[int] = []
    publish_times: List[int] = []
    sequences: List[int] = []
    # Rows grouped by label set: names tuple -> list of (row, pos bytes, vel bytes, eff bytes)
    groups: Dict[Tuple[str, ...], List[Tuple[int, bytes, bytes, bytes]]] = {}
    prev_block = b''
    prev_names: Tuple[str, ...] = ()
    prev_end = 0
    type_name = ''
    for item in reader.messages((topic,)):
        if item.type_name != cdr.JOINT_STATE:
            raise ValueError(f'topic {topic!r} has type {item.type_name}, not JointState')
        type_name = item.type_name
        data = item.data
        if len(data) < 16 or data[0] != 0 or data[1] != 1:
            raise cdr.CdrError(f'{topic} message {len(stamps)} is not little-endian CDR')
        try:
            sec, nanosec = _STAMP(data, 4)
            # The name block parses the same whenever its bytes are the same.
            if prev_end and data[12:prev_end] == prev_block:
                names, pos = prev_names, prev_end
            else:
                names, pos = _joint_state_names(data)
                prev_block, prev_names, prev_end = data[12:pos], names, pos
            arrays = []
            for _ in range(3):
                pos += -(pos - 4) % 4
                (n,) = _U32(data, pos)
                pos += 4
                if n:
                    pos += -(pos - 4) % 8
                    if pos + 8 * n > len(data):
                        raise cdr.CdrError(f'{topic}: float64[{n}] runs past the message')
                    arrays.append(data[pos:pos + 8 * n])
                    pos += 8 * n
                else:
                    arrays.append(b'')
        except struct.error as exc:
            raise cdr.CdrError(f'{topic} message {len(stamps)} ends early: {exc}')
        width = max(len(a) for a in arrays) // 8
        if width > len(names):  # values without labels get positional ones: '#2', ...
            names = names + tuple(f'#{i}' for i in range(len(names), width))
        row = len(stamps)
        stamps.append(sec * cdr.NS_PER_S + nanosec)
        log_times.append(item.log_time_ns)
        publish_times.append(item.publish_time_ns)
        sequences.append(item.sequence)
        groups.setdefault(names, []).append((row, arrays[0], arrays[1], arrays[2]))
    n_rows = len(stamps)
    labels: List[str] = []
    for names in groups:
        for label in names:
            if label not in labels:
                labels.append(label)
    columns = {label: j for j, label in enumerate(labels)}
    out = {key: np.full((n_rows, len(labels)), np.nan) for key in
           ('position', 'velocity', 'effort')}
    for names, rows in groups.items():
        index = np.array([row for row, _, _, _ in rows], dtype=np.int64)
        cols = np.array([columns[label] for label in names], dtype=np.int64)
        width = len(names)
        for k, key in enumerate(('position', 'velocity', 'effort')):
            blobs = [r[k + 1] for r in rows]
            if width and all(len(b) == 8 * width for b in blobs):
                block = np.frombuffer(b''.join(blobs), dtype='<f8').reshape(len(rows), width)
                out[key][np.ix_(index, cols)] = block
            else:
                for row, blob in zip(index, blobs):
                    values = np.frombuffer(blob, dtype='<f8')
                    m = min(len(values), width)
                    out[key][row, cols[:m]] = values[:m]
    return {
        'stamp_ns': np.array(stamps, dtype=np.int64),
        'log_time_ns': np.array(log_times, dtype=np.int64),
        'publish_time_ns': np.array(publish_times, dtype=np.int64),
        'sequence': np.array(sequences, dtype=np.int64),
        'names': labels,
        'position': out['position'],
        'velocity': out['velocity'],
        'effort': out['effort'],
        'truncated': reader.truncated,
        'problem': reader.problem,
        'type_name': type_name,
    }


def recover_recording(source: Union[PathLike, BinaryIO], destination: PathLike, *,
                      overwrite: bool = False) -> Dict[str, int]:
    """Copy what a truncated recording holds into a complete file (with summary/footer).

    rosbag2 and rosbags need the footer; this makes a killed recording readable by them.
    Messages keep their bytes, times and order; Metadata records are copied after the new
    file's own ``rfpt_recording`` record (so the original one wins in
    :func:`read_metadata`), plus a ``rfpt_recovery`` record saying what was recovered.
    Channel metadata (QoS, type hash) is copied; schemas are rebuilt from
    :mod:`rfpt_common.msgdefs` for each type.

    Parameters
    ----------
    source : str, os.PathLike or binary file object
        The truncated (or complete) recording.
    destination : str or os.PathLike
        New file.
    overwrite : bool, optional
        Replace an existing ``destination``.

    Returns
    -------
    dict
        Messages copied per topic.

    Raises
    ------
    RecordingError
        If the destination cannot be written.
    """
    reader = RecordingReader(source)
    with McapRecorder(destination, overwrite=overwrite) as rec:
        registered = set()
        for item in reader.messages():
            if item.topic not in registered:
                qos = None
                for channel, _ in reader.channel_info().values():
                    if channel.topic == item.topic:
                        qos = channel.metadata.get('offered_qos_profiles')
                rec.add_channel(item.topic, item.type_name, offered_qos_profiles=qos)
                registered.add(item.topic)
            rec.write_cdr(item.topic, item.log_time_ns, item.publish_time_ns, item.data)
        for name, data in reader.metadata.items():
            if name != ROSBAG2_METADATA_NAME:  # the new file writes its own at close
                rec.add_metadata(name, data)
        counts = rec.stats()
        rec.add_metadata('rfpt_recovery', {
            'source': str(source), 'source_truncated': str(reader.truncated),
            'source_problem': reader.problem, 'source_bytes_read': str(reader.bytes_read),
            'source_lost_ranges': ' '.join(f'{a}-{b}' for a, b in reader.lost_ranges),
            'messages': str(sum(counts.values()))})
    return counts


__all__ = [
    'DEFAULT_CHUNK_SIZE_BYTES', 'DEFAULT_FLUSH_PERIOD_S', 'DEFAULT_QOS_PROFILES_YAML',
    'LEGACY_LOG_TIME_CLOCK', 'LOG_TIME_CLOCK', 'LOG_TIME_CLOCK_ROS', 'RECORDING_LAYOUT_VERSION',
    'RECORDING_METADATA_NAME', 'ROSBAG2_METADATA_NAME', 'rosbag2_serialized_metadata', 'McapRecorder', 'RawMessage', 'RecordingError',
    'RecordingReader', 'TruncatedRecordingWarning', 'qos_profiles_yaml', 'read_bag',
    'recover_recording',
    'read_joint_state_columns', 'read_metadata',
]
