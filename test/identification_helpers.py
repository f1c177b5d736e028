"""Emulated recordings for the identification tests: a scenario run on an arm whose physics
the fit is not told, written as the graph's bag, and that bag as a real arm's would be
(only the measured topics, epoch stamps, sqlite3 storage)."""

from __future__ import annotations

from pathlib import Path

from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from mm_control.identification import emulated

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "config" / "scenarios"
# an arm that is not the report's: every one of the ten default fit parameters off
TRUE_PHYSICS = {
    "link.spring_stiffness": 540.0,
    "micro.resistance": 22.5,
    "macro.resistance": 0.65,
    "micro.rotor_inertia": 4.6e-7,
    "macro.rotor_inertia": 72e-7,
    "micro.viscous_damping": 7e-6,
    "macro.viscous_damping": 5e-6,
    "micro.coulomb_friction": 0.0005,
    "macro.coulomb_friction": 0.003,
}
EPOCH_NS = 1_766_500_000_123_456_789  # a real arm's clock (Dec 2025)


def emulate(scenario: str, path: Path, physics: dict[str, float] | None = None, **kw) -> Path:
    """``emulated.emulate`` of a file in config/scenarios on TRUE_PHYSICS (by default), the
    link length the report's (geometry is known from the drawings)."""
    physics = {"link.link_length": 0.4, **(TRUE_PHYSICS if physics is None else physics)}
    return emulated.emulate(SCENARIOS / scenario, path, physics, **kw)


def as_real_arm_bag(
    source: Path,
    target: Path,
    keep: tuple[str, ...],
    storage: str = "sqlite3",
    offset_ns: int = EPOCH_NS,
) -> Path:
    """A copy of ``source`` holding only topics ending in one of ``keep``, log times and
    header stamps moved by ``offset_ns`` (epoch stamps), in ``storage``."""
    ts = get_typestore(Stores.ROS2_KILTED)
    plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
    writer = Writer(target, version=9, storage_plugin=plugin)
    writer.open()
    try:
        with AnyReader([source], default_typestore=ts) as reader:
            conns = [c for c in reader.connections if c.topic.endswith(keep)]
            out = {c.topic: writer.add_connection(c.topic, c.msgtype, typestore=ts) for c in conns}
            for conn, stamp, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                header = getattr(msg, "header", None)
                if header is not None:
                    ns = header.stamp.sec * 1_000_000_000 + header.stamp.nanosec + offset_ns
                    header.stamp.sec, header.stamp.nanosec = divmod(ns, 1_000_000_000)
                writer.write(
                    out[conn.topic], stamp + offset_ns, ts.serialize_cdr(msg, conn.msgtype)
                )
    finally:
        writer.close()
    return target
