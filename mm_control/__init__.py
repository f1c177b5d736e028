"""ROS-free control laws, estimators and the cubic planner, plus the controller nodes."""
