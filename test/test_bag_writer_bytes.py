"""BagWriter's fast message and chunk paths write the bag rosbags' own MCAP writer writes, byte
for byte."""

from __future__ import annotations

import random
from pathlib import Path

import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.rosbag2.storage_mcap import McapWriter

from mm_control.bags import writer as writer_module
from mm_control.bags.writer import BagWriter, qos_from_rclpy

TOPICS = (
    ("/motors/feedback", "sensor_msgs/msg/JointState"),
    ("/micro_motor/voltage_command", "std_msgs/msg/Float64"),
    ("/plant/ground_truth", "sensor_msgs/msg/JointState"),
    ("/plant/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
)
RELIABLE = qos_from_rclpy(QoSProfile(depth=10))
BEST_EFFORT = qos_from_rclpy(QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
# offered QoS per topic: shared, two publishers, another profile, none
OFFERED = ([RELIABLE], [RELIABLE, BEST_EFFORT], [BEST_EFFORT], [])


def _write(path: Path, chunk_bytes: int) -> tuple[bytes, str]:
    """A bag of 3000 messages, one at a time and in batches of 1-40; its MCAP bytes and its
    metadata.yaml."""
    rng = random.Random(7)
    path.parent.mkdir()
    bag = BagWriter(path, chunk_bytes=chunk_bytes, chunk_period=1e9)
    for (topic, msgtype), offered in zip(TOPICS, OFFERED, strict=True):
        bag.add_topic(topic, msgtype, offered)
    t, left = 1_000_000_000, 3000
    while left:
        batch = []
        for _ in range(min(left, rng.choice((1, rng.randrange(1, 41))))):
            t += rng.randrange(0, 400_000)  # some equal log times, as at one sample
            batch.append((t, rng.choice(TOPICS)[0], rng.randbytes(rng.randrange(12, 320))))
        if len(batch) == 1 and rng.random() < 0.5:
            bag.write(batch[0][1], batch[0][0], batch[0][2])
        else:
            bag.write_many(batch)
        left -= len(batch)
    bag.close()
    return (path / f"{path.name}.mcap").read_bytes(), (path / "metadata.yaml").read_text()


@pytest.mark.parametrize("chunk_bytes", [4096, 256 * 1024])
def test_the_fast_message_chunk_and_topic_records_give_rosbags_bytes(
    tmp_path, monkeypatch, chunk_bytes
):
    fast, fast_metadata = _write(tmp_path / "fast" / "bag", chunk_bytes)  # (name: in metadata)
    make = writer_module._chunked_mcap_writer

    def rosbags_write(limit: int) -> type:
        cls = make(limit)

        def write_many(self, messages):  # what the subclass replaced: rosbags' write, each
            for timestamp, cid, data in messages:
                connection = next(c for c in self.channels if c.id == cid)
                McapWriter.write(self, connection, timestamp, data)
                if self.chunk.bio.tell() >= limit:
                    self.close_chunk()

        def close_chunk(self):  # the same: rosbags' chunk and message index records
            McapWriter.close_chunk(self)
            self.bio.flush()

        cls.write_many, cls.close_chunk = write_many, close_chunk
        return cls

    def rosbags_connection(self, topic, msgtype, msgdef, rihs01, serialization_format, offered):
        return self._writer.add_connection(
            topic,
            msgtype,
            msgdef=msgdef,
            rihs01=rihs01,
            serialization_format=serialization_format,
            offered_qos_profiles=list(offered),
        )

    monkeypatch.setattr(writer_module, "_chunked_mcap_writer", rosbags_write)
    monkeypatch.setattr(BagWriter, "_add_connection", rosbags_connection)
    reference, reference_metadata = _write(tmp_path / "reference" / "bag", chunk_bytes)
    assert len(fast) > 3000 * 12
    assert fast == reference
    assert fast_metadata.replace("fast", "") == reference_metadata.replace("reference", "")
    assert "best_effort" in fast_metadata  # (the profiles are in it)


def test_a_message_on_a_topic_not_in_the_bag_is_refused_and_nothing_written(tmp_path):
    bag = BagWriter(tmp_path / "b", chunk_period=1e9)
    bag.add_topic(*TOPICS[1])
    data = b"\x00\x01\x00\x00" + bytes(8)
    before = bag._writer.storage.pending_bytes()
    with pytest.raises(ValueError, match="/nowhere"):
        bag.write_many([(1, TOPICS[1][0], data), (2, "/nowhere", data)])
    assert bag.written[TOPICS[1][0]] == 0
    assert bag._writer.storage.pending_bytes() == before
    bag.close()


def test_a_closed_bag_refuses_a_message(tmp_path):
    bag = BagWriter(tmp_path / "b")
    bag.add_topic(*TOPICS[1])
    bag.close()
    with pytest.raises(ValueError, match="closed"):
        bag.write(TOPICS[1][0], 1, b"\x00\x01\x00\x00" + bytes(8))


def test_a_background_file_writes_everything_in_order_and_reports_a_write_error(tmp_path):
    from mm_control.bags.writer import BackgroundFile

    path = tmp_path / "f"
    out = BackgroundFile(path.open("wb"))
    parts = [bytes([i % 251]) * (i % 7 + 1) for i in range(2000)]
    buffer = bytearray(b"reused")
    for part in parts:
        out.write(part)
    out.write(memoryview(buffer))
    buffer[:] = b"XXXXXX"  # (what was written is a copy)
    out.flush()
    assert out.tell() == sum(map(len, parts)) + 6
    out.close()
    assert path.read_bytes() == b"".join(parts) + b"reused"

    class FullDisk:
        def tell(self) -> int:
            return 0

        def write(self, data: bytes) -> int:
            raise OSError(28, "No space left on device")

        def flush(self) -> None: ...

        def close(self) -> None: ...

    failing = BackgroundFile(FullDisk())
    failing.write(b"chunk")
    with pytest.raises(OSError, match="No space"):
        failing.close()  # (at the latest: the next call after the failed write raises it)
