"""The plant alone in lockstep against a scripted voltage profile (the README's first demo).

    python -m mm_sim.node.scripted_demo [--duration 2.0] [--payload 2.0] [--model inductive]

Runs ``PlantNode`` and a ``ScriptedCommander`` (answers every feedback sample with the
profile's voltages) on one executor and prints the link angle and nut position over time.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from mm_msgs_py import topics
from mm_msgs_py.messages import GroundTruth, MotorFeedback
from mm_msgs_py.qos import qos_for
from mm_sim.node.plant_node import PlantNode

VoltageProfile = Callable[[float], tuple[float, float]]


def demo_profile(t: float) -> tuple[float, float]:
    """Micro: +3 V then -3 V pulses; macro: a 0.2 s push of the nut, then shorted."""
    v_micro = 3.0 if t < 0.5 else (-3.0 if t < 1.0 else 0.0)
    v_macro = 4.0 if t < 0.2 else 0.0
    return v_micro, v_macro


class ScriptedCommander(Node):
    """Answers each new feedback stamp once with profile(t) on both voltage topics."""

    def __init__(
        self, profile: VoltageProfile, name: str = "scripted_commander", **kwargs: object
    ) -> None:
        super().__init__(name, **kwargs)
        self.profile = profile
        self.feedback: list[MotorFeedback] = []
        self.truth: list[GroundTruth] = []
        self._last_stamp: int | None = None
        self._micro = self.create_publisher(
            Float64, topics.MICRO_VOLTAGE_COMMAND, qos_for(topics.MICRO_VOLTAGE_COMMAND)
        )
        self._macro = self.create_publisher(
            Float64, topics.MACRO_VOLTAGE_COMMAND, qos_for(topics.MACRO_VOLTAGE_COMMAND)
        )
        self.create_subscription(
            JointState, topics.MOTOR_FEEDBACK, self._on_feedback, qos_for(topics.MOTOR_FEEDBACK)
        )
        self.create_subscription(
            JointState, topics.GROUND_TRUTH, self._on_truth, qos_for(topics.GROUND_TRUTH)
        )

    def _on_feedback(self, msg: JointState) -> None:
        fb = MotorFeedback.from_msg(msg)
        if fb.stamp_ns == self._last_stamp:
            return  # a re-sent sample we answered already
        self._last_stamp = fb.stamp_ns
        self.feedback.append(fb)
        v_micro, v_macro = self.profile(fb.stamp_ns * 1e-9)
        self._micro.publish(Float64(data=float(v_micro)))
        self._macro.publish(Float64(data=float(v_macro)))

    def _on_truth(self, msg: JointState) -> None:
        self.truth.append(GroundTruth.from_msg(msg))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=2.0, help="plant time to run [s]")
    ap.add_argument("--payload", type=float, default=2.0, help="true payload [kg]")
    ap.add_argument("--model", default="inductive", choices=("inductive", "quasi_static"))
    ap.add_argument("--angle", type=float, default=90.0, help="initial link angle [deg]")
    args = ap.parse_args(argv)

    rclpy.init()
    balance = args.payload * 9.8 * 0.4 / (568.0 * 0.075)
    plant = PlantNode(
        parameter_overrides=[
            Parameter("duration", value=args.duration),
            Parameter("payload_mass", value=args.payload),
            Parameter("electrical_model", value=args.model),
            Parameter("initial_link_angle", value=math.radians(args.angle)),
            Parameter("initial_nut_position", value=balance),
        ]
    )
    commander = ScriptedCommander(demo_profile)
    executor = SingleThreadedExecutor()
    executor.add_node(plant)
    executor.add_node(commander)
    print(
        f"{'t [s]':>7} {'phi [deg]':>10} {'a [m]':>8} {'V_m':>6} {'V_M':>6} {'I_m [A]':>8} "
        f"{'I_M [A]':>8}"
    )
    printed = -1
    try:
        while rclpy.ok() and not plant.finished:
            executor.spin_once(timeout_sec=0.1)
            while printed + 1 < len(commander.truth):
                printed += 1
                g = commander.truth[printed]
                if printed % 100 == 0:
                    print(
                        f"{g.stamp_ns * 1e-9:7.3f} {math.degrees(g.link_angle):10.3f} "
                        f"{g.nut_position:8.4f} {g.micro_voltage_applied:6.2f} "
                        f"{g.macro_voltage_applied:6.2f} {g.micro_current:8.4f} "
                        f"{g.macro_current:8.4f}"
                    )
    except KeyboardInterrupt:
        pass
    finally:
        executor.shutdown()
        plant.destroy_node()
        commander.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
