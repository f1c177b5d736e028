"""CDR bytes of a ``visualization_msgs/MarkerArray``, written without ROS message objects.

rclpy's conversion of a 14-marker MarkerArray from Python objects to CDR took ~0.9 ms here;
at 30 Hz of plant time in a lockstep graph running 9x real time that would be a quarter of
the loop's wall time. The scene (``mm_sim.viz.scene``) is written here instead, one
``struct.pack`` per field group: the bytes rclpy's ``serialize_message`` gives for the same
markers (``test_marker_cdr`` holds them to it), padding zeroed.

A marker is anything with the attributes of ``MarkerLike`` (the scene's ``Shape``): every
marker is ``ADD``, never expires, carries no per-point colours, texture or mesh. Layout rules
(XCDR1, little endian) are those of ``mm_msgs_py.cdr``.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from itertools import chain
from typing import Protocol

from mm_msgs_py.cdr import CDR_LE

# visualization_msgs/Marker type constants
ARROW, CUBE, SPHERE, CYLINDER, LINE_STRIP, LINE_LIST = 0, 1, 2, 3, 4, 5
SPHERE_LIST, TEXT_VIEW_FACING = 7, 9
ADD = 0

_NS = 1_000_000_000
_U32 = struct.Struct("<I")
_TIME = struct.Struct("<iI")
_IDS = struct.Struct("<iii")  # id, type, action
_POSE_SCALE = struct.Struct("<10d")  # position xyz, orientation xyzw, scale xyz
_COLOR_LIFE = struct.Struct("<4fiIB")  # color rgba, lifetime sec / nanosec, frame_locked
_POINT = struct.Struct("<3d")


class MarkerLike(Protocol):
    """What ``marker_array_cdr`` reads of each marker (SI units, the frame's axes)."""

    ns: str
    id: int
    kind: int  # a Marker type constant above
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]  # quaternion x, y, z, w
    scale: tuple[float, float, float]
    color: tuple[float, float, float, float]  # r, g, b, a in 0..1
    points: Sequence[tuple[float, float, float]]
    text: str


def _string(out: bytearray, text: str) -> None:
    data = text.encode()
    out += b"\x00" * ((-(len(out) - 4)) % 4) + _U32.pack(len(data) + 1) + data + b"\x00"


def _align(out: bytearray, size: int) -> None:
    pad = (-(len(out) - 4)) % size
    if pad:
        out += b"\x00" * pad


def _after_stamp(frame_id: str, ns: str, marker_id: int, kind: int) -> bytes:
    """A marker's bytes from the end of its stamp to its id/type/action, for a marker that
    starts 4-aligned (every alignment inside is 4: the same bytes wherever it starts)."""
    out = bytearray(CDR_LE + b"\x00" * 8)  # (an offset of 4 mod 4, as in the array)
    _string(out, frame_id)
    _string(out, ns)
    _align(out, 4)
    out += _IDS.pack(marker_id, kind, ADD)
    return bytes(out[12:])


def _middle() -> bytes:
    """From the (empty) colors to the uv_coordinates count: all 4-aligned, so constant."""
    out = bytearray(CDR_LE)
    out += b"\x00\x00\x00\x00"  # colors: none
    _string(out, "")  # texture_resource
    _align(out, 4)
    out += b"\x00" * 8  # texture.header.stamp
    _string(out, "")  # texture.header.frame_id
    _string(out, "")  # texture.format
    _align(out, 4)
    out += b"\x00\x00\x00\x00"  # texture.data: none
    out += b"\x00\x00\x00\x00"  # uv_coordinates: none
    return bytes(out[4:])


def _tail(offset: int) -> bytes:
    """After the text, ending at ``offset`` mod 4: mesh_resource, mesh_file, the last bool."""
    out = bytearray(CDR_LE + b"\x00" * offset)
    _string(out, "")  # mesh_resource
    _string(out, "")  # mesh_file.filename
    _align(out, 4)
    out += b"\x00\x00\x00\x00"  # mesh_file.data: none
    out += b"\x00"  # mesh_use_embedded_materials
    return bytes(out[4 + offset :])


_MIDDLE = _middle()
_TAILS = tuple(_tail(k) for k in range(4))
_HEADS: dict[tuple[str, str, int, int], bytes] = {}
_POINTS: dict[int, struct.Struct] = {}


def _put_markers(
    out: bytearray, stamp: bytes, frame_id: str, markers: Sequence[MarkerLike]
) -> list[int]:
    """Append ``markers`` to a MarkerArray's bytes; the offsets of their stamps."""
    heads, middle, tails = _HEADS, _MIDDLE, _TAILS
    stamps = []
    for m in markers:
        pad = (-(len(out) - 4)) % 4
        if pad:
            out += b"\x00" * pad
        key = (frame_id, m.ns, m.id, m.kind)
        head = heads.get(key)
        if head is None:
            head = heads[key] = _after_stamp(*key)
        stamps.append(len(out))
        out += stamp  # header.stamp
        out += head
        pad = (-(len(out) - 4)) % 8
        if pad:
            out += b"\x00" * pad
        out += _POSE_SCALE.pack(*m.position, *m.orientation, *m.scale)
        out += _COLOR_LIFE.pack(*m.color, 0, 0, 0)  # (after doubles: aligned to 4)
        pad = (-(len(out) - 4)) % 4
        if pad:
            out += b"\x00" * pad
        points = m.points
        n = len(points)
        out += _U32.pack(n)
        if n:
            pad = (-(len(out) - 4)) % 8
            if pad:
                out += b"\x00" * pad
            packer = _POINTS.get(n)
            if packer is None:
                packer = _POINTS[n] = struct.Struct(f"<{3 * n}d")
            out += packer.pack(*chain.from_iterable(points))
        out += middle  # (after a u32 or doubles: 4-aligned)
        text = m.text.encode()
        out += _U32.pack(len(text) + 1)
        out += text
        out += b"\x00"
        out += tails[(len(out) - 4) % 4]
    return stamps


def marker_array_cdr(stamp_ns: int, frame_id: str, markers: Sequence[MarkerLike]) -> bytes:
    """The CDR bytes of a MarkerArray of ``markers``, each stamped ``stamp_ns`` [ns] in
    ``frame_id``."""
    out = bytearray(CDR_LE)
    out += _U32.pack(len(markers))
    _put_markers(out, _TIME.pack(*divmod(stamp_ns, _NS)), frame_id, markers)
    return bytes(out)


class MarkerArrayCdr:
    """``marker_array_cdr`` for arrays that begin with the same ``static`` markers every time:
    their bytes are written once, and only their stamps are set at each ``encode``.

        encoder = MarkerArrayCdr("base", scene.static)
        data = encoder.encode(stamp_ns, moving_markers)     # static first, then these
    """

    def __init__(self, frame_id: str, static: Sequence[MarkerLike] = ()) -> None:
        self.frame_id = frame_id
        self.n_static = len(static)
        block = bytearray(CDR_LE + b"\x00\x00\x00\x00")  # (the count: set at encode)
        self._stamps = _put_markers(block, b"\x00" * 8, frame_id, static)
        self._block = bytes(block)

    def encode(self, stamp_ns: int, markers: Sequence[MarkerLike]) -> bytes:
        """The CDR bytes of the MarkerArray of the static markers and then ``markers``."""
        sec, nanosec = divmod(stamp_ns, _NS)
        out = bytearray(self._block)
        _U32.pack_into(out, 4, self.n_static + len(markers))
        for at in self._stamps:
            _TIME.pack_into(out, at, sec, nanosec)
        _put_markers(out, _TIME.pack(sec, nanosec), self.frame_id, markers)
        return bytes(out)


__all__ = [
    "ARROW",
    "CUBE",
    "CYLINDER",
    "LINE_LIST",
    "LINE_STRIP",
    "SPHERE",
    "SPHERE_LIST",
    "TEXT_VIEW_FACING",
    "MarkerArrayCdr",
    "MarkerLike",
    "marker_array_cdr",
]
