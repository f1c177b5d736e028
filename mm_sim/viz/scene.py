"""The joint as a 3-D scene: physics parameters and one state in, shapes (markers) out.

Frame ``base`` (ROS convention: z up): the link's pivot at the origin, the link turning in the
x-z plane about +y, phi = 0 upright (+z), pi/2 horizontal (+x), so a point at distance s on
the link is s (sin phi, 0, cos phi). The lead screw stands on the upright axis, ``SCREW_Y``
behind the link's plane, and its nut sits at height a. The spring (zero free length) joins the
anchor at radius r on the link to the nut. That is the geometry of the physics: the spring's
energy k |d|^2 / 2, with d = (r sin phi, SCREW_Y, r cos phi - a), gives the torque
-k a r sin(phi) on the link and the force k (a - r cos phi) along the screw (the y offset adds
a constant to |d|^2 only), so what is drawn is what the plant integrates.

Sizes come from the plant's physics (``JointGeometry.from_params``: l, r, the nut's travel,
both stops; a longer link is drawn longer); the payload is a steel sphere of the true mass;
colours show state: the link red while a supervisor holds it, the spring from blue (slack) to
red (its force at full travel), the nut's target (the balance point of the estimate
m_hat g l / (k r)) as a translucent ghost; a text line gives angle, error and m_hat.

``JointScene(geometry).shapes(state)`` gives the markers (``Shape``: what
``mm_msgs_py.marker_cdr`` encodes); the static ones are built once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from mm_msgs_py import marker_cdr as mk
from mm_sim.model.params import PlantParams

FRAME = "base"
SCREW_Y = -0.05  # m: the screw's offset behind the link's plane (drawn apart, same physics)
LINK_DIAMETER = 0.02  # m
SCREW_DIAMETER = 0.008  # m
NUT_SIZE = (0.03, 0.03, 0.015)  # m
STEEL_DENSITY = 7850.0  # kg/m^3: the payload drawn as a steel sphere of the true mass
MIN_PAYLOAD_DIAMETER = 0.015  # m (an empty gripper still shows)
SPRING_TURNS = 10
SPRING_WIDTH = 0.012  # m: the coil's half width
SCREW_OVERHANG = 0.02  # m of screw past the nut's upper stop
_IDENTITY = (0.0, 0.0, 0.0, 1.0)
# the coil's inner points: (fraction of the way from anchor to nut, offset across it [m])
COIL_STEPS = tuple(
    (i / (2 * SPRING_TURNS), SPRING_WIDTH if i % 2 else -SPRING_WIDTH)
    for i in range(1, 2 * SPRING_TURNS)
)
_Y_AXIS = (-math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5))  # turns a marker's z axis onto +y
STEEL = (0.55, 0.6, 0.68, 1.0)
LINK_OK = (0.2, 0.45, 0.8, 1.0)
LINK_HELD = (0.85, 0.1, 0.1, 1.0)
DARK = (0.25, 0.25, 0.28, 1.0)
NUT = (0.95, 0.7, 0.1, 1.0)
GHOST = (0.95, 0.7, 0.1, 0.3)
PAYLOAD = (0.3, 0.3, 0.3, 1.0)
WHITE = (1.0, 1.0, 1.0, 1.0)


class Shape(NamedTuple):
    """One marker (``mm_msgs_py.marker_cdr.MarkerLike``) in frame ``FRAME``, SI units (a
    NamedTuple: ~13 are made at every published instant)."""

    ns: str
    kind: int
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: tuple[float, float, float, float] = _IDENTITY
    scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    color: tuple[float, float, float, float] = WHITE
    points: tuple[tuple[float, float, float], ...] = ()
    text: str = ""
    id: int = 0


class SceneState(NamedTuple):
    """What the scene shows of one instant (SI units; NaN: not known)."""

    stamp_ns: int
    link_angle: float  # phi [rad]
    nut_position: float  # a [m]
    spring_force: float  # along the screw [N]
    payload_mass: float  # true [kg]
    reference: float = math.nan  # phi_d [rad]
    mass_estimate: float = math.nan  # m_hat [kg]
    held: bool = False  # a supervisor stopped or zeroed the arm


@dataclass(frozen=True)
class JointGeometry:
    """The joint's sizes [m, rad, N/m, m/s^2], from the plant's physics parameters."""

    link_length: float
    spring_radius: float
    spring_stiffness: float
    gravity: float
    link_min: float
    link_max: float
    nut_min: float
    nut_max: float

    @classmethod
    def from_params(cls, params: PlantParams) -> JointGeometry:
        lk, st = params.link, params.stops
        return cls(
            lk.link_length,
            lk.spring_radius,
            lk.spring_stiffness,
            lk.gravity,
            st.link_min,
            st.link_max,
            st.nut_min,
            st.nut_max,
        )

    def on_link(self, distance: float, phi: float) -> tuple[float, float, float]:
        """The point ``distance`` [m] from the pivot along the link at angle ``phi``."""
        return (distance * math.sin(phi), 0.0, distance * math.cos(phi))

    def nut_point(self, a: float) -> tuple[float, float, float]:
        return (0.0, SCREW_Y, a)

    def balance_point(self, mass: float) -> float:
        """a* = m g l / (k r) [m]."""
        return (
            mass * self.gravity * self.link_length / (self.spring_stiffness * self.spring_radius)
        )

    @property
    def max_spring_force(self) -> float:
        """k times the longest spring: nut at its upper stop, link hanging [N]."""
        return self.spring_stiffness * (self.nut_max + self.spring_radius)

    def spring_coil(self, phi: float, a: float) -> tuple[tuple[float, float, float], ...]:
        """The spring from its anchor to the nut as a zigzag (``SPRING_TURNS`` turns)."""
        x0, y0, z0 = self.on_link(self.spring_radius, phi)
        x1, y1, z1 = self.nut_point(a)
        dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
        # a unit vector across the spring in the link's plane (x-z): the zigzag's direction
        norm = math.hypot(dx, dz) or 1.0
        px, pz = -dz / norm, dx / norm
        inner = [(x0 + f * dx + w * px, y0 + f * dy, z0 + f * dz + w * pz) for f, w in COIL_STEPS]
        return ((x0, y0, z0), *inner, (x1, y1, z1))


def payload_diameter(mass: float) -> float:
    """The diameter [m] of a steel sphere of ``mass`` [kg]."""
    d = (6.0 * max(mass, 0.0) / (math.pi * STEEL_DENSITY)) ** (1.0 / 3.0)
    return max(d, MIN_PAYLOAD_DIAMETER)


def link_orientation(phi: float) -> tuple[float, float, float, float]:
    """The quaternion (x, y, z, w) turning +z onto the link at ``phi``: phi about +y."""
    return (0.0, math.sin(0.5 * phi), 0.0, math.cos(0.5 * phi))


def angle_of_orientation(q: tuple[float, float, float, float]) -> float:
    """The link angle [rad] of a ``link_orientation`` quaternion (its inverse)."""
    return 2.0 * math.atan2(q[1], q[3])


def spring_color(force: float, max_force: float) -> tuple[float, float, float, float]:
    """Blue (slack) to red (``max_force`` and beyond) by |force|."""
    f = min(abs(force) / max_force, 1.0) if max_force > 0 else 0.0
    return (f, 0.25, 1.0 - f, 1.0)


def state_text(state: SceneState) -> str:
    """``phi 90.00 deg  e +0.012 deg  m_hat 1.93 kg (m 2.00)``; unknowns as ``-``."""
    phi = math.degrees(state.link_angle)
    err = math.degrees(state.reference - state.link_angle)
    e_text = f"{err:+.3f} deg" if math.isfinite(err) else "-"
    m_text = f"{state.mass_estimate:.2f} kg" if math.isfinite(state.mass_estimate) else "-"
    held = "  HELD" if state.held else ""
    return f"phi {phi:.2f} deg  e {e_text}  m_hat {m_text} (m {state.payload_mass:.2f}){held}"


class JointScene:
    """The joint's markers for a state (see the module docstring)."""

    def __init__(self, geometry: JointGeometry) -> None:
        self.geometry = g = geometry
        screw_top = g.nut_max + SCREW_OVERHANG
        stop_ray = 0.3 * g.link_length
        stop_bar = 0.02  # m: half length of a nut stop's bar
        self.static: tuple[Shape, ...] = (
            Shape(
                "base", mk.CUBE, (0.0, 0.5 * SCREW_Y, -0.06), scale=(0.16, 0.16, 0.03), color=DARK
            ),
            Shape(
                "screw",
                mk.CYLINDER,
                (0.0, SCREW_Y, 0.5 * screw_top),
                scale=(SCREW_DIAMETER, SCREW_DIAMETER, screw_top),
                color=STEEL,
            ),
            Shape(
                "stops",
                mk.LINE_LIST,
                scale=(0.006, 0.0, 0.0),
                color=DARK,
                points=(
                    (0.0, 0.0, 0.0),
                    g.on_link(stop_ray, g.link_min),
                    (0.0, 0.0, 0.0),
                    g.on_link(stop_ray, g.link_max),
                    (-stop_bar, SCREW_Y, g.nut_min - 0.5 * NUT_SIZE[2]),
                    (stop_bar, SCREW_Y, g.nut_min - 0.5 * NUT_SIZE[2]),
                    (-stop_bar, SCREW_Y, g.nut_max + 0.5 * NUT_SIZE[2]),
                    (stop_bar, SCREW_Y, g.nut_max + 0.5 * NUT_SIZE[2]),
                ),
            ),
            # the micro motor turns the link through its gearbox at the pivot
            Shape(
                "micro_motor",
                mk.CYLINDER,
                (0.0, 0.035, 0.0),
                _Y_AXIS,
                scale=(0.035, 0.035, 0.04),
                color=DARK,
            ),
            # the macro motor drives the screw from its upper end (k_G = 1: on its axis)
            Shape(
                "macro_motor",
                mk.CYLINDER,
                (0.0, SCREW_Y, screw_top + 0.025),
                scale=(0.04, 0.04, 0.05),
                color=DARK,
            ),
        )
        self.max_force = g.max_spring_force
        self.text_at = (0.0, 0.0, g.link_length + 0.12)

    def shapes(self, state: SceneState) -> list[Shape]:
        """Every marker of the scene at ``state`` (the static ones first)."""
        return [*self.static, *self.moving(state)]

    def moving(self, state: SceneState) -> list[Shape]:
        """The markers that follow the state (``shapes`` without the static ones)."""
        g = self.geometry
        phi, a = state.link_angle, state.nut_position
        half = g.on_link(0.5 * g.link_length, phi)
        d = payload_diameter(state.payload_mass)
        out: list[Shape] = []
        out.append(
            Shape(
                "link",
                mk.CYLINDER,
                half,
                link_orientation(phi),
                (LINK_DIAMETER, LINK_DIAMETER, g.link_length),
                LINK_HELD if state.held else LINK_OK,
            )
        )
        out.append(
            Shape(
                "payload", mk.SPHERE, g.on_link(g.link_length, phi), scale=(d, d, d), color=PAYLOAD
            )
        )
        out.append(
            Shape(
                "spring",
                mk.LINE_STRIP,
                scale=(0.004, 0.0, 0.0),
                color=spring_color(state.spring_force, self.max_force),
                points=g.spring_coil(phi, a),
            )
        )
        out.append(Shape("nut", mk.CUBE, g.nut_point(a), scale=NUT_SIZE, color=NUT))
        if math.isfinite(state.mass_estimate):
            target = g.balance_point(state.mass_estimate)
            out.append(
                Shape("nut_target", mk.CUBE, g.nut_point(target), scale=NUT_SIZE, color=GHOST)
            )
        out.append(
            Shape(
                "text",
                mk.TEXT_VIEW_FACING,
                self.text_at,
                scale=(0.0, 0.0, 0.03),
                text=state_text(state),
            )
        )
        return out


__all__ = [
    "FRAME",
    "JointGeometry",
    "JointScene",
    "SceneState",
    "Shape",
    "angle_of_orientation",
    "link_orientation",
    "payload_diameter",
    "spring_color",
    "state_text",
]
