"""The plant: the emulated hardware of one macro-micro joint.

Rooms: ``model`` (the ROS-free physics: parameters, dynamics, integrator, amplifiers, sensors,
faults, the plant) and ``node`` (the ``mm_plant`` ROS node that runs the model on the graph).
"""
