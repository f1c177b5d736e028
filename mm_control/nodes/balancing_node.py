"""``mm_balancing_controller``: the macro motor keeps the nut at the static balance point.

Subscribes ``motors/feedback`` and ``payload/mass_estimate`` (the balance point is
m_hat g l / (k r); until the first estimate arrives, ``initial_mass_estimate``). In the
chapter-3 linear schemes where the macro tracks the link too, it also subscribes
``trajectory``. Publishes ``macro_motor/voltage_command`` (one per feedback stamp) and
``~/state``. Parameters: the ``ControllerConfig`` fields, as the tracking node.
"""

from __future__ import annotations

import math
from typing import Any

from std_msgs.msg import Float64

from mm_control.laws.balancing import BalancingController, BalancingState
from mm_control.laws.measurement import Measurement
from mm_control.nodes.controller_node import ControllerNode
from mm_msgs_py import topics
from mm_msgs_py.cdr import CdrFormatError, float64_from_cdr
from mm_msgs_py.intra_process import sample_subscription
from mm_msgs_py.node_runtime import LogThrottle, run_node
from mm_msgs_py.qos import qos_for


class BalancingNode(ControllerNode):
    def __init__(self, **kwargs: Any) -> None:
        super().__init__("mm_balancing_controller", topics.MACRO_VOLTAGE_COMMAND, **kwargs)
        self.law = self.pair.macro
        self.mass_estimate = self.config.initial_mass_estimate
        self.estimates_received = 0
        sample_subscription(  # raw: decoded from its bytes, no message object a period
            self,
            Float64,
            topics.MASS_ESTIMATE,
            self._on_mass_estimate,
            qos_for(topics.MASS_ESTIMATE),
        )
        self._bad_estimate_log = LogThrottle(5.0)
        self.follows_plan = hasattr(self.law, "set_plan")  # chapter 3: the macro tracks too
        if self.follows_plan:
            self.follow_trajectory(self.law.set_plan)

    def _on_mass_estimate(self, data: bytes) -> None:
        try:
            m = float64_from_cdr(data)
        except CdrFormatError:
            m = math.nan
        if not math.isfinite(m) or m < 0.0:
            if self._bad_estimate_log.due():
                self.get_logger().error(
                    f"mass estimate {m!r} kg ignored" + self._bad_estimate_log.and_more()
                )
            return
        self.mass_estimate = m
        self.estimates_received += 1
        self.law.set_mass_estimate(m)

    def control(self, t: float, dt: float, measurement: Measurement) -> float:
        return self.law.update(t, dt, measurement)

    def law_state(self) -> Any:
        return self.law.state

    def law_state_values(self) -> tuple[type, tuple[Any, ...]] | None:
        if type(self.law) is not BalancingController:  # (other schemes: they build their state)
            return None
        values = self.law.state_values  # (the default law keeps it as a tuple)
        return None if values is None else (BalancingState, values)


def main(args: list[str] | None = None) -> int:
    return run_node(BalancingNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
