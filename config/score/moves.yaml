name: score_moves
scenario: move_base.yaml
grid:
  payload: [0.35, 1.2, 2.0]
  move_time: [1.5, 3.0]
  goal_deg: [40, 60, 140]
