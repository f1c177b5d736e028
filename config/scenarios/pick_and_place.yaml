# Pick and place (the README's main demo): hold 90 deg with 0.35 kg, pick 2 kg, move to
# 40 deg in 1.5 s, place (back to 0.35 kg), move to 140 deg in 1.5 s. Our default controller.
name: pick_and_place
duration: 12.0
seed: 0
controller_config: controllers.yaml
plant:
  payload_mass: 0.35
  initial_link_angle_deg: 90
  initial_nut_position: balance
  electrical_model: inductive
events:
  - {t: 1.0, payload: 2.0}
  - {t: 3.0, goal_deg: 40, duration: 1.5}
  - {t: 6.5, payload: 0.35}
  - {t: 8.5, goal_deg: 140, duration: 1.5}
record:
  enabled: true
