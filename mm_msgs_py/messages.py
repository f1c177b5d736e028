"""Typed views of the graph's JointState messages, and their conversion to and from ROS.

``motors/feedback`` (what the real arm's drivers give; the only thing controllers read):

    name     = [micro_motor, macro_motor]
    position = raw encoder counts (whole numbers, as float64)
    velocity = back-EMF velocity measured by the amplifier [rad/s, motor side]
    effort   = measured motor current [A]

``plant/ground_truth`` (for analysis and tests only, never read by a controller):

    name             position           velocity            effort
    link             phi [rad]          phi' [rad/s]        micro torque at the link [N m]
    nut              a [m]              a' [m/s]            spring force along the screw [N]
    micro_motor      beta [rad]         beta' [rad/s]       true current I_m [A]
    macro_motor      theta [rad]        theta' [rad/s]      true current I_M [A]
    payload          mass m [kg]        0                   0
    micro_amplifier  applied V_m [V]    commanded V_m [V]   current limit in force [A]
    macro_amplifier  applied V_M [V]    commanded V_M [V]   current limit in force [A]
    micro_period     peak |I_m| [A]     time above I_c [s]  thermal RMS current [A]
    macro_period     peak |I_M| [A]     time above I_c [s]  thermal RMS current [A]

Applied voltages are the means over the period just ended (the current limit varies the
voltage inside it); the peak |I| and the time above the continuous current I_c are over the
same period, at every instant; the current limit is the one in force for the next period.

The stamp is the sample time on the plant's clock (sim time in lockstep).
The ROS message packages are imported lazily, so the dataclasses work without ROS.
"""

from __future__ import annotations

import operator
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import chain
from typing import Any, NamedTuple

from mm_msgs_py.cdr import JointStateCdr, aligned, diagnostic_array_cdr
from mm_msgs_py.topics import LINK_JOINT, MACRO_MOTOR, MICRO_MOTOR, NUT_JOINT

FEEDBACK_NAMES = (MICRO_MOTOR, MACRO_MOTOR)
HARDWARE_ID = "mm_arm"  # the hardware_id of every DiagnosticStatus the nodes publish
GROUND_TRUTH_NAMES = (
    LINK_JOINT,
    NUT_JOINT,
    MICRO_MOTOR,
    MACRO_MOTOR,
    "payload",
    "micro_amplifier",
    "macro_amplifier",
    "micro_period",
    "macro_period",
)


FEEDBACK_CDR = JointStateCdr(FEEDBACK_NAMES, 2, 2, 2)
GROUND_TRUTH_CDR = JointStateCdr(GROUND_TRUTH_NAMES, 9, 9, 9)


class MessageFormatError(ValueError):
    """A message does not have the layout the contract gives."""


def stamp_to_ns(stamp: Any) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int, stamp: Any) -> Any:
    """Write integer nanoseconds into a builtin_interfaces/Time (in place) and return it."""
    stamp.sec, stamp.nanosec = divmod(int(ns), 1_000_000_000)
    return stamp


def _joint_state() -> Any:
    from sensor_msgs.msg import JointState

    return JointState()


def diagnostic_status(
    name: str, level: int, message: str, values: dict[str, Any], float_format: str = ".6g"
) -> Any:
    """A diagnostic_msgs/DiagnosticStatus of mm_arm: ``values`` as KeyValue text (floats in
    ``float_format``), ``level`` 0 OK, 1 WARN, 2 ERROR."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    return DiagnosticStatus(
        level=bytes([level]),
        name=name,
        message=message,
        hardware_id=HARDWARE_ID,
        values=[KeyValue(key=k, value=v) for k, v in key_values(values, float_format)],
    )


def key_values(values: dict[str, Any], float_format: str = ".6g") -> list[tuple[str, str]]:
    """``values`` as the (key, text) pairs of diagnostic KeyValues: floats in ``float_format``,
    anything else as ``str``."""
    return [
        (k, format(v, float_format) if isinstance(v, float) else str(v)) for k, v in values.items()
    ]


def diagnostics_cdr(stamp_ns: int, reports: Sequence[Any], float_format: str = ".6g") -> bytes:
    """The CDR bytes of the DiagnosticArray of ``reports`` (each with ``name``, ``level``,
    ``message`` and ``values`` as ``diagnostic_status`` takes them) at ``stamp_ns``: the same
    message, without building it as objects."""
    return diagnostic_array_cdr(
        stamp_ns,
        [
            (r.level, r.name, r.message, HARDWARE_ID, key_values(r.values, float_format))
            for r in reports
        ],
    )


def _check_names(msg: Any, expected: tuple[str, ...]) -> None:
    names = tuple(msg.name)
    if names != expected:
        raise MessageFormatError(f"JointState names {names} != expected {expected}")
    for field_name in ("position", "velocity", "effort"):
        if len(getattr(msg, field_name)) != len(expected):
            raise MessageFormatError(
                f"JointState.{field_name} has {len(getattr(msg, field_name))} entries, "
                f"expected {len(expected)}"
            )


class MotorFeedback(NamedTuple):
    """One sample of ``motors/feedback``: raw counts, back-EMF velocity, measured current.

    A NamedTuple (immutable, typed, cheap to build: the plant makes one every period).
    """

    stamp_ns: int
    micro_counts: int
    macro_counts: int
    micro_velocity: float  # rad/s, back-EMF
    macro_velocity: float  # rad/s, back-EMF
    micro_current: float  # A, measured
    macro_current: float  # A, measured

    def to_msg(self, msg: Any | None = None) -> Any:
        msg = msg if msg is not None else _joint_state()
        ns_to_stamp(self.stamp_ns, msg.header.stamp)
        if len(msg.name) != len(FEEDBACK_NAMES):  # a reused message keeps its names
            msg.name = list(FEEDBACK_NAMES)
        msg.position = [float(self.micro_counts), float(self.macro_counts)]
        msg.velocity = [float(self.micro_velocity), float(self.macro_velocity)]
        msg.effort = [float(self.micro_current), float(self.macro_current)]
        return msg

    def to_cdr(self, stamp_ns: int) -> bytes:
        """The CDR bytes of ``to_msg()`` with the stamp ``stamp_ns`` (what the plant sends)."""
        return FEEDBACK_CDR.encode(stamp_ns, self[1:])

    @classmethod
    def from_msg(cls, msg: Any) -> MotorFeedback:
        _check_names(msg, FEEDBACK_NAMES)
        return cls(
            stamp_ns=stamp_to_ns(msg.header.stamp),
            micro_counts=round(msg.position[0]),
            macro_counts=round(msg.position[1]),
            micro_velocity=float(msg.velocity[0]),
            macro_velocity=float(msg.velocity[1]),
            micro_current=float(msg.effort[0]),
            macro_current=float(msg.effort[1]),
        )


class StateSignals(NamedTuple):
    """One ``~/state`` of a controller: the sample answered, the signal names, their values."""

    stamp_ns: int
    names: tuple[str, ...]
    values: tuple[float, ...]


class GroundTruth(NamedTuple):
    """One sample of ``plant/ground_truth`` (see the module docstring for the layout)."""

    stamp_ns: int
    link_angle: float  # phi, rad
    link_rate: float  # rad/s
    nut_position: float  # a, m
    nut_rate: float  # m/s
    micro_angle: float  # beta, rad
    micro_rate: float  # rad/s
    macro_angle: float  # theta, rad
    macro_rate: float  # rad/s
    micro_current: float  # A
    macro_current: float  # A
    micro_link_torque: float  # N m at the link
    spring_force_on_nut: float  # N along the screw
    payload_mass: float  # kg
    micro_voltage_applied: float  # V
    macro_voltage_applied: float  # V
    micro_voltage_command: float  # V
    macro_voltage_command: float  # V
    micro_current_limit: float  # A
    macro_current_limit: float  # A
    micro_current_peak: float  # A, max |I_m| inside the period
    macro_current_peak: float  # A
    micro_time_above_continuous: float  # s of the period with |I_m| above the continuous limit
    macro_time_above_continuous: float  # s
    micro_thermal_current: float  # A, the bridge's I^2 t (RMS) estimate
    macro_thermal_current: float  # A

    def to_msg(self, msg: Any | None = None) -> Any:
        msg = msg if msg is not None else _joint_state()
        ns_to_stamp(self.stamp_ns, msg.header.stamp)
        if len(msg.name) != len(GROUND_TRUTH_NAMES):  # a reused message keeps its names
            msg.name = list(GROUND_TRUTH_NAMES)
        msg.position, msg.velocity, msg.effort = self.arrays()
        return msg

    def to_cdr(self, stamp_ns: int) -> bytes:
        """The CDR bytes of ``to_msg()`` with the stamp ``stamp_ns`` (what the plant sends):
        ``arrays()`` concatenated, picked in one call (the plant sends one every period)."""
        return GROUND_TRUTH_CDR.encode(stamp_ns, _TRUTH_ARRAYS((*self, 0.0)))

    def arrays(self) -> tuple[list[float], list[float], list[float]]:
        """(position, velocity, effort) in the order of the module docstring's table."""
        position = [
            self.link_angle,
            self.nut_position,
            self.micro_angle,
            self.macro_angle,
            self.payload_mass,
            self.micro_voltage_applied,
            self.macro_voltage_applied,
            self.micro_current_peak,
            self.macro_current_peak,
        ]
        velocity = [
            self.link_rate,
            self.nut_rate,
            self.micro_rate,
            self.macro_rate,
            0.0,
            self.micro_voltage_command,
            self.macro_voltage_command,
            self.micro_time_above_continuous,
            self.macro_time_above_continuous,
        ]
        effort = [
            self.micro_link_torque,
            self.spring_force_on_nut,
            self.micro_current,
            self.macro_current,
            0.0,
            self.micro_current_limit,
            self.macro_current_limit,
            self.micro_thermal_current,
            self.macro_thermal_current,
        ]
        return position, velocity, effort

    @classmethod
    def from_msg(cls, msg: Any) -> GroundTruth:
        _check_names(msg, GROUND_TRUTH_NAMES)
        p, v, e = list(msg.position), list(msg.velocity), list(msg.effort)
        return cls(
            stamp_ns=stamp_to_ns(msg.header.stamp),
            link_angle=p[0],
            link_rate=v[0],
            nut_position=p[1],
            nut_rate=v[1],
            micro_angle=p[2],
            micro_rate=v[2],
            macro_angle=p[3],
            macro_rate=v[3],
            micro_current=e[2],
            macro_current=e[3],
            micro_link_torque=e[0],
            spring_force_on_nut=e[1],
            payload_mass=p[4],
            micro_voltage_applied=p[5],
            macro_voltage_applied=p[6],
            micro_voltage_command=v[5],
            macro_voltage_command=v[6],
            micro_current_limit=e[5],
            macro_current_limit=e[6],
            micro_current_peak=p[7],
            macro_current_peak=p[8],
            micro_time_above_continuous=v[7],
            macro_time_above_continuous=v[8],
            micro_thermal_current=e[7],
            macro_thermal_current=e[8],
        )


# ``GroundTruth.arrays()`` concatenated (position, velocity, effort) as one itemgetter over
# the fields and a trailing 0.0 (its unused slots), found from ``_arrays`` itself: each field of
# a probe holds its index + 1, so a 0.0 in the result is an unused slot.
_PROBE = GroundTruth(*range(1, len(GroundTruth._fields) + 1))
_TRUTH_ARRAYS = operator.itemgetter(
    *(int(v) - 1 if v else len(GroundTruth._fields) for v in chain(*_PROBE.arrays()))
)
del _PROBE


def _duration_to_s(d: Any) -> float:
    return int(d.sec) + int(d.nanosec) * 1e-9


def _s_to_duration(seconds: float, d: Any) -> Any:
    ns = round(seconds * 1e9)
    d.sec, d.nanosec = divmod(ns, 1_000_000_000)
    return d


@dataclass(frozen=True)
class GoalPoint:
    """One point of a ``goal``: link angle [rad] at time_from_start [s] after receipt."""

    position: float
    time_from_start: float
    velocity: float | None = None  # rad/s; None = the planner's default


def goal_points_from_msg(msg: Any) -> list[GoalPoint]:
    """The points of a ``goal`` JointTrajectory (joint ``link``); MessageFormatError if malformed.

    Velocities are optional per point (an empty ``velocities`` list means "planner default").
    """
    names = list(msg.joint_names)
    if LINK_JOINT not in names:
        raise MessageFormatError(f"goal joint_names {names} do not include {LINK_JOINT!r}")
    j = names.index(LINK_JOINT)  # (a goal for several joints: this node plans the link's)
    points = []
    for i, p in enumerate(msg.points):
        if len(p.positions) != len(names):
            raise MessageFormatError(
                f"goal point {i} has {len(p.positions)} position(s) for the "
                f"{len(names)} joint(s) {names}"
            )
        if len(p.velocities) not in (0, len(names)):
            raise MessageFormatError(
                f"goal point {i} has {len(p.velocities)} velocities for the "
                f"{len(names)} joint(s) {names} (give none or one per joint)"
            )
        if not 0 <= p.time_from_start.nanosec < 1_000_000_000:
            raise MessageFormatError(
                f"goal point {i}: time_from_start.nanosec = {p.time_from_start.nanosec} is "
                "not below 1e9"
            )
        velocity = float(p.velocities[j]) if len(p.velocities) > j else None
        points.append(
            GoalPoint(float(p.positions[j]), _duration_to_s(p.time_from_start), velocity)
        )
    if not points:
        raise MessageFormatError("goal has no points")
    return points


def goal_msg(points: list[GoalPoint]) -> Any:
    """A ``goal`` JointTrajectory for the planner (what a user or a scenario sends)."""
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    msg = JointTrajectory(joint_names=[LINK_JOINT])
    for gp in points:
        p = JointTrajectoryPoint(positions=[float(gp.position)])
        if gp.velocity is not None:
            p.velocities = [float(gp.velocity)]
        _s_to_duration(gp.time_from_start, p.time_from_start)
        msg.points.append(p)
    return msg


@dataclass(frozen=True)
class TrajectoryKnots:
    """The ``trajectory`` topic: a plan as knots of cubic Hermite segments (joint ``link``).

    header.stamp = the plan's start on the plant's clock; knot i is at start + times[i].
    """

    start_ns: int
    times: tuple[float, ...]  # s from the start
    positions: tuple[float, ...]  # rad
    velocities: tuple[float, ...]  # rad/s
    accelerations: tuple[float, ...]  # rad/s^2

    def to_msg(self) -> Any:
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        msg = JointTrajectory(joint_names=[LINK_JOINT])
        ns_to_stamp(self.start_ns, msg.header.stamp)
        for t, p, v, a in zip(
            self.times, self.positions, self.velocities, self.accelerations, strict=True
        ):
            point = JointTrajectoryPoint(positions=[p], velocities=[v], accelerations=[a])
            _s_to_duration(t, point.time_from_start)
            msg.points.append(point)
        return msg

    @classmethod
    def from_msg(cls, msg: Any) -> TrajectoryKnots:
        if list(msg.joint_names) != [LINK_JOINT]:
            raise MessageFormatError(f"trajectory joint_names {list(msg.joint_names)} != ['link']")
        pts = list(msg.points)
        if not pts or any(len(p.positions) != 1 or len(p.velocities) != 1 for p in pts):
            raise MessageFormatError("trajectory points need one position and one velocity each")
        return cls(
            start_ns=stamp_to_ns(msg.header.stamp),
            times=tuple(_duration_to_s(p.time_from_start) for p in pts),
            positions=tuple(float(p.positions[0]) for p in pts),
            velocities=tuple(float(p.velocities[0]) for p in pts),
            accelerations=tuple(
                float(p.accelerations[0]) if p.accelerations else 0.0 for p in pts
            ),
        )


def joint_state_from_cdr(
    data: bytes,
) -> tuple[int, tuple[str, ...], tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """(stamp_ns, names, position, velocity, effort) of a CDR-serialized sensor_msgs/JointState.

    For raw subscriptions on the per-sample hot path: a struct-level decode costs a few
    microseconds, where rclpy's conversion to Python message objects costs tens.
    """
    if data[1] != 1:  # encapsulation: CDR little endian
        raise MessageFormatError("JointState: only little-endian CDR is decoded here")
    sec, nanosec = struct.unpack_from("<iI", data, 4)
    (n,) = struct.unpack_from("<I", data, 12)
    offset = 16 + n  # frame_id string (length includes the NUL)
    offset = aligned(offset, 4)
    (count,) = struct.unpack_from("<I", data, offset)
    offset += 4
    names = []
    for _ in range(count):
        offset = aligned(offset, 4)
        (n,) = struct.unpack_from("<I", data, offset)
        names.append(data[offset + 4 : offset + 3 + n].decode())
        offset += 4 + n
    arrays = []
    for _ in range(3):
        offset = aligned(offset, 4)
        (n,) = struct.unpack_from("<I", data, offset)
        offset = aligned(offset + 4, 8) if n else offset + 4
        arrays.append(struct.unpack_from(f"<{n}d", data, offset))
        offset += 8 * n
    return sec * 1_000_000_000 + nanosec, tuple(names), arrays[0], arrays[1], arrays[2]


def feedback_stamp_from_cdr(data: bytes) -> int:
    """The header stamp [ns] of a CDR-serialized stamped message (its first 8 payload bytes)."""
    sec, nanosec = struct.unpack_from("<iI", data, 4)
    return sec * 1_000_000_000 + nanosec


_last_feedback: list[Any] = [None, None]  # (bytes, MotorFeedback) decoded last


def motor_feedback_from_cdr(data: bytes) -> MotorFeedback:
    """``MotorFeedback.from_msg`` for the raw CDR bytes of a ``motors/feedback`` sample.

    The plant's own layout (``FEEDBACK_CDR``) is read in one unpack; the same bytes object
    again (every node of a process gets the one the intra-process bus delivers) is not read
    again: the result is immutable, so it is shared."""
    last = _last_feedback
    if data is last[0]:
        return last[1]
    fast = FEEDBACK_CDR.decode(data)
    if fast is not None:
        stamp_ns, (p0, p1, v0, v1, e0, e1) = fast
        fb = MotorFeedback(stamp_ns, round(p0), round(p1), v0, v1, e0, e1)
        last[0], last[1] = data, fb
        return fb
    try:
        stamp_ns, names, pos, vel, eff = joint_state_from_cdr(data)
    except (struct.error, IndexError, UnicodeDecodeError) as err:
        raise MessageFormatError(f"feedback bytes do not decode as a JointState: {err}") from None
    if names != FEEDBACK_NAMES or not len(pos) == len(vel) == len(eff) == 2:
        raise MessageFormatError(f"JointState names {names} != expected {FEEDBACK_NAMES}")
    return MotorFeedback(stamp_ns, round(pos[0]), round(pos[1]), vel[0], vel[1], eff[0], eff[1])
