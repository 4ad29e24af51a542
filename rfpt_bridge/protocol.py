"""Serial link codec between the host and the Teensy motor controller (docs/PROTOCOL.md).

Pure standard library (no numpy, no rclpy), so the bridge node, the board emulator, the tests and
offline tools share it. The C++ side (``firmware/rfpt_fw_core``) implements the same spec; both
are checked byte for byte against ``test/vectors/frames.json``.

Wire format (PROTOCOL §1-§2): each frame is COBS-encoded and terminated by one 0x00 byte; the
decoded frame is ``ver u8 | type u8 | session u16 | seq u16 | payload | crc32 u32``, little-endian,
10..64 bytes, CRC-32/IEEE (``zlib.crc32``) over everything before the CRC.

Main entry points
-----------------
encode_frame
    Frame dataclass -> wire bytes (COBS + trailing 0x00).
FrameDecoder
    Streaming decoder: ``feed(bytes) -> list of frames``; resynchronises on 0x00, never raises on
    garbage, counts every kind of error.
SequenceTracker
    Session / sequence-number rule of PROTOCOL §5 (duplicates, reordering, old sessions, gaps).
HostSession
    Numbers host frames (seq +1 per frame, wrapping) for one session.
pwm_to_wire
    Float control output -> wire PWM (refuses non-finite values, rounds, saturates).
"""
from __future__ import annotations

import enum
import math
import numbers
import operator
import random
import struct
import sys
import time
import zlib
from dataclasses import dataclass
from typing import ClassVar, Dict, List, Optional, Tuple, Type

__all__ = [
    'PROTOCOL_VERSION', 'HOST_VERSIONS', 'HEADER_SIZE', 'CRC_SIZE', 'MIN_FRAME_SIZE', 'MAX_FRAME_SIZE',
    'MAX_PAYLOAD_SIZE', 'MAX_ENCODED_SIZE', 'MAX_WIRE_SIZE', 'PWM_MAX', 'WATCHDOG_MS',
    'TICK_PERIOD_US', 'FrameType', 'McuState', 'Fault', 'LATCHING_FAULTS', 'TlmFlag',
    'Direction', 'ProtocolError', 'CobsError', 'FrameError', 'crc32', 'cobs_encode',
    'cobs_decode', 'Frame', 'Hello', 'Arm', 'Disarm', 'Cmd', 'Ping', 'Telemetry', 'HelloAck',
    'Pong', 'FRAME_CLASSES', 'encode_raw', 'encode_frame', 'decode_raw', 'decode_encoded',
    'FrameDecoder', 'seq_delta', 'seq_newer', 'SeqVerdict', 'SequenceTracker', 'HostSession',
    'pwm_to_wire',
]

# ---- PROTOCOL §2, §9: layout and limits ---------------------------------------------------------
PROTOCOL_VERSION = 3
#: Versions a host speaks (PROTOCOL §9): 2 differs only by the 26 B TLM without the edge velocity.
HOST_VERSIONS = (3, 2)
_V2_TLM_SIZE = 26
HEADER_SIZE = 6
CRC_SIZE = 4
MIN_FRAME_SIZE = HEADER_SIZE + CRC_SIZE           # 10
MAX_FRAME_SIZE = 64                               # decoded, including the CRC
MAX_PAYLOAD_SIZE = MAX_FRAME_SIZE - MIN_FRAME_SIZE  # 54
MAX_ENCODED_SIZE = MAX_FRAME_SIZE + 1             # COBS adds exactly one byte below 254 B
MAX_WIRE_SIZE = MAX_ENCODED_SIZE + 1              # plus the 0x00 delimiter: 66
PWM_MAX = 255
WATCHDOG_MS = 100
TICK_PERIOD_US = 1000
SEQ_MODULUS = 1 << 16
SEQ_HALF_RANGE = 1 << 15

_HEADER = struct.Struct('<BBHH')
_CRC = struct.Struct('<I')
_DELIM = b'\x00'


class FrameType(enum.IntEnum):
    """Frame types, PROTOCOL §4 (bit 7 set = MCU -> host)."""

    HELLO = 0x01
    ARM = 0x02
    DISARM = 0x03
    CMD = 0x04
    PING = 0x05
    TLM = 0x81
    HELLO_ACK = 0x82
    PONG = 0x83


class McuState(enum.IntEnum):
    """MCU state machine states, PROTOCOL §6."""

    DISARMED = 0
    ARMED = 1
    FAULT = 2


class Fault(enum.IntFlag):
    """Fault bits carried in ``Telemetry.fault_bits``, PROTOCOL §7 (sticky until ARM)."""

    WATCHDOG = 1 << 0
    HOST_LINK_LOST = 1 << 1
    RX_STORM = 1 << 2
    ENCODER_JUMP = 1 << 3
    TX_OVERRUN = 1 << 4
    TICK_OVERRUN = 1 << 5


#: Fault bits whose event latches the FAULT state (the others are informational).
LATCHING_FAULTS = Fault.WATCHDOG | Fault.RX_STORM | Fault.ENCODER_JUMP


class TlmFlag(enum.IntFlag):
    """``Telemetry.flags`` bits, PROTOCOL §4.2."""

    CMD_VALID = 1 << 0
    PWM_CLAMPED = 1 << 1
    EDGE_VELOCITY = 1 << 2


class Direction(enum.Enum):
    """Which frame types a decoder accepts (PROTOCOL §3 step 6)."""

    TO_MCU = 'to_mcu'
    TO_HOST = 'to_host'
    ANY = 'any'


class ProtocolError(ValueError):
    """Base class of the codec's errors (a ``ValueError``)."""


class CobsError(ProtocolError):
    """Malformed COBS data."""


class FrameError(ProtocolError):
    """A frame failed validation; ``kind`` names the PROTOCOL §3 step.

    Parameters
    ----------
    kind : str
        One of ``'oversize'``, ``'cobs'``, ``'short'``, ``'crc'``, ``'version'``, ``'type'``,
        ``'length'``.
    message : str
        Human-readable detail.
    """

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(f'{kind}: {message}')
        self.kind = kind


# ---- PROTOCOL §2.1: CRC --------------------------------------------------------------------------
def crc32(data: bytes, crc: int = 0) -> int:
    """CRC-32/IEEE 802.3 of ``data`` (``zlib.crc32``), PROTOCOL §2.1.

    Parameters
    ----------
    data : bytes-like
        Input bytes.
    crc : int, optional
        Running CRC to continue from (0 to start).

    Returns
    -------
    int
        Unsigned 32-bit CRC; ``crc32(b'123456789') == 0xCBF43926``.
    """
    return zlib.crc32(data, crc) & 0xFFFFFFFF


# ---- PROTOCOL §2: COBS ---------------------------------------------------------------------------
def cobs_encode(data: bytes) -> bytes:
    """COBS-encode ``data`` (no delimiter appended), PROTOCOL §2.

    Parameters
    ----------
    data : bytes-like
        Bytes to encode (any length).

    Returns
    -------
    bytes
        Encoded bytes, free of 0x00, ``len(data) + 1`` long for inputs under 254 bytes.
    """
    out = bytearray()
    segments = bytes(data).split(_DELIM)
    last = len(segments) - 1
    for k, segment in enumerate(segments):
        ends_on_full_block = len(segment) > 0 and len(segment) % 254 == 0
        # each zero-free run becomes blocks of <= 254 data bytes; 0xFF = full block, no zero
        while len(segment) >= 254:
            out.append(0xFF)
            out += segment[:254]
            segment = segment[254:]
        if k == last and ends_on_full_block:
            break  # classic COBS: no empty block after a final full one
        out.append(len(segment) + 1)
        out += segment
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Decode COBS ``data`` (without the delimiter), PROTOCOL §2.

    Parameters
    ----------
    data : bytes-like
        Encoded bytes.

    Returns
    -------
    bytes
        The decoded bytes.

    Raises
    ------
    CobsError
        If ``data`` contains 0x00 or a block runs past the end.
    """
    data = bytes(data)
    n = len(data)
    if _DELIM in data:
        raise CobsError('0x00 inside COBS data')
    # fast path (every frame of this protocol: < 254 B, so no 0xFF block): the decoded bytes are
    # the encoded ones after the first code byte with each later code byte replaced by 0x00; only
    # the code bytes are visited (measured: a 36 B TLM frame decodes in 5.5 µs instead of 24 µs)
    buf = bytearray(data)
    i = 0
    code = buf[0] if n else 0
    while i < n:
        if code == 0xFF:
            break  # a full block: no implied zero, take the general loop below
        j = i + code
        if j > n:
            raise CobsError('COBS block runs past the end')
        if j < n:
            code = buf[j]
            buf[j] = 0  # the implied zero that the code byte at j stands for
        i = j
    else:
        return bytes(buf[1:])
    out = bytearray()
    i = 0
    while i < n:
        code = data[i]
        if code == 0:
            raise CobsError('0x00 inside COBS data')
        i += 1
        j = i + code - 1
        if j > n:
            raise CobsError('COBS block runs past the end')
        block = data[i:j]
        if _DELIM in block:
            raise CobsError('0x00 inside COBS data')
        out += block
        i = j
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


# ---- PROTOCOL §4: value validation ---------------------------------------------------------------
def _as_int(name: str, value: object) -> int:
    """Integer value of ``value`` (int-like only: no bool, no float)."""
    if isinstance(value, bool):
        raise ValueError(f'{name} must be an integer, got bool {value!r}')
    try:
        return operator.index(value)  # int, numpy integers
    except TypeError:
        raise ValueError(
            f'{name} must be an integer, got {type(value).__name__} {value!r}') from None


def _check_range(name: str, value: int, lo: int, hi: int) -> int:
    if not lo <= value <= hi:
        raise ValueError(f'{name}={value} outside [{lo}, {hi}]')
    return value


def _uint(name: str, value: object, bits: int) -> int:
    return _check_range(name, _as_int(name, value), 0, (1 << bits) - 1)


def _sint(name: str, value: object, bits: int) -> int:
    return _check_range(name, _as_int(name, value), -(1 << (bits - 1)), (1 << (bits - 1)) - 1)


def _as_float(name: str, value: object) -> float:
    """Float value of a real number (int, float, numpy scalar, Fraction); no str/bytes/bool."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f'{name} must be a real number, got {type(value).__name__} {value!r}')
    return float(value)


def _wire_pwm(value: object) -> int:
    """Validate a wire PWM (PROTOCOL §4.1, §10): a finite integral value within i16.

    Accepts int-likes and floats with an exact integer value; refuses bool, NaN, +-inf, fractions
    and anything outside [-32768, 32767] with ValueError, so a NaN can never reach the wire.
    """
    if isinstance(value, bool):
        raise ValueError(f'pwm must be an integer, got bool {value!r}')
    try:
        ivalue = operator.index(value)
    except TypeError:
        fvalue = _as_float('pwm', value)
        if not math.isfinite(fvalue):
            raise ValueError(f'pwm must be finite, got {fvalue!r}')
        if not fvalue.is_integer():
            raise ValueError(f'pwm must be integral on the wire, got {fvalue!r} (use pwm_to_wire)')
        ivalue = int(fvalue)
    return _check_range('pwm', ivalue, -32768, 32767)


def _payload_bytes(name: str, value: object) -> bytes:
    if not isinstance(value, (bytes, bytearray, memoryview)):
        raise ValueError(f'{name} must be bytes, got {type(value).__name__}')
    data = bytes(value)
    if len(data) > MAX_PAYLOAD_SIZE:
        raise ValueError(f'{name} is {len(data)} B, at most {MAX_PAYLOAD_SIZE} B fit in a frame')
    return data


# ---- PROTOCOL §4: frame dataclasses --------------------------------------------------------------
#: Field names in payload order per frame class, for the trusted decode path of ``from_payload``.
_FIELD_NAMES: Dict[type, Tuple[str, ...]] = {}


@dataclass(frozen=True)
class Frame:
    """Common header of every frame (PROTOCOL §2); subclasses add the payload fields.

    Parameters
    ----------
    session : int
        u16 session id (0 = no session), PROTOCOL §5.
    seq : int
        u16 sender sequence number, PROTOCOL §5.
    """

    session: int
    seq: int

    TYPE: ClassVar[FrameType]
    _PAYLOAD: ClassVar[Optional[struct.Struct]] = None  # None: variable-length ``data``
    _FIELDS: ClassVar[Tuple[Tuple[str, str, int], ...]] = ()  # (name, 'u'|'i', bits)

    def __post_init__(self) -> None:
        object.__setattr__(self, 'session', _uint('session', self.session, 16))
        object.__setattr__(self, 'seq', _uint('seq', self.seq, 16))
        for name, kind, bits in self._FIELDS:
            check = _uint if kind == 'u' else _sint
            object.__setattr__(self, name, check(name, getattr(self, name), bits))

    def payload(self) -> bytes:
        """Payload bytes of this frame (PROTOCOL §4 layout).

        Returns
        -------
        bytes
            The packed payload.
        """
        if self._PAYLOAD is None:
            return b''
        return self._PAYLOAD.pack(*(getattr(self, name) for name, _, _ in self._FIELDS))

    @classmethod
    def from_payload(cls, session: int, seq: int, payload: bytes) -> 'Frame':
        """Build the frame from header values and its payload bytes.

        Parameters
        ----------
        session, seq : int
            Header values.
        payload : bytes
            Payload of exactly the type's length (PROTOCOL §4).

        Returns
        -------
        Frame
            An instance of ``cls``.

        Raises
        ------
        FrameError
            If the payload length is wrong for the type (kind ``'length'``).
        """
        if cls._PAYLOAD is None:
            if payload:
                raise FrameError(
                    'length', f'{cls.TYPE.name} carries no payload, got {len(payload)} B')
            return cls(session, seq)
        if len(payload) != cls._PAYLOAD.size:
            raise FrameError('length', f'{cls.TYPE.name} payload is {cls._PAYLOAD.size} B, '
                                       f'got {len(payload)} B')
        # Unpacked with the type's own layout (and session/seq with the header's), every value is an
        # int in its field's range by construction, so the validating __post_init__ is skipped on
        # this 1 kHz path (measured: decode_raw of a TLM 12.6 -> 3.0 µs, FrameDecoder.feed 24.9 -> 11.7 µs).
        names = _FIELD_NAMES.get(cls)
        if names is None:
            names = _FIELD_NAMES[cls] = ('session', 'seq') + tuple(name for name, _, _ in cls._FIELDS)
        frame = object.__new__(cls)
        frame.__dict__.update(zip(names, (session, seq) + cls._PAYLOAD.unpack(payload)))
        return frame

    def fields_dict(self) -> Dict[str, object]:
        """Payload field values by name (as in ``test/vectors/frames.json``).

        Returns
        -------
        dict
            ``{field name: value}``, ``data`` as a hex string for PING/PONG.
        """
        return {name: getattr(self, name) for name, _, _ in self._FIELDS}


@dataclass(frozen=True)
class _DataFrame(Frame):
    """Frame with a variable-length opaque payload (PING, PONG)."""

    data: bytes = b''

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, 'data', _payload_bytes('data', self.data))

    def payload(self) -> bytes:
        return self.data

    @classmethod
    def from_payload(cls, session: int, seq: int, payload: bytes) -> 'Frame':
        if len(payload) > MAX_PAYLOAD_SIZE:
            raise FrameError(
                'length', f'{cls.TYPE.name} payload {len(payload)} B > {MAX_PAYLOAD_SIZE} B')
        return cls(session, seq, bytes(payload))

    def fields_dict(self) -> Dict[str, object]:
        return {'data': self.data.hex()}


@dataclass(frozen=True)
class Hello(Frame):
    """HELLO (host -> MCU): start session ``session`` (must be non-zero for the MCU to accept it).

    Parameters
    ----------
    nonce : int
        u32 echoed by the MCU in HELLO_ACK so the host can match the answer.
    """

    nonce: int = 0
    TYPE: ClassVar[FrameType] = FrameType.HELLO
    _PAYLOAD: ClassVar[Optional[struct.Struct]] = struct.Struct('<I')
    _FIELDS: ClassVar[Tuple[Tuple[str, str, int], ...]] = (('nonce', 'u', 32),)


@dataclass(frozen=True)
class Arm(Frame):
    """ARM (host -> MCU): DISARMED/FAULT -> ARMED, clears the fault bits (PROTOCOL §6)."""

    TYPE: ClassVar[FrameType] = FrameType.ARM


@dataclass(frozen=True)
class Disarm(Frame):
    """DISARM = STOP (host -> MCU): ARMED -> DISARMED, PWM 0 at once (PROTOCOL §6)."""

    TYPE: ClassVar[FrameType] = FrameType.DISARM


@dataclass(frozen=True)
class Cmd(Frame):
    """CMD (host -> MCU): PWM command answering one telemetry frame.

    Parameters
    ----------
    pwm : int
        Signed PWM on the wire (i16); the MCU clamps it to +-255. Floats are accepted only when
        finite and integral; NaN, +-inf, bool, fractions or values outside i16 raise ValueError.
        Use :func:`pwm_to_wire` to convert a float control output.
    answers_seq : int
        u16 ``seq`` of the TLM frame this command answers.
    """

    pwm: int = 0
    answers_seq: int = 0
    TYPE: ClassVar[FrameType] = FrameType.CMD
    _PAYLOAD: ClassVar[Optional[struct.Struct]] = struct.Struct('<hH')
    _FIELDS: ClassVar[Tuple[Tuple[str, str, int], ...]] = (
        ('pwm', 'i', 16), ('answers_seq', 'u', 16))

    def __post_init__(self) -> None:
        object.__setattr__(self, 'pwm', _wire_pwm(self.pwm))  # PROTOCOL §10: before any encoding
        super().__post_init__()


@dataclass(frozen=True)
class Ping(_DataFrame):
    """PING (host -> MCU): the MCU echoes ``data`` (0..54 B) in a PONG with the next tick."""

    TYPE: ClassVar[FrameType] = FrameType.PING


@dataclass(frozen=True)
class Telemetry(Frame):
    """TLM (MCU -> host), one per 1 kHz tick; field meanings in PROTOCOL §4.2.

    Parameters
    ----------
    t_us : int
        u32 MCU clock at the tick (encoder sample time), wraps after 71.6 min.
    encoder_counts : int
        i32 quadrature count at ``t_us``.
    pwm_applied : int
        i16 PWM in effect during the interval that ended at this tick.
    last_cmd_seq : int
        u16 seq of the most recent accepted CMD.
    applied_answers_seq : int
        u16 ``answers_seq`` of the CMD behind ``pwm_applied`` (valid with ``TlmFlag.CMD_VALID``).
    state : int
        u8 :class:`McuState` value.
    flags : int
        u8 :class:`TlmFlag` bits.
    fault_bits : int
        u16 :class:`Fault` bits.
    crc_errors, frame_errors, seq_rejects, rx_ok : int
        u16 MCU receive counters since boot, modulo 2**16.
    edge_velocity_mcps : int
        i32 encoder-edge velocity [counts/s × 1000] at ``t_us`` (valid with
        ``TlmFlag.EDGE_VELOCITY``), PROTOCOL §6.1.
    """

    t_us: int = 0
    encoder_counts: int = 0
    pwm_applied: int = 0
    last_cmd_seq: int = 0
    applied_answers_seq: int = 0
    state: int = 0
    flags: int = 0
    fault_bits: int = 0
    crc_errors: int = 0
    frame_errors: int = 0
    seq_rejects: int = 0
    rx_ok: int = 0
    edge_velocity_mcps: int = 0
    TYPE: ClassVar[FrameType] = FrameType.TLM
    _PAYLOAD: ClassVar[Optional[struct.Struct]] = struct.Struct('<IihHHBBHHHHHi')
    _FIELDS: ClassVar[Tuple[Tuple[str, str, int], ...]] = (
        ('t_us', 'u', 32), ('encoder_counts', 'i', 32), ('pwm_applied', 'i', 16),
        ('last_cmd_seq', 'u', 16), ('applied_answers_seq', 'u', 16), ('state', 'u', 8),
        ('flags', 'u', 8), ('fault_bits', 'u', 16), ('crc_errors', 'u', 16),
        ('frame_errors', 'u', 16), ('seq_rejects', 'u', 16), ('rx_ok', 'u', 16),
        ('edge_velocity_mcps', 'i', 32))

    @property
    def edge_velocity_counts_s(self) -> Optional[float]:
        """Encoder-edge velocity [counts/s], or None if the board does not measure it (no
        ``TlmFlag.EDGE_VELOCITY``), PROTOCOL §6.1."""
        if not self.flags & TlmFlag.EDGE_VELOCITY:
            return None
        return self.edge_velocity_mcps / 1000.0

    @property
    def mcu_state(self) -> Optional[McuState]:
        """The :class:`McuState`, or None for a value this version does not define."""
        try:
            return McuState(self.state)
        except ValueError:
            return None

    @property
    def faults(self) -> Fault:
        """``fault_bits`` as :class:`Fault` flags (unknown bits kept)."""
        return Fault(self.fault_bits)


@dataclass(frozen=True)
class HelloAck(Frame):
    """HELLO_ACK (MCU -> host): the session in the header is now the MCU's session.

    Parameters
    ----------
    nonce : int
        u32 echo of the HELLO nonce.
    fw_version : int
        u16 firmware release, major * 256 + minor.
    watchdog_ms : int
        u16 command watchdog of this firmware.
    tick_period_us : int
        u16 control tick period.
    pwm_max : int
        u16 PWM clamp of this firmware.
    """

    nonce: int = 0
    fw_version: int = 0
    watchdog_ms: int = 0
    tick_period_us: int = 0
    pwm_max: int = 0
    TYPE: ClassVar[FrameType] = FrameType.HELLO_ACK
    _PAYLOAD: ClassVar[Optional[struct.Struct]] = struct.Struct('<IHHHH')
    _FIELDS: ClassVar[Tuple[Tuple[str, str, int], ...]] = (
        ('nonce', 'u', 32), ('fw_version', 'u', 16), ('watchdog_ms', 'u', 16),
        ('tick_period_us', 'u', 16), ('pwm_max', 'u', 16))


@dataclass(frozen=True)
class Pong(_DataFrame):
    """PONG (MCU -> host): echo of a PING's ``data``."""

    TYPE: ClassVar[FrameType] = FrameType.PONG


#: Frame class by type id.
FRAME_CLASSES: Dict[int, Type[Frame]] = {
    cls.TYPE: cls for cls in (Hello, Arm, Disarm, Cmd, Ping, Telemetry, HelloAck, Pong)}

_TYPES_BY_DIRECTION = {
    Direction.TO_MCU: frozenset(t for t in FRAME_CLASSES if t < 0x80),
    Direction.TO_HOST: frozenset(t for t in FRAME_CLASSES if t >= 0x80),
    Direction.ANY: frozenset(FRAME_CLASSES),
}


# ---- PROTOCOL §2: build --------------------------------------------------------------------------
def encode_raw(frame: Frame, version: int = PROTOCOL_VERSION) -> bytes:
    """Decoded frame bytes: header, payload and CRC (PROTOCOL §2).

    Parameters
    ----------
    frame : Frame
        A frame dataclass instance (validated at construction).
    version : int, optional
        ``ver`` byte; a host talking to a version-2 board sends its (unchanged) host frames with 2
        (PROTOCOL §9). Only MCU→host TLM frames differ between 2 and 3.

    Returns
    -------
    bytes
        10..64 bytes.

    Raises
    ------
    ValueError
        If ``frame`` is not a frame instance.
    """
    if not isinstance(frame, Frame) or type(frame) not in FRAME_CLASSES.values():
        raise ValueError(f'not a protocol frame: {frame!r}')
    if version not in HOST_VERSIONS or (version != PROTOCOL_VERSION and frame.TYPE == FrameType.TLM):
        raise ValueError(f'cannot encode {type(frame).__name__} as version {version!r}')
    body = _HEADER.pack(version, frame.TYPE, frame.session, frame.seq) + frame.payload()
    return body + _CRC.pack(crc32(body))


def encode_frame(frame: Frame, version: int = PROTOCOL_VERSION) -> bytes:
    """Wire bytes of ``frame``: COBS of :func:`encode_raw` plus the 0x00 delimiter (PROTOCOL §1).

    Parameters
    ----------
    frame : Frame
        A frame dataclass instance.
    version : int, optional
        ``ver`` byte (:func:`encode_raw`).

    Returns
    -------
    bytes
        At most ``MAX_WIRE_SIZE`` (66) bytes, ending in the only 0x00.

    Raises
    ------
    ValueError
        If ``frame`` is not a frame instance.
    """
    return cobs_encode(encode_raw(frame, version)) + _DELIM


# ---- PROTOCOL §3: parse --------------------------------------------------------------------------
def decode_raw(raw: bytes, direction: Direction = Direction.ANY,
               versions: Tuple[int, ...] = (PROTOCOL_VERSION,)) -> Frame:
    """Validate and decode a decoded frame (PROTOCOL §3 steps 3-7).

    Parameters
    ----------
    raw : bytes-like
        Header, payload and CRC.
    direction : Direction, optional
        Which types to accept (default: all).
    versions : tuple of int, optional
        Accepted ``ver`` values (default: this version only; a host may add 2, PROTOCOL §9). A
        version-2 TLM (26 B) decodes with ``edge_velocity_mcps`` 0 and no ``EDGE_VELOCITY`` flag.

    Returns
    -------
    Frame
        The frame dataclass.

    Raises
    ------
    FrameError
        With ``kind`` ``'short'``, ``'oversize'``, ``'crc'``, ``'version'``, ``'type'`` or
        ``'length'``.
    """
    raw = bytes(raw)
    n = len(raw)
    if n < MIN_FRAME_SIZE:
        raise FrameError('short', f'{n} B < {MIN_FRAME_SIZE} B')
    if n > MAX_FRAME_SIZE:
        raise FrameError('oversize', f'{n} B > {MAX_FRAME_SIZE} B')
    body = raw[:-CRC_SIZE]
    (crc_rx,) = _CRC.unpack_from(raw, n - CRC_SIZE)
    if crc32(body) != crc_rx:
        raise FrameError('crc', 'CRC mismatch')
    ver, ftype, session, seq = _HEADER.unpack_from(raw)
    if ver not in versions or ver not in HOST_VERSIONS:
        raise FrameError('version', f'version {ver} not in {versions}')
    if ftype not in _TYPES_BY_DIRECTION[direction]:
        raise FrameError('type', f'type 0x{ftype:02x} not accepted ({direction.value})')
    payload = body[HEADER_SIZE:]
    if ver == 2 and ftype == FrameType.TLM:
        if len(payload) != _V2_TLM_SIZE:
            raise FrameError('length', f'version 2 TLM payload {len(payload)} B != {_V2_TLM_SIZE} B')
        # version 2 has no edge velocity: 0, flag bit 2 cleared (reserved there)
        flags = payload[15] & ~int(TlmFlag.EDGE_VELOCITY) & 0xFF
        payload = payload[:15] + bytes([flags]) + payload[16:] + bytes(4)
    return FRAME_CLASSES[ftype].from_payload(session, seq, payload)


def decode_encoded(encoded: bytes, direction: Direction = Direction.ANY,
                   versions: Tuple[int, ...] = (PROTOCOL_VERSION,)) -> Frame:
    """Validate and decode one COBS-encoded frame without its delimiter (PROTOCOL §3).

    Parameters
    ----------
    encoded : bytes-like
        COBS bytes of one frame.
    direction : Direction, optional
        Which types to accept.
    versions : tuple of int, optional
        Accepted ``ver`` values (:func:`decode_raw`).

    Returns
    -------
    Frame
        The frame dataclass.

    Raises
    ------
    FrameError
        On any §3 failure (``kind`` says which).
    """
    if len(encoded) > MAX_ENCODED_SIZE:
        raise FrameError('oversize', f'{len(encoded)} encoded B > {MAX_ENCODED_SIZE} B')
    try:
        raw = cobs_decode(encoded)
    except CobsError as exc:
        raise FrameError('cobs', str(exc)) from None
    return decode_raw(raw, direction, versions)


class FrameDecoder:
    """Streaming receiver: split at 0x00, validate, count (PROTOCOL §1, §3, §8).

    ``feed`` accepts arbitrary chunks (a frame may span calls) and returns the frames completed by
    that chunk. Garbage never raises: it is dropped and counted, and decoding resumes after the
    next 0x00. Session/sequence rules are separate (:class:`SequenceTracker`).

    Parameters
    ----------
    direction : Direction, optional
        Frame types to accept; ``Direction.TO_HOST`` on the host, ``TO_MCU`` in an emulator.
    versions : tuple of int, optional
        Accepted ``ver`` values; ``HOST_VERSIONS`` on a host that also talks to version-2 boards.

    Attributes
    ----------
    frames_ok : int
        Frames returned so far.
    bytes_in : int
        Bytes fed so far.
    crc_errors, cobs_errors, oversize_errors, short_errors, version_errors, type_errors, \
length_errors : int
        Dropped frames by PROTOCOL §3 step.
    """

    _KINDS = ('crc', 'cobs', 'oversize', 'short', 'version', 'type', 'length')

    def __init__(self, direction: Direction = Direction.ANY,
                 versions: Tuple[int, ...] = (PROTOCOL_VERSION,)) -> None:
        if not isinstance(direction, Direction):
            raise ValueError(f'direction must be a Direction, got {direction!r}')
        if not versions or any(v not in HOST_VERSIONS for v in versions):
            raise ValueError(f'versions must be a non-empty subset of {HOST_VERSIONS}, got {versions!r}')
        self.direction = direction
        self.versions = tuple(versions)
        self.reset()

    def reset(self) -> None:
        """Forget buffered bytes and zero all counters."""
        self._buf = bytearray()
        self._overflow = False
        self.frames_ok = 0
        self.bytes_in = 0
        for kind in self._KINDS:
            setattr(self, f'{kind}_errors', 0)

    @property
    def frame_errors(self) -> int:
        """All non-CRC drops (oversize + cobs + short + version + type + length), PROTOCOL §8."""
        return (self.oversize_errors + self.cobs_errors + self.short_errors + self.version_errors
                + self.type_errors + self.length_errors)

    def stats(self) -> Dict[str, int]:
        """Counters as a dict (for diagnostics).

        Returns
        -------
        dict
            ``frames_ok``, ``bytes_in``, ``frame_errors`` and each ``<kind>_errors``.
        """
        out = {'frames_ok': self.frames_ok, 'bytes_in': self.bytes_in,
               'frame_errors': self.frame_errors}
        out.update({f'{k}_errors': getattr(self, f'{k}_errors') for k in self._KINDS})
        return out

    def _append(self, data: bytes) -> None:
        if self._overflow:
            return
        if len(self._buf) + len(data) > MAX_ENCODED_SIZE:
            self._overflow = True  # discard until the next delimiter (PROTOCOL §2)
            self._buf.clear()
        else:
            self._buf += data

    def _handle(self, encoded: bytes, out: List[Frame]) -> None:
        if not encoded:
            return  # empty frame: filler (PROTOCOL §1)
        try:
            frame = decode_encoded(encoded, self.direction, self.versions)
        except FrameError as exc:
            attr = f'{exc.kind}_errors'
            setattr(self, attr, getattr(self, attr) + 1)
            return
        self.frames_ok += 1
        out.append(frame)

    def feed(self, data: bytes) -> List[Frame]:
        """Consume a chunk of the byte stream.

        Parameters
        ----------
        data : bytes-like
            Any number of received bytes.

        Returns
        -------
        list of Frame
            Frames completed by this chunk, in order.
        """
        data = bytes(data)
        self.bytes_in += len(data)
        out: List[Frame] = []
        if _DELIM not in data:
            self._append(data)
            return out
        parts = data.split(_DELIM)
        first = parts[0]
        if self._overflow or len(self._buf) + len(first) > MAX_ENCODED_SIZE:
            self.oversize_errors += 1
        else:
            self._handle(bytes(self._buf) + first, out)
        self._buf.clear()
        self._overflow = False
        for chunk in parts[1:-1]:
            if len(chunk) > MAX_ENCODED_SIZE:
                self.oversize_errors += 1
            else:
                self._handle(chunk, out)
        self._append(parts[-1])
        return out


# ---- PROTOCOL §5: sessions and sequence numbers --------------------------------------------------
def seq_delta(seq: int, last: int) -> int:
    """``(seq - last) mod 2**16`` (PROTOCOL §5).

    Parameters
    ----------
    seq, last : int
        u16 sequence numbers.

    Returns
    -------
    int
        0..65535.
    """
    return (seq - last) % SEQ_MODULUS


def seq_newer(seq: int, last: int) -> bool:
    """True if ``seq`` is newer than ``last``: ``1 <= seq_delta <= 32767`` (PROTOCOL §5).

    Parameters
    ----------
    seq, last : int
        u16 sequence numbers.

    Returns
    -------
    bool
        Whether a receiver accepts ``seq`` after ``last``.
    """
    return 0 < seq_delta(seq, last) < SEQ_HALF_RANGE


class SeqVerdict(enum.Enum):
    """Outcome of :meth:`SequenceTracker.check`."""

    ACCEPTED = 'accepted'
    DUPLICATE = 'duplicate'
    OLD = 'old'
    WRONG_SESSION = 'wrong_session'
    NO_SESSION = 'no_session'


class SequenceTracker:
    """Receiver side of the PROTOCOL §5 session and sequence rule.

    Accepts a frame only if it belongs to the current session and its seq is newer than the last
    accepted one (serial-number arithmetic, so 65535 -> 0 is +1). Duplicates, reordered/old
    frames and frames of another session are rejected; gaps are accepted and counted as lost.

    Parameters
    ----------
    session : int or None, optional
        Current session; None rejects everything until :meth:`reset` sets one.
    last_seq : int or None, optional
        Baseline seq (e.g. the HELLO_ACK's); None accepts any first seq as the baseline.

    Attributes
    ----------
    accepted, duplicates, old, wrong_session, no_session : int
        Verdict counts.
    lost : int
        Frames missing between accepted ones (sum of gaps).
    """

    def __init__(self, session: Optional[int] = None, last_seq: Optional[int] = None) -> None:
        self.reset(session, last_seq)
        self.accepted = self.duplicates = self.old = self.wrong_session = self.no_session = 0
        self.lost = 0

    def reset(self, session: Optional[int] = None, last_seq: Optional[int] = None) -> None:
        """Start tracking ``session`` (counters are kept).

        Parameters
        ----------
        session : int or None
            New current session (u16) or None for none.
        last_seq : int or None
            Baseline seq, or None to take the first frame's.

        Raises
        ------
        ValueError
            If a value is not a u16.
        """
        self.session = None if session is None else _uint('session', session, 16)
        self.last_seq = None if last_seq is None else _uint('last_seq', last_seq, 16)

    @property
    def rejected(self) -> int:
        """All rejected frames."""
        return self.duplicates + self.old + self.wrong_session + self.no_session

    def check(self, session: int, seq: int) -> SeqVerdict:
        """Apply the rule to one frame's header and update the state if accepted.

        Parameters
        ----------
        session, seq : int
            Header values of a frame that passed PROTOCOL §3.

        Returns
        -------
        SeqVerdict
            ``ACCEPTED`` or the reason for rejection.
        """
        if self.session is None:
            self.no_session += 1
            return SeqVerdict.NO_SESSION
        if session != self.session:
            self.wrong_session += 1
            return SeqVerdict.WRONG_SESSION
        if self.last_seq is not None:
            d = seq_delta(seq, self.last_seq)
            if d == 0:
                self.duplicates += 1
                return SeqVerdict.DUPLICATE
            if d >= SEQ_HALF_RANGE:
                self.old += 1
                return SeqVerdict.OLD
            self.lost += d - 1
        self.last_seq = seq
        self.accepted += 1
        return SeqVerdict.ACCEPTED

    def accept(self, frame: Frame) -> bool:
        """:meth:`check` a frame; True if it is to be used.

        Parameters
        ----------
        frame : Frame
            A decoded frame.

        Returns
        -------
        bool
            Whether the frame was accepted.
        """
        return self.check(frame.session, frame.seq) is SeqVerdict.ACCEPTED


class HostSession:
    """Numbers the host's frames of one session (PROTOCOL §5: +1 per frame, wrapping).

    Parameters
    ----------
    session : int
        Non-zero u16 session id, fresh per connection.
    first_seq : int, optional
        Seq of the first frame (the HELLO).
    version : int, optional
        ``ver`` of the frames sent (one of ``HOST_VERSIONS``; 2 for a version-2 board, §9).

    Raises
    ------
    ValueError
        If ``session`` is 0 or not a u16, or ``version`` is not one a host speaks.
    """

    def __init__(self, session: int, first_seq: int = 0, version: int = PROTOCOL_VERSION) -> None:
        self.session = _uint('session', session, 16)
        if self.session == 0:
            raise ValueError('session 0 means "no session" (PROTOCOL §5)')
        self.next_seq = _uint('first_seq', first_seq, 16)
        if version not in HOST_VERSIONS:
            raise ValueError(f'version must be one of {HOST_VERSIONS}, got {version!r}')
        self.version = version

    def _take(self) -> int:
        seq = self.next_seq
        self.next_seq = (seq + 1) % SEQ_MODULUS
        return seq

    def hello(self, nonce: int) -> bytes:
        """Wire bytes of a HELLO, preceded by a 0x00 that flushes receiver garbage (§10)."""
        return _DELIM + encode_frame(Hello(self.session, self._take(), nonce), self.version)

    def arm(self) -> bytes:
        """Wire bytes of an ARM."""
        return encode_frame(Arm(self.session, self._take()), self.version)

    def disarm(self) -> bytes:
        """Wire bytes of a DISARM (STOP)."""
        return encode_frame(Disarm(self.session, self._take()), self.version)

    def cmd(self, pwm: int, answers_seq: int) -> bytes:
        """Wire bytes of a CMD; ``pwm`` is validated as in :class:`Cmd` before the seq is used.

        Raises
        ------
        ValueError
            For a non-finite, non-integral or out-of-i16 ``pwm`` (the seq is not consumed).
        """
        frame = Cmd(self.session, self.next_seq, pwm, answers_seq)
        self._take()
        return encode_frame(frame, self.version)

    def ping(self, data: bytes = b'') -> bytes:
        """Wire bytes of a PING carrying ``data`` (<= 54 B)."""
        frame = Ping(self.session, self.next_seq, data)
        self._take()
        return encode_frame(frame, self.version)


def pwm_to_wire(value: float, pwm_max: int = PWM_MAX) -> int:
    """Convert a float control output to a wire PWM (PROTOCOL §10).

    Rounds half away from zero, then saturates to ``[-pwm_max, pwm_max]``.

    Parameters
    ----------
    value : float
        Controller output in PWM units.
    pwm_max : int, optional
        Saturation limit (default 255, the MCU clamp).

    Returns
    -------
    int
        Integer PWM in ``[-pwm_max, pwm_max]``.

    Raises
    ------
    ValueError
        If ``value`` is NaN, +-inf, bool or not a number, or ``pwm_max`` is not in 0..32767.
    """
    limit = _check_range('pwm_max', _as_int('pwm_max', pwm_max), 0, 32767)
    x = _as_float('pwm', value)
    if not math.isfinite(x):
        raise ValueError(f'pwm must be finite, got {x!r}')
    # saturate first so huge finite values never overflow the rounding
    x = max(-float(limit), min(float(limit), x))
    return int(math.copysign(math.floor(abs(x) + 0.5), x))


# ---- throughput benchmark (python -m rfpt_bridge.protocol bench N) ------------------------------
def _random_frame(rng: random.Random) -> Frame:
    kind = rng.randrange(8)
    s, q = rng.randrange(1, 1 << 16), rng.randrange(1 << 16)
    if kind == 0:
        return Hello(s, q, rng.randrange(1 << 32))
    if kind == 1:
        return Arm(s, q)
    if kind == 2:
        return Disarm(s, q)
    if kind == 3:
        return Cmd(s, q, rng.randrange(-32768, 32768), rng.randrange(1 << 16))
    if kind == 4:
        return Ping(s, q, rng.randbytes(rng.randrange(MAX_PAYLOAD_SIZE + 1)))
    if kind == 5:
        return Telemetry(s, q, rng.randrange(1 << 32), rng.randrange(-(1 << 31), 1 << 31),
                         rng.randrange(-255, 256), rng.randrange(1 << 16), rng.randrange(1 << 16),
                         rng.randrange(3), rng.randrange(4), rng.randrange(64),
                         *(rng.randrange(1 << 16) for _ in range(4)))
    if kind == 6:
        return HelloAck(s, q, rng.randrange(1 << 32), 0x0100, 100, 1000, 255)
    return Pong(s, q, rng.randbytes(rng.randrange(MAX_PAYLOAD_SIZE + 1)))


def bench_decoder(n_frames: int = 100000, seed: int = 1) -> Dict[str, float]:
    """Feed ``n_frames`` seeded frames, half of them mutated, through a :class:`FrameDecoder`.

    Parameters
    ----------
    n_frames : int
        Frames to generate.
    seed : int
        RNG seed.

    Returns
    -------
    dict
        ``frames``, ``seconds``, ``frames_per_s``, ``accepted``, ``rejected``.
    """
    rng = random.Random(seed)
    pool = [encode_frame(_random_frame(rng)) for _ in range(512)]
    stream = bytearray()
    for i in range(n_frames):
        wire = bytearray(pool[i % len(pool)])
        if i & 1:
            pos = rng.randrange(len(wire) - 1)
            wire[pos] ^= 1 << rng.randrange(8)
        stream += wire
    dec = FrameDecoder()
    chunk = 4096
    t0 = time.perf_counter()
    for i in range(0, len(stream), chunk):
        dec.feed(stream[i:i + chunk])
    dt = time.perf_counter() - t0
    rejected = dec.crc_errors + dec.frame_errors
    return {'frames': float(n_frames), 'seconds': dt, 'frames_per_s': n_frames / dt,
            'accepted': float(dec.frames_ok), 'rejected': float(rejected)}


def main(argv: Optional[List[str]] = None) -> int:
    """``python -m rfpt_bridge.protocol bench [N]``: print decoder throughput."""
    args = sys.argv[1:] if argv is None else argv
    usage = 'usage: rfpt-protocol-bench bench [N_FRAMES]   (decoder throughput on N_FRAMES frames, default 100000)'
    if args and args[0] in ('-h', '--help'):
        print(usage)
        return 0
    if not args or args[0] != 'bench':
        print(usage, file=sys.stderr)
        return 2
    n = int(args[1]) if len(args) > 1 else 100000
    r = bench_decoder(n)
    print(f"{int(r['frames'])} frames in {r['seconds']:.3f} s: {r['frames_per_s']:.0f} frames/s "
          f"(accepted {int(r['accepted'])}, rejected {int(r['rejected'])})")
    return 0


if __name__ == '__main__':
    sys.exit(main())
