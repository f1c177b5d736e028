"""BagWriter's fast message and chunk paths write the bag rosbags' own MCAP writer writes, byte
for byte."""

from __future__ import annotations

import random
from pathlib import Path

import pytest
from rosbags.rosbag2.storage_mcap import McapWriter

from mm_control.bags import writer as writer_module
from mm_control.bags.writer import BagWriter

TOPICS = (
    ("/motors/feedback", "sensor_msgs/msg/JointState"),
    ("/micro_motor/voltage_command", "std_msgs/msg/Float64"),
    ("/plant/ground_truth", "sensor_msgs/msg/JointState"),
)


def _write(path: Path, chunk_bytes: int) -> bytes:
    rng = random.Random(7)
    path.parent.mkdir()
    bag = BagWriter(path, chunk_bytes=chunk_bytes, chunk_period=1e9)
    for topic, msgtype in TOPICS:
        bag.add_topic(topic, msgtype)
    t = 1_000_000_000
    for _ in range(3000):
        topic = rng.choice(TOPICS)[0]
        t += rng.randrange(0, 400_000)  # some equal log times, as at one sample
        bag.write(topic, t, rng.randbytes(rng.randrange(12, 320)))
    bag.close()
    return (path / f"{path.name}.mcap").read_bytes()


@pytest.mark.parametrize("chunk_bytes", [4096, 256 * 1024])
def test_the_fast_message_and_chunk_records_give_rosbags_bytes(tmp_path, monkeypatch, chunk_bytes):
    fast = _write(tmp_path / "fast" / "bag", chunk_bytes)  # (the name is in the metadata)
    make = writer_module._chunked_mcap_writer

    def rosbags_write(limit: int) -> type:
        cls = make(limit)

        def write(self, connection, timestamp, data):  # what the subclass replaced
            McapWriter.write(self, connection, timestamp, data)
            if self.chunk.bio.tell() >= limit:
                self.close_chunk()

        def close_chunk(self):  # the same: rosbags' chunk and message index records
            McapWriter.close_chunk(self)
            self.bio.flush()

        cls.write, cls.close_chunk = write, close_chunk
        return cls

    monkeypatch.setattr(writer_module, "_chunked_mcap_writer", rosbags_write)
    reference = _write(tmp_path / "reference" / "bag", chunk_bytes)
    assert len(fast) > 3000 * 12
    assert fast == reference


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
