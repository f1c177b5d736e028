"""The interface contract of the mm_arm graph: topic names, message types, QoS, units.

Pure Python over standard ROS 2 message types (no generated code). ``topics`` and ``units``
import nothing from ROS; ``qos`` and ``messages`` import rclpy / message packages lazily, so the
ROS-free model and control layers can use the unit conversions without a ROS install.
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
