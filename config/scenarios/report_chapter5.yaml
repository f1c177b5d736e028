# The report's chapter 5: an unknown 2 kg payload (the controllers start at 0.35 kg, the nut
# at the 0.35 kg balance point), a 3 s cubic move 60 -> 90 deg, with the report's controller
# (feedback linearization + sliding-mode estimation, Kp = diag(49, 16), Kd = diag(14, 8)),
# as the report gives it: the relay between the bounds, the nut target stepped.
name: report_chapter5
duration: 6.0
seed: 0
controller_config: report_chapter5.yaml
plant:
  payload_mass: 2.0
  initial_link_angle_deg: 60
  initial_nut_position: 0.032206572769953055   # 0.35 kg * g * l / (k r)
events:
  - {t: 0.0, goal_deg: 90, duration: 3.0}
