"""What ``bench_soak.py`` reads after a soak: each node's published counts and exceptions
(from its log), the bag's message counts and where ground-truth samples went missing, and the
memory figures per node. A child is anything with ``name``, ``log_path`` and ``rss`` (a list
of (s since the start, MB))."""

from __future__ import annotations

import re
import struct
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mm_msgs_py import topics
from mm_msgs_py.node_runtime import published_counts_in

RECORDER_RE = re.compile(r"^\s*(/\S+): received (\d+), written (\d+)", re.MULTILINE)
EXCEPTION_RE = re.compile(r"Traceback|Exception")
STAMP = struct.Struct("<iI")  # builtin_interfaces/Time in little-endian CDR
STAMP_BE = struct.Struct(">iI")


def published_counts(child: Any) -> dict[str, int] | None:
    return published_counts_in(child.log_path.read_text(errors="replace"))


@dataclass
class BagScan:
    read: dict[str, int]  # messages read per topic
    meta: dict[str, int]  # the bag's metadata count per topic
    truth_stamps: list[int]  # header stamps of plant/ground_truth [ns], in order
    published_at: list[tuple[int, int]]  # (diagnostics stamp, samples_published so far)


def scan_bag(bag: Path) -> BagScan:
    """Count every topic's messages; keep what locates lost ground-truth samples in time."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    read: Counter[str] = Counter()
    meta: Counter[str] = Counter()
    stamps: list[int] = []
    published_at: list[tuple[int, int]] = []
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_KILTED)) as reader:
        for conn in reader.connections:
            meta[conn.topic] += conn.msgcount
            read.setdefault(conn.topic, 0)
        for conn, _, raw in reader.messages():
            read[conn.topic] += 1
            if conn.topic == "/plant/ground_truth":  # CDR: 4 bytes header, then the stamp
                sec, nanosec = (
                    STAMP.unpack_from(raw, 4) if raw[1] == 1 else STAMP_BE.unpack_from(raw, 4)
                )
                stamps.append(sec * 1_000_000_000 + nanosec)
            elif conn.topic == "/plant/diagnostics":
                msg = reader.deserialize(raw, conn.msgtype)
                for status in msg.status:
                    if status.name == topics.TIMING_STATUS:
                        values = {kv.key: kv.value for kv in status.values}
                        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
                        published_at.append((stamp, int(values["samples_published"])))
    return BagScan(dict(read), dict(meta), stamps, published_at)


def truth_losses(scan: BagScan) -> list[tuple[float, int]]:
    """(plant time [s], samples lost since the previous diagnostics) where ground-truth
    samples the plant published up to a diagnostics message are missing from the bag."""
    import numpy as np

    if not scan.truth_stamps:
        return []
    stamps = np.asarray(scan.truth_stamps)
    t0 = int(stamps[0])
    out = []
    lost_before = 0
    for stamp, published in scan.published_at:
        lost = published - int(np.searchsorted(stamps, stamp, side="right"))
        if lost != lost_before:
            out.append(((stamp - t0) * 1e-9, lost - lost_before))
            lost_before = lost
    return out


def memory_rows(children: list[Any], warmup: float) -> list[tuple[Any, ...]]:
    import numpy as np

    rows = []
    for child in children:
        late = [(t, mb) for t, mb in child.rss if t >= warmup]
        if not late:
            rows.append((child.name, None, None, None, None, 0))
            continue
        first, last = late[0][1], late[-1][1]
        slope = None
        if len(late) >= 2 and late[-1][0] > late[0][0]:
            t = np.array([s[0] for s in late]) / 60.0
            mb = np.array([s[1] for s in late])
            slope = float(np.polyfit(t, mb, 1)[0])
        rows.append((child.name, first, last, last - first, slope, len(late)))
    return rows


def exception_lines(child: Any) -> list[str]:
    lines = child.log_path.read_text(errors="replace").splitlines()
    hits = []
    for i, line in enumerate(lines):
        if EXCEPTION_RE.search(line):
            hits.append(f"{child.log_path.name}:{i + 1}: {line.strip()}")
    return hits


def fmt(value: float | None, spec: str = "8.1f") -> str:
    return format(value, spec) if value is not None else format("n/a", f">{spec.split('.')[0]}")
