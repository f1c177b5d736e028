"""What the balancing and tracking nodes share: one voltage answer per feedback sample.

    motors/feedback --(MeasurementProcessor)--> Measurement --(law.update)--> voltage command

Each feedback stamp is answered exactly once: a repeated stamp (the lockstep plant re-sending a
pending sample) or an older one (out of order) is ignored, which is what lockstep relies on.
dt is the difference of consecutive stamps (the control period for the first sample). The
command is clamped to the amplifier's +-27.5 V before publishing. After each answer the node
publishes its internal state on ``~/state`` (sensor_msgs/JointState: ``name`` = signal names,
``position`` = values, stamp = the sample's) for recording and analysis.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from mm_control.measurement import Measurement, MeasurementConfig, MeasurementProcessor
from mm_msgs_py import topics
from mm_msgs_py.messages import MessageFormatError, MotorFeedback, ns_to_stamp
from mm_msgs_py.qos import STREAM_QOS, qos_for
from mm_msgs_py.units import Transmission

MAX_VOLTAGE = 27.5  # V, the amplifiers' supply (report table 5-3)
STATE_TOPIC = "~/state"


class ControllerNode(Node):
    """Base of the controller nodes: subclasses implement ``control(t, dt, measurement)``."""

    def __init__(
        self,
        node_name: str,
        command_topic: str,
        measurement: MeasurementConfig,
        transmission: Transmission,
        control_period: float,
        **kwargs: Any,
    ) -> None:
        super().__init__(node_name, **kwargs)
        self._processor = MeasurementProcessor(measurement, transmission)
        self._period = control_period
        self._last_stamp: int | None = None
        self.answered = 0
        self.ignored_repeats = 0
        self._command_pub = self.create_publisher(Float64, command_topic, qos_for(command_topic))
        self._state_pub = self.create_publisher(JointState, STATE_TOPIC, STREAM_QOS)
        self._command = Float64()
        self._state_msg = JointState()
        self.create_subscription(
            JointState, topics.MOTOR_FEEDBACK, self._on_feedback, qos_for(topics.MOTOR_FEEDBACK)
        )

    def control(self, t: float, dt: float, measurement: Measurement) -> float:
        """The voltage command for this sample [V]."""
        raise NotImplementedError

    def state_signals(self) -> tuple[Sequence[str], Sequence[float]]:
        """(names, values) of the internal state after the last ``control`` call."""
        return (), ()

    def _on_feedback(self, msg: JointState) -> None:
        try:
            fb = MotorFeedback.from_msg(msg)
        except MessageFormatError as err:
            self.get_logger().error(f"bad feedback ignored: {err}", throttle_duration_sec=5.0)
            return
        if self._last_stamp is not None and fb.stamp_ns <= self._last_stamp:
            self.ignored_repeats += 1  # answered already (a re-send) or out of order
            return
        dt = self._period if self._last_stamp is None else (fb.stamp_ns - self._last_stamp) * 1e-9
        self._last_stamp = fb.stamp_ns
        t = fb.stamp_ns * 1e-9
        measurement = self._processor.update(t, dt, fb)
        volts = self.control(t, dt, measurement)
        if not math.isfinite(volts):
            self.get_logger().error(
                "non-finite command replaced by 0 V", throttle_duration_sec=1.0
            )
            volts = 0.0
        self._command.data = min(max(volts, -MAX_VOLTAGE), MAX_VOLTAGE)
        self._command_pub.publish(self._command)
        self.answered += 1
        names, values = self.state_signals()
        if names:
            state = self._state_msg
            ns_to_stamp(fb.stamp_ns, state.header.stamp)
            state.name = list(names)
            state.position = [float(v) for v in values]
            self._state_pub.publish(state)
