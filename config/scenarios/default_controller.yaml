# Our default controller on the chapter-5 start, but a 1.5 s move.
name: default_controller
duration: 4.0
seed: 0
controller_config: controllers.yaml
plant:
  payload_mass: 2.0
  initial_link_angle_deg: 60
  initial_nut_position: 0.032206572769953055
events:
  - {t: 0.0, goal_deg: 90, duration: 1.5}
