"""Tolerant MCAP stream reader: :class:`RecordingReader`, :func:`read_bag`, :func:`read_metadata`.

Reads a recording in file order without needing its footer (a killed recorder's file reads up to the
last complete chunk; a corrupt chunk costs that chunk only). See ``docs/RECORDING.md``, "Reading".
"""
import io
import os
import struct
import warnings
import zlib
from typing import IO, Any, BinaryIO, Callable, Dict, Iterable, Iterator, List, NamedTuple, Optional, Tuple, Union

from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from rfpt_common import cdr
from rfpt_record.mcap_format import PathLike

try:
    import zstandard as _zstd
except ImportError:  # pragma: no cover - mcap depends on zstandard
    _zstd = None
try:
    import lz4.frame as _lz4
except ImportError:  # pragma: no cover - optional
    _lz4 = None


class TruncatedRecordingWarning(UserWarning):
    """A recording ended without its footer (recorder killed, disk full); read up to there."""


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
