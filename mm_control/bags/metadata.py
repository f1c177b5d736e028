"""A rosbag2 bag's ``metadata.yaml`` (version 9), written from what the bag writer wrote.

``BagWriter`` (``mm_control.bags.writer``) writes the ``.mcap`` through the ``mcap`` library's
writer and keeps, as it writes, what rosbag2 keeps: per topic its type, serialization format,
offered QoS profiles, RIHS01 type hash and message count, and the first and last log time of
the whole bag. ``bag_metadata`` turns that into the ``rosbag2_bagfile_information`` mapping
that ``ros2 bag info``, rosbags' ``Reader`` / ``AnyReader`` and the analysis read:

    starting_time.nanoseconds_since_epoch = min log time   (0 for a bag without messages)
    duration.nanoseconds                  = max log time - min log time
    message_count                         = sum of the topics' counts

the same in the one ``files`` entry (a bag is one ``.mcap``, never split). A lockstep bag's
log times are plant time from 0, so its ``starting_time`` is 0 and its ``duration`` the run's
length; a wall-clock bag's are epoch nanoseconds. The same text, without the outer key, goes
into the ``.mcap`` as its ``rosbag2`` metadata record (``serialized_metadata``), as rosbag2's
MCAP storage does.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from io import StringIO
from pathlib import Path
from typing import Any

from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import dump_qos_v9
from ruamel.yaml import YAML

BAG_VERSION = 9
STORAGE_IDENTIFIER = "mcap"
ROS_DISTRO = "kilted"  # the type definitions and hashes in the bag are Kilted's


@dataclass(frozen=True)
class TopicRecord:
    """One topic of a bag as its writer knows it (``count``: messages written)."""

    name: str
    msgtype: str
    serialization_format: str
    offered_qos_profiles: tuple[Qos, ...]
    type_description_hash: str  # RIHS01
    count: int


def bag_metadata(
    file_name: str,
    topics: Sequence[TopicRecord],
    first_log_time_ns: int | None,
    last_log_time_ns: int | None,
) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of a one-file bag (module docstring).

    ``first_log_time_ns`` / ``last_log_time_ns``: the smallest and largest log time written
    (None for both: no message written).
    """
    count = sum(t.count for t in topics)
    if (first_log_time_ns is None) != (last_log_time_ns is None):
        raise ValueError("first and last log time: give both or neither")
    if first_log_time_ns is None or last_log_time_ns is None:
        if count:
            raise ValueError(f"{count} messages written but no log time given")
        start, duration = 0, 0
    else:
        if last_log_time_ns < first_log_time_ns:
            raise ValueError(
                f"last log time {last_log_time_ns} ns is before the first {first_log_time_ns} ns"
            )
        start, duration = int(first_log_time_ns), int(last_log_time_ns - first_log_time_ns)
    return {
        "version": BAG_VERSION,
        "storage_identifier": STORAGE_IDENTIFIER,
        "relative_file_paths": [file_name],
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.msgtype,
                    "serialization_format": t.serialization_format,
                    "offered_qos_profiles": dump_qos_v9(list(t.offered_qos_profiles)),
                    "type_description_hash": t.type_description_hash,
                },
                "message_count": t.count,
            }
            for t in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "files": [
            {
                "path": file_name,
                "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": duration},
                "message_count": count,
            }
        ],
        "custom_data": None,
        "ros_distro": ROS_DISTRO,
    }


def dump_yaml(data: Any) -> str:
    """YAML block style, as rosbag2 and rosbags write ``metadata.yaml``."""
    stream = StringIO()
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    yaml.dump(data, stream)
    return stream.getvalue()


def write_metadata_yaml(bag_dir: Path, information: dict[str, Any]) -> Path:
    """``bag_dir/metadata.yaml`` with ``information`` under ``rosbag2_bagfile_information``,
    replaced in one step (a reader never sees half a file)."""
    path = bag_dir / "metadata.yaml"
    tmp = path.with_suffix(".yaml.tmp")
    tmp.write_text(dump_yaml({"rosbag2_bagfile_information": information}), "utf8")
    tmp.replace(path)
    return path
