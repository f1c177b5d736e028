"""``mm_plant``: the joint's hardware (mechanics, amplifiers, encoders) as a ROS 2 node.

Publishes ``motors/feedback`` and ``plant/ground_truth`` once per control period (stamped with
the sample time), ``plant/diagnostics`` at 10 Hz of its own time, and ``/clock`` in lockstep.
Subscribes the two voltage commands, each held over the next period.

lockstep  The plant owns time (from 0): sample k goes out, and the plant integrates to
          (k+1) T once one message on each voltage topic answered it
          (``LockstepStepping``: re-sends, lost samples, the peer timeout).
realtime  A wall-clock timer steps the plant and holds the last commands; a watchdog zeroes
          the amplifiers when they stop (``RealtimeStepping``: catch-up, late commands).

Before sample 0 the node waits for its peers (``min_feedback_subscribers`` on the feedback, a
publisher on each command topic) and ``start_delay`` more, if ``wait_for_peers`` (default: in
lockstep; a real-time plant publishes from the start, as the arm's driver does, its watchdog
holding both amplifiers at 0 V until commands come).

Faults (``mm_sim.model.faults``) come from the ``faults`` parameter (scheduled, YAML list) or, at
run time, from setting ``inject_fault`` (one YAML mapping; it starts now unless it says later).
Each fault's start and end go out on ``plant/faults``. A sample lost on its way (feedback
loss, the first samples of a latency) cannot be answered: in lockstep the amplifiers hold the
last commands for that period and the next sample follows at once, as in real time. A tripped
amplifier stays off until ``~/reset_amplifier`` (std_srvs/Trigger) is called.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RclpyClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from mm_msgs_py import topics
from mm_msgs_py.cdr import CdrFormatError, clock_cdr, float64_from_cdr
from mm_msgs_py.intra_process import sample_publisher, sample_subscription
from mm_msgs_py.messages import diagnostic_status, diagnostics_cdr, ns_to_stamp
from mm_msgs_py.node_runtime import (
    LogThrottle,
    PeerTimeoutError,
    run_node,
    serve_trigger,
    without_timer_info,
)
from mm_msgs_py.parameters import declare, finish_parameters
from mm_msgs_py.qos import (
    REALTIME_STREAM_DEPTH,
    STREAM_DEPTH,
    declare_stream_depth,
    publisher_qos_for,
    qos_for,
)
from mm_msgs_py.realtime_settings import declare_realtime
from mm_msgs_py.validation import ParameterError, check_value, spec_of
from mm_sim.model.faults import FaultEvent, FaultInjector, fault_from_mapping, parse_faults
from mm_sim.model.params import InitialConditions
from mm_sim.model.plant import JointPlant
from mm_sim.model.plant_parameters import (
    CONSTRAINTS,
    PARAMETERS,
    PHYSICS,
    RUNTIME_SETTABLE,
    default_for,
    limits_of,
    physics_doc,
    plant_config,
    read_only,
    typed_value,
    unknown_physics,
)
from mm_sim.node.command_log import BadCommandLog
from mm_sim.node.diagnostics import (
    OK,
    WARN,
    faults_status,
    physics_status,
    plant_statuses,
    timing_status,
)
from mm_sim.node.lockstep_stepping import LockstepStepping
from mm_sim.node.realtime_stepping import RealtimeStepping

DIAGNOSTICS_PERIOD = 0.1  # s of plant time
PHYSICS_EVERY = 10  # diagnostics messages: the physics status once a second


class PlantNode(Node):
    """The plant emulator node (see the module docstring)."""

    def __init__(self, peers_in_process: bool = False, **kwargs: Any) -> None:
        """``peers_in_process``: the controllers are built in this process too (``mm_stack``),
        so ``wait_for_peers`` defaults to true in real time as well."""
        super().__init__("mm_plant", **kwargs)
        # (types and ranges are checked here first, not by rclpy: a whole number for a float is
        # fine, a wrong type is named with its range); "mode" first: some defaults depend on it
        for name in ["mode", *(n for n in PARAMETERS if n != "mode"), *PHYSICS]:
            mode = self.get_parameter("mode").value if name != "mode" else "lockstep"
            default = PHYSICS[name] if name in PHYSICS else default_for(name, str(mode))
            if name == "wait_for_peers" and peers_in_process:
                default = True
            low, high, whole = limits_of(name) or (None, None, None)
            declare(
                self,
                name,
                default,
                physics_doc(name) if name in PHYSICS else PARAMETERS[name][1],
                low=low,
                high=high,
                integer=whole,
                read_only=read_only(name),
                constraints=CONSTRAINTS.get(name, ""),
            )
        unknown_physics(self._parameter_overrides)  # (rclpy keeps the overrides there)
        values = {name: typed_value(name, self.get_parameter(name).value) for name in PARAMETERS}
        values.update({name: self.get_parameter(name).value for name in PHYSICS})
        self.params, initial = plant_config(values)
        declare_realtime(self)  # thread_priority, cpu_affinity, ...: applied by run_nodes
        realtime = values["mode"] == "realtime"
        depth = declare_stream_depth(self, REALTIME_STREAM_DEPTH if realtime else STREAM_DEPTH)
        finish_parameters(self)  # ranges and read-only for `ros2 param describe`; typos warned
        self.mode: str = values["mode"]
        # real time publishes a sample's feedback before its ground truth and diagnostics (a
        # diagnostics message costs ~0.5 ms: the answers would miss the next tick)
        self._feedback_first = realtime
        self.duration: float = float(values["duration"])
        self._startup_timeout = float(values["startup_timeout"])
        self._min_subscribers = int(values["min_feedback_subscribers"])
        self._start_delay = float(values["start_delay"])
        self._wait_for_peers = bool(values["wait_for_peers"])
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
        self.finish_callbacks: list[Callable[[], None]] = []  # called when duration is reached
        # In-process hook, called with the plant just before each new sample goes out (a
        # scenario runner injects its timed events here); None for a plain node.
        # Returning False holds the sample back until ``release_sample()``.
        self.on_sample: Callable[[JointPlant], bool | None] | None = None
        self.gated = False

        # (per-sample topics: between the nodes of one process over the intra-process bus)
        self._feedback_pub = sample_publisher(
            self,
            JointState,
            topics.MOTOR_FEEDBACK,
            publisher_qos_for(topics.MOTOR_FEEDBACK, depth),
        )
        self._truth_pub = sample_publisher(
            self, JointState, topics.GROUND_TRUTH, publisher_qos_for(topics.GROUND_TRUTH, depth)
        )
        self._diag_pub = self.create_publisher(
            DiagnosticArray, topics.DIAGNOSTICS, qos_for(topics.DIAGNOSTICS)
        )
        self._fault_pub = self.create_publisher(
            DiagnosticArray, topics.FAULTS, qos_for(topics.FAULTS)
        )
        serve_trigger(self, "~/reset_amplifier", self.reset_amplifiers)
        self._clock_pub = (
            sample_publisher(self, Clock, topics.CLOCK, publisher_qos_for(topics.CLOCK, depth))
            if self.mode == "lockstep"
            else None
        )
        sample_subscription(
            self,
            Float64,
            topics.MICRO_VOLTAGE_COMMAND,
            self._on_micro,
            qos_for(topics.MICRO_VOLTAGE_COMMAND),
        )
        sample_subscription(
            self,
            Float64,
            topics.MACRO_VOLTAGE_COMMAND,
            self._on_macro,
            qos_for(topics.MACRO_VOLTAGE_COMMAND),
        )
        # The per-sample messages go out as CDR bytes (mm_msgs_py.cdr): no message objects on
        # the hot path; the last feedback is kept for a lockstep re-send.
        self._feedback_cdr = b""
        self._bad_command_bytes = LogThrottle(5.0)
        self._diag_every = max(1, round(DIAGNOSTICS_PERIOD / self.params.control_period))
        self._diagnostics_published = 0
        self._truth_every = int(values["ground_truth_decimation"])
        self.feedback_published = 0
        self.samples_published = 0  # samples sent (each has a /clock tick in lockstep)
        self.truth_published = 0
        self.started = False
        self.started_at = math.nan
        self._created = time.monotonic()
        self._last_wait_log = 0.0
        self._bad_commands = BadCommandLog(self.get_logger(), self.params.amplifier.max_voltage)
        self.stepping: LockstepStepping | RealtimeStepping = (
            RealtimeStepping(self, self.params.control_period, float(values["watchdog_timeout"]))
            if self.mode == "realtime"
            else LockstepStepping(
                self, float(values["resend_period"]), float(values["peer_timeout"])
            )
        )
        # The plant owns time: its timers run on the steady clock whatever ``use_sim_time``
        # says (on sim time they would wait for the /clock the plant itself publishes).
        self.steady = RclpyClock(clock_type=ClockType.STEADY_TIME)
        self._supervise_timer = self.create_timer(
            0.02, without_timer_info(self._supervise), clock=self.steady
        )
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
                    f"payload mass -> {change.value} kg at plant t={self.plant.time:.3f} s"
                )
        for fault in faults:
            self._schedule_now(fault)
        return SetParametersResult(successful=True)

    def published_counts(self) -> dict[str, int]:
        """Messages this node published, by resolved topic (compare with a recording)."""
        counts = {
            self._truth_pub.topic_name: self.truth_published,
            self._feedback_pub.topic_name: self.feedback_published + self.stepping.resends,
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
            f"{' and '.join(reset)} amplifier reset at plant t={self.plant.time:.3f} s"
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
                f"fault {ev.index} {ev.fault.kind} {ev.event} at "
                f"plant t={ev.stamp_ns * 1e-9:.3f} s"
            )
        self._fault_pub.publish(arr)

    def _follow_payload_drops(self, events: list[FaultEvent]) -> None:
        """The ``payload_mass`` parameter says the true payload: after a drop, the mass left."""
        for ev in events:
            if ev.fault.kind == "payload_drop" and ev.event == "start":
                self.set_parameters([Parameter("payload_mass", value=float(ev.fault.mass))])

    # --- commands ----------------------------------------------------------------------
    def _on_micro(self, data: bytes) -> None:
        self._on_command_cdr(0, data)

    def _on_macro(self, data: bytes) -> None:
        self._on_command_cdr(1, data)

    def _on_command_cdr(self, motor: int, data: bytes) -> None:
        # raw: a Float64 decoded from its bytes costs ~1 us, rclpy's message object ~5
        try:
            volts = float64_from_cdr(data)
        except CdrFormatError as err:
            if self._bad_command_bytes.due():
                self.get_logger().error(
                    f"command ignored: {err}" + self._bad_command_bytes.and_more()
                )
            return
        self._on_command(motor, volts)

    def _on_command(self, motor: int, volts: float) -> None:
        arrived = time.monotonic()
        # the amplifier applies 0 V (NaN/inf) or clamps, and counts it in diagnostics; the
        # log says so once per burst
        self._bad_commands.observe(motor, volts, arrived)
        self.stepping.on_command(motor, volts, arrived)

    # --- start ---------------------------------------------------------------------------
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

    def _start(self, why: str) -> None:
        self.started = True
        self.started_at = time.perf_counter()  # (for runners: wall time from sample 0)
        self.get_logger().info(f"{why} {self.mode} at plant t=0")
        self.stepping.start()

    def _supervise(self) -> None:
        now = time.monotonic()
        if self.finished:
            return
        if self.started:
            self.stepping.supervise(now)
            return
        if not self._wait_for_peers:
            self._start("starting")
            return
        missing = self._peers_missing()
        if not missing and self._peers_found_at is None:
            # discovery completes on both sides a little later: let it settle, so every
            # subscriber gets sample 0 itself rather than a re-send
            self._peers_found_at = now
        if not missing and now - self._peers_found_at >= self._start_delay:
            self._start("peers found: starting")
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

    # --- shared ----------------------------------------------------------------------
    def advance(self, v_m: float, v_M: float) -> None:
        """Integrate one control period with these voltages (before the amplifiers)."""
        self.faults.before_period(self.plant)
        self.plant.step(v_m, v_M)
        if self.duration and self.plant.time >= self.duration - 0.5 * self.params.control_period:
            self.publish_sample()
            self.finished = True
            for callback in self.finish_callbacks:  # (a spinner stops at once, not later)
                callback()
            self.get_logger().info(f"duration reached at plant t={self.plant.time:.3f} s")

    def publish_sample(self, resend: bool = False) -> None:
        """Send the present sample (``resend``: the pending one again, lockstep)."""
        self.stepping.sample_out(resend)
        if self.on_sample is not None and not resend and self.on_sample(self.plant) is False:
            self.gated = True  # the in-process runner holds this sample back for now
            return
        self._emit_and_go_on(resend)

    def release_sample(self) -> None:
        """Publish the sample the ``on_sample`` hook held back (no-op if none)."""
        if self.gated:
            self.gated = False
            self.stepping.sample_released()
            self._emit_and_go_on(resend=False)

    def _emit_and_go_on(self, resend: bool) -> None:
        # (a sample whose feedback was lost cannot be answered: lockstep goes on without)
        self.stepping.after_emit(self._emit(resend) or resend or self.finished)

    def _emit(self, resend: bool) -> bool:
        """Publish the present sample; False if its feedback was lost on the way."""
        offset = self.stepping.time_origin_ns
        stamp = offset + self.plant.stamp_ns
        if resend:  # the same message again
            self._feedback_pub.publish(self._feedback_cdr)
            return True
        if self._clock_pub is not None:
            self._clock_pub.publish(clock_cdr(stamp))
        sample = self.faults.deliver(self.plant.feedback)
        events = self.faults.drain_events() if self.faults.events else None
        if self._feedback_first:  # (real time: the controllers' input goes out first)
            sent = self._send_feedback(sample, offset)
            self._publish_the_rest(stamp, events, offset)
            return sent
        # Lockstep counts before each publish: on an intra-process bus a publish outside a
        # drain runs the next samples inside it (their diagnostics then saw this sample
        # uncounted: a bag differing between runs of a lockstep graph), so the feedback,
        # which the next sample waits for, goes last
        self._publish_the_rest(stamp, events, offset)
        return self._send_feedback(sample, offset)

    def _send_feedback(self, sample: Any, offset: int) -> bool:
        if sample is None:
            return False
        self._feedback_cdr = sample.to_cdr(offset + sample.stamp_ns)
        self.feedback_published += 1
        self._feedback_pub.publish(self._feedback_cdr)
        return True

    def _publish_the_rest(self, stamp: int, events: Any, offset: int) -> None:
        """Ground truth, fault events and diagnostics of the present sample."""
        if self.plant.step_index % self._truth_every == 0:
            self.truth_published += 1
            self._truth_pub.publish(self.plant.ground_truth.to_cdr(stamp))
        self.samples_published += 1
        if events:
            self._publish_fault_events(events, offset)
            self._follow_payload_drops(events)
        if self.plant.step_index % self._diag_every == 0:
            self._publish_diagnostics(stamp)

    def _publish_diagnostics(self, stamp_ns: int) -> None:
        timing = timing_status(
            self.mode, self.stepping, self.samples_published, self.feedback_published
        )
        faults = faults_status(self.faults, self.plant)
        reports = [*plant_statuses(self.plant), timing, faults]
        if self._diagnostics_published % PHYSICS_EVERY == 0:
            reports.append(physics_status(self.plant.params))
        self._diagnostics_published += 1
        # (the CDR bytes at once: ~50 key-values as message objects took ~0.5 ms a time)
        self._diag_pub.publish(diagnostics_cdr(stamp_ns, reports))


def main(args: list[str] | None = None) -> int:
    return run_node(PlantNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
