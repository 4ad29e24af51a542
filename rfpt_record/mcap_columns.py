"""Columnar reader of one JointState topic (:func:`read_joint_state_columns`): the fast path of the report."""
import struct
from typing import Any, BinaryIO, Dict, List, Tuple, Union

import numpy as np

from rfpt_common import cdr
from rfpt_record.mcap_format import PathLike
from rfpt_record.mcap_reader import RecordingReader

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
