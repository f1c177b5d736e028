"""``mm_plant``: the joint's hardware (mechanics, amplifiers, encoders) as a ROS 2 node.

Publishes ``motors/feedback`` and ``plant/ground_truth`` once per control period (stamped with
the sample time), ``plant/diagnostics`` at 10 Hz of its own time, and ``/clock`` in lockstep.
Subscribes the two voltage commands, each held over the next period.

lockstep  The plant owns time (from 0). Sample k goes out; the plant waits for one message on
          each voltage topic; then it integrates to (k+1) T. Before sample 0 it waits for its
          peers (a feedback subscriber, a publisher on each command topic). A pending sample
          that is not answered within ``resend_period`` (wall time) is re-sent with the same
          stamp, which controllers ignore if they answered it already; after ``peer_timeout``
          the node fails with an error naming the silent topic(s).
realtime  A wall-clock timer steps the plant; the last command is held (zero-order hold); a
          period without a new command counts as late; after ``watchdog_timeout`` without any
          command both amplifiers are zeroed until commands return.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from mm_msgs_py import topics
from mm_msgs_py.messages import ns_to_stamp
from mm_msgs_py.node_runtime import PeerTimeoutError, run_node
from mm_msgs_py.qos import qos_for
from mm_msgs_py.units import Transmission
from mm_msgs_py.validation import ParameterError, check_value, spec_of
from mm_sim.diagnostics import StatusReport, plant_statuses
from mm_sim.params import InitialConditions, PlantParams, SensorParams
from mm_sim.plant import JointPlant

MODES = ("lockstep", "realtime")
DIAGNOSTICS_PERIOD = 0.1  # s of plant time
MAX_CATCHUP = 20  # realtime: most periods integrated in one late tick

# name: (default, description). Ranges come from the dataclass declarations.
PARAMETERS: dict[str, tuple[Any, str]] = {
    "payload_mass": (2.0, "true payload [kg]; settable at run time (a pick or place)"),
    "initial_link_angle": (math.pi / 2, "phi(0) [rad], 0 = upright"),
    "initial_nut_position": (0.184, "a(0) [m]"),
    "electrical_model": ("inductive", "inductive | quasi_static"),
    "control_period": (0.001, "T [s]"),
    "mode": ("lockstep", "lockstep | realtime"),
    "seed": (0, "seed of the sensor noise"),
    "duration": (0.0, "stop stepping at this plant time [s]; 0 = run until shut down"),
    "counts_per_turn": (512, "encoder resolution [counts per motor turn]"),
    "back_emf_noise_std": (0.02, "noise on the back-EMF voltage [V]; 0 = off"),
    "velocity_filter_time_constant": (0.002, "back-EMF velocity filter [s]; 0 = off"),
    "current_noise_std": (0.005, "noise on the measured current [A]; 0 = off"),
    "startup_timeout": (0.0, "lockstep: fail if peers are missing this long [s]; 0 = wait"),
    "min_feedback_subscribers": (1, "wait for this many feedback subscribers before sample 0"),
    "start_delay": (0.25, "wait this long [s wall] after the peers are found, before sample 0"),
    "peer_timeout": (10.0, "lockstep: fail when a command is this late [s wall]"),
    "resend_period": (0.2, "lockstep: re-send an unanswered sample after this [s wall]"),
    "watchdog_timeout": (0.05, "realtime: zero the amplifiers after this without commands [s]"),
}
RUNTIME_SETTABLE = {"payload_mass"}
POSITIVE_WALL_TIMES = ("peer_timeout", "resend_period", "watchdog_timeout")


def plant_config(values: dict[str, Any]) -> tuple[PlantParams, InitialConditions]:
    """Build and validate the model's parameters from the node's parameter values."""
    for name in POSITIVE_WALL_TIMES:
        if not isinstance(values[name], (int, float)) or not values[name] > 0:
            raise ParameterError(f"{name} = {values[name]!r} s must be a number > 0")
    if (
        not isinstance(values["min_feedback_subscribers"], int)
        or values["min_feedback_subscribers"] < 1
    ):
        raise ParameterError(
            f"min_feedback_subscribers = {values['min_feedback_subscribers']!r} must be an "
            "integer >= 1"
        )
    for name in ("startup_timeout", "duration", "start_delay"):
        if not isinstance(values[name], (int, float)) or not values[name] >= 0:
            raise ParameterError(f"{name} = {values[name]!r} s must be a number >= 0")
    if values["mode"] not in MODES:
        raise ParameterError(f"mode = {values['mode']!r} is not one of {MODES}")
    if not isinstance(values["seed"], int) or isinstance(values["seed"], bool):
        raise ParameterError(f"seed = {values['seed']!r} must be an integer")
    params = PlantParams(
        electrical_model=values["electrical_model"],
        control_period=float(values["control_period"]),
        transmission=Transmission(counts_per_turn=values["counts_per_turn"]),
        sensors=SensorParams(
            back_emf_noise_std=float(values["back_emf_noise_std"]),
            velocity_filter_time_constant=float(values["velocity_filter_time_constant"]),
            current_noise_std=float(values["current_noise_std"]),
        ),
    )
    initial = InitialConditions(
        link_angle=float(values["initial_link_angle"]),
        nut_position=float(values["initial_nut_position"]),
        payload_mass=float(values["payload_mass"]),
    )
    return params, initial


class PlantNode(Node):
    """The plant emulator node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("mm_plant", **kwargs)
        for name, (default, doc) in PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=doc))
        values = {name: self.get_parameter(name).value for name in PARAMETERS}
        self.params, initial = plant_config(values)
        self.mode: str = values["mode"]
        self.duration: float = float(values["duration"])
        self._startup_timeout = float(values["startup_timeout"])
        self._peer_timeout = float(values["peer_timeout"])
        self._resend_period = float(values["resend_period"])
        self._watchdog_timeout = float(values["watchdog_timeout"])
        self._min_subscribers = int(values["min_feedback_subscribers"])
        self._start_delay = float(values["start_delay"])
        self._peers_found_at: float | None = None
        self.plant = JointPlant(self.params, initial, seed=values["seed"])
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.finished = False
        # In-process hook, called with the plant just before each new sample goes out (a
        # scenario runner injects its timed events here); None for a plain node.
        # Returning False holds the sample back until ``release_sample()``.
        self.on_sample: Callable[[JointPlant], bool | None] | None = None
        self.gated = False

        self._feedback_pub = self.create_publisher(
            JointState, topics.MOTOR_FEEDBACK, qos_for(topics.MOTOR_FEEDBACK)
        )
        self._truth_pub = self.create_publisher(
            JointState, topics.GROUND_TRUTH, qos_for(topics.GROUND_TRUTH)
        )
        self._diag_pub = self.create_publisher(
            DiagnosticArray, topics.DIAGNOSTICS, qos_for(topics.DIAGNOSTICS)
        )
        self._clock_pub = (
            self.create_publisher(Clock, topics.CLOCK, qos_for(topics.CLOCK))
            if self.mode == "lockstep"
            else None
        )
        self.create_subscription(
            Float64,
            topics.MICRO_VOLTAGE_COMMAND,
            self._on_micro,
            qos_for(topics.MICRO_VOLTAGE_COMMAND),
        )
        self.create_subscription(
            Float64,
            topics.MACRO_VOLTAGE_COMMAND,
            self._on_macro,
            qos_for(topics.MACRO_VOLTAGE_COMMAND),
        )
        # Reused message objects: no allocation on the hot path.
        self._feedback_msg = JointState()
        self._truth_msg = JointState()
        self._clock_msg = Clock()
        self._diag_every = max(1, round(DIAGNOSTICS_PERIOD / self.params.control_period))

        self._micro: float | None = None  # answer to the pending sample (lockstep)
        self._macro: float | None = None
        self._held = [0.0, 0.0]  # last commands (realtime zero-order hold)
        self._last_command_wall = [time.monotonic()] * 2
        self.late_commands = [0, 0]
        self.watchdog_trips = 0
        self._watchdog_active = False
        self.resends = 0
        self.resends_for_sample = 0
        self.started = False
        self._created = time.monotonic()
        self._sent_wall = 0.0
        self._last_wait_log = 0.0

        self._rt_start_wall = 0.0  # realtime: monotonic time of sample 0
        self._rt_start_ns = 0  # realtime: node-clock stamp of sample 0
        self.overruns = 0  # realtime: ticks that fell more than MAX_CATCHUP periods behind
        self._supervise_timer = self.create_timer(0.02, self._supervise)
        self.get_logger().info(
            f"mm_plant up: mode={self.mode}, model={self.params.electrical_model}, "
            f"T={self.params.control_period} s, m={self.plant.payload_mass} kg, "
            f"phi0={math.degrees(initial.link_angle):.1f} deg, a0={initial.nut_position} m"
        )

    # --- parameters ----------------------------------------------------------------------
    def _on_set_parameters(self, changes: list[Any]) -> SetParametersResult:
        for change in changes:
            if change.name not in RUNTIME_SETTABLE:
                return SetParametersResult(
                    successful=False, reason=f"{change.name} is read-only at run time"
                )
            try:
                check_value(change.name, change.value, spec_of(InitialConditions, change.name))
            except ParameterError as err:
                return SetParametersResult(successful=False, reason=str(err))
        for change in changes:  # all valid: apply
            self.plant.set_payload_mass(float(change.value))
            self.get_logger().info(
                f"payload mass -> {change.value} kg at t={self.plant.time:.3f} s"
            )
        return SetParametersResult(successful=True)

    # --- commands ----------------------------------------------------------------------
    def _on_micro(self, msg: Float64) -> None:
        self._on_command(0, msg.data)

    def _on_macro(self, msg: Float64) -> None:
        self._on_command(1, msg.data)

    def _on_command(self, motor: int, volts: float) -> None:
        self._last_command_wall[motor] = time.monotonic()
        if not abs(volts) <= self.params.amplifier.max_voltage:  # also NaN
            # the amplifier applies 0 V (NaN/inf) or clamps, and counts it in diagnostics;
            # the log says so once per burst
            self.get_logger().warning(
                f"{('micro', 'macro')[motor]} command {volts!r} V: "
                + ("0 V applied" if not math.isfinite(volts) else "clamped to the supply"),
                throttle_duration_sec=1.0,
            )
        if self.mode == "realtime":
            self._held[motor] = volts
            return
        if not self.started or self.finished:
            return
        if motor == 0:
            if self._micro is not None:
                self.get_logger().warning(
                    "two micro commands for one sample: is a second controller publishing?",
                    throttle_duration_sec=5.0,
                )
            self._micro = volts
        else:
            if self._macro is not None:
                self.get_logger().warning(
                    "two macro commands for one sample: is a second controller publishing?",
                    throttle_duration_sec=5.0,
                )
            self._macro = volts
        if self._micro is not None and self._macro is not None:
            v_m, v_M = self._micro, self._macro
            self._micro = self._macro = None
            self._advance(v_m, v_M)
            if not self.finished:
                self._publish_sample()

    # --- lockstep ----------------------------------------------------------------------
    def _peers_missing(self) -> list[str]:
        missing = []
        have = self._feedback_pub.get_subscription_count()
        if have < self._min_subscribers:
            missing.append(
                f"{self._min_subscribers - have} more subscriber(s) on "
                f"{self._feedback_pub.topic_name}"
            )
        for topic in (topics.MICRO_VOLTAGE_COMMAND, topics.MACRO_VOLTAGE_COMMAND):
            if self.count_publishers(self.resolve_topic_name(topic)) == 0:
                missing.append(f"a publisher on {self.resolve_topic_name(topic)}")
        return missing

    def _supervise(self) -> None:
        now = time.monotonic()
        if self.finished:
            return
        if not self.started:
            missing = self._peers_missing()
            if not missing and self._peers_found_at is None:
                # discovery completes on both sides a little later: let it settle, so every
                # subscriber gets sample 0 itself rather than a re-send
                self._peers_found_at = now
            if not missing and now - self._peers_found_at >= self._start_delay:
                self.started = True
                self.get_logger().info(f"peers found: starting {self.mode} at t=0")
                if self.mode == "realtime":
                    self._rt_start_wall = now
                    self._rt_start_ns = self.get_clock().now().nanoseconds
                    self._last_command_wall = [now, now]
                    self._rt_timer = self.create_timer(
                        self.params.control_period, self._realtime_tick
                    )
                self._publish_sample()
                return
            if not missing:
                return
            self._peers_found_at = None
            waited = now - self._created
            if self._startup_timeout and waited > self._startup_timeout:
                raise PeerTimeoutError(
                    f"mm_plant: no peers after {waited:.1f} s; missing " + ", ".join(missing)
                )
            if now - self._last_wait_log > 5.0:
                self._last_wait_log = now
                self.get_logger().info("waiting for " + ", ".join(missing))
            return
        if self.mode == "realtime" or self.gated:
            return
        waited = now - self._sent_wall
        if waited > self._peer_timeout:
            silent = [
                self.resolve_topic_name(topic)
                for topic, answer in (
                    (topics.MICRO_VOLTAGE_COMMAND, self._micro),
                    (topics.MACRO_VOLTAGE_COMMAND, self._macro),
                )
                if answer is None
            ]
            raise PeerTimeoutError(
                f"mm_plant: no answer to the sample at t={self.plant.time:.3f} s for "
                f"{waited:.1f} s on " + ", ".join(silent)
            )
        if waited > self._resend_period * (1 + self.resends_for_sample):
            self.resends += 1
            self.resends_for_sample += 1
            self._publish_sample(resend=True)

    # --- realtime ----------------------------------------------------------------------
    def _realtime_tick(self) -> None:
        """Catch up with the wall clock: every period due since the last tick is integrated
        with the held commands (a late tick does not slow plant time down); only the newest
        sample is published. More than MAX_CATCHUP periods behind counts as an overrun."""
        if self.finished:
            return
        now = time.monotonic()
        period = self.params.control_period
        due = math.floor((now - self._rt_start_wall) / period) - self.plant.step_index
        if due <= 0:
            return
        if due > MAX_CATCHUP:
            self.overruns += 1
            self.get_logger().warning(
                f"real time overrun: {due} periods behind", throttle_duration_sec=5.0
            )
            due = MAX_CATCHUP
        stale = [now - t > self._watchdog_timeout for t in self._last_command_wall]
        for motor in (0, 1):
            if now - self._last_command_wall[motor] > period * 1.5:
                self.late_commands[motor] += 1
        if any(stale):
            if not self._watchdog_active:
                self._watchdog_active = True
                self.watchdog_trips += 1
                self.get_logger().warning("watchdog: no commands, amplifiers zeroed")
            v_m = v_M = 0.0
        else:
            if self._watchdog_active:
                self._watchdog_active = False
                self.get_logger().info("watchdog: commands back, amplifiers resume")
            v_m, v_M = self._held
        for _ in range(due):
            self._advance(v_m, v_M)
            if self.finished:
                return
        self._publish_sample()

    # --- shared ----------------------------------------------------------------------
    def _advance(self, v_m: float, v_M: float) -> None:
        self.plant.step(v_m, v_M)
        if self.duration and self.plant.time >= self.duration - 0.5 * self.params.control_period:
            self._publish_sample()
            self.finished = True
            self.get_logger().info(f"duration reached at t={self.plant.time:.3f} s")

    def _stamp_ns(self) -> int:
        if self.mode == "lockstep":
            return self.plant.stamp_ns
        return self._rt_start_ns + self.plant.stamp_ns

    def _publish_sample(self, resend: bool = False) -> None:
        if not resend:
            self.resends_for_sample = 0
        self._sent_wall = time.monotonic() if not resend else self._sent_wall
        if self.on_sample is not None and not resend and self.on_sample(self.plant) is False:
            self.gated = True  # the in-process runner holds this sample back for now
            return
        self._emit(resend)

    def release_sample(self) -> None:
        """Publish the sample the ``on_sample`` hook held back (no-op if none)."""
        if self.gated:
            self.gated = False
            self._sent_wall = time.monotonic()
            self._emit(resend=False)

    def _emit(self, resend: bool) -> None:
        stamp = self._stamp_ns()
        if self._clock_pub is not None and not resend:
            ns_to_stamp(stamp, self._clock_msg.clock)
            self._clock_pub.publish(self._clock_msg)
        fb = self.plant.feedback.to_msg(self._feedback_msg)
        ns_to_stamp(stamp, fb.header.stamp)
        if not resend:
            truth = self.plant.ground_truth.to_msg(self._truth_msg)
            ns_to_stamp(stamp, truth.header.stamp)
            self._truth_pub.publish(truth)
            if self.plant.step_index % self._diag_every == 0:
                self._publish_diagnostics(stamp)
        self._feedback_pub.publish(fb)

    def _publish_diagnostics(self, stamp_ns: int) -> None:
        arr = DiagnosticArray()
        ns_to_stamp(stamp_ns, arr.header.stamp)
        timing = StatusReport(
            "mm_plant: timing",
            0,
            self.mode,
            {
                "resends": self.resends,
                "overruns": self.overruns,
                "late_micro_commands": self.late_commands[0],
                "late_macro_commands": self.late_commands[1],
                "watchdog_trips": self.watchdog_trips,
                "watchdog_active": self._watchdog_active,
            },
        )
        for report in [*plant_statuses(self.plant), timing]:
            arr.status.append(
                DiagnosticStatus(
                    level=bytes([report.level]),
                    name=report.name,
                    message=report.message,
                    hardware_id="mm_arm",
                    values=[KeyValue(key=k, value=v) for k, v in report.key_values()],
                )
            )
        self._diag_pub.publish(arr)


def main(args: list[str] | None = None) -> int:
    return run_node(PlantNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
