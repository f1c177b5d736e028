"""The interface contract of the mm_arm graph: topic names, message types, QoS, units.

Pure Python over standard ROS 2 message types (no generated code). ``topics``, ``units``,
``validation`` and ``metrics`` import nothing from ROS; ``qos`` and ``messages`` import rclpy /
message packages lazily, so the ROS-free model and control layers can use the unit conversions
without a ROS install; ``parameters`` and ``node_runtime`` are the helpers every node shares.

May import: numpy, rclpy and ROS messages (lazily, where a ROS-free layer uses the module).
Must not import: ``mm_sim`` or ``mm_control`` (everything else builds on this contract).
"""

from mm_msgs_py.topics import (
    CLOCK,
    DIAGNOSTICS,
    GOAL,
    GROUND_TRUTH,
    LINK_JOINT,
    MACRO_MOTOR,
    MACRO_VOLTAGE_COMMAND,
    MASS_ESTIMATE,
    MICRO_MOTOR,
    MICRO_VOLTAGE_COMMAND,
    MOTOR_FEEDBACK,
    TRAJECTORY,
)
from mm_msgs_py.units import Transmission

__all__ = [
    "CLOCK",
    "DIAGNOSTICS",
    "GOAL",
    "GROUND_TRUTH",
    "LINK_JOINT",
    "MACRO_MOTOR",
    "MACRO_VOLTAGE_COMMAND",
    "MASS_ESTIMATE",
    "MICRO_MOTOR",
    "MICRO_VOLTAGE_COMMAND",
    "MOTOR_FEEDBACK",
    "TRAJECTORY",
    "Transmission",
]
