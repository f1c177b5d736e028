"""The controllers and everything that runs, records and analyses the joint.

Rooms, each importing only from the rooms before it (and from ``mm_msgs_py``, ``mm_sim``):
``laws`` (ROS-free control laws, estimators, supervisor, planner) <- ``nodes`` (the
controller and planner nodes) <- ``runs`` (scenarios, the ROS-free loop, the lockstep graph,
the real-time runner) <- ``bags`` (recorder node, writer, reader, repair, synthesis) <-
``analysis`` (ROS-free: run data to metrics, reports and plots) <- ``cli`` (``mm_arm``).
"""
