"""laws: the ROS-free control laws -- measurement, feedback linearization, tracking and
balancing, linear schemes, estimators, supervisor, the cubic planner, and the controller
configuration that assembles them.

May import: ``mm_msgs_py`` (units, validation, typed message views), ``mm_sim.model``
(the nominal parameters), numpy, scipy.
Must not import: rclpy or any ROS message package, ``mm_sim.node``, or any other room of
``mm_control``.
"""
