"""laws: the ROS-free control laws -- measurement, feedback linearization, tracking and
balancing, linear schemes, estimators, supervisor, the cubic planner, the controller
configuration that assembles them, plug-in laws named by import path (``plugins``) and the
shipped plug-ins: passivity-based adaptive tracking and observer-based control.

May import: ``mm_msgs_py`` (units, validation, typed message views), ``mm_sim.model``
(the nominal parameters), numpy, scipy.
Must not import: rclpy or any ROS message package, ``mm_sim.node``, or any other room of
``mm_control``.
"""
