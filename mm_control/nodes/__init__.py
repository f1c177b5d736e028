"""nodes: the controller and planner ROS 2 nodes -- thin adapters from messages to the laws.

May import: ``mm_msgs_py``, ``mm_sim.model``, ``mm_control.laws``, rclpy and ROS messages.
Must not import: ``mm_sim.node``, ``mm_control.runs``, ``bags``, ``analysis``, ``cli``.
"""
