# One fault: the micro encoder freezes for 50 ms in the middle of a 1.5 s move with 2 kg
# unknown (the chapter-5 start), then a second move. Run in the lockstep graph: the safety
# supervisors watch it (a trip is counted; the link must still end on target).
name: score_fault_encoder_dropout
duration: 5.0
seed: 0
controller_config: ../controllers.yaml
plant:
  payload_mass: 2.0
  initial_link_angle_deg: 60
  initial_nut_position: 0.032206572769953055
events:
  - {t: 0.0, goal_deg: 90, duration: 1.5}
  - {t: 0.7, fault: encoder_dropout, motor: micro, duration: 0.05}
  - {t: 2.5, goal_deg: 70, duration: 1.5}
record:
  enabled: false
