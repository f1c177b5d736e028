"""The per-sample messages' CDR bytes (mm_msgs_py.cdr) are the messages rclpy would send.

Each encoder is checked against both readers a user has: rclpy's ``deserialize_message`` (what
every subscriber does) and rosbags' CDR reader (what the analysis and the outside checker do).
"""

from __future__ import annotations

import inspect
import math
import random
import struct
import time

import pytest

from mm_msgs_py.cdr import (
    CdrFormatError,
    JointStateCdr,
    clock_cdr,
    float64_cdr,
    float64_from_cdr,
)
from mm_msgs_py.messages import (
    FEEDBACK_NAMES,
    GROUND_TRUTH_NAMES,
    GroundTruth,
    MessageFormatError,
    MotorFeedback,
    joint_state_from_cdr,
    motor_feedback_from_cdr,
)
from mm_msgs_py.node_runtime import LogThrottle, without_timer_info

rclpy_serialization = pytest.importorskip("rclpy.serialization")
JointState = pytest.importorskip("sensor_msgs.msg").JointState
Float64 = pytest.importorskip("std_msgs.msg").Float64
Clock = pytest.importorskip("rosgraph_msgs.msg").Clock

LAYOUTS = [
    (FEEDBACK_NAMES, 2, 2, 2),
    (GROUND_TRUTH_NAMES, 9, 9, 9),
    (("t", "reference", "error", "mass_estimate", "safety_mode"), 5, 0, 0),  # a ~/state
    (("x",), 1, 0, 0),
    ((), 0, 0, 0),
    (("ab", "c"), 2, 1, 0),
    (("abc",), 0, 0, 3),
]


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_KILTED)


@pytest.mark.parametrize(("names", "n_pos", "n_vel", "n_eff"), LAYOUTS)
def test_a_joint_state_encodes_to_what_rclpy_and_rosbags_read_back(names, n_pos, n_vel, n_eff):
    rng = random.Random(len(names) * 7 + n_pos)
    values = [rng.uniform(-1e3, 1e3) for _ in range(n_pos + n_vel + n_eff)]
    stamp_ns = rng.randrange(0, 2**41)
    data = JointStateCdr(names, n_pos, n_vel, n_eff).encode(stamp_ns, values)
    msg = rclpy_serialization.deserialize_message(data, JointState)
    assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp_ns
    assert tuple(msg.name) == tuple(names)
    assert list(msg.position) == values[:n_pos]  # exact: the doubles are copied, not rounded
    assert list(msg.velocity) == values[n_pos : n_pos + n_vel]
    assert list(msg.effort) == values[n_pos + n_vel :]
    bag = _typestore().deserialize_cdr(data, "sensor_msgs/msg/JointState")
    assert list(bag.name) == list(names)
    assert [float(v) for v in bag.position] == values[:n_pos]
    assert [float(v) for v in bag.effort] == values[n_pos + n_vel :]
    # the hot-path decoder reads them too
    assert joint_state_from_cdr(data)[0] == stamp_ns
    encoder = JointStateCdr(names, n_pos, n_vel, n_eff)
    assert encoder.decode_values(data) == tuple(values)
    assert encoder.decode(data) == (stamp_ns, tuple(values))


def test_the_one_unpack_decoder_takes_only_its_own_layout():
    encoder = JointStateCdr(FEEDBACK_NAMES, 2, 2, 2)
    values = (5120.0, -77.0, 1.5, -2.25, 0.125, -3.0)
    other_frame = JointStateCdr(FEEDBACK_NAMES, 2, 2, 2, frame_id="base").encode(7, values)
    other_names = JointStateCdr(("micro_motor", "macro_motoR"), 2, 2, 2).encode(7, values)
    swapped = JointStateCdr(FEEDBACK_NAMES, 2, 1, 3).encode(7, values)
    for data in (other_frame, other_names, swapped, encoder.encode(7, values)[:-8]):
        assert encoder.decode(data) is None  # (a general decoder reads those)
    # the general feedback decoder still reads a frame id the plant does not write
    assert motor_feedback_from_cdr(other_frame) == MotorFeedback(7, 5120, -77, *values[2:])
    with pytest.raises(MessageFormatError):
        motor_feedback_from_cdr(other_names)


def test_the_same_feedback_bytes_are_decoded_once_and_equal_bytes_anew():
    fb = MotorFeedback(1_000_000, 3, -4, 0.5, -0.25, 1.0, 2.0)
    data = fb.to_cdr(fb.stamp_ns)
    first = motor_feedback_from_cdr(data)
    assert first == fb
    assert motor_feedback_from_cdr(data) is first  # one bus delivery, several controllers
    copy = bytes(bytearray(data))
    assert copy is not data and motor_feedback_from_cdr(copy) == fb
    changed = MotorFeedback(2_000_000, 3, -4, 0.5, -0.25, 1.0, 2.0)
    assert motor_feedback_from_cdr(changed.to_cdr(changed.stamp_ns)) == changed


def test_feedback_and_ground_truth_bytes_carry_exactly_their_messages():
    fb = MotorFeedback(1_234_567_890_123, 5120, -77, 1.5, -2.25, 0.125, -3.0)
    msg = rclpy_serialization.deserialize_message(fb.to_cdr(fb.stamp_ns), JointState)
    assert MotorFeedback.from_msg(msg) == fb
    truth = GroundTruth(*(float(k) * 0.5 - 3.0 for k in range(len(GroundTruth._fields))))
    truth = truth._replace(stamp_ns=42_000_000)
    msg = rclpy_serialization.deserialize_message(truth.to_cdr(truth.stamp_ns), JointState)
    assert GroundTruth.from_msg(msg) == truth
    assert tuple(msg.name) == GROUND_TRUTH_NAMES


@pytest.mark.parametrize("value", [0.0, -3.25, 27.5, 1e300, -math.inf])
def test_a_float64_round_trips_through_rclpy(value):
    data = float64_cdr(value)
    assert data == rclpy_serialization.serialize_message(Float64(data=value))
    assert float64_from_cdr(rclpy_serialization.serialize_message(Float64(data=value))) == value


def test_a_nan_command_stays_nan_for_the_amplifier_to_refuse():
    assert math.isnan(float64_from_cdr(float64_cdr(math.nan)))


def test_a_big_endian_float64_is_read_and_garbage_is_refused():
    assert float64_from_cdr(b"\x00\x00\x00\x00" + struct.pack(">d", 12.5)) == 12.5
    for bad in (b"", b"\x00\x01\x00\x00\x00", b"\x07\x07\x00\x00" + bytes(8)):
        with pytest.raises(CdrFormatError):
            float64_from_cdr(bad)


def test_the_clock_bytes_are_rclpys():
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = 12, 345
    assert clock_cdr(12 * 10**9 + 345) == rclpy_serialization.serialize_message(msg)


def test_a_wrong_size_joint_state_is_refused_by_its_decoder():
    encoder = JointStateCdr(FEEDBACK_NAMES, 2, 2, 2)
    data = encoder.encode(0, [0.0] * 6)
    with pytest.raises(CdrFormatError):
        encoder.decode_values(data[:-8])


def test_a_log_throttle_lets_one_line_through_per_period_and_counts_the_rest():
    throttle = LogThrottle(0.2)
    assert throttle.due()
    assert [throttle.due() for _ in range(5)] == [False] * 5
    assert throttle.and_more() == " (and 5 more since the last)"
    assert throttle.and_more() == ""
    time.sleep(0.21)
    assert throttle.due()


def test_a_timer_callback_without_timer_info_has_an_empty_declared_signature():
    fired = []
    callback = without_timer_info(lambda: fired.append(1))
    assert inspect.signature(callback).parameters == {}
    callback()
    assert fired == [1]


def test_diagnostics_bytes_are_what_rclpy_serializes_for_the_same_reports():
    from types import SimpleNamespace

    from diagnostic_msgs.msg import DiagnosticArray

    from mm_msgs_py.messages import diagnostic_status, diagnostics_cdr, ns_to_stamp

    reports = [
        SimpleNamespace(name="mm_plant: micro motor", level=0, message="ok", values={}),
        SimpleNamespace(
            name="mm_plant: timing",
            level=1,
            message="late commands: ünïcode",
            values={"late_micro_commands": 3, "watchdog_active": False, "rtf": 1.0 / 3.0},
        ),
        SimpleNamespace(name="x", level=2, message="", values={"a": "b", "cc": 1e-300}),
    ]
    stamp_ns = 1_797_911_292_394_889_597
    arr = DiagnosticArray()
    ns_to_stamp(stamp_ns, arr.header.stamp)
    arr.status = [diagnostic_status(r.name, r.level, r.message, r.values) for r in reports]
    data, reference = (
        diagnostics_cdr(stamp_ns, reports),
        rclpy_serialization.serialize_message(arr),
    )
    # the same layout (rclpy leaves its padding bytes unset, so compare the lengths and what
    # rclpy and rosbags read back, not the bytes)
    assert len(data) == len(reference)
    assert rclpy_serialization.deserialize_message(data, DiagnosticArray) == arr
    bag = _typestore().deserialize_cdr(data, "diagnostic_msgs/msg/DiagnosticArray")
    assert [s.message for s in bag.status] == [r.message for r in reports]
    assert [(kv.key, kv.value) for kv in bag.status[1].values] == [
        ("late_micro_commands", "3"),
        ("watchdog_active", "False"),
        ("rtf", "0.333333"),
    ]
    empty = rclpy_serialization.deserialize_message(diagnostics_cdr(0, []), DiagnosticArray)
    assert empty == DiagnosticArray()
