"""Topic names (relative, so a namespace such as ``/joint4`` runs joints side by side) and types.

| topic                         | type                           | from -> to              |
|-------------------------------|--------------------------------|-------------------------|
| /clock                        | rosgraph_msgs/msg/Clock        | plant -> all (lockstep) |
| motors/feedback               | sensor_msgs/msg/JointState     | plant -> controllers    |
| micro_motor/voltage_command   | std_msgs/msg/Float64 [V]       | tracking -> plant       |
| macro_motor/voltage_command   | std_msgs/msg/Float64 [V]       | balancing -> plant      |
| goal                          | trajectory_msgs/msg/JointTrajectory | user -> planner    |
| goal_status                   | diagnostic_msgs/msg/DiagnosticArray | planner -> user    |
| trajectory                    | trajectory_msgs/msg/JointTrajectory | planner -> tracking |
| payload/mass_estimate         | std_msgs/msg/Float64 [kg]      | tracking -> balancing   |
| plant/ground_truth            | sensor_msgs/msg/JointState     | plant -> recorder/tests |
| plant/diagnostics             | diagnostic_msgs/msg/DiagnosticArray | plant -> anyone    |
| plant/faults                  | diagnostic_msgs/msg/DiagnosticArray | plant -> analysis  |
| mm_tracking_controller/state  | sensor_msgs/msg/JointState     | tracking -> analysis    |
| mm_balancing_controller/state | sensor_msgs/msg/JointState     | balancing -> analysis   |
| mm_*_controller/safety        | diagnostic_msgs/msg/DiagnosticArray | supervisor -> planner |
| viz/scene                     | visualization_msgs/msg/MarkerArray | mm_viz -> viewers    |
| joint_states                  | sensor_msgs/msg/JointState     | mm_viz -> viewers (URDF) |
| robot_description             | std_msgs/msg/String (latched)  | mm_viz -> viewers        |

The two state topics are each controller's ``~/state`` (name = signal names, position =
values, stamp = the feedback sample answered). ``/clock`` is absolute (rclpy's sim time
subscribes to it): a namespaced graph remaps it to ``/NS/clock`` for every node
(``mm_control.runs.bringup.clock_remap``), so two namespaced joints keep two clocks.
"""

from __future__ import annotations

import importlib
from typing import Any

CLOCK = "/clock"
MOTOR_FEEDBACK = "motors/feedback"
MICRO_VOLTAGE_COMMAND = "micro_motor/voltage_command"
MACRO_VOLTAGE_COMMAND = "macro_motor/voltage_command"
GOAL = "goal"
GOAL_STATUS = "goal_status"  # the planner's verdict on each goal (mm_msgs_py.goal_status)
TRAJECTORY = "trajectory"
MASS_ESTIMATE = "payload/mass_estimate"
GROUND_TRUTH = "plant/ground_truth"
DIAGNOSTICS = "plant/diagnostics"
FAULTS = "plant/faults"  # an injected fault's start / end
# The controllers' internal state ("~/state" of each node, resolved under its node name).
TRACKING_STATE = "mm_tracking_controller/state"
BALANCING_STATE = "mm_balancing_controller/state"
# Their supervisors' verdicts ("~/safety": a trip or a reset, latched).
TRACKING_SAFETY = "mm_tracking_controller/safety"
BALANCING_SAFETY = "mm_balancing_controller/safety"
# The 3-D scene (mm_viz, from the ground truth, decimated): markers, the URDF's joints (names
# LINK_JOINT and NUT_JOINT, as robot_state_publisher reads them) and the URDF itself (latched).
SCENE = "viz/scene"
JOINT_STATES = "joint_states"
ROBOT_DESCRIPTION = "robot_description"

# Services (std_srvs/Trigger): the plant's "~/reset_amplifier" and each controller's
# "~/reset_supervisor", resolved under the node names; RESETS: what a scenario's reset calls.
RESET_AMPLIFIER = "mm_plant/reset_amplifier"
TRACKING_RESET_SUPERVISOR = "mm_tracking_controller/reset_supervisor"
BALANCING_RESET_SUPERVISOR = "mm_balancing_controller/reset_supervisor"
RESETS: dict[str, tuple[str, ...]] = {
    "amplifier": (RESET_AMPLIFIER,),
    "supervisor": (TRACKING_RESET_SUPERVISOR, BALANCING_RESET_SUPERVISOR),
    "all": (RESET_AMPLIFIER, TRACKING_RESET_SUPERVISOR, BALANCING_RESET_SUPERVISOR),
}
# plant/diagnostics: the plant's timing status, and its key for the node-clock time [ns] of
# plant t = 0 (0 in lockstep, where the stamps are plant time)
# Stamps within this of the node's wall clock are wall-clock stamps (real time); farther off,
# they are plant time from 0 (lockstep, seen by a node that does not use sim time).
WALL_CLOCK_STAMPS_NS = 3600 * 10**9
TIMING_STATUS = "mm_plant: timing"
# plant/diagnostics: the physical parameters the plant runs (dotted names, as repr text), in
# the first message and then once a second, so a bag says which arm it recorded
PHYSICS_STATUS = "mm_plant: physics"
TIME_ORIGIN_KEY = "time_origin_ns"

# Joint and motor names used in JointState / JointTrajectory messages.
MICRO_MOTOR = "micro_motor"
MACRO_MOTOR = "macro_motor"
LINK_JOINT = "link"
NUT_JOINT = "nut"

# Message type of each topic, as the ROS interface name ("package/msg/Name").
TOPIC_TYPES: dict[str, str] = {
    CLOCK: "rosgraph_msgs/msg/Clock",
    MOTOR_FEEDBACK: "sensor_msgs/msg/JointState",
    MICRO_VOLTAGE_COMMAND: "std_msgs/msg/Float64",
    MACRO_VOLTAGE_COMMAND: "std_msgs/msg/Float64",
    GOAL: "trajectory_msgs/msg/JointTrajectory",
    GOAL_STATUS: "diagnostic_msgs/msg/DiagnosticArray",
    TRAJECTORY: "trajectory_msgs/msg/JointTrajectory",
    MASS_ESTIMATE: "std_msgs/msg/Float64",
    GROUND_TRUTH: "sensor_msgs/msg/JointState",
    DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray",
    FAULTS: "diagnostic_msgs/msg/DiagnosticArray",
    TRACKING_STATE: "sensor_msgs/msg/JointState",
    BALANCING_STATE: "sensor_msgs/msg/JointState",
    TRACKING_SAFETY: "diagnostic_msgs/msg/DiagnosticArray",
    BALANCING_SAFETY: "diagnostic_msgs/msg/DiagnosticArray",
    SCENE: "visualization_msgs/msg/MarkerArray",
    JOINT_STATES: "sensor_msgs/msg/JointState",
    ROBOT_DESCRIPTION: "std_msgs/msg/String",
}

# The per-sample topics (one message a control period, sent as CDR bytes): between the nodes
# of one process they go over mm_msgs_py.intra_process instead of the middleware.
SAMPLE_TOPICS: tuple[str, ...] = (
    CLOCK,
    MOTOR_FEEDBACK,
    GROUND_TRUTH,
    MICRO_VOLTAGE_COMMAND,
    MACRO_VOLTAGE_COMMAND,
    MASS_ESTIMATE,
    TRACKING_STATE,
    BALANCING_STATE,
    # (not one a period, but CDR bytes: in one process the recorder taps them off the bus, so
    # a lockstep run records them at the same log times in every run)
    SCENE,
    JOINT_STATES,
    ROBOT_DESCRIPTION,
)


def message_class(type_name: str) -> Any:
    """Import and return the message class for ``"package/msg/Name"`` (needs the ROS msgs)."""
    package, kind, name = type_name.split("/")
    if kind != "msg":
        raise ValueError(f"not a message type: {type_name!r}")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def topic_class(topic: str) -> Any:
    """The message class of one of the graph's topics."""
    try:
        return message_class(TOPIC_TYPES[topic])
    except KeyError:
        raise KeyError(f"unknown topic {topic!r}; known: {sorted(TOPIC_TYPES)}") from None
