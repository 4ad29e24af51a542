"""The testbench's MCAP recording layout: names, clocks, QoS and rosbag2 metadata texts.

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
import importlib.metadata
import operator
import os
from typing import Dict, Iterable, Tuple, Union

from rfpt_common import msgdefs

PathLike = Union[str, 'os.PathLike[str]']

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


def package_versions(distributions: Iterable[Tuple[str, str]], suffix: str = '') -> Dict[str, str]:
    """Installed versions for the metadata records: ``{key + suffix: version}``.

    Parameters
    ----------
    distributions : iterable of (str, str)
        ``(key, distribution name)`` pairs, e.g. ``('mcap_ros2', 'mcap-ros2-support')``.
    suffix : str, optional
        Appended to each key (``'_version'`` in the ``rfpt_recording`` record).

    Returns
    -------
    dict
        The version of each distribution, ``'unknown'`` for one that is not installed.
    """
    out = {}
    for key, distribution in distributions:
        try:
            out[key + suffix] = importlib.metadata.version(distribution)
        except importlib.metadata.PackageNotFoundError:
            out[key + suffix] = 'unknown'
    return out
