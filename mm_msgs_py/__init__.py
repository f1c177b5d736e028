"""The interface contract of the mm_arm graph: topic names, message types, QoS, units.

Pure Python over standard ROS 2 message types (no generated code). ``topics``, ``units``,
``validation`` and ``metrics`` import nothing from ROS; ``qos`` and ``messages`` import rclpy /
message packages lazily, so the ROS-free model and control layers can use the unit conversions
without a ROS install; ``parameters`` and ``node_runtime`` are the helpers every node shares.

May import: numpy, rclpy and ROS messages (lazily, where a ROS-free layer uses the module).
Must not import: ``mm_sim`` or ``mm_control`` (everything else builds on this contract).
"""

import os

# One BLAS thread unless the user says otherwise, set before numpy loads: the model's only
# BLAS work is a few small expm() calls (per payload), and on a busy 2-core machine an
# OpenBLAS thread pool turns each into ~4 ms and then spins for ~0.1 s against the 1 kHz
# loop (measured: a ROS-free case at 26x real time with the pool, 50x without; results are
# bit-identical either way).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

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
