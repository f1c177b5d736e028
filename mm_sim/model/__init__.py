"""model: the ROS-free plant -- mechanics, electrics, amplifiers, sensors and faults.

May import: ``mm_msgs_py`` (units, validation, typed message views), numpy, scipy.
Must not import: rclpy or any ROS message package, ``mm_sim.node``, ``mm_control``.
"""
