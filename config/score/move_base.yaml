# The base of the scoring moves: from 90 deg, the payload unknown (the estimate and the nut
# at 0.35 kg), one move; the sweeps set the payload, the move time and the target.
name: score_move
duration: 5.0
seed: 0
controller_config: controllers.yaml
plant:
  payload_mass: 2.0
  initial_link_angle_deg: 90
  initial_nut_position: 0.032206572769953055   # 0.35 kg's balance point
events:
  - {t: 0.0, goal_deg: 40, duration: 1.5}
