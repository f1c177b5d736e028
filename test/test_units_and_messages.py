"""Unit conversions (counts <-> motor angle <-> joint coordinates), parameter validation and the
JointState views of ``motors/feedback`` and ``plant/ground_truth``."""

from __future__ import annotations

import math
import random
import re

import pytest

from mm_msgs_py.messages import (
    FEEDBACK_NAMES,
    GROUND_TRUTH_NAMES,
    GroundTruth,
    MessageFormatError,
    MotorFeedback,
)
from mm_msgs_py.units import Transmission
from mm_msgs_py.validation import ParameterError
from mm_sim.model.params import MotorParams

TWO_PI = 2.0 * math.pi
TR = Transmission()
COUNTS = [*range(-2000, 2001), -(10**6), 10**6, -1234567, 7654321, 2**31 - 1, -(2**31)]


# --- Transmission conversions -------------------------------------------------------------------
@pytest.mark.parametrize("cpt", [1, 512, 2048, 10000])
def test_counts_to_angle_to_counts_is_identity_including_negative_counts(cpt: int) -> None:
    tr = Transmission(counts_per_turn=cpt)
    for c in COUNTS:
        assert tr.counts(tr.motor_angle(c)) == c


@pytest.mark.parametrize("cpt", [512, 2048])
def test_counts_to_link_angle_and_nut_position_roundtrip(cpt: int) -> None:
    tr = Transmission(counts_per_turn=cpt)
    for c in COUNTS:
        assert tr.micro_counts(tr.link_angle_from_counts(c)) == c
        assert tr.macro_counts(tr.nut_position_from_counts(c)) == c


def test_link_angle_and_micro_motor_angle_are_inverse_and_scale_by_gear_ratio() -> None:
    rng = random.Random(3)
    for _ in range(1000):
        phi = rng.uniform(-math.pi, 2 * math.pi)
        beta = TR.micro_motor_angle(phi)
        assert beta == pytest.approx(410.0 * phi, rel=1e-15, abs=1e-12)
        assert TR.link_angle(beta) == pytest.approx(phi, rel=1e-14, abs=1e-15)


def test_nut_position_and_macro_motor_angle_are_inverse_and_scale_by_screw_lead() -> None:
    rng = random.Random(4)
    n = 0.00254 / TWO_PI
    assert TR.screw_lead == pytest.approx(n, rel=1e-15)
    for _ in range(1000):
        a = rng.uniform(-0.3, 0.3)
        theta = TR.macro_motor_angle(a)
        assert theta == pytest.approx(a / n, rel=1e-14, abs=1e-12)
        assert TR.nut_position(theta) == pytest.approx(a, rel=1e-14, abs=1e-17)


@pytest.mark.parametrize("cpt", [512, 2048])
def test_quantization_error_is_at_most_half_a_count(cpt: int) -> None:
    tr = Transmission(counts_per_turn=cpt)
    rng = random.Random(cpt)
    half_count = math.pi / cpt
    worst = 0.0
    for _ in range(20000):
        angle = rng.uniform(-5000.0, 5000.0)
        err = abs(tr.motor_angle(tr.counts(angle)) - angle)
        worst = max(worst, err)
        assert err <= half_count * (1 + 1e-9)
        # and in joint coordinates, through the gearing
        phi = angle / tr.micro_gear_ratio
        assert abs(tr.link_angle_from_counts(tr.micro_counts(phi)) - phi) <= (
            half_count / tr.micro_gear_ratio * (1 + 1e-9)
        )
        a = angle * tr.screw_lead
        assert abs(tr.nut_position_from_counts(tr.macro_counts(a)) - a) <= (
            half_count * tr.screw_lead * (1 + 1e-9)
        )
    # the bound is tight: the error gets close to half a count somewhere
    assert worst > 0.99 * half_count


def test_counts_floor_toward_minus_infinity_for_negative_angles() -> None:
    res = TR.count_resolution
    assert TR.counts(0.0) == 0
    assert TR.counts(-1e-12) == -1
    assert TR.counts(0.5 * res) == 0
    assert TR.counts(-0.5 * res) == -1
    assert TR.counts(-1.5 * res) == -2


# --- ParameterError ----------------------------------------------------------------------------
def _error_text(cls: type, **kwargs: object) -> str:
    with pytest.raises(ParameterError) as info:
        cls(**kwargs)
    return str(info.value)


@pytest.mark.parametrize(
    "value, shown",
    [(float("nan"), "nan"), (float("inf"), "inf"), (-0.5, "-0.5"), (2e3, "2000.0")],
)
def test_parameter_error_names_field_value_and_range_for_bad_numbers(
    value: float, shown: str
) -> None:
    text = _error_text(MotorParams, resistance=value)
    assert "MotorParams.resistance" in text
    assert shown in text
    assert "[0.001, 1000.0]" in text
    assert "ohm" in text


@pytest.mark.parametrize("value", ["21", None, [21.0], True])
def test_parameter_error_names_field_value_and_range_for_wrong_type(value: object) -> None:
    text = _error_text(MotorParams, resistance=value)
    assert "MotorParams.resistance" in text
    assert repr(value) in text
    assert "[0.001, 1000.0]" in text


@pytest.mark.parametrize("value", [512.5, 1.0000001, 0.25])
def test_parameter_error_names_field_value_and_range_for_non_integer_counts(value: float) -> None:
    text = _error_text(Transmission, counts_per_turn=value)
    assert "Transmission.counts_per_turn" in text
    assert repr(value) in text
    assert "[1, 10000000.0]" in text
    if value >= 1:  # in range, so the complaint is that it is not whole
        assert "whole number" in text


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_counts_per_turn_raises_parameter_error(value: float) -> None:
    text = _error_text(Transmission, counts_per_turn=value)
    assert "Transmission.counts_per_turn" in text
    assert "[1, 10000000.0]" in text


@pytest.mark.parametrize("value", [0, -512, 10**8])
def test_out_of_range_counts_per_turn_raises_parameter_error(value: int) -> None:
    text = _error_text(Transmission, counts_per_turn=value)
    assert "Transmission.counts_per_turn" in text
    assert repr(value) in text


def test_range_limits_themselves_are_accepted() -> None:
    assert MotorParams(resistance=1e-3).resistance == 1e-3
    assert MotorParams(resistance=1e3).resistance == 1e3
    assert Transmission(counts_per_turn=1).counts_per_turn == 1


# --- messages -----------------------------------------------------------------------------------
def _feedback() -> MotorFeedback:
    return MotorFeedback(
        stamp_ns=12_345_678_901,
        micro_counts=-184_321,
        macro_counts=37_155,
        micro_velocity=-123.456789,
        macro_velocity=0.1 + 0.2,
        micro_current=-0.3141592653589793,
        macro_current=2.718281828459045,
    )


def _ground_truth() -> GroundTruth:
    # every field a distinct value, so a swapped slot cannot roundtrip
    values = [math.pi / (k + 2) * (-1) ** k for k in range(len(GroundTruth._fields) - 1)]
    names = [f for f in GroundTruth._fields if f != "stamp_ns"]
    return GroundTruth(stamp_ns=3_000_000_001, **dict(zip(names, values, strict=True)))


def test_motor_feedback_roundtrips_through_joint_state() -> None:
    fb = _feedback()
    msg = fb.to_msg()
    assert tuple(msg.name) == FEEDBACK_NAMES == ("micro_motor", "macro_motor")
    assert list(msg.position) == [-184_321.0, 37_155.0]
    assert msg.header.stamp.sec == 12 and msg.header.stamp.nanosec == 345_678_901
    assert MotorFeedback.from_msg(msg) == fb


def test_ground_truth_roundtrips_through_joint_state() -> None:
    gt = _ground_truth()
    msg = gt.to_msg()
    assert tuple(msg.name) == GROUND_TRUTH_NAMES
    assert len(msg.position) == len(msg.velocity) == len(msg.effort) == len(GROUND_TRUTH_NAMES)
    # spot-check the documented layout
    assert msg.position[0] == gt.link_angle and msg.position[1] == gt.nut_position
    assert msg.effort[2] == gt.micro_current and msg.effort[3] == gt.macro_current
    assert msg.position[4] == gt.payload_mass
    assert GroundTruth.from_msg(msg) == gt


def test_to_msg_fills_a_given_message_in_place() -> None:
    from sensor_msgs.msg import JointState

    msg = JointState()
    out = _feedback().to_msg(msg)
    assert out is msg
    assert MotorFeedback.from_msg(msg) == _feedback()


@pytest.mark.parametrize(
    "names",
    [
        ["macro_motor", "micro_motor"],
        ["micro_motor"],
        ["micro_motor", "macro_motor", "link"],
        ["micro", "macro"],
    ],
)
def test_feedback_from_msg_with_wrong_names_raises_message_format_error(names: list[str]) -> None:
    msg = _feedback().to_msg()
    msg.name = names
    with pytest.raises(MessageFormatError):
        MotorFeedback.from_msg(msg)


def test_ground_truth_from_msg_with_wrong_names_raises_message_format_error() -> None:
    msg = _ground_truth().to_msg()
    msg.name = list(reversed(GROUND_TRUTH_NAMES))
    with pytest.raises(MessageFormatError):
        GroundTruth.from_msg(msg)
    with pytest.raises(MessageFormatError):
        MotorFeedback.from_msg(msg)


def test_feedback_from_msg_with_short_arrays_raises_message_format_error() -> None:
    msg = _feedback().to_msg()
    msg.effort = [1.0]
    with pytest.raises(MessageFormatError):
        MotorFeedback.from_msg(msg)


def test_feedback_decodes_from_raw_cdr_exactly_as_from_the_message():
    serialization = pytest.importorskip("rclpy.serialization")
    from mm_msgs_py.messages import MessageFormatError, MotorFeedback, motor_feedback_from_cdr

    for fb in (
        MotorFeedback(0, 0, 0, 0.0, 0.0, 0.0, 0.0),
        MotorFeedback(123_456_789_012, 37089, -5, 1.5, -2.25, 0.125, -3.0),
        MotorFeedback(10**15, -(2**40), 2**40, 1e300, -1e-300, float("inf"), 7.0),
    ):
        data = serialization.serialize_message(fb.to_msg())
        assert motor_feedback_from_cdr(data) == fb
    with pytest.raises(MessageFormatError):
        motor_feedback_from_cdr(data[:40])


def test_a_goal_takes_the_link_column_and_refuses_ragged_points():
    pytest.importorskip("trajectory_msgs")
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from mm_msgs_py.messages import goal_points_from_msg

    def goal(names, positions, velocities=(), nanosec=0):
        point = JointTrajectoryPoint(positions=list(positions), velocities=list(velocities))
        point.time_from_start.sec, point.time_from_start.nanosec = 2, nanosec
        return JointTrajectory(joint_names=names, points=[point])

    (p,) = goal_points_from_msg(goal(["wrist", "link"], [0.3, 1.2], [0.0, 0.5], 500_000_000))
    assert (p.position, p.velocity, p.time_from_start) == (1.2, 0.5, 2.5)
    for msg, fragment in [
        (goal(["link"], [1.2, 1.3]), "2 position(s) for the 1 joint(s)"),
        (goal(["wrist", "link"], [1.2]), "1 position(s) for the 2 joint(s)"),
        (goal(["link"], [1.2], [0.1, 0.2]), "2 velocities"),
        (goal(["link"], [1.2], nanosec=2_000_000_000), "not below 1e9"),
        (goal(["elbow"], [1.2]), "do not include 'link'"),
    ]:
        with pytest.raises(MessageFormatError, match=re.escape(fragment)):
            goal_points_from_msg(msg)
