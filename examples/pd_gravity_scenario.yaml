# The chapter-5 start (2 kg unknown, from 60 deg) with examples/pd_gravity.yaml's plug-in law:
#   mm_arm run examples/pd_gravity_scenario.yaml -o results/pd_gravity
name: pd_gravity
duration: 4.0
seed: 0
controller_config: pd_gravity.yaml
plant:
  payload_mass: 2.0
  initial_link_angle_deg: 60
  initial_nut_position: 0.032206572769953055
events:
  - {t: 0.0, goal_deg: 90, duration: 1.5}
