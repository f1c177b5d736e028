"""``mm_tracking_controller``: the micro motor follows the planned link angle.

Subscribes ``motors/feedback`` and ``trajectory`` (latched: a late start still gets the plan;
sampled exactly at every feedback stamp, holding the last point after the end; before any
plan the law holds the first measured angle). Publishes ``micro_motor/voltage_command`` (one
per feedback stamp), ``payload/mass_estimate`` [kg] (one per sample, from the estimator this
node runs) and ``~/state``. Parameters: the ``ControllerConfig`` fields (config/controllers.yaml;
the built-in defaults are our best controller, config/report_chapter5.yaml is the report's).
"""

from __future__ import annotations

from typing import Any

from std_msgs.msg import Float64

from mm_control.laws.measurement import Measurement
from mm_control.laws.tracking import TrackingController, TrackingState
from mm_control.nodes.controller_node import ControllerNode
from mm_msgs_py import topics
from mm_msgs_py.cdr import float64_cdr
from mm_msgs_py.intra_process import sample_publisher
from mm_msgs_py.node_runtime import run_node
from mm_msgs_py.qos import publisher_qos_for


class TrackingNode(ControllerNode):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("mm_tracking_controller", topics.MICRO_VOLTAGE_COMMAND, **kwargs)
        self.law = self.pair.micro
        self._mass_pub = sample_publisher(
            self,
            Float64,
            topics.MASS_ESTIMATE,
            publisher_qos_for(topics.MASS_ESTIMATE, self.stream_depth),
        )
        self.follow_trajectory(self.law.set_plan)

    def control(self, t: float, dt: float, measurement: Measurement) -> float:
        volts = self.law.update(t, dt, measurement)
        self._mass_pub.publish(float64_cdr(self.law.mass_estimate))
        return volts

    def law_state(self) -> Any:
        return self.law.state

    def law_state_values(self) -> tuple[type, tuple[Any, ...]] | None:
        if type(self.law) is not TrackingController:  # (other schemes: they build their state)
            return None
        values = self.law.state_values  # (the default law keeps it as a tuple)
        return None if values is None else (TrackingState, values)


def main(args: list[str] | None = None) -> int:
    return run_node(TrackingNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
