"""viewer: seeing the arm. ``mm_arm urdf`` (the URDF of the physics), ``mm_arm animate``
(``analysis.animation`` on a bag) and ``mm_arm view`` (``server``: the scene over the Foxglove
WebSocket protocol, live from a running graph or from a bag).

May import: every room below the cli (bags, analysis, runs, nodes, the model and viz rooms);
rclpy and foxglove-sdk lazily (``mm_arm view`` only). Must not import: ``mm_control.cli``.
"""
