"""What the balancing and tracking nodes share: one voltage answer per feedback sample.

    motors/feedback --(MeasurementProcessor)--> Measurement --(law.update)--> voltage command

Each feedback stamp is answered exactly once: a repeated stamp (the lockstep plant re-sending a
pending sample) or an older one (out of order) is ignored, which is what lockstep relies on.
No sample is answered before the command topic has a subscriber (an answer sent then would be
lost, and its re-sends ignored): see ``_plant_listens``.
dt is the time since the last sample the law saw (the control period for the first one).
An implausible sample (a non-finite value, or an encoder that moved faster than
``measurement.max_motor_speed``: a glitch; see ``measurement.encoder_jump``) is answered
with the last command and not shown to the law; after ``measurement.resync_after`` encoder
jumps in a row the encoders are believed again (a re-homing, say) and the measurement
filters restart; a non-finite sample is never shown to the law. The command is clamped to
the amplifier's +-27.5 V before publishing. After each answer the node publishes its
internal state on ``~/state`` (sensor_msgs/JointState: ``name`` = signal names,
``position`` = values, stamp = the sample's) for recording and analysis.

Every plausible sample also goes through the node's ``SafetySupervisor`` (``supervisor.py``,
against the plan in force): on a trip the node publishes why on ``~/safety``
(diagnostic_msgs/DiagnosticArray, latched), then holds the link where it was (STOPPING: new
plans are ignored) or commands 0 V (ZEROED), until ``~/reset_supervisor`` (std_srvs/Trigger)
is called; after a reset the link holds where it is until the next plan.

``max_feedback_age`` (s, default 0.02, 0 = off): in real time, a sample that arrives that
much later than the timeliest recent one (a backlog after a stall or a restart) is not
answered; see ``_stale``. In lockstep it never applies: with sim time the node clock is the
sample's time, without it the stamps (plant time from 0) are far from the wall clock.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import struct
import time
from collections.abc import Callable, Sequence
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory

from mm_control.laws.controller_config import ControllerPair, build_controllers
from mm_control.laws.measurement import (
    Measurement,
    MeasurementProcessor,
    encoder_jump,
    non_finite,
)
from mm_control.laws.planner import CubicPlan, PlanningError
from mm_control.laws.plugins import PluginLaw
from mm_control.laws.supervisor import OK, ZEROED, SafetySupervisor, Verdict
from mm_control.nodes.controller_parameters import declare_and_read
from mm_control.nodes.planner_node import knots_to_plan
from mm_msgs_py import topics
from mm_msgs_py.cdr import JointStateCdr, float64_cdr
from mm_msgs_py.intra_process import is_heard, sample_publisher, sample_subscription
from mm_msgs_py.messages import (
    MessageFormatError,
    MotorFeedback,
    StateSignals,
    TrajectoryKnots,
    diagnostic_status,
    motor_feedback_from_cdr,
    ns_to_stamp,
)
from mm_msgs_py.node_runtime import LogThrottle, serve_trigger
from mm_msgs_py.parameters import refuse_run_time_changes
from mm_msgs_py.plant_clock import PlantClock
from mm_msgs_py.qos import LATCHED_QOS, publisher_qos_for, qos_for, stream_publisher_qos

MAX_VOLTAGE = 27.5  # V, the amplifiers' supply (report table 5-3)
# ~/state signals that are the command: 0 V while the supervisor has zeroed it
ZEROED_SIGNALS = ("voltage", "voltage_unclamped")
STATE_TOPIC = "~/state"
SAFETY_TOPIC = "~/safety"


class ControllerNode(Node):
    """Base of the controller nodes: subclasses implement ``control(t, dt, measurement)``."""

    def __init__(self, node_name: str, command_topic: str, **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        settings = declare_and_read(self)  # (all read-only; typos warned)
        self.config, self.model_params = settings.config, settings.model_params
        period, transmission = settings.control_period, settings.transmission
        self._max_age_ns = round(settings.max_feedback_age * 1e9)
        self._state_every = settings.state_decimation
        self.stream_depth = settings.stream_depth  # (its per-sample publishers' history)
        self._delay_floor_ns: int | None = None
        # sim time is lockstep (and its clock reads 0 until the first /clock): never stale
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self._floor_wall_ns = 0
        self.stale_samples = 0
        # (per-sample warnings: rclpy's throttle costs 0.4 ms a call, see LogThrottle)
        self._stale_log = LogThrottle(1.0)
        self._bad_feedback_log = LogThrottle(5.0)
        self._implausible_log = LogThrottle(1.0)
        self._non_finite_log = LogThrottle(1.0)
        self.pair: ControllerPair = build_controllers(self.config, self.model_params)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._processor = MeasurementProcessor(self.config.measurement, transmission)
        self._transmission = transmission
        self._cpt = transmission.counts_per_turn
        self._last_good: MotorFeedback | None = None  # the last plausible sample
        self._glitches = 0  # implausible samples in a row
        self.rejected_samples = 0
        self._period = float(period)
        self._pending_plan: CubicPlan | None = None
        self._apply_plan: Callable[[CubicPlan], None] | None = None
        self.plan: CubicPlan | None = None  # the plan in force (what the supervisor checks)
        self.plans_received = 0
        self.last_trajectory: TrajectoryKnots | None = None  # the latest plan taken, as sent
        self.supervisor = SafetySupervisor(self.config.supervisor, transmission)
        self.plant_clock = PlantClock(self)  # (log lines and trip reasons say plant time)
        self.supervisor.describe_time = self.plant_clock.describe_seconds
        self._last_t = 0.0
        self._last_stamp: int | None = None
        self.answered = 0
        self.states_published = 0
        self.ignored_repeats = 0
        self._heard = False  # the command topic had a matched reader (see _plant_listens)
        self.unheard_samples = 0
        # (per-sample topics: between the nodes of one process over the intra-process bus)
        self._command_pub = sample_publisher(
            self, Float64, command_topic, publisher_qos_for(command_topic, self.stream_depth)
        )
        self._state_pub = sample_publisher(
            self, JointState, STATE_TOPIC, stream_publisher_qos(self.stream_depth)
        )
        self._safety_pub = self.create_publisher(DiagnosticArray, SAFETY_TOPIC, LATCHED_QOS)
        serve_trigger(self, "~/reset_supervisor", self.reset_supervisor)
        self.create_subscription(
            JointTrajectory, topics.TRAJECTORY, self._on_trajectory, qos_for(topics.TRAJECTORY)
        )
        # Published as CDR bytes (mm_msgs_py.cdr): no message objects on the per-sample path
        self._volts = 0.0  # the last command sent [V]
        self._state_cdr: JointStateCdr | None = None  # for the state's names, made once
        self._last_state = StateSignals(0, (), ())
        self._signal_class: type | None = None  # state_signals' names are of this class
        self._signal_names: tuple[str, ...] = ()
        self._signal_index: tuple[int, ...] | None = None  # their fields' positions (None: all)
        self._law_names: Any = None  # the signal names ~/state was last built for,
        self._state_names: tuple[str, ...] = ()  # and those with "safety_mode"
        # raw: the sample is decoded from its CDR bytes (a few us) instead of rclpy building
        # a Python JointState (tens of us): this callback runs every period in both nodes
        sample_subscription(
            self,
            JointState,
            topics.MOTOR_FEEDBACK,
            self._on_feedback,
            qos_for(topics.MOTOR_FEEDBACK),
        )
        self.get_logger().info(
            f"{self.get_name()} up: T={self._period} s on "
            f"{'sim time' if self._sim_time else 'the wall clock'}; answers "
            f"{self.resolve_topic_name(topics.MOTOR_FEEDBACK)} on {self._command_pub.topic_name}"
        )

    def published_counts(self) -> dict[str, int]:
        """Commands and states this node published, by resolved topic."""
        return {
            self._command_pub.topic_name: self.answered,
            self._state_pub.topic_name: self.states_published,
        }

    def follow_trajectory(self, apply: Callable[[CubicPlan], None]) -> None:
        """Hand each plan of the latched ``trajectory`` to ``apply`` at the first sample at
        or after its start (until then the previous plan runs), so a plan announced ahead of
        its start time switches in exactly then. (Every controller node subscribes to the
        plan, for its supervisor; only a law that follows it gets it.)"""
        self._apply_plan = apply

    def _set_plan(self, plan: CubicPlan) -> None:
        self.plan = plan
        if self._apply_plan is not None:
            self._apply_plan(plan)

    # --- supervisor ----------------------------------------------------------------------
    def _publish_safety(self, verdict: Verdict, stamp_ns: int, event: str) -> None:
        arr = DiagnosticArray()
        ns_to_stamp(stamp_ns, arr.header.stamp)
        values = {
            "mode": verdict.name,
            "event": event,
            "hold_angle_deg": f"{math.degrees(verdict.hold_angle):.6f}",
            "trips": self.supervisor.trips,
        }
        # the supervisor's modes are the diagnostic levels: ok 0, stopping 1 (WARN), zeroed 2
        arr.status.append(
            diagnostic_status(self.get_name(), verdict.mode, verdict.reason or "ok", values)
        )
        self._safety_pub.publish(arr)

    def _on_verdict(self, t: float, verdict: Verdict, stamp_ns: int) -> None:
        text = f"supervisor -> {verdict.name}: {verdict.reason}"
        if verdict.mode == ZEROED:  # (rclpy: one severity per call site)
            self.get_logger().error(text)
        else:
            self.get_logger().warning(text)
        self._pending_plan = None  # latched: no plan is followed until a reset
        self._set_plan(CubicPlan.hold(t, verdict.hold_angle))
        self._freeze_estimate(True)
        self._publish_safety(verdict, stamp_ns, "trip")

    def _freeze_estimate(self, frozen: bool) -> None:
        """While the supervisor has stopped the arm the payload estimate stays where it was
        (see ``PayloadEstimator``; the micro law runs the estimator; a plug-in has none)."""
        estimator = self.pair.micro.estimator
        if estimator is not None:
            estimator.frozen = frozen

    @property
    def last_command(self) -> float:
        """The voltage this node sent last [V] (0 V while zeroed, the held one for a rejected
        sample): what the amplifier was told, not what the law computed."""
        return self._volts

    @property
    def last_state(self) -> StateSignals:
        """The last ``~/state`` published: its stamp, names and values."""
        return self._last_state

    def reset_supervisor(self) -> str:
        """Clear a latched trip: the link holds where it was last measured."""
        was = self.supervisor.mode
        verdict = self.supervisor.reset()
        if was == OK:
            return "supervisor was not tripped"
        self._freeze_estimate(False)
        for law in (self.pair.micro, self.pair.macro):
            if isinstance(law, PluginLaw):  # a plug-in starts again from its reset state
                law.reset()
        if math.isfinite(verdict.hold_angle):
            self._set_plan(CubicPlan.hold(self._last_t, verdict.hold_angle))
        self._publish_safety(verdict, round(self._last_t * 1e9), "reset")
        message = (
            f"supervisor reset at {self.plant_clock.describe_seconds(self._last_t)}: holding "
            f"{math.degrees(verdict.hold_angle):.2f} deg until the next plan"
        )
        self.get_logger().info(message)
        return message

    def _on_trajectory(self, msg: JointTrajectory) -> None:
        try:
            knots = TrajectoryKnots.from_msg(msg)
            self._pending_plan = knots_to_plan(knots)
        except (MessageFormatError, PlanningError) as err:
            self.get_logger().error(f"trajectory rejected: {err}")
            return
        self.last_trajectory = knots
        self.plans_received += 1

    def control(self, t: float, dt: float, measurement: Measurement) -> float:
        """The voltage command for this sample [V]."""
        raise NotImplementedError

    def law_state(self) -> Any:
        """The law's state dataclass after the last ``control`` call (None: nothing to say)."""
        return None

    def law_state_values(self) -> tuple[type, tuple[Any, ...]] | None:
        """(the state dataclass, its field values in order) after the last ``control`` call,
        without building the dataclass (None: ``state_signals`` asks ``law_state()``)."""
        return None

    def state_signals(self) -> tuple[Sequence[str], Sequence[float]]:
        """(names, values) of the numeric fields of the law's state.

        The names are found once per state class (this runs every period); from
        ``law_state_values`` where the law keeps its state as a tuple (no object a period)."""
        fast = self.law_state_values()
        if fast is not None:
            cls, values = fast
            if cls is not self._signal_class:
                self._learn_signals(cls, values)
            index = self._signal_index
            return self._signal_names, values if index is None else tuple(
                [values[i] for i in index]
            )
        state = self.law_state()
        if state is None:
            return (), ()
        if type(state) is not self._signal_class:
            fields = dataclasses.fields(state)
            self._learn_signals(type(state), tuple(getattr(state, f.name) for f in fields))
        return self._signal_names, tuple([getattr(state, name) for name in self._signal_names])

    def _learn_signals(self, cls: type, values: tuple[Any, ...]) -> None:
        """The names (and positions) of the fields of ``cls`` whose ``values`` are numbers."""
        fields = dataclasses.fields(cls)
        numeric = [i for i, v in enumerate(values) if isinstance(v, numbers.Real)]
        self._signal_class = cls
        self._signal_names = tuple(fields[i].name for i in numeric)
        self._signal_index = None if len(numeric) == len(fields) else tuple(numeric)

    def _on_set_parameters(self, changes: list[Any]) -> SetParametersResult:
        result = refuse_run_time_changes(changes)
        if result.successful:  # only use_sim_time changes
            for change in changes:
                self._sim_time = bool(change.value)
        return result

    def _stale(self, stamp_ns: int) -> bool:
        """Real time: is this sample ``max_feedback_age`` later than the timeliest one of late?

        delay = now - stamp holds the transport delay and any offset between the plant's clock
        and ours; its floor (the smallest delay seen, rising 1 ms per second so it follows a
        drifting clock) stands for "on time". Stamps more than an hour from the node's clock
        are plant time (lockstep without sim time): never stale. A backlog (a restarted or a
        stalled process working through its queue) is answered from its newest samples only:
        an answer to a sample 0.2 s old would only be applied 0.2 s late."""
        if self._sim_time:
            return False
        now = time.time_ns()  # the node's clock without sim time (rclpy's now(): ~8 us)
        delay = now - stamp_ns
        if abs(delay) > topics.WALL_CLOCK_STAMPS_NS:  # lockstep, no sim time: plant-time stamps
            return False
        floor = self._delay_floor_ns
        if floor is not None:
            floor += (now - self._floor_wall_ns) // 1000  # +1 ms per s
        self._floor_wall_ns = now
        if floor is None or delay < floor:
            floor = delay
        self._delay_floor_ns = floor
        if delay - floor <= self._max_age_ns:
            return False
        self.stale_samples += 1
        if self._stale_log.due():
            self.get_logger().warning(
                f"feedback {(delay - floor) * 1e-9:.3f} s late: not answered (backlog)"
                + self._stale_log.and_more()
            )
        return True

    def _plant_listens(self) -> bool:
        """Until the command topic has a matched reader an answer would be lost (a volatile
        topic keeps nothing for a reader matched later), and the plant's re-send of that
        sample ignored as answered: a restarted controller whose feedback reader matched
        before its command writer did left a lockstep plant waiting for good. So a sample is
        answered only once the plant listens (in lockstep it re-sends; in real time the next
        one comes)."""
        if is_heard(self._command_pub):
            self._heard = True
            if self.unheard_samples:
                self.get_logger().info(f"{self._command_pub.topic_name} has a subscriber now")
            return True
        if not self.unheard_samples:
            self.get_logger().info(
                f"no subscriber on {self._command_pub.topic_name} yet: samples are not answered"
                " until one matches"
            )
        self.unheard_samples += 1
        return False

    def _on_feedback(self, data: bytes) -> None:
        try:
            fb = motor_feedback_from_cdr(data)
        except MessageFormatError as err:
            if self._bad_feedback_log.due():
                self.get_logger().error(
                    f"bad feedback ignored: {err}" + self._bad_feedback_log.and_more()
                )
            return
        if not self._heard and not self._plant_listens():
            return
        if self._last_stamp is not None and fb.stamp_ns <= self._last_stamp:
            self.ignored_repeats += 1  # answered already (a re-send) or out of order
            return
        self._last_stamp = fb.stamp_ns
        if self._max_age_ns and not self._sim_time and self._stale(fb.stamp_ns):
            return
        last = self._last_good
        # dt: since the sample the law last saw (the control period for the first one)
        dt = self._period if last is None else (fb.stamp_ns - last.stamp_ns) * 1e-9
        if non_finite(fb):
            reason: str | None = "non-finite velocity or current"
            resync = False  # never show the law a NaN
        else:
            reason = (
                None
                if last is None
                else encoder_jump(last, fb, dt, self.config.measurement, self._cpt)
            )
            resync = self._glitches + 1 >= self.config.measurement.resync_after
        if reason is not None:
            self._glitches += 1
            if not resync:
                self.rejected_samples += 1
                if self._implausible_log.due():
                    self.get_logger().warning(
                        f"implausible feedback at {self.plant_clock.describe(fb.stamp_ns)} "
                        f"({reason}): "
                        "holding the last command" + self._implausible_log.and_more()
                    )
                if self.supervisor.mode == ZEROED:
                    self._volts = 0.0
                self._command_pub.publish(float64_cdr(self._volts))  # the answer: the last one
                self.answered += 1
                return
            self.get_logger().error(
                f"{self._glitches} implausible samples in a row: "
                "accepting the encoders as they read now"
            )
            self._processor = MeasurementProcessor(self.config.measurement, self._transmission)
        self._glitches = 0
        self._last_good = fb
        self._last_t = t = fb.stamp_ns * 1e-9
        pending = self._pending_plan
        if pending is not None and t >= pending.start_time:
            self._pending_plan = None
            if self.supervisor.mode == OK:
                self._set_plan(pending)
        measurement = self._processor.update(t, dt, fb)
        plan = self.plan
        reference = plan.sample(t).pos if plan is not None else None
        verdict = self.supervisor.update(t, dt, fb, measurement, reference)
        if verdict.changed:
            self._on_verdict(t, verdict, fb.stamp_ns)
        volts = 0.0 if verdict.mode == ZEROED else self.control(t, dt, measurement)
        if not math.isfinite(volts):
            if self._non_finite_log.due():
                self.get_logger().error(
                    "non-finite command replaced by 0 V" + self._non_finite_log.and_more()
                )
            volts = 0.0
        if self.answered % self._state_every == 0:
            self._publish_state(t, fb.stamp_ns, verdict.mode)
        # The command goes last: it lets the plant step, so everything this node says about
        # sample k (state, estimate) is out before sample k + 1 can exist.
        self._volts = volts = min(max(volts, -MAX_VOLTAGE), MAX_VOLTAGE)
        self._command_pub.publish(float64_cdr(volts))
        if not self.answered:  # (a restarted process says where it took over)
            self.get_logger().info(
                f"first sample answered: {self.plant_clock.describe(fb.stamp_ns)}"
            )
        self.answered += 1

    def _publish_state(self, t: float, stamp_ns: int, mode: int) -> None:
        """``~/state``: the law's signals at this sample, and the supervisor's mode."""
        names, values = self.state_signals()
        if names and mode == ZEROED:  # the law is not run: say what goes out
            values = [
                t if n == "t" else 0.0 if n in ZEROED_SIGNALS else v
                for n, v in zip(names, values, strict=True)
            ]
        if names:
            if names is not self._law_names:  # the names do not change: once
                self._law_names, self._state_names = names, (*names, "safety_mode")
            names, values = self._state_names, (*values, mode)
            encoder = self._state_cdr
            if encoder is None or (encoder.names is not names and encoder.names != names):
                encoder = self._state_cdr = JointStateCdr(names, len(names))
            try:
                data = encoder.encode(stamp_ns, values)
            except struct.error:  # a field that held a number holds none now:
                self._signal_class = None  # state_signals looks at the fields again
                self._publish_state(t, stamp_ns, mode)
                return
            self._state_pub.publish(data)
            self._last_state = StateSignals(stamp_ns, names, values)
            self.states_published += 1
