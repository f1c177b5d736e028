"""node: the ``mm_plant`` ROS 2 node (lockstep and real-time stepping, diagnostics) and the
scripted open-loop commander that drives it without controllers.

May import: ``mm_msgs_py``, ``mm_sim.model``, rclpy and ROS messages.
Must not import: ``mm_control`` (the plant knows nothing of the controllers).
"""
