"""Exact, fast CDR encoding and decoding of the testbench's ROS 2 message types (no rclpy).

ROS 2 (Fast DDS) serializes messages as XCDR1 ("classic CDR"), little endian:

* a 4-byte encapsulation header ``00 01 00 00`` (representation ``CDR_LE``, options 0),
* then the payload, where every primitive of size *n* (2, 4 or 8 bytes) starts at an
  offset, counted from the start of the payload (i.e. after the header), that is a
  multiple of *n*; padding bytes are zero;
* a ``string`` is a ``uint32`` length that counts the terminating NUL, the UTF-8 bytes and
  the NUL; a sequence ``T[]`` is a ``uint32`` element count then the elements, and the
  alignment of the first element applies only when there is one (an empty ``float64[]``
  adds no padding);
* the message ends right after its last field: no trailing padding.

``rclpy.serialization.serialize_message`` returns a buffer that is longer than that
(trailing bytes, uninitialised padding that changes from run to run), which ``rosbags``
rejects ("CDR message size mismatch"); the encoders here produce the exact bytes, equal to
the ``mcap_ros2`` encoder's, and accept what the recorder is handed: Python lists/tuples,
``array.array('d')`` (what rclpy message fields hold), numpy arrays, ``bytes`` for ``byte``
fields.

Message arguments are duck-typed: a mapping with the ROS field names, or any object with
those attributes (an rclpy message instance works as is). For the stamped types a mapping
may give ``stamp_ns`` (int, nanoseconds) and ``frame_id`` instead of a nested ``header``.
"""
import array
import struct
import sys
from collections.abc import Mapping
from types import SimpleNamespace
from typing import Any, Callable, Dict, List, NamedTuple, Sequence, Tuple

import numpy as np

CDR_LE_HEADER = b'\x00\x01\x00\x00'
NS_PER_S = 1_000_000_000
_INT32_MIN = -(2 ** 31)
_INT32_MAX = 2 ** 31 - 1

_LITTLE_ENDIAN_HOST = sys.byteorder == 'little'
_U32 = struct.Struct('<I')
_TIME = struct.Struct('<iI')
_pack_u32 = _U32.pack
_unpack_u32 = _U32.unpack_from
_unpack_time = _TIME.unpack_from
_ZEROS = b'\x00' * 8
_F64_STRUCTS: Dict[int, struct.Struct] = {}

JOINT_STATE = 'sensor_msgs/msg/JointState'
CLOCK = 'rosgraph_msgs/msg/Clock'
DIAGNOSTIC_ARRAY = 'diagnostic_msgs/msg/DiagnosticArray'


class CdrError(ValueError):
    """A message cannot be encoded to, or decoded from, CDR."""


# --------------------------------------------------------------------------------------
# field access helpers

_MISSING = object()


def _field(msg: Any, name: str, default: Any = _MISSING) -> Any:
    if type(msg) is dict or isinstance(msg, Mapping):
        value = msg.get(name, default)
    else:
        value = getattr(msg, name, default)
    if value is _MISSING:
        raise CdrError(f'message {type(msg).__name__} has no field {name!r}')
    return value


def split_stamp_ns(stamp_ns: int) -> Tuple[int, int]:
    """Split integer nanoseconds into ROS ``builtin_interfaces/Time`` (sec, nanosec).

    Parameters
    ----------
    stamp_ns : int
        Time in nanoseconds (may be negative).

    Returns
    -------
    (int, int)
        ``sec`` (int32) and ``nanosec`` in [0, 1e9): -1.7 s gives (-2, 300000000).

    Raises
    ------
    CdrError
        If ``sec`` does not fit an int32.
    """
    # sec = floor(t / 1e9), nanosec = t - sec * 1e9 (floor division keeps nanosec >= 0)
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    if not _INT32_MIN <= sec <= _INT32_MAX:
        raise CdrError(f'stamp {stamp_ns} ns is outside the int32 seconds range')
    return sec, nanosec


def _time_of(stamp: Any) -> Tuple[int, int]:
    """(sec, nanosec) from an int of nanoseconds or a Time-like mapping/object."""
    if isinstance(stamp, (int, np.integer)) and not isinstance(stamp, bool):
        return split_stamp_ns(stamp)
    sec = int(_field(stamp, 'sec'))
    nanosec = int(_field(stamp, 'nanosec'))
    if not _INT32_MIN <= sec <= _INT32_MAX or not 0 <= nanosec <= 0xFFFFFFFF:
        raise CdrError(f'stamp sec={sec} nanosec={nanosec} out of int32/uint32 range')
    return sec, nanosec


def _header_of(msg: Any) -> Tuple[int, int, str]:
    """(sec, nanosec, frame_id) of a stamped message (nested header or flat stamp_ns)."""
    header = _field(msg, 'header', None)
    if header is not None:
        sec, nanosec = _time_of(_field(header, 'stamp', 0))
        return sec, nanosec, _field(header, 'frame_id', '')
    sec, nanosec = split_stamp_ns(_field(msg, 'stamp_ns', 0))
    return sec, nanosec, _field(msg, 'frame_id', '')


def _encode_str(value: Any) -> bytes:
    if not isinstance(value, str):
        raise CdrError(f'expected str, got {type(value).__name__}')
    data = value.encode('utf-8')
    if b'\x00' in data:
        raise CdrError(f'string {value!r} contains a NUL character')
    return data


def _f64_bytes(values: Any) -> Tuple[int, bytes]:
    """(count, little-endian float64 bytes) of a 1-D sequence of numbers."""
    if type(values) is np.ndarray:
        if values.ndim != 1:
            raise CdrError(f'expected a 1-D array, got shape {values.shape}')
        try:
            return values.shape[0], np.ascontiguousarray(values, dtype='<f8').tobytes()
        except (TypeError, ValueError) as exc:
            raise CdrError(f'cannot convert array of {values.dtype} to float64: {exc}')
    if (type(values) is array.array and values.typecode == 'd' and _LITTLE_ENDIAN_HOST):
        return len(values), values.tobytes()
    if isinstance(values, np.ndarray):
        return _f64_bytes(np.asarray(values))
    try:
        n = len(values)
    except TypeError:
        raise CdrError(f'expected a sequence of numbers, got {type(values).__name__}')
    packer = _F64_STRUCTS.get(n)
    if packer is None:
        packer = struct.Struct(f'<{n}d')
        if len(_F64_STRUCTS) < 1024:
            _F64_STRUCTS[n] = packer
    try:
        return n, packer.pack(*values)
    except (struct.error, TypeError) as exc:
        raise CdrError(f'cannot encode {values!r} as float64[]: {exc}')


class _PrefixCache:
    """Encoded bytes of constant leading fields, keyed by their values (bounded)."""

    def __init__(self, max_entries: int = 256):
        self._entries: Dict[Any, Tuple[bytes, int]] = {}
        self._max_entries = max_entries

    def get(self, key: Any) -> Any:
        return self._entries.get(key)

    def put(self, key: Any, value: Tuple[bytes, int]) -> None:
        if len(self._entries) >= self._max_entries:
            self._entries.clear()
        self._entries[key] = value


_joint_state_prefixes = _PrefixCache()


def _names_block(frame_id: str, names: Tuple[str, ...]) -> Tuple[bytes, int]:
    """Encode ``frame_id`` then ``string[] name``, starting at payload offset 8."""
    parts = []
    off = 8  # payload offset after the stamp (int32 + uint32)
    fid = _encode_str(frame_id)
    parts.append(_pack_u32(len(fid) + 1))
    parts.append(fid + b'\x00')
    off += 4 + len(fid) + 1
    pad = -off % 4
    parts.append(_ZEROS[:pad])
    parts.append(_pack_u32(len(names)))
    off += pad + 4
    for name in names:
        pad = -off % 4
        data = _encode_str(name)
        parts.append(_ZEROS[:pad])
        parts.append(_pack_u32(len(data) + 1))
        parts.append(data + b'\x00')
        off += pad + 4 + len(data) + 1
    return b''.join(parts), off


def encode_joint_state_fields(sec: int, nanosec: int, frame_id: str, names: Sequence[str],
                              position: Any, velocity: Any, effort: Any) -> bytes:
    """Encode a ``sensor_msgs/msg/JointState`` from its field values to exact CDR.

    Parameters
    ----------
    sec, nanosec : int
        ``header.stamp`` (int32 seconds, uint32 nanoseconds).
    frame_id : str
        ``header.frame_id``.
    names : sequence of str
        ``name``.
    position, velocity, effort : sequence of float, array.array('d') or numpy.ndarray
        1-D float64 arrays (may be empty).

    Returns
    -------
    bytes
        Encapsulation header plus payload, no trailing padding.

    Raises
    ------
    CdrError
        On a non-string name, NUL in a string, non-numeric or non-1-D values, or a stamp
        outside the int32/uint32 range.
    """
    if isinstance(names, str):
        raise CdrError(f'name must be a sequence of str, got the str {names!r}')
    try:
        key = (frame_id, tuple(names))
        cached = _joint_state_prefixes.get(key)
    except TypeError as exc:  # unhashable items: not strings anyway
        raise CdrError(f'name must be a sequence of str: {exc}')
    if cached is None:
        cached = _names_block(frame_id, key[1])
        _joint_state_prefixes.put(key, cached)
    block, off = cached
    try:
        parts = [CDR_LE_HEADER, _TIME.pack(sec, nanosec), block]
    except struct.error as exc:
        raise CdrError(f'stamp sec={sec} nanosec={nanosec}: {exc}')
    for values in (position, velocity, effort):
        n, data = _f64_bytes(values)
        pad = -off % 4
        parts.append(_ZEROS[:pad])
        parts.append(_pack_u32(n))
        off += pad + 4
        if n:
            pad = -off % 8
            parts.append(_ZEROS[:pad])
            parts.append(data)
            off += pad + len(data)
    return b''.join(parts)


def encode_joint_state(msg: Any) -> bytes:
    """Encode a JointState-like mapping or object to exact CDR.

    Parameters
    ----------
    msg : mapping or object
        Fields ``header`` (``stamp`` as ``{sec, nanosec}`` or int ns, ``frame_id``) or flat
        ``stamp_ns`` / ``frame_id``; ``name``, ``position``, ``velocity``, ``effort``
        (missing arrays are empty).

    Returns
    -------
    bytes
        Exact CDR (see :func:`encode_joint_state_fields`).

    Raises
    ------
    CdrError
        If a field has the wrong type or range.
    """
    sec, nanosec, frame_id = _header_of(msg)
    return encode_joint_state_fields(
        sec, nanosec, frame_id, _field(msg, 'name', ()), _field(msg, 'position', ()),
        _field(msg, 'velocity', ()), _field(msg, 'effort', ()))


def encode_clock(msg: Any) -> bytes:
    """Encode a ``rosgraph_msgs/msg/Clock`` to exact CDR.

    Parameters
    ----------
    msg : int, mapping or object
        Nanoseconds, or a message with field ``clock`` (Time-like or int ns); a mapping
        may give ``stamp_ns`` instead.

    Returns
    -------
    bytes
        12 bytes: header, int32 sec, uint32 nanosec.

    Raises
    ------
    CdrError
        If the time is out of range.
    """
    if isinstance(msg, (int, np.integer)) and not isinstance(msg, bool):
        sec, nanosec = split_stamp_ns(msg)
    else:
        clock = _field(msg, 'clock', None)
        if clock is None:
            clock = _field(msg, 'stamp_ns')
        sec, nanosec = _time_of(clock)
    return CDR_LE_HEADER + _TIME.pack(sec, nanosec)


class _Writer:
    """Append-only CDR payload builder with alignment relative to the payload start."""

    __slots__ = ('parts', 'off')

    def __init__(self):
        self.parts: List[bytes] = [CDR_LE_HEADER]
        self.off = 0

    def align(self, size: int) -> None:
        pad = -self.off % size
        if pad:
            self.parts.append(_ZEROS[:pad])
            self.off += pad

    def u8(self, value: int) -> None:
        self.parts.append(bytes((value,)))
        self.off += 1

    def u32(self, value: int) -> None:
        self.align(4)
        self.parts.append(_pack_u32(value))
        self.off += 4

    def time(self, sec: int, nanosec: int) -> None:
        self.align(4)
        self.parts.append(_TIME.pack(sec, nanosec))
        self.off += 8

    def string(self, value: Any) -> None:
        data = _encode_str(value)
        self.u32(len(data) + 1)
        self.parts.append(data + b'\x00')
        self.off += len(data) + 1

    def getvalue(self) -> bytes:
        return b''.join(self.parts)


def _byte_value(value: Any) -> int:
    if isinstance(value, (bytes, bytearray)):
        if len(value) != 1:
            raise CdrError(f'byte field needs exactly one byte, got {value!r}')
        return value[0]
    try:
        number = int(value)
    except (TypeError, ValueError):
        raise CdrError(f'byte field needs an int in [0, 255] or bytes, got {value!r}')
    if not 0 <= number <= 255:
        raise CdrError(f'byte field value {number} outside [0, 255]')
    return number


def _key_value(item: Any) -> Tuple[Any, Any]:
    if isinstance(item, tuple) and len(item) == 2:
        return item
    return _field(item, 'key'), _field(item, 'value')


def encode_diagnostic_array(msg: Any) -> bytes:
    """Encode a ``diagnostic_msgs/msg/DiagnosticArray`` to exact CDR.

    Parameters
    ----------
    msg : mapping or object
        ``header`` (or flat ``stamp_ns``/``frame_id``) and ``status``: a sequence of
        DiagnosticStatus-like items with ``level`` (int 0..255 or a 1-byte ``bytes``, as
        rclpy gives it), ``name``, ``message``, ``hardware_id`` and ``values`` (KeyValue-like
        items with ``key``/``value``, or ``(key, value)`` tuples).

    Returns
    -------
    bytes
        Exact CDR.

    Raises
    ------
    CdrError
        If a field has the wrong type or range.
    """
    sec, nanosec, frame_id = _header_of(msg)
    out = _Writer()
    out.time(sec, nanosec)
    out.string(frame_id)
    statuses = _field(msg, 'status', ())
    out.u32(len(statuses))
    for status in statuses:
        out.u8(_byte_value(_field(status, 'level', 0)))
        out.string(_field(status, 'name', ''))
        out.string(_field(status, 'message', ''))
        out.string(_field(status, 'hardware_id', ''))
        values = _field(status, 'values', ())
        out.u32(len(values))
        for item in values:
            key, value = _key_value(item)
            out.string(key)
            out.string(value)
    return out.getvalue()


# --------------------------------------------------------------------------------------
# decoding

class _Reader:
    """Sequential CDR reader over one message (little-endian payload)."""

    __slots__ = ('data', 'pos')

    def __init__(self, data: bytes):
        if len(data) < 4 or data[1] != 1 or data[0] != 0:
            raise CdrError(f'not little-endian CDR (header {bytes(data[:4]).hex()})')
        self.data = data
        self.pos = 4

    def align(self, size: int) -> None:
        self.pos += -(self.pos - 4) % size

    def u8(self) -> int:
        if self.pos >= len(self.data):
            raise CdrError('CDR data ends inside a byte field')
        value = self.data[self.pos]
        self.pos += 1
        return value

    def u32(self) -> int:
        self.align(4)
        try:
            (value,) = _unpack_u32(self.data, self.pos)
        except struct.error:
            raise CdrError(f'CDR data ends inside a uint32 at {self.pos}')
        self.pos += 4
        return value

    def time(self) -> Tuple[int, int]:
        self.align(4)
        try:
            value = _unpack_time(self.data, self.pos)
        except struct.error:
            raise CdrError(f'CDR data ends inside a Time at {self.pos}')
        self.pos += 8
        return value

    def string(self) -> str:
        n = self.u32()
        end = self.pos + n
        if n == 0 or end > len(self.data):
            raise CdrError(f'bad string length {n} at {self.pos - 4}')
        raw = bytes(self.data[self.pos:end - 1])
        self.pos = end
        try:
            return raw.decode('utf-8')
        except UnicodeDecodeError as exc:
            raise CdrError(f'string is not UTF-8: {exc}')

    def f64_array(self) -> np.ndarray:
        n = self.u32()
        if not n:
            return np.empty(0)
        self.align(8)
        end = self.pos + 8 * n
        if end > len(self.data):
            raise CdrError(f'float64[{n}] runs past the end of the CDR data')
        values = np.frombuffer(self.data, dtype='<f8', count=n, offset=self.pos)
        self.pos = end
        return values.astype(np.float64)


def _time_ns(sec: int, nanosec: int) -> SimpleNamespace:
    return SimpleNamespace(sec=sec, nanosec=nanosec)


def decode_joint_state(data: bytes) -> SimpleNamespace:
    """Decode CDR ``sensor_msgs/msg/JointState``.

    Parameters
    ----------
    data : bytes
        Little-endian CDR (trailing bytes after the last field are ignored, so rmw's
        padded buffers decode too).

    Returns
    -------
    types.SimpleNamespace
        ``header.stamp.sec``, ``header.stamp.nanosec``, ``header.frame_id``, ``name``
        (list of str), ``position``, ``velocity``, ``effort`` (float64 numpy arrays) and the
        convenience ``stamp_ns`` (int).

    Raises
    ------
    CdrError
        If the data is not little-endian CDR or ends early.
    """
    layout = _joint_state_layouts.get(len(data))
    if layout is not None and data[12:layout.names_end] == layout.names_bytes and data[:2] == b'\x00\x01':
        (at_p, n_p, off_p), (at_v, n_v, off_v), (at_e, n_e, off_e) = layout.counts
        if (_unpack_u32(data, at_p)[0] == n_p and _unpack_u32(data, at_v)[0] == n_v
                and _unpack_u32(data, at_e)[0] == n_e):
            sec, nanosec = _unpack_time(data, 4)
            unpack_p, unpack_v, unpack_e = layout.unpackers
            position = np.array(unpack_p(data, off_p), dtype=np.float64)
            velocity = np.array(unpack_v(data, off_v), dtype=np.float64)
            effort = np.array(unpack_e(data, off_e), dtype=np.float64)
            return SimpleNamespace(
                header=SimpleNamespace(stamp=_time_ns(sec, nanosec), frame_id=layout.frame_id),
                name=list(layout.names), position=position, velocity=velocity, effort=effort,
                stamp_ns=sec * NS_PER_S + nanosec)
    reader = _Reader(data)
    sec, nanosec = reader.time()
    frame_id = reader.string()
    names = [reader.string() for _ in range(reader.u32())]
    names_end = reader.pos
    counts = []
    arrays = []
    for _ in range(3):
        reader.align(4)
        at = reader.pos
        arrays.append(reader.f64_array())
        n = len(arrays[-1])
        counts.append((at, n, reader.pos - 8 * n))
    if 0 <= len(data) - reader.pos < 4:   # no trailing bytes but rmw's alignment padding
        # a 1 kHz stream repeats its frame and names: the next message of this length with the same
        # bytes up to the arrays (and the same counts) is read from the offsets alone
        _joint_state_layouts.put(len(data), _JointStateLayout(
            names_end, bytes(data[12:names_end]), frame_id, tuple(names), tuple(counts),
            tuple(struct.Struct(f'<{n}d').unpack_from for _, n, _ in counts)))
    position, velocity, effort = arrays
    return SimpleNamespace(
        header=SimpleNamespace(stamp=_time_ns(sec, nanosec), frame_id=frame_id),
        name=names, position=position, velocity=velocity, effort=effort,
        stamp_ns=sec * NS_PER_S + nanosec)


class _JointStateLayout(NamedTuple):
    """Where a JointState's arrays sit, for messages with the same frame, names and counts."""

    names_end: int          # offset just past the last name
    names_bytes: bytes      # data[12:names_end]: frame_id and names as encoded
    frame_id: str
    names: Tuple[str, ...]
    counts: Tuple[Tuple[int, int, int], ...]  # per array: (offset of its count, count, offset of its data)
    unpackers: Tuple[Callable, ...]            # per array: struct unpack_from of its float64s


_joint_state_layouts = _PrefixCache(64)


def decode_clock(data: bytes) -> SimpleNamespace:
    """Decode CDR ``rosgraph_msgs/msg/Clock``.

    Parameters
    ----------
    data : bytes
        Little-endian CDR.

    Returns
    -------
    types.SimpleNamespace
        ``clock.sec``, ``clock.nanosec`` and ``stamp_ns``.

    Raises
    ------
    CdrError
        If the data is not little-endian CDR or ends early.
    """
    reader = _Reader(data)
    sec, nanosec = reader.time()
    return SimpleNamespace(clock=_time_ns(sec, nanosec), stamp_ns=sec * NS_PER_S + nanosec)


def decode_diagnostic_array(data: bytes) -> SimpleNamespace:
    """Decode CDR ``diagnostic_msgs/msg/DiagnosticArray``.

    Parameters
    ----------
    data : bytes
        Little-endian CDR.

    Returns
    -------
    types.SimpleNamespace
        ``header`` (as in :func:`decode_joint_state`), ``status``: list of namespaces with
        ``level`` (int), ``name``, ``message``, ``hardware_id`` and ``values`` (list of
        namespaces with ``key``, ``value``); plus ``stamp_ns``.

    Raises
    ------
    CdrError
        If the data is not little-endian CDR or ends early.
    """
    reader = _Reader(data)
    sec, nanosec = reader.time()
    frame_id = reader.string()
    statuses = []
    for _ in range(reader.u32()):
        level = reader.u8()
        name = reader.string()
        message = reader.string()
        hardware_id = reader.string()
        values = []
        for _ in range(reader.u32()):
            key = reader.string()
            values.append(SimpleNamespace(key=key, value=reader.string()))
        statuses.append(SimpleNamespace(level=level, name=name, message=message,
                                        hardware_id=hardware_id, values=values))
    return SimpleNamespace(
        header=SimpleNamespace(stamp=_time_ns(sec, nanosec), frame_id=frame_id),
        status=statuses, stamp_ns=sec * NS_PER_S + nanosec)


ENCODERS: Dict[str, Callable[[Any], bytes]] = {
    JOINT_STATE: encode_joint_state,
    CLOCK: encode_clock,
    DIAGNOSTIC_ARRAY: encode_diagnostic_array,
}
"""Hand-written encoders by ``pkg/msg/Type``."""

DECODERS: Dict[str, Callable[[bytes], SimpleNamespace]] = {
    JOINT_STATE: decode_joint_state,
    CLOCK: decode_clock,
    DIAGNOSTIC_ARRAY: decode_diagnostic_array,
}
"""Hand-written decoders by ``pkg/msg/Type``."""
