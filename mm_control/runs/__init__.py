"""runs: scenarios and scenario files, the ROS-free closed loop (and a scenario file run in it,
``scenario_run``), the in-process lockstep graph and the real-time runner.

May import: ``mm_msgs_py``, ``mm_sim``, ``mm_control.laws``, ``mm_control.nodes``, rclpy
(only in the graph and real-time modules: ``closed_loop``, ``scenarios``, ``scenario_file``
and ``scenario_run`` stay ROS-free).
Must not import: ``mm_control.bags``, ``analysis``, ``cli``.
"""
