"""The plant: a ROS-free model of the macro-micro joint (mechanics, electrics, amplifiers,
sensors) in ``params``, ``dynamics``, ``integrator``, ``amplifier``, ``sensors``, ``plant``, and
the plant-emulator node in ``plant_node``."""
