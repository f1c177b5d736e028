"""viz: the ROS-free 3-D scene of the joint (physics parameters and a state to shapes) and
its URDF.

May import: ``mm_msgs_py`` (marker type constants), ``mm_sim.model`` (the parameters).
Must not import: rclpy or any ROS message package, ``mm_sim.node``, ``mm_control``.
"""
