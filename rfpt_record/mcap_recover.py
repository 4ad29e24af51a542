"""Recovery of a truncated recording into a complete file (:func:`recover_recording`)."""
from typing import BinaryIO, Dict, Union

from rfpt_record.mcap_format import ROSBAG2_METADATA_NAME, PathLike
from rfpt_record.mcap_reader import RecordingReader
from rfpt_record.mcap_writer import McapRecorder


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
