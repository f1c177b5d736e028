"""CDR bytes of the per-sample messages, both ways, without building ROS message objects.

rclpy's ``publish(msg)`` converts a Python message to C and serializes it (a JointState: 10-20
us here); ``publish(data: bytes)`` hands the bytes to the middleware as they are. The same
goes for receiving: a ``raw=True`` subscription delivers bytes, where a typed one builds Python
objects first (a JointState: 35-40 us). At 1 kHz, with 7 publications a period, that
conversion is a fifth of the period, so the per-sample topics are written here, one
``struct.pack`` each, into exactly the bytes rclpy would have made (a test holds every
encoder to ``rclpy.serialization.serialize_message``).

The layout is XCDR1 little endian (``00 01 00 00`` encapsulation): a field is aligned to its
size, counted from the byte after the 4-byte encapsulation header; a string is its uint32
length (NUL included), its bytes and the NUL; a sequence its uint32 count and its items.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

CDR_LE = b"\x00\x01\x00\x00"  # encapsulation: plain CDR, little endian, no options
_NS = 1_000_000_000
_FLOAT64 = struct.Struct("<4sd")  # std_msgs/Float64: the header, then the double at 0
_U32 = struct.Struct("<I")
_TIME = struct.Struct("<4siI")  # builtin_interfaces/Time (rosgraph_msgs/Clock): sec, nanosec


class CdrFormatError(ValueError):
    """Bytes that are not the CDR of the expected message."""


def _pad(offset: int, size: int) -> int:
    """Padding before a field of ``size`` bytes at ``offset`` (counted from the buffer start,
    aligned from the end of the 4-byte encapsulation header)."""
    return (-(offset - 4)) % size


def aligned(offset: int, size: int) -> int:
    """The offset of a field of ``size`` bytes that could start at ``offset`` (the one
    alignment rule of every CDR reader and writer here)."""
    return offset + _pad(offset, size)


def _string(offset: int, text: str) -> bytes:
    data = text.encode() + b"\x00"
    return b"\x00" * _pad(offset, 4) + struct.pack("<I", len(data)) + data


class JointStateCdr:
    """``sensor_msgs/JointState`` with fixed names and array lengths, to and from CDR.

        encoder = JointStateCdr(("micro_motor", "macro_motor"), 2, 2, 2)
        data = encoder.encode(stamp_ns, (p0, p1, v0, v1, e0, e1))

    ``values`` are position, velocity and effort one after the other. The layout is fixed
    by the names and lengths, so the whole message is one precompiled ``struct.Struct``: the
    constant parts (frame id, names, sequence counts, padding) are byte fields of it.
    """

    def __init__(
        self,
        names: Sequence[str],
        n_position: int,
        n_velocity: int = 0,
        n_effort: int = 0,
        frame_id: str = "",
    ) -> None:
        self.names = tuple(names)
        self.lengths = (n_position, n_velocity, n_effort)
        self.size = sum(self.lengths)
        offset = 12  # header, then stamp sec / nanosec
        constants: list[bytes] = []
        fmt = "<4siI"
        head = _string(offset, frame_id)
        offset += len(head)
        names_part = b"\x00" * _pad(offset, 4) + struct.pack("<I", len(self.names))
        offset += len(names_part)
        for name in self.names:
            part = _string(offset, name)
            names_part += part
            offset += len(part)
        pending = head + names_part  # constant bytes before the next array of doubles
        for n in self.lengths:
            count = b"\x00" * _pad(offset, 4) + struct.pack("<I", n)
            offset += len(count)
            pad = b"\x00" * _pad(offset, 8) if n else b""
            offset += len(pad)
            pending += count + pad
            constants.append(pending)
            fmt += f"{len(pending)}s{n}d"
            offset += 8 * n
            pending = b""
        self._struct = struct.Struct(fmt)
        self._constants = constants
        # where each array starts (for decode) and the whole message's size
        starts, at = [], 12
        for const, n in zip(constants, self.lengths, strict=True):
            at += len(const)
            starts.append(at)
            at += 8 * n
        self._starts = tuple(starts)
        self.nbytes = self._struct.size

    def encode(self, stamp_ns: int, values: Sequence[float]) -> bytes:
        """The CDR bytes of the message at ``stamp_ns`` [ns] with ``values`` (position,
        velocity, effort concatenated; ``self.size`` floats)."""
        sec, nanosec = divmod(stamp_ns, _NS)
        c0, c1, c2 = self._constants
        n0, n1, n2 = self.lengths
        v = values
        if not n1 and not n2:  # positions only (a controller's ~/state, every period)
            return self._struct.pack(CDR_LE, sec, nanosec, c0, *v, c1, c2)
        return self._struct.pack(
            CDR_LE, sec, nanosec, c0, *v[:n0], c1, *v[n0 : n0 + n1], c2, *v[n0 + n1 :]
        )

    def decode(self, data: bytes) -> tuple[int, tuple[float, ...]] | None:
        """(stamp_ns, values) of bytes in exactly this encoder's layout (its names, lengths,
        frame id), in one unpack; None for any other bytes (a general decoder reads those)."""
        if len(data) != self.nbytes:
            return None
        head, sec, nanosec, c0, *rest = self._struct.unpack(data)
        n0, n1, _ = self.lengths
        c0_, c1_, c2_ = self._constants
        if head != CDR_LE or c0 != c0_ or rest[n0] != c1_ or rest[n0 + n1 + 1] != c2_:
            return None
        values = (*rest[:n0], *rest[n0 + 1 : n0 + n1 + 1], *rest[n0 + n1 + 2 :])
        return sec * _NS + nanosec, values

    def decode_values(self, data: bytes) -> tuple[float, ...]:
        """The values of bytes this encoder's layout made (position, velocity, effort)."""
        if len(data) != self.nbytes or data[:4] != CDR_LE:
            raise CdrFormatError(f"not a {self.names} JointState of {self.nbytes} bytes")
        out: tuple[float, ...] = ()
        for start, n in zip(self._starts, self.lengths, strict=True):
            out += struct.unpack_from(f"<{n}d", data, start)
        return out


def diagnostic_array_cdr(
    stamp_ns: int, statuses: Sequence[tuple[int, str, str, str, Sequence[tuple[str, str]]]]
) -> bytes:
    """The CDR bytes of a ``diagnostic_msgs/DiagnosticArray`` (empty frame id) at ``stamp_ns``
    [ns] holding ``statuses``: (level, name, message, hardware_id, [(key, value), ...]) each.

    The message rclpy's serialization of the objects gives, in the same layout (its padding
    bytes zeroed; rclpy leaves them unset), at a fraction of the cost: a plant's 10 Hz
    diagnostics (some 50 key-values) took ~0.5 ms as objects."""
    sec, nanosec = divmod(stamp_ns, _NS)
    out = bytearray(_TIME.pack(CDR_LE, sec, nanosec))
    put = _put_string
    put(out, "")
    out += b"\x00" * _pad(len(out), 4) + _U32.pack(len(statuses))
    for level, name, message, hardware_id, values in statuses:
        out.append(level)  # (an octet: no alignment)
        put(out, name)
        put(out, message)
        put(out, hardware_id)
        out += b"\x00" * _pad(len(out), 4) + _U32.pack(len(values))
        for key, value in values:
            put(out, key)
            put(out, value)
    return bytes(out)


def _put_string(out: bytearray, text: str) -> None:
    """Append a CDR string (aligned length with its NUL, the UTF-8 bytes, the NUL)."""
    data = text.encode()
    out += b"\x00" * _pad(len(out), 4) + _U32.pack(len(data) + 1) + data + b"\x00"


def float64_cdr(value: float) -> bytes:
    """The CDR bytes of a ``std_msgs/Float64`` holding ``value``."""
    return _FLOAT64.pack(CDR_LE, value)


def float64_from_cdr(data: bytes) -> float:
    """``std_msgs/Float64.data`` of CDR bytes (either byte order)."""
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        raise CdrFormatError(f"{len(data)} bytes are not a CDR std_msgs/Float64")
    return struct.unpack_from("<d" if data[1] else ">d", data, 4)[0]


def clock_cdr(stamp_ns: int) -> bytes:
    """The CDR bytes of a ``rosgraph_msgs/Clock`` at ``stamp_ns`` [ns]."""
    sec, nanosec = divmod(stamp_ns, _NS)
    return _TIME.pack(CDR_LE, sec, nanosec)


def clock_from_cdr(data: bytes) -> int:
    """``rosgraph_msgs/Clock.clock`` of CDR bytes (either byte order) [ns]."""
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        raise CdrFormatError(f"{len(data)} bytes are not a CDR rosgraph_msgs/Clock")
    sec, nanosec = struct.unpack_from("<iI" if data[1] else ">iI", data, 4)
    return sec * _NS + nanosec


__all__ = [
    "CDR_LE",
    "CdrFormatError",
    "JointStateCdr",
    "aligned",
    "clock_cdr",
    "clock_from_cdr",
    "float64_cdr",
    "float64_from_cdr",
]
