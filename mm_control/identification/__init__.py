"""System identification (ROS-free): fit the twin's physics to a recording of the arm.

Reads bags through ``mm_control.bags.measured`` (only what a real arm's bag holds), simulates
the project's own model through ``mm_sim.model.plant.JointPlant`` and runs the shooting
windows on the sweeps' process pool. ``mm_arm identify`` (``command``) is the verb;
docs/identification.md the method.
"""
