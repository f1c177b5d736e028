# A 5 deg step (a 0.5 s cubic) at 1.5 s, after the controllers have met an unknown payload:
# they start believing 0.35 kg with the nut at its balance point, the true payload is 2 kg.
# The base of config/sweeps/report_figure_3_3.yaml, which plays it at every operating angle
# (angle_deg) with every payload: the report's figure 3-3 region in the time domain.
name: step_5deg
duration: 3.5
seed: 0
controller_config: controllers.yaml
plant:
  payload_mass: 2.0
  initial_link_angle_deg: 30
  initial_nut_position: 0.032206572769953055   # 0.35 kg * g * l / (k r)
events:
  - {t: 1.5, goal_deg: 35, duration: 0.5}
