name: score_moves_quick
scenario: move_base.yaml
duration: 3.5
grid:
  payload: [2.0]
  move_time: [1.5]
  goal_deg: [60]
