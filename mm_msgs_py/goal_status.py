"""``goal_status``: the planner's verdict on each goal, latched (imports the ROS messages).

One diagnostic_msgs/DiagnosticArray per goal received on ``goal``, reliable + transient local
(depth 1: a subscriber that joins later gets the verdict on the latest goal). Its one
DiagnosticStatus, named ``mm_planner: goal``:

| field / key      | accepted                               | rejected                      |
|------------------|----------------------------------------|-------------------------------|
| level            | 0 (OK)                                 | 2 (ERROR)                     |
| message          | ``accepted``                           | the reason                    |
| ``goal``         | the goal's sequence number at this planner (1, 2, ...)     | same          |
| ``goal_stamp_ns``| the goal's header.stamp [ns] (0: "start at receipt")       | same          |
| ``goal_id``      | the goal's header.frame_id (free text; a client's id)      | same          |
| ``received``     | plant time of receipt [s]                                  | same          |
| ``plan_start``, ``plan_end`` | the plan's start and end, plant time [s]   | absent        |
| ``plan_start_stamp_ns``, ``plan_end_stamp_ns`` | the same as stamps [ns]  | absent        |
| ``target``       | the last position [rad]                | absent                        |
| ``segments``     | cubic segments of the plan             | absent                        |

header.stamp = the time of receipt (the planner's plant clock, as a stamp). Plant time is
what ``mm_msgs_py.plant_clock`` says (NaN while a real-time plant's time origin is unheard).
A goal is named by its stamp, its ``frame_id`` and its sequence: ``mm_arm goal`` sets a
``frame_id`` of its own and waits for the status that carries it.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

STATUS_NAME = "mm_planner: goal"
ACCEPTED = "accepted"
OK_LEVEL, ERROR_LEVEL = 0, 2


class GoalStatus(NamedTuple):
    """One verdict of ``goal_status`` (see the module docstring)."""

    sequence: int
    goal_stamp_ns: int
    goal_id: str
    accepted: bool
    reason: str  # "accepted", or why not
    received: float  # plant time [s]
    plan_start: float = math.nan  # plant time [s]
    plan_end: float = math.nan
    plan_start_stamp_ns: int = 0
    plan_end_stamp_ns: int = 0
    target: float = math.nan  # rad
    segments: int = 0

    def to_msg(self, stamp_ns: int) -> Any:
        from diagnostic_msgs.msg import DiagnosticArray

        from mm_msgs_py.messages import diagnostic_status, ns_to_stamp

        values: dict[str, Any] = {
            "goal": self.sequence,
            "goal_stamp_ns": self.goal_stamp_ns,
            "goal_id": self.goal_id,
            "received": self.received,
        }
        if self.accepted:
            values.update(
                plan_start=self.plan_start,
                plan_end=self.plan_end,
                plan_start_stamp_ns=self.plan_start_stamp_ns,
                plan_end_stamp_ns=self.plan_end_stamp_ns,
                target=self.target,
                segments=self.segments,
            )
        msg = DiagnosticArray()
        ns_to_stamp(stamp_ns, msg.header.stamp)
        level = OK_LEVEL if self.accepted else ERROR_LEVEL
        # (floats as they round-trip: a reader gets the plan's numbers, not 9 digits of them)
        msg.status.append(diagnostic_status(STATUS_NAME, level, self.reason, values, ".17g"))
        return msg

    @classmethod
    def from_msg(cls, msg: Any) -> GoalStatus | None:
        """The verdict a DiagnosticArray of ``goal_status`` carries (None if it holds none):
        an rclpy message, or one rosbags read from a bag."""
        for status in msg.status:
            if status.name != STATUS_NAME:
                continue
            v = {kv.key: kv.value for kv in status.values}
            level = status.level  # (bytes in rclpy, an int from rosbags)
            accepted = (level[0] if isinstance(level, (bytes, bytearray)) else level) == OK_LEVEL
            return cls(
                sequence=int(v.get("goal", 0)),
                goal_stamp_ns=int(v.get("goal_stamp_ns", 0)),
                goal_id=v.get("goal_id", ""),
                accepted=accepted,
                reason=status.message,
                received=float(v.get("received", "nan")),
                plan_start=float(v.get("plan_start", "nan")),
                plan_end=float(v.get("plan_end", "nan")),
                plan_start_stamp_ns=int(v.get("plan_start_stamp_ns", 0)),
                plan_end_stamp_ns=int(v.get("plan_end_stamp_ns", 0)),
                target=float(v.get("target", "nan")),
                segments=int(v.get("segments", 0)),
            )
        return None

    def summary(self) -> str:
        """One line for a user: what was decided, with the plant times."""
        name = f"goal {self.sequence}" + (f" ({self.goal_id})" if self.goal_id else "")
        if self.accepted:
            return (
                f"{name} accepted: plan from plant t={self.plan_start:.3f} s to "
                f"{math.degrees(self.target):.2f} deg at plant t={self.plan_end:.3f} s "
                f"({self.segments} segment(s))"
            )
        return f"{name} rejected at plant t={self.received:.3f} s: {self.reason}"
