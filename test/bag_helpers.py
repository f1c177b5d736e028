"""``check_bag_metadata``: a bag's metadata.yaml against what is in it, read by two readers.

Independent of the project's writer: the content is read with the ``mcap`` library (every
message record, the summary's statistics, each channel's offered QoS profiles, the embedded
``rosbag2`` metadata record) and with rosbags (``rosbag2.Reader`` from metadata.yaml and
``highlevel.AnyReader``), and every number metadata.yaml states is compared with it.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos

INT64_MAX = 2**63 - 1


@dataclass(frozen=True)
class BagContent:
    """What the bag holds, as read (log times in ns)."""

    counts: dict[str, int]  # messages per topic (every channel, empty ones with 0)
    first_ns: int | None
    last_ns: int | None
    information: dict  # metadata.yaml's rosbag2_bagfile_information

    @property
    def total(self) -> int:
        return sum(self.counts.values())


def _metadata(bag: Path) -> dict:
    text = (bag / "metadata.yaml").read_text()
    return yaml.safe_load(text)["rosbag2_bagfile_information"]


def _read_mcap(path: Path) -> tuple[Counter, list[int], dict[str, list], dict[str, str], object]:
    """Per-topic counts and every log time from the message records; each channel's QoS
    (as dicts), each topic's schema name; the summary."""
    counts: Counter = Counter()
    times: list[int] = []
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None, f"{path}: no summary"
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            counts[channel.topic] += 1
            times.append(message.log_time)
        qos = {}
        types = {}
        for channel in summary.channels.values():
            qos[channel.topic] = dump_qos_v9(
                parse_qos(channel.metadata.get("offered_qos_profiles", "[]"))
            )
            types[channel.topic] = summary.schemas[channel.schema_id].name
            counts.setdefault(channel.topic, 0)
        embedded = [
            r for r in reader.iter_metadata() if r.name == "rosbag2"
        ]  # (rosbag2's own copy of metadata.yaml)
    return counts, times, qos, types, (summary, embedded)


def check_bag_metadata(bag: str | Path) -> BagContent:
    """Assert that ``bag``'s metadata.yaml states its content (start, duration, message counts
    per topic and in total, topics, types, QoS; the file entry the same), as the mcap and the
    rosbags readers read it; return the content."""
    bag = Path(bag)
    info = _metadata(bag)
    assert info["version"] == 9 and info["storage_identifier"] == "mcap", info
    (name,) = info["relative_file_paths"]  # (one file: the project never splits a bag)
    mcap_path = bag / name
    assert mcap_path.is_file(), f"{bag}: metadata.yaml names {name}, not in the bag"
    counts, times, qos, types, (summary, embedded) = _read_mcap(mcap_path)
    first = min(times) if times else None
    last = max(times) if times else None

    # the bag's own numbers
    start = info["starting_time"]["nanoseconds_since_epoch"]
    duration = info["duration"]["nanoseconds"]
    assert start != INT64_MAX, f"{bag}: starting_time is the 'no message yet' sentinel"
    assert start == (first if first is not None else 0), (bag, start, first)
    assert duration == (last - first if times else 0), (bag, duration, first, last)
    assert info["message_count"] == len(times), (bag, info["message_count"], len(times))
    per_topic = {
        t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]
    }
    assert per_topic == dict(counts), f"{bag}: per-topic counts {per_topic} != {dict(counts)}"
    for entry in info["topics_with_message_count"]:
        meta = entry["topic_metadata"]
        assert meta["type"] == types[meta["name"]], meta
        assert meta["offered_qos_profiles"] == qos[meta["name"]], meta["name"]
        assert meta["serialization_format"] == "cdr", meta
        assert meta["type_description_hash"].startswith("RIHS01_"), meta
    (file_entry,) = info["files"]
    assert file_entry == {
        "path": name,
        "starting_time": {"nanoseconds_since_epoch": start},
        "duration": {"nanoseconds": duration},
        "message_count": len(times),
    }, file_entry

    # the MCAP summary and its embedded rosbag2 metadata agree
    stats = summary.statistics
    assert stats.message_count == len(times)
    if times:
        assert (stats.message_start_time, stats.message_end_time) == (first, last)
    by_topic = {summary.channels[c].topic: n for c, n in stats.channel_message_counts.items()}
    assert {t: n for t, n in by_topic.items() if n} == {t: n for t, n in counts.items() if n}
    if embedded:
        (record,) = embedded
        assert yaml.safe_load(record.metadata["serialized_metadata"]) == info

    # rosbags: the rosbag2 reader (from metadata.yaml) and AnyReader (what analysis uses)
    with Reader(bag) as reader:
        assert reader.message_count == len(times)
        if times:
            assert reader.start_time == first  # (rosbags: end_time = last + 1 ns)
            assert reader.duration == last - first + 1 and reader.end_time == last + 1
        assert {c.topic: c.msgcount for c in reader.connections} == dict(counts)
        for conn in reader.connections:
            assert dump_qos_v9(conn.ext.offered_qos_profiles) == qos[conn.topic], conn.topic
    with AnyReader([bag]) as reader:
        read = Counter(c.topic for c, _, _ in reader.messages())
        assert {t: n for t, n in read.items()} == {t: n for t, n in counts.items() if n}
        if times:
            assert reader.start_time == first and reader.end_time == last + 1
    return BagContent(dict(counts), first, last, info)
