"""BagWriter: every message comes back from both readers as written, chunks close at
``chunk_bytes`` and every ``chunk_period``, what is on disk before close is whole chunks, and
bad calls are refused."""

from __future__ import annotations

import contextlib
import random
from io import BytesIO
from pathlib import Path

import pytest
from bag_helpers import check_bag_metadata
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader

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
FLOAT64 = b"\x00\x01\x00\x00" + bytes(8)


class FakeWall:
    """A wall clock the test moves."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _write(path: Path, chunk_bytes: int) -> tuple[BagWriter, list[tuple[str, int, bytes]]]:
    """A bag of 3000 random messages, one at a time and in batches of 1-40; what was written."""
    rng = random.Random(7)
    bag = BagWriter(path, chunk_bytes=chunk_bytes, chunk_period=1e9)
    for (topic, msgtype), offered in zip(TOPICS, OFFERED, strict=True):
        bag.add_topic(topic, msgtype, offered)
    t, left, sent = 1_000_000_000, 3000, []
    while left:
        batch = []
        for _ in range(min(left, rng.choice((1, rng.randrange(1, 41))))):
            t += rng.randrange(0, 400_000)  # some equal log times, as at one sample
            batch.append((t, rng.choice(TOPICS)[0], rng.randbytes(rng.randrange(12, 320))))
        if len(batch) == 1 and rng.random() < 0.5:
            bag.write(batch[0][1], batch[0][0], batch[0][2])
        else:
            bag.write_many(batch)
        sent += [(topic, time, data) for time, topic, data in batch]
        left -= len(batch)
    bag.close()
    return bag, sent


@pytest.mark.parametrize("chunk_bytes", [4096, 256 * 1024])
def test_every_message_reads_back_from_both_readers_in_chunks_of_chunk_bytes(
    tmp_path, chunk_bytes
):
    bag, sent = _write(tmp_path / "bag", chunk_bytes)
    with AnyReader([tmp_path / "bag"]) as reader:
        assert [(c.topic, t, bytes(d)) for c, t, d in reader.messages()] == sent
        offered = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert offered == {topic: list(qos) for (topic, _), qos in zip(TOPICS, OFFERED, strict=True)}
    with (tmp_path / "bag" / "bag.mcap").open("rb") as f:
        reader = make_reader(f)
        topic_of = {c.id: c.topic for c in reader.get_summary().channels.values()}
        read = [(topic_of[m.channel_id], m.log_time, m.data) for _, _, m in reader.iter_messages()]
        chunk_indexes = reader.get_summary().chunk_indexes
    assert read == sent
    assert len(chunk_indexes) == bag.chunks_written > 1
    largest_record = 31 + 320  # (a message record's head is 31 bytes)
    for chunk in chunk_indexes[:-1]:  # each closed once it held more than chunk_bytes
        assert chunk_bytes < chunk.uncompressed_size <= chunk_bytes + largest_record
    check_bag_metadata(tmp_path / "bag")


def test_before_close_the_file_holds_every_chunk_written_and_chunk_period_closes_one(tmp_path):
    wall = FakeWall()
    bag = BagWriter(tmp_path / "b", chunk_bytes=1 << 30, chunk_period=0.5, wall_clock=wall)
    bag.add_topic(*TOPICS[1])
    for i in range(100):
        bag.write(TOPICS[1][0], i, FLOAT64)
    assert bag.chunks_written == 0  # (neither full nor due)
    wall.now = 0.6
    bag.write(TOPICS[1][0], 100, FLOAT64)  # (a write past chunk_period closes the chunk)
    assert bag.chunks_written == 1
    for i in range(101, 150):
        bag.write(TOPICS[1][0], i, FLOAT64)
    assert not bag.maybe_flush()  # (not due yet)
    bag.abort()  # what kill -9 leaves: the open chunk (49 messages) is lost
    data = (tmp_path / "b" / "b.mcap").read_bytes()
    assert sum(isinstance(r, Chunk) for r in _records(data, emit_chunks=True)) == 1
    records = _records(data, emit_chunks=False)
    assert [r.log_time for r in records if isinstance(r, Message)] == list(range(101))


def _records(data: bytes, emit_chunks: bool) -> list:
    """The records of an unfinished MCAP file, up to where it ends."""
    records = []
    with contextlib.suppress(Exception):  # (a file without its footer ends in an error)
        for record in StreamReader(BytesIO(data), emit_chunks=emit_chunks).records:
            records.append(record)
    return records


def test_a_message_on_a_topic_not_in_the_bag_is_refused_and_nothing_of_its_batch_written(
    tmp_path,
):
    bag = BagWriter(tmp_path / "b", chunk_period=1e9)
    bag.add_topic(*TOPICS[1])
    with pytest.raises(ValueError, match="/nowhere"):
        bag.write_many([(1, TOPICS[1][0], FLOAT64), (2, "/nowhere", FLOAT64)])
    assert bag.written[TOPICS[1][0]] == 0
    bag.write(TOPICS[1][0], 3, FLOAT64)
    bag.close()
    content = check_bag_metadata(tmp_path / "b")
    assert content.counts == {TOPICS[1][0]: 1} and content.first_ns == 3


def test_a_closed_bag_refuses_a_message_and_an_existing_directory_is_refused(tmp_path):
    bag = BagWriter(tmp_path / "b")
    bag.add_topic(*TOPICS[1])
    bag.close()
    with pytest.raises(ValueError, match="closed"):
        bag.write(TOPICS[1][0], 1, FLOAT64)
    with pytest.raises(FileExistsError, match="exists already"):
        BagWriter(tmp_path / "b")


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
