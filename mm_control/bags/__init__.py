"""bags: recording and reading runs -- the recorder node, the MCAP bag writer, the reader
that turns a bag (or an in-memory run) into run data, repair of a killed recorder's bag, and
synthetic bags from ROS-free runs.

May import: ``mm_msgs_py``, ``mm_sim``, ``mm_control.laws``, ``mm_control.runs``, rclpy
(the recorder node only), rosbags, mcap.
Must not import: ``mm_control.analysis``, ``cli``.
"""
