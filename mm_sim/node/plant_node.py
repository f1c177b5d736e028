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
          command both amplifiers are zeroed until commands return. Plant time k T is wall time
          w_k = (start) + k T: a late tick that catches up integrates each period k -> k+1
          with the commands received by w_(k+1) and decides the watchdog there, as a tick on
          time would have (a stalled plant process does not apply a command to the time it
          missed).

Faults (``mm_sim.faults``) come from the ``faults`` parameter (scheduled, YAML list) or, at run
time, from setting ``inject_fault`` (one YAML mapping; it starts now unless it says later).
Each fault's start and end go out on ``plant/faults``. A sample lost on its way (feedback
loss, the first samples of a latency) cannot be answered: in lockstep the amplifiers hold the
last commands for that period and the next sample follows at once, as in real time. A tripped
amplifier stays off until ``~/reset_amplifier`` (std_srvs/Trigger) is called.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from mm_msgs_py import topics
from mm_msgs_py.messages import diagnostic_status, ns_to_stamp
from mm_msgs_py.node_runtime import PeerTimeoutError, run_node, serve_trigger
from mm_msgs_py.qos import publisher_qos_for, qos_for
from mm_msgs_py.validation import ParameterError, check_value, spec_of
from mm_sim.diagnostics import OK, WARN, StatusReport, plant_statuses
from mm_sim.faults import FaultEvent, FaultInjector, fault_from_mapping, parse_faults
from mm_sim.params import InitialConditions
from mm_sim.plant import JointPlant
from mm_sim.plant_parameters import (
    PARAMETERS,
    RUNTIME_SETTABLE,
    plant_config,
    typed_value,
)

DIAGNOSTICS_PERIOD = 0.1  # s of plant time
MAX_CATCHUP = 20  # realtime: most periods integrated in one late tick
COMMAND_HISTORY = 256  # realtime: commands kept per motor (one a period) for a catch-up
LOST_BURST = 100  # lockstep: lost samples skipped in one callback before yielding
BURST_LOG_INTERVAL = 0.2  # s wall: at most one logged burst of bad commands per motor
MOTOR_NAMES = ("micro", "macro")


class PlantNode(Node):
    """The plant emulator node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("mm_plant", **kwargs)
        for name, (default, doc) in PARAMETERS.items():  # (types are checked here, not by
            # rclpy: a whole number for a float is fine, a wrong type is named with its range)
            descriptor = ParameterDescriptor(description=doc, dynamic_typing=True)
            self.declare_parameter(name, default, descriptor)
        values = {name: typed_value(name, self.get_parameter(name).value) for name in PARAMETERS}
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
        self.faults = FaultInjector(
            self.params.control_period,
            values["seed"],
            (self.params.micro.back_emf_constant, self.params.macro.back_emf_constant),
        )
        for fault in parse_faults(str(values["faults"])):
            self.faults.schedule(fault)
        if values["inject_fault"]:
            self.inject_fault(str(values["inject_fault"]))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.finished = False
        # In-process hook, called with the plant just before each new sample goes out (a
        # scenario runner injects its timed events here); None for a plain node.
        # Returning False holds the sample back until ``release_sample()``.
        self.on_sample: Callable[[JointPlant], bool | None] | None = None
        self.gated = False

        self._feedback_pub = self.create_publisher(
            JointState, topics.MOTOR_FEEDBACK, publisher_qos_for(topics.MOTOR_FEEDBACK)
        )
        self._truth_pub = self.create_publisher(
            JointState, topics.GROUND_TRUTH, publisher_qos_for(topics.GROUND_TRUTH)
        )
        self._diag_pub = self.create_publisher(
            DiagnosticArray, topics.DIAGNOSTICS, qos_for(topics.DIAGNOSTICS)
        )
        self._fault_pub = self.create_publisher(
            DiagnosticArray, topics.FAULTS, qos_for(topics.FAULTS)
        )
        serve_trigger(self, "~/reset_amplifier", self.reset_amplifiers)
        self._clock_pub = (
            self.create_publisher(Clock, topics.CLOCK, publisher_qos_for(topics.CLOCK))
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
        self._lost_in_a_row = 0
        self._lost_pending = False  # lockstep: a burst of lost samples to go on with
        self.feedback_published = 0
        self.samples_published = 0

        self._micro: float | None = None  # answer to the pending sample (lockstep)
        self._macro: float | None = None
        self._held = [0.0, 0.0]  # lockstep: the last commands, held over a lost sample
        # realtime: (wall arrival, volts) of each motor's recent commands, oldest first; the
        # first one is in force at the wall time of the last period integrated, the last one
        # is the newest command
        self._commands = [self._command_history(time.monotonic()) for _ in range(2)]
        self.late_commands = [0, 0]
        self._burst: list[list[Any] | None] = [None, None]  # [kind, commands, logged]
        self._burst_logged = [-math.inf, -math.inf]  # wall time of each motor's last burst log
        self._bursts_unlogged = [0, 0]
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
        faults = []
        for change in changes:
            if change.name not in RUNTIME_SETTABLE:
                return SetParametersResult(
                    successful=False, reason=f"{change.name} is read-only at run time"
                )
            try:
                if change.name == "inject_fault":
                    if not isinstance(change.value, str):
                        raise ParameterError(
                            f"inject_fault must be a YAML string, got {change.value!r}"
                        )
                    if change.value.strip():
                        faults.append(self._parse_injection(change.value))
                else:
                    check_value(change.name, change.value, spec_of(InitialConditions, change.name))
            except ParameterError as err:
                return SetParametersResult(successful=False, reason=str(err))
        for change in changes:  # all valid: apply
            if change.name == "payload_mass":
                self.plant.set_payload_mass(float(change.value))
                self.get_logger().info(
                    f"payload mass -> {change.value} kg at t={self.plant.time:.3f} s"
                )
        for fault in faults:
            self._schedule_now(fault)
        return SetParametersResult(successful=True)

    def published_counts(self) -> dict[str, int]:
        """Messages this node published, by resolved topic (compare with a recording)."""
        counts = {
            self._truth_pub.topic_name: self.samples_published,
            self._feedback_pub.topic_name: self.feedback_published + self.resends,
        }
        if self._clock_pub is not None:
            counts[self._clock_pub.topic_name] = self.samples_published
        return counts

    # --- faults ----------------------------------------------------------------------------
    def _parse_injection(self, text: str) -> Any:
        import yaml

        try:
            raw = yaml.safe_load(text)
        except yaml.YAMLError as err:
            raise ParameterError(f"inject_fault: not YAML: {err}") from None
        fault = fault_from_mapping(raw, "inject_fault")
        now = self.plant.time
        if ("start" in raw or "t" in raw) and fault.start < now - 1e-12:
            raise ParameterError(
                f"inject_fault: start {fault.start} s is in the past (plant time {now:.4f} s)"
            )
        return fault

    def _schedule_now(self, fault: Any) -> None:
        fault = self.faults.schedule_now(fault, self.plant.time + self.params.control_period)
        self.get_logger().warning(f"fault scheduled: {fault.summary()}")

    def inject_fault(self, text: str) -> None:
        """Inject one fault given as YAML (what setting ``inject_fault`` does)."""
        self._schedule_now(self._parse_injection(text))

    def reset_amplifiers(self) -> str:
        """Clear a latched amplifier trip (both bridges); the message says what was reset."""
        amplifiers = (("micro", self.plant.micro_amplifier), ("macro", self.plant.macro_amplifier))
        reset = [name for name, amp in amplifiers if amp.reset()]
        message = (
            f"{' and '.join(reset)} amplifier reset at t={self.plant.time:.3f} s"
            if reset
            else "no amplifier was tripped"
        )
        self.get_logger().info(message)
        return message

    def _publish_fault_events(self, events: list[FaultEvent], offset_ns: int) -> None:
        arr = DiagnosticArray()
        ns_to_stamp(offset_ns + events[0].stamp_ns, arr.header.stamp)
        for ev in events:
            values = {"event": ev.event, "index": ev.index, **ev.fault.summary()}
            values["at"] = ev.stamp_ns * 1e-9
            arr.status.append(
                diagnostic_status(
                    f"mm_plant: fault {ev.index} {ev.fault.kind}",
                    WARN if ev.event == "start" else OK,
                    ev.event,
                    values,
                    float_format=".9g",  # plant time to the nanosecond
                )
            )
            self.get_logger().warning(
                f"fault {ev.index} {ev.fault.kind} {ev.event} at t={ev.stamp_ns * 1e-9:.3f} s"
            )
        self._fault_pub.publish(arr)

    def _follow_payload_drops(self, events: list[FaultEvent]) -> None:
        """The ``payload_mass`` parameter says the true payload: after a drop, the mass left."""
        for ev in events:
            if ev.fault.kind == "payload_drop" and ev.event == "start":
                self.set_parameters([Parameter("payload_mass", value=float(ev.fault.mass))])

    # --- commands ----------------------------------------------------------------------
    def _on_micro(self, msg: Float64) -> None:
        self._on_command(0, msg.data)

    def _on_macro(self, msg: Float64) -> None:
        self._on_command(1, msg.data)

    def _bad_command(self, motor: int, volts: float, now: float) -> None:
        """Log a burst of invalid (NaN/inf) or clamped commands once, at its first command
        (at most one burst start per motor and BURST_LOG_INTERVAL s; the rest are counted)."""
        kind = "invalid" if not math.isfinite(volts) else "clamped"
        burst = self._burst[motor]
        if burst is not None and burst[0] == kind:
            burst[1] += 1
            return
        if burst is not None:
            self._end_burst(motor)
        logged = now - self._burst_logged[motor] >= BURST_LOG_INTERVAL
        self._burst[motor] = [kind, 1, logged]
        if not logged:
            self._bursts_unlogged[motor] += 1
            return
        self._burst_logged[motor] = now
        unlogged, self._bursts_unlogged[motor] = self._bursts_unlogged[motor], 0
        self.get_logger().warning(
            f"{MOTOR_NAMES[motor]} command {volts!r} V: "
            + ("0 V applied" if kind == "invalid" else "clamped to the supply")
            + " (counted in plant/diagnostics)"
            + (f"; {unlogged} short burst(s) before it not logged" if unlogged else "")
        )

    def _end_burst(self, motor: int) -> None:
        kind, count, logged = self._burst[motor]
        self._burst[motor] = None
        if logged:
            self.get_logger().info(
                f"{MOTOR_NAMES[motor]} commands valid again after {count} {kind} one(s)"
            )

    def _on_command(self, motor: int, volts: float) -> None:
        arrived = time.monotonic()
        if not abs(volts) <= self.params.amplifier.max_voltage:  # also NaN
            # the amplifier applies 0 V (NaN/inf) or clamps, and counts it in diagnostics;
            # the log says so once per burst
            self._bad_command(motor, volts, arrived)
        elif self._burst[motor] is not None:
            self._end_burst(motor)
        if self.mode == "realtime":
            self._commands[motor].append((arrived, volts))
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
            self._held = [v_m, v_M]  # held over a period whose sample is lost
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
        if self._lost_pending:  # lockstep: go on after a long burst of lost samples
            self._lost_pending = False
            self._skip_lost_sample()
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
                    # the newest commands before sample 0 count as received then
                    self._commands = [self._command_history(now, c[-1][1]) for c in self._commands]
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
        (a late tick does not slow plant time down); only the newest sample is published.
        More than MAX_CATCHUP periods behind counts as an overrun.

        Each period k -> k+1 gets the commands in force at its wall time w_(k+1) (the time
        of the tick that would have integrated it), and the watchdog is decided there: in a
        catch-up after a stall of this process, commands that arrived after w_(k+1) do not
        reach back to period k. The newest period of a tick on time takes the commands
        received by now, as a single-period tick always has."""
        if self.finished:
            return
        now = time.monotonic()
        period = self.params.control_period
        due = math.floor((now - self._rt_start_wall) / period) - self.plant.step_index
        if due <= 0:
            return
        behind = due > MAX_CATCHUP
        if behind:
            self.overruns += 1
            self.get_logger().warning(
                f"real time overrun: {due} periods behind", throttle_duration_sec=5.0
            )
            due = MAX_CATCHUP
        for motor, commands in enumerate(self._commands):
            if now - commands[-1][0] > period * 1.5:  # the newest command is old
                self.late_commands[motor] += 1
        for step in range(due):
            if step == due - 1 and not behind:
                wall = now
            else:
                wall = self._rt_start_wall + (self.plant.step_index + 1) * period
            self._advance(*self._commands_in_force(wall))
            if self.finished:
                return
            if step < due - 1:
                self.faults.observe(self.plant.feedback)  # measured, never sent
        self._publish_sample()

    @staticmethod
    def _command_history(arrived: float, volts: float = 0.0) -> deque[tuple[float, float]]:
        return deque([(arrived, volts)], maxlen=COMMAND_HISTORY)

    def _commands_in_force(self, wall: float) -> tuple[float, float]:
        """Realtime: the voltages for the period integrated at wall time ``wall`` (which only
        increases from call to call): each motor's last command received by then, or 0 V on
        both while the watchdog is active (either command older than the timeout there).
        Commands older than the one in force are dropped. (Should more than COMMAND_HISTORY
        commands have arrived since, the oldest kept one stands in, as fresh.)"""
        for commands in self._commands:
            while len(commands) > 1 and commands[1][0] <= wall:
                commands.popleft()
        (t_m, v_m), (t_M, v_M) = (commands[0] for commands in self._commands)
        if wall - t_m > self._watchdog_timeout or wall - t_M > self._watchdog_timeout:
            if not self._watchdog_active:
                self._watchdog_active = True
                self.watchdog_trips += 1
                self.get_logger().warning("watchdog: no commands, amplifiers zeroed")
            return 0.0, 0.0
        if self._watchdog_active:
            self._watchdog_active = False
            self.get_logger().info("watchdog: commands back, amplifiers resume")
        return v_m, v_M

    # --- shared ----------------------------------------------------------------------
    def _advance(self, v_m: float, v_M: float) -> None:
        self.faults.before_period(self.plant)
        self.plant.step(v_m, v_M)
        if self.duration and self.plant.time >= self.duration - 0.5 * self.params.control_period:
            self._publish_sample()
            self.finished = True
            self.get_logger().info(f"duration reached at t={self.plant.time:.3f} s")

    def _time_origin_ns(self) -> int:
        """The node-clock stamp of plant t = 0 (0 in lockstep: the stamps are plant time)."""
        return self._rt_start_ns  # (set when real time starts; 0 otherwise)

    def _publish_sample(self, resend: bool = False) -> None:
        if not resend:
            self.resends_for_sample = 0
        self._sent_wall = time.monotonic() if not resend else self._sent_wall
        if self.on_sample is not None and not resend and self.on_sample(self.plant) is False:
            self.gated = True  # the in-process runner holds this sample back for now
            return
        self._emit_and_go_on(resend)

    def release_sample(self) -> None:
        """Publish the sample the ``on_sample`` hook held back (no-op if none)."""
        if self.gated:
            self.gated = False
            self._sent_wall = time.monotonic()
            self._emit_and_go_on(resend=False)

    def _emit_and_go_on(self, resend: bool) -> None:
        if self._emit(resend) or resend or self.mode != "lockstep" or self.finished:
            self._lost_in_a_row = 0
            return
        # Lockstep and the sample was lost on its way: nobody can answer it. The amplifiers
        # hold the last commands for this period (as in real time) and the next sample follows.
        self._lost_in_a_row += 1
        if self._lost_in_a_row >= LOST_BURST:  # yield to the executor; _supervise goes on
            self._lost_in_a_row = 0
            self._lost_pending = True
            return
        self._skip_lost_sample()

    def _skip_lost_sample(self) -> None:
        self._advance(*self._held)
        if not self.finished:
            self._publish_sample()

    def _emit(self, resend: bool) -> bool:
        """Publish the present sample; False if its feedback was lost on the way."""
        offset = self._time_origin_ns()
        stamp = offset + self.plant.stamp_ns
        if resend:  # the same message again
            self._feedback_pub.publish(self._feedback_msg)
            return True
        if self._clock_pub is not None:
            ns_to_stamp(stamp, self._clock_msg.clock)
            self._clock_pub.publish(self._clock_msg)
        sample = self.faults.deliver(self.plant.feedback)
        events = self.faults.drain_events() if self.faults.events else None
        truth = self.plant.ground_truth.to_msg(self._truth_msg)
        ns_to_stamp(stamp, truth.header.stamp)
        self._truth_pub.publish(truth)
        self.samples_published += 1
        if events:
            self._publish_fault_events(events, offset)
            self._follow_payload_drops(events)
        if self.plant.step_index % self._diag_every == 0:
            self._publish_diagnostics(stamp)
        if sample is None:
            return False
        fb = sample.to_msg(self._feedback_msg)
        ns_to_stamp(offset + sample.stamp_ns, fb.header.stamp)
        self._feedback_pub.publish(fb)
        self.feedback_published += 1
        return True

    def _publish_diagnostics(self, stamp_ns: int) -> None:
        arr = DiagnosticArray()
        ns_to_stamp(stamp_ns, arr.header.stamp)
        timing = StatusReport(
            topics.TIMING_STATUS,
            0,
            self.mode,
            {
                "resends": self.resends,
                "overruns": self.overruns,
                "late_micro_commands": self.late_commands[0],
                "late_macro_commands": self.late_commands[1],
                "watchdog_trips": self.watchdog_trips,
                "watchdog_active": self._watchdog_active,
                "samples_published": self.samples_published,
                "feedback_published": self.feedback_published,
                topics.TIME_ORIGIN_KEY: self._time_origin_ns(),
            },
        )
        active = self.faults.active
        faults = StatusReport(
            "mm_plant: faults",
            1 if active else 0,
            ", ".join(f.kind for f in active) if active else "none active",
            {
                "scheduled": len(self.faults.faults),
                "active": len(active),
                "lost_feedback_samples": self.faults.lost_samples,
                "delayed_feedback_samples": self.faults.delayed_samples,
                "micro_motor_stuck": self.plant.locked_motors[0],
                "macro_motor_stuck": self.plant.locked_motors[1],
            },
        )
        for report in [*plant_statuses(self.plant), timing, faults]:
            arr.status.append(
                diagnostic_status(report.name, report.level, report.message, report.values)
            )
        self._diag_pub.publish(arr)


def main(args: list[str] | None = None) -> int:
    return run_node(PlantNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
