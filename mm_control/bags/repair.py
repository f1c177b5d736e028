"""Rebuild a rosbag2/MCAP bag whose writer died (``kill -9``, power loss): ROS-free.

    python -m mm_control.bags.repair BAG [--no-backup] [--force]

A killed ``mm_recorder`` leaves ``BAG/<name>.mcap`` without its summary (index, statistics,
footer) and without ``metadata.yaml``; the chunk it was filling is lost, and the last chunk
on disk may be cut short. ``repair_bag`` reads the file record by record (the ``mcap``
library's record parsers; a chunk or record cut short ends the scan), keeps every complete
chunk's schemas, channels (with their offered QoS profiles) and messages in file order, and
writes a new bag of the same name with ``mm_control.bags.writer.BagWriter``: a valid indexed
``.mcap`` plus a ``metadata.yaml`` of what was recovered (its first and last log time, counts,
QoS: ``mm_control.bags.metadata``). The damaged file is kept as
``<name>.mcap.damaged`` (and a stale ``metadata.yaml`` as ``metadata.yaml.damaged``) unless
``keep_backup=False``. A bag that is already complete (footer, summary and a ``metadata.yaml``
whose message count matches it) is left alone unless ``force=True``.
"""

from __future__ import annotations

import argparse
import shutil
import struct
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any, BinaryIO

import yaml

MCAP_MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEADER = struct.Struct("<BQ")
OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x03, 0x04, 0x05, 0x06
OP_FOOTER, OP_DATA_END = 0x02, 0x0F


class RepairError(RuntimeError):
    """The path is not a bag, or nothing in it can be read."""


@dataclass
class RepairReport:
    """What ``repair_bag`` found and did."""

    bag: Path
    mcap: Path
    was_complete: bool  # nothing to do: footer, summary and a matching metadata.yaml
    repaired: bool  # a new .mcap and metadata.yaml were written
    messages: int  # messages in the bag now
    topic_counts: dict[str, int] = field(default_factory=dict)
    chunks: int = 0  # complete chunks read from the damaged file
    bytes_scanned: int = 0  # length of the readable prefix of the damaged file
    bytes_discarded: int = 0  # bytes after it (a chunk or record cut short)
    first_log_time_ns: int | None = None
    last_log_time_ns: int | None = None
    backup: Path | None = None
    problems: list[str] = field(default_factory=list)

    def summary(self) -> str:
        if self.was_complete:
            head = f"{self.bag}: complete, nothing to repair ({self.messages} messages)"
        else:
            span = ""
            if self.first_log_time_ns is not None and self.last_log_time_ns is not None:
                span = (
                    f", log time {self.first_log_time_ns * 1e-9:.3f} .. "
                    f"{self.last_log_time_ns * 1e-9:.3f} s"
                )
            head = (
                f"{self.bag}: repaired: {self.messages} messages in {self.chunks} chunks "
                f"recovered{span}; {self.bytes_discarded} bytes after the last complete record "
                "discarded"
            )
            if self.backup is not None:
                head += f"; damaged file kept as {self.backup.name}"
        lines = [head] + [f"  {t}: {n}" for t, n in sorted(self.topic_counts.items())]
        lines += [f"  note: {p}" for p in self.problems]
        return "\n".join(lines)


# --- locating the bag --------------------------------------------------------------------
def _find_mcap(path: Path) -> tuple[Path, Path]:
    """(bag directory, its .mcap file) for a bag directory or a path to its .mcap."""
    if path.is_file():
        if path.suffix != ".mcap":
            raise RepairError(f"{path} is not an .mcap file")
        return path.parent, path
    if not path.is_dir():
        raise RepairError(f"{path}: no such bag directory")
    meta = _load_metadata(path / "metadata.yaml")
    if meta is not None:
        for rel in meta.get("relative_file_paths") or []:
            if (path / rel).is_file() and rel.endswith(".mcap"):
                return path, path / rel
    found = sorted(p for p in path.glob("*.mcap") if p.is_file())
    if not found:
        raise RepairError(f"{path}: no .mcap file in the bag directory")
    if len(found) > 1:
        raise RepairError(f"{path}: several .mcap files ({[p.name for p in found]}); name one")
    return path, found[0]


def _load_metadata(path: Path) -> dict[str, Any] | None:
    try:
        info = yaml.safe_load(path.read_text())["rosbag2_bagfile_information"]
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return None
    return info if isinstance(info, dict) else None


def bag_is_complete(bag: Path, mcap_path: Path) -> tuple[bool, int]:
    """(complete?, message count): footer + summary present and metadata.yaml agrees."""
    from mcap.reader import make_reader

    meta = _load_metadata(bag / "metadata.yaml")
    if meta is None:
        return False, 0
    try:
        with mcap_path.open("rb") as f:
            f.seek(-len(MCAP_MAGIC), 2)
            if f.read() != MCAP_MAGIC:
                return False, 0
            f.seek(0)
            summary = make_reader(f).get_summary()
    except Exception:  # any reader error: not complete
        return False, 0
    if summary is None or summary.statistics is None:
        return False, 0
    count = summary.statistics.message_count
    return meta.get("message_count") == count, count


# --- reading what is on disk -------------------------------------------------------------
@dataclass
class _Scan:
    valid_end: int = 0
    chunks: int = 0
    problems: list[str] = field(default_factory=list)


def _records(f: BinaryIO, size: int, scan: _Scan) -> Iterator[Any]:
    """Schema, Channel and Message records of the data section, in file order.

    Stops at the data end / footer, or at the first record that is cut short or unreadable;
    ``scan.valid_end`` is then the end of the last complete record.
    """
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Chunk, Message, Schema
    from mcap.stream_reader import breakup_chunk

    magic = f.read(len(MCAP_MAGIC))
    if len(magic) < len(MCAP_MAGIC) and MCAP_MAGIC.startswith(magic):
        scan.problems.append(f"the .mcap file holds {len(magic)} bytes: nothing to recover")
        return
    if magic != MCAP_MAGIC:
        raise RepairError("not an MCAP file (bad magic)")
    pos = len(MCAP_MAGIC)
    scan.valid_end = pos
    while True:
        header = f.read(_RECORD_HEADER.size)
        if len(header) < _RECORD_HEADER.size:
            return
        opcode, length = _RECORD_HEADER.unpack(header)
        if opcode in (OP_DATA_END, OP_FOOTER):
            return
        if pos + _RECORD_HEADER.size + length > size:
            scan.problems.append(
                f"record 0x{opcode:02x} at byte {pos} is cut short "
                f"({size - pos - _RECORD_HEADER.size} of {length} bytes)"
            )
            return
        body = f.read(length)
        try:
            stream = ReadDataStream(BytesIO(body))
            if opcode == OP_CHUNK:
                inner = breakup_chunk(Chunk.read(stream), validate_crc=True)
                records = [r for r in inner if isinstance(r, (Schema, Channel, Message))]
            elif opcode == OP_SCHEMA:
                records = [Schema.read(stream)]
            elif opcode == OP_CHANNEL:
                records = [Channel.read(stream)]
            elif opcode == OP_MESSAGE:
                records = [Message.read(stream, length)]
            else:  # header, message indexes, metadata, attachments: nothing to keep
                records = []
        except Exception as err:  # a corrupt record ends what can be trusted
            scan.problems.append(f"record 0x{opcode:02x} at byte {pos} is unreadable: {err!r}")
            return
        pos += _RECORD_HEADER.size + length
        scan.valid_end = pos
        if opcode == OP_CHUNK:
            scan.chunks += 1
        yield from records


# --- writing the new bag ---------------------------------------------------------------
def _offered_qos(channel: Any) -> list[Any]:
    from rosbags.rosbag2.metadata import parse_qos

    text = channel.metadata.get("offered_qos_profiles", "")
    try:
        return parse_qos(text) if text else []
    except Exception:  # unreadable QoS: keep the messages, drop the profiles
        return []


def _rebuild(mcap_path: Path, out_dir: Path, report: RepairReport) -> None:
    from mcap.records import Channel, Message, Schema

    from mm_control.bags.writer import BagWriter

    scan = _Scan()
    writer = BagWriter(out_dir)
    schemas: dict[int, Any] = {}
    channels: dict[int, str | None] = {}  # channel id -> topic in the new bag (None: skipped)
    try:
        size = mcap_path.stat().st_size
        with mcap_path.open("rb") as f:
            for rec in _records(f, size, scan):
                if isinstance(rec, Schema):
                    schemas.setdefault(rec.id, rec)
                elif isinstance(rec, Channel):
                    if rec.id not in channels:
                        channels[rec.id] = _add_channel(writer, rec, schemas, report)
                elif isinstance(rec, Message):
                    topic = channels.get(rec.channel_id)
                    if topic is None:
                        if rec.channel_id not in channels:
                            channels[rec.channel_id] = None
                            report.problems.append(
                                f"messages on unknown channel {rec.channel_id} dropped"
                            )
                        continue
                    writer.write(topic, rec.log_time, rec.data)
                    first, last = report.first_log_time_ns, report.last_log_time_ns
                    report.first_log_time_ns = (
                        rec.log_time if first is None else min(first, rec.log_time)
                    )
                    report.last_log_time_ns = (
                        rec.log_time if last is None else max(last, rec.log_time)
                    )
        writer.close()
    except BaseException:
        writer.abort()
        raise
    report.topic_counts = {t: writer.written[t] for t in writer.written}
    report.messages = writer.message_count
    report.chunks = scan.chunks
    report.bytes_scanned = scan.valid_end
    report.bytes_discarded = size - scan.valid_end
    report.problems.extend(scan.problems)


def _add_channel(writer: Any, channel: Any, schemas: dict[int, Any], report: RepairReport) -> Any:
    from mm_control.bags.writer import kilted_typestore

    schema = schemas.get(channel.schema_id)
    if schema is None:
        report.problems.append(f"channel {channel.topic}: no schema {channel.schema_id}; skipped")
        return None
    if writer.has_topic(channel.topic):
        report.problems.append(f"second channel for {channel.topic} merged into the first")
        return channel.topic
    msgdef: str | None = schema.data.decode() if schema.encoding == "ros2msg" else None
    if msgdef is None:
        try:  # not a ros2msg schema: regenerate the definition if the type is a known one
            kilted_typestore().get_msgdef(schema.name)
        except Exception:
            report.problems.append(
                f"channel {channel.topic}: schema encoding {schema.encoding!r} of unknown type "
                f"{schema.name}; skipped"
            )
            return None
    try:
        writer.add_topic(
            channel.topic,
            schema.name,
            _offered_qos(channel),
            msgdef=msgdef,
            serialization_format=channel.message_encoding or "cdr",
        )
    except Exception as err:
        report.problems.append(f"channel {channel.topic}: cannot be added ({err}); skipped")
        return None
    return channel.topic


# --- the entry point ---------------------------------------------------------------------
def repair_bag(path: str | Path, *, keep_backup: bool = True, force: bool = False) -> RepairReport:
    """Make the bag at ``path`` (its directory or its .mcap) readable again; see the module doc."""
    bag, mcap = _find_mcap(Path(path))
    complete, count = bag_is_complete(bag, mcap)
    report = RepairReport(
        bag=bag, mcap=mcap, was_complete=complete, repaired=False, messages=count
    )
    if complete and not force:
        meta = _load_metadata(bag / "metadata.yaml") or {}
        report.topic_counts = {
            t["topic_metadata"]["name"]: t["message_count"]
            for t in meta.get("topics_with_message_count") or []
        }
        return report
    report.was_complete = False
    work = bag.parent / f".{bag.name}.repair"
    if work.exists():
        shutil.rmtree(work)
    out_dir = work / mcap.stem  # rosbags names the file <dir>.mcap: the original name
    try:
        _rebuild(mcap, out_dir, report)
        new_mcap = out_dir / f"{mcap.stem}.mcap"
        meta_path = bag / "metadata.yaml"
        if keep_backup:
            report.backup = mcap.with_name(mcap.name + ".damaged")
            mcap.replace(report.backup)
            if meta_path.exists():
                meta_path.replace(meta_path.with_name("metadata.yaml.damaged"))
        new_mcap.replace(mcap)
        (out_dir / "metadata.yaml").replace(meta_path)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    report.mcap = mcap
    report.repaired = True
    return report


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m mm_control.bags.repair", description=__doc__.splitlines()[0]
    )
    ap.add_argument("bag", help="bag directory (or its .mcap file)")
    ap.add_argument("--no-backup", action="store_true", help="do not keep the damaged file")
    ap.add_argument("--force", action="store_true", help="rewrite even a complete bag")
    args = ap.parse_args(argv)
    try:
        report = repair_bag(args.bag, keep_backup=not args.no_backup, force=args.force)
    except RepairError as err:
        print(f"[mm_arm] repair: {err}", file=sys.stderr)
        return 1
    print(report.summary())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
