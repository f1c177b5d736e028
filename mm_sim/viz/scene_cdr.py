"""The scene's MarkerArray as CDR bytes in one ``struct.pack``: what ``mm_viz`` publishes.

``SceneCdr(scene).encode(state)`` gives the bytes of
``MarkerArrayCdr(FRAME, scene.static).encode(state.stamp_ns, scene.moving(state))``
(``test_viz_bag`` holds them equal, state by state), at a fraction of its cost: ``mm_viz``'s
instants run in the thread of the 1 kHz loop when it shares a process with the plant, where a
cold instant of the general path (shapes as objects, then each marker's fields packed one by
one) cost about one loop period. Here the moving markers' values go straight into one flat
list for the layout of their run (``marker_cdr.run_layout``: fixed by whether the nut's
target is drawn and the text's length), computed by the same functions as
``JointScene.moving`` so the numbers are the same to the bit.
"""

from __future__ import annotations

import math

from mm_msgs_py import marker_cdr as mk
from mm_sim.viz.scene import (
    COIL_STEPS,
    FRAME,
    GHOST,
    LINK_DIAMETER,
    LINK_HELD,
    LINK_OK,
    NUT,
    NUT_SIZE,
    PAYLOAD,
    SCREW_Y,
    WHITE,
    JointScene,
    SceneState,
    link_orientation,
    payload_diameter,
    spring_color,
    state_text,
)

_NS = 1_000_000_000
_N_COIL = len(COIL_STEPS) + 2  # the spring's points: anchor, the coil's, nut
# the moving markers' (ns, id, type, points) in JointScene.moving's order; the target's optional
_LINK = ("link", 0, mk.CYLINDER, 0)
_PAYLOAD = ("payload", 0, mk.SPHERE, 0)
_SPRING = ("spring", 0, mk.LINE_STRIP, _N_COIL)
_NUT = ("nut", 0, mk.CUBE, 0)
_TARGET = ("nut_target", 0, mk.CUBE, 0)
_TEXT = ("text", 0, mk.TEXT_VIEW_FACING, 0)


class SceneCdr:
    """The scene's bytes at a state (see the module docstring)."""

    def __init__(self, scene: JointScene) -> None:
        self.scene = scene
        self._static = mk.MarkerArrayCdr(FRAME, scene.static)
        self._start = len(self._static.begin(0, 0, 0)) - 4  # the moving run's CDR offset
        self._layouts: dict[tuple[bool, int], mk.Layout] = {}

    def _layout(self, target: bool, n_text: int) -> mk.Layout:
        layout = self._layouts.get((target, n_text))
        if layout is None:
            runs = (_LINK, _PAYLOAD, _SPRING, _NUT, *((_TARGET,) if target else ()), _TEXT)
            signature = (*((*run, 0) for run in runs[:-1]), (*_TEXT, n_text))
            layout = self._layouts[target, n_text] = mk.run_layout(self._start, FRAME, signature)
        return layout

    def encode(self, state: SceneState) -> bytes:
        g = self.scene.geometry
        sec, nanosec = divmod(state.stamp_ns, _NS)
        phi, a = state.link_angle, state.nut_position
        target = math.isfinite(state.mass_estimate)
        text = state_text(state).encode()
        layout = self._layout(target, len(text))
        h, t, middle = layout.heads, layout.tails, mk.MIDDLE
        s, c = math.sin(phi), math.cos(phi)
        half, length = 0.5 * g.link_length, g.link_length
        d = payload_diameter(state.payload_mass)
        # the spring: anchor at r on the link, then the coil, then the nut (scene.spring_coil)
        x0, z0 = g.spring_radius * s, g.spring_radius * c
        dx, dy, dz = 0.0 - x0, SCREW_Y - 0.0, a - z0  # (as spring_coil: -0.0 stays 0.0)
        norm = math.hypot(dx, dz) or 1.0
        px, pz = -dz / norm, dx / norm
        coil = [x0, 0.0, z0]
        for f, w in COIL_STEPS:
            coil += (x0 + f * dx + w * px, 0.0 + f * dy, z0 + f * dz + w * pz)
        coil += (0.0, SCREW_Y, a)
        values = [
            *(sec, nanosec, h[0], half * s, 0.0, half * c, *link_orientation(phi)),
            *(LINK_DIAMETER, LINK_DIAMETER, length, *(LINK_HELD if state.held else LINK_OK)),
            *(0, 0, 0, 0, middle, 1, b"", t[0]),
            *(sec, nanosec, h[1], length * s, 0.0, length * c, 0.0, 0.0, 0.0, 1.0, d, d, d),
            *(*PAYLOAD, 0, 0, 0, 0, middle, 1, b"", t[1]),
            *(sec, nanosec, h[2], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.004, 0.0, 0.0),
            *(*spring_color(state.spring_force, self.scene.max_force), 0, 0, 0, _N_COIL),
            *coil,
            *(middle, 1, b"", t[2]),
            *(sec, nanosec, h[3], 0.0, SCREW_Y, a, 0.0, 0.0, 0.0, 1.0, *NUT_SIZE, *NUT),
            *(0, 0, 0, 0, middle, 1, b"", t[3]),
        ]
        k = 4
        if target:
            values += (sec, nanosec, h[4], 0.0, SCREW_Y, g.balance_point(state.mass_estimate))
            values += (0.0, 0.0, 0.0, 1.0, *NUT_SIZE, *GHOST, 0, 0, 0, 0, middle, 1, b"", t[4])
            k = 5
        values += (sec, nanosec, h[k], *self.scene.text_at, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.03)
        values += (*WHITE, 0, 0, 0, 0, middle, len(text) + 1, text, t[k])
        out = self._static.begin(sec, nanosec, k + 1)
        out += layout.packer.pack(*values)
        return bytes(out)


__all__ = ["SceneCdr"]
