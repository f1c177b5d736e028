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
from typing import NamedTuple, Protocol

from mm_msgs_py.cdr import CDR_LE

# visualization_msgs/Marker type constants
ARROW, CUBE, SPHERE, CYLINDER, LINE_STRIP, LINE_LIST = 0, 1, 2, 3, 4, 5
SPHERE_LIST, TEXT_VIEW_FACING = 7, 9
ADD = 0

_NS = 1_000_000_000
_U32 = struct.Struct("<I")
_TIME = struct.Struct("<iI")
_IDS = struct.Struct("<iii")  # id, type, action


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


MIDDLE = _middle()  # (a marker's bytes from its colors to its text: the same for every marker)
_TAILS = tuple(_tail(k) for k in range(4))

# A run of markers' signature: (ns, id, type, points, text bytes) each; with the CDR offset
# (mod 8) the run starts at, it fixes every byte's place, so a run is one struct.pack
Signature = tuple[tuple[str, int, int, int, int], ...]


class Layout(NamedTuple):
    """A run of markers as one struct: ``packer.pack(*values)`` with, per marker, the values
    (sec, nanosec, heads[i], *position, *orientation, *scale, *color, 0, 0, 0, n_points,
    *points (flat), MIDDLE, text bytes + 1, text bytes, tails[i])."""

    packer: struct.Struct
    stamps: tuple[int, ...]  # each marker's stamp offset from the run's start
    heads: tuple[bytes, ...]  # each marker's bytes from its stamp's end to its action
    tails: tuple[bytes, ...]  # each marker's bytes after its text


_LAYOUTS: dict[tuple[int, str, Signature], Layout] = {}
_MAX_LAYOUTS = 1024  # (text lengths vary: a few dozen in practice; a bound all the same)


def run_layout(start: int, frame_id: str, signature: Signature) -> Layout:
    """The struct of a run of markers of ``signature`` beginning at the 4-aligned CDR offset
    ``start`` (from the end of the encapsulation header; only start mod 8 matters), pads as
    zero bytes; cached."""
    key = (start % 8, frame_id, signature)
    layout = _LAYOUTS.get(key)
    if layout is None:
        if len(_LAYOUTS) >= _MAX_LAYOUTS:
            _LAYOUTS.clear()
        layout = _LAYOUTS[key] = _new_layout(start % 8, frame_id, signature)
    return layout


def _new_layout(start: int, frame_id: str, signature: Signature) -> Layout:
    fmt, stamps, heads, tails = ["<"], [], [], []
    at = start

    def put(code: str, size: int) -> None:
        nonlocal at
        fmt.append(code)
        at += size

    def align(size: int) -> None:
        pad = (-at) % size
        if pad:
            put(f"{pad}x", pad)

    for ns, marker_id, kind, n_points, n_text in signature:
        align(4)
        stamps.append(at - start)
        put("iI", 8)  # header.stamp
        head = _after_stamp(frame_id, ns, marker_id, kind)
        heads.append(head)
        put(f"{len(head)}s", len(head))
        align(8)
        put("10d4fiIB", 80 + 25)  # pose, scale, color, lifetime, frame_locked
        align(4)
        put("I", 4)  # points: count
        if n_points:
            align(8)
            put(f"{3 * n_points}d", 24 * n_points)
        put(f"{len(MIDDLE)}s", len(MIDDLE))  # (after a u32 or doubles: 4-aligned)
        put("I", 4)  # text: length with its NUL
        put(f"{n_text + 1}s", n_text + 1)  # (struct pads it with the NUL)
        tail = _TAILS[at % 4]
        tails.append(tail)
        put(f"{len(tail)}s", len(tail))
    return Layout(struct.Struct("".join(fmt)), tuple(stamps), tuple(heads), tuple(tails))


def _put_markers(
    out: bytearray, stamp: tuple[int, int], frame_id: str, markers: Sequence[MarkerLike]
) -> list[int]:
    """Append ``markers`` (stamped (sec, nanosec)) to a MarkerArray's bytes; the offsets of
    their stamps."""
    pad = (-(len(out) - 4)) % 4
    if pad:
        out += b"\x00" * pad
    texts = [m.text.encode() for m in markers]
    signature = tuple(
        (m.ns, m.id, m.kind, len(m.points), len(text))
        for m, text in zip(markers, texts, strict=True)
    )
    start = len(out) - 4
    layout = run_layout(start, frame_id, signature)
    values: list = []
    put = values.extend
    for m, text, head, tail in zip(markers, texts, layout.heads, layout.tails, strict=True):
        put(stamp)
        values.append(head)
        put(m.position)
        put(m.orientation)
        put(m.scale)
        put(m.color)
        points = m.points
        put((0, 0, 0, len(points)))  # lifetime, frame_locked; the points' count
        for point in points:
            put(point)
        put((MIDDLE, len(text) + 1, text, tail))
    out += layout.packer.pack(*values)
    return [start + 4 + at for at in layout.stamps]


def marker_array_cdr(stamp_ns: int, frame_id: str, markers: Sequence[MarkerLike]) -> bytes:
    """The CDR bytes of a MarkerArray of ``markers``, each stamped ``stamp_ns`` [ns] in
    ``frame_id``."""
    out = bytearray(CDR_LE)
    out += _U32.pack(len(markers))
    _put_markers(out, divmod(stamp_ns, _NS), frame_id, markers)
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
        self._stamps = _put_markers(block, (0, 0), frame_id, static)
        self._block = bytes(block)

    def encode(self, stamp_ns: int, markers: Sequence[MarkerLike]) -> bytes:
        """The CDR bytes of the MarkerArray of the static markers and then ``markers``."""
        sec, nanosec = divmod(stamp_ns, _NS)
        out = self.begin(sec, nanosec, len(markers))
        _put_markers(out, (sec, nanosec), self.frame_id, markers)
        return bytes(out)

    def begin(self, sec: int, nanosec: int, n_more: int) -> bytearray:
        """The static markers' bytes stamped, the count set for ``n_more`` after them, padded
        to where the next marker starts (CDR offset ``len(out) - 4``: a ``run_layout``'s
        start)."""
        out = bytearray(self._block)
        _U32.pack_into(out, 4, self.n_static + n_more)
        for at in self._stamps:
            _TIME.pack_into(out, at, sec, nanosec)
        pad = (-(len(out) - 4)) % 4
        if pad:
            out += b"\x00" * pad
        return out


__all__ = [
    "ARROW",
    "CUBE",
    "CYLINDER",
    "LINE_LIST",
    "LINE_STRIP",
    "MIDDLE",
    "SPHERE",
    "SPHERE_LIST",
    "TEXT_VIEW_FACING",
    "Layout",
    "MarkerArrayCdr",
    "MarkerLike",
    "Signature",
    "marker_array_cdr",
    "run_layout",
]
