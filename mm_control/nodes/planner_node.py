"""``mm_planner``: goals in, cubic plans out (report appendix C).

Subscribes ``goal`` (trajectory_msgs/JointTrajectory, joint ``link``: positions[0] in rad,
time_from_start counted from the goal's receipt, velocities optional) and ``motors/feedback``
(the measured link angle, and the plant's clock). Publishes ``trajectory`` once per new plan:
reliable + transient local (latched), so a tracking node that joins late still gets it;
header.stamp = the plan's start, knots with positions, velocities, accelerations.

A goal's plan starts at its header.stamp when that is set (non-zero, as ros2_control's
trajectory controllers read it: "start at this time"; a time in the past means now) and
otherwise at its receipt, on the plant's clock: the node clock where that is plant time (sim
time in lockstep; the wall clock in real time, where the stamps are wall-clock times), else the
stamp of the newest feedback sample (lockstep without ``use_sim_time``). The first feedback
sample makes a plan that holds the measured link angle (published, so the tracking node holds
it too); after it the planner unsubscribes from ``motors/feedback`` where its clock is plant
time, so it wakes for goals and safety verdicts only. A new goal starts from the reference of
the present plan at the start time, so it blends without a jump. A goal outside the link
range, with a non-positive duration or non-increasing times, or before any feedback, is
rejected with a logged reason, and the running plan continues. Every goal gets a verdict on
``goal_status`` (latched; ``mm_msgs_py.goal_status``): accepted with the plan's start and end,
or rejected with the reason, naming the goal by its header stamp, its frame_id and its
sequence number here. Log lines and verdicts give plant time (``mm_msgs_py.plant_clock``).
Feedback is taken raw: after the first sample only its stamp is read (8 bytes).
"""

from __future__ import annotations

import math
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from mm_control.laws.planner import (
    CubicPlan,
    PlannerLimits,
    PlanningError,
    ViaPoint,
    replan,
)
from mm_msgs_py import topics
from mm_msgs_py.goal_status import ACCEPTED, GoalStatus
from mm_msgs_py.intra_process import end_subscription, sample_subscription
from mm_msgs_py.messages import (
    MessageFormatError,
    TrajectoryKnots,
    feedback_stamp_from_cdr,
    goal_points_from_msg,
    motor_feedback_from_cdr,
    stamp_to_ns,
)
from mm_msgs_py.node_runtime import LogThrottle, run_node
from mm_msgs_py.parameters import (
    declare,
    declare_config,
    finish_parameters,
    read_config,
    refuse_run_time_changes,
)
from mm_msgs_py.plant_clock import PlantClock
from mm_msgs_py.qos import qos_for
from mm_msgs_py.units import Transmission
from mm_msgs_py.validation import ParameterError, spec_of


def plan_to_knots(plan: CubicPlan) -> TrajectoryKnots:
    start = plan.knots[0].t
    return TrajectoryKnots(
        start_ns=round(start * 1e9),
        times=tuple(k.t - start for k in plan.knots),
        positions=tuple(k.pos for k in plan.knots),
        velocities=tuple(k.vel for k in plan.knots),
        accelerations=tuple(k.acc for k in plan.knots),
    )


def knots_to_plan(knots: TrajectoryKnots) -> CubicPlan:
    start = knots.start_ns * 1e-9
    return CubicPlan.from_points(
        [start + t for t in knots.times], knots.positions, knots.velocities
    )


class PlannerNode(Node):
    """Cubic planner node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("mm_planner", **kwargs)
        # typed and range-checked by PlannerLimits (a whole number for a float is fine); all
        # read-only at run time
        declare_config(self, PlannerLimits())
        cpt = spec_of(Transmission, "counts_per_turn")
        declare(self, "counts_per_turn", 512, cpt.doc, low=cpt.low, high=cpt.high)
        try:
            self.limits = read_config(self, PlannerLimits())
            self._transmission = Transmission(
                counts_per_turn=self.get_parameter("counts_per_turn").value
            )
        except PlanningError as err:  # (the limits' consistency: min below max)
            raise ParameterError(str(err)) from None
        finish_parameters(self)  # ranges and read-only for `ros2 param describe`; typos warned
        self.add_on_set_parameters_callback(refuse_run_time_changes)
        self.plan: CubicPlan | None = None
        self._bad_feedback_log = LogThrottle(5.0)
        self.plans_published = 0
        self.last_trajectory: TrajectoryKnots | None = None  # the latest plan sent
        self.rejected: list[str] = []
        self.goals_received = 0  # (the sequence number goal_status names a goal by)
        self.last_status: GoalStatus | None = None
        self.plant_clock = PlantClock(self)
        self._latest_feedback_ns: int | None = None
        self._measured_phi: float | None = None
        self._pub = self.create_publisher(
            JointTrajectory, topics.TRAJECTORY, qos_for(topics.TRAJECTORY)
        )
        self._feedback_sub: Any = sample_subscription(
            self,
            JointState,
            topics.MOTOR_FEEDBACK,
            self._on_feedback,
            qos_for(topics.MOTOR_FEEDBACK),
        )
        # (before the goal subscription: a client that hears the status hears every verdict)
        self._status_pub = self.create_publisher(
            DiagnosticArray, topics.GOAL_STATUS, qos_for(topics.GOAL_STATUS)
        )
        self.create_subscription(JointTrajectory, topics.GOAL, self._on_goal, qos_for(topics.GOAL))
        # The tracking controller's supervisor: after a trip the arm holds elsewhere than the
        # plan, so goals are refused until a reset, and the next plan starts where it holds.
        self.stopped: str | None = None
        self.create_subscription(
            DiagnosticArray,
            topics.TRACKING_SAFETY,
            self._on_safety,
            qos_for(topics.TRACKING_SAFETY),
        )

    def _on_safety(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            try:
                hold = math.radians(float(values["hold_angle_deg"]))
            except (KeyError, ValueError):
                continue
            self.stopped = None if values.get("mode") == "ok" else status.message
            if math.isfinite(hold):
                self.plan = CubicPlan.hold(self.now_s(), hold)
            self.get_logger().warning(
                f"supervisor {values.get('mode')}: planning from {math.degrees(hold):.2f} deg"
            )

    def _on_feedback(self, data: bytes) -> None:
        if self._latest_feedback_ns is not None:  # (kept where the clock is not plant time)
            self._latest_feedback_ns = feedback_stamp_from_cdr(data)
            return
        try:
            fb = motor_feedback_from_cdr(data)
        except MessageFormatError as err:
            if self._bad_feedback_log.due():
                self.get_logger().error(f"bad feedback: {err}" + self._bad_feedback_log.and_more())
            return
        self._latest_feedback_ns = fb.stamp_ns
        self._measured_phi = self._transmission.link_angle_from_counts(fb.micro_counts)
        if self.plan is None:
            self._publish(CubicPlan.hold(fb.stamp_ns * 1e-9, self._measured_phi))
        if self._clock_tells_plant_time(fb.stamp_ns):
            # the node clock is plant time from now on: this subscription (a wake-up every
            # sample, 17-25 % of a core at 1 kHz in real time) has done its job
            end_subscription(self, self._feedback_sub)
            self._feedback_sub = None

    def _clock_tells_plant_time(self, stamp_ns: int) -> bool:
        """Sim time (lockstep), or stamps on this node's wall clock (real time)."""
        if self.get_parameter("use_sim_time").value:
            return True
        return abs(stamp_ns - self.get_clock().now().nanoseconds) < topics.WALL_CLOCK_STAMPS_NS

    def now_s(self) -> float:
        """The plant's time: the node clock where that is plant time (sim time, or real time),
        else (lockstep without sim time) the newest feedback stamp; before any, the clock."""
        if self._feedback_sub is None or self._latest_feedback_ns is None:
            return self.get_clock().now().nanoseconds * 1e-9
        return self._latest_feedback_ns * 1e-9

    def _on_goal(self, msg: JointTrajectory) -> None:
        now = self.now_s()
        goal_stamp_ns = stamp_to_ns(msg.header.stamp)
        start = max(now, goal_stamp_ns * 1e-9)
        self.goals_received += 1
        verdict = {
            "sequence": self.goals_received,
            "goal_stamp_ns": goal_stamp_ns,
            "goal_id": msg.header.frame_id,
            "received": self._plant_seconds(now),
        }
        try:
            points = [
                ViaPoint(p.position, p.time_from_start, p.velocity)
                for p in goal_points_from_msg(msg)
            ]
            if self.plan is None:
                raise PlanningError("no feedback yet: the link angle to start from is unknown")
            if self.stopped is not None:
                raise PlanningError(
                    f"the supervisor stopped the arm ({self.stopped}); "
                    "call ~/reset_supervisor on both controllers first"
                )
            plan = replan(self.plan, start, points, self.limits)
        except (PlanningError, MessageFormatError) as err:
            self.rejected.append(str(err))
            self._publish_status(GoalStatus(accepted=False, reason=str(err), **verdict), now)
            self.get_logger().error(
                f"goal {self.goals_received} rejected at {self.plant_clock.describe_seconds(now)}"
                f": {err}"
            )
            return
        self._publish(plan)
        end = plan.knots[-1]
        self._publish_status(
            GoalStatus(
                accepted=True,
                reason=ACCEPTED,
                plan_start=self._plant_seconds(start),
                plan_end=self._plant_seconds(end.t),
                plan_start_stamp_ns=round(start * 1e9),
                plan_end_stamp_ns=round(end.t * 1e9),
                target=end.pos,
                segments=len(plan.knots) - 1,
                **verdict,
            ),
            now,
        )
        self.get_logger().info(
            f"goal {self.goals_received} -> plan {self.plans_published}: from "
            f"{self.plant_clock.describe_seconds(start)} to {end.pos:.4f} rad at "
            f"{self.plant_clock.describe_seconds(end.t)} ({len(plan.knots) - 1} segment(s))"
        )

    def _plant_seconds(self, t: float) -> float:
        """Plant time [s] of a time on this node's plant clock (NaN: origin not heard yet)."""
        seconds = self.plant_clock.seconds(round(t * 1e9))
        return math.nan if seconds is None else seconds

    def _publish_status(self, status: GoalStatus, now: float) -> None:
        self.last_status = status
        self._status_pub.publish(status.to_msg(round(now * 1e9)))

    def _publish(self, plan: CubicPlan) -> None:
        self.plan = plan
        msg = plan_to_knots(plan).to_msg()
        self._pub.publish(msg)
        # (as a subscriber reads it back: a later plan may replace it unread, depth 1)
        self.last_trajectory = TrajectoryKnots.from_msg(msg)
        self.plans_published += 1


def main(args: list[str] | None = None) -> int:
    return run_node(PlannerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
