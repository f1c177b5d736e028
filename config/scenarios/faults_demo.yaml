# Every injected fault in one run (see README "Faults"), with the default controller. Each
# fault's window, the largest tracking error during and after it, the recovery time and the
# supervisor's verdict are in the analysis summary.
name: faults_demo
duration: 16.0
seed: 0
controller_config: controllers.yaml
plant:
  payload_mass: 0.35
  initial_link_angle_deg: 90
  initial_nut_position: balance
events:
  - {t: 0.5, payload: 2.0}
  - {t: 1.0, goal_deg: 40, duration: 1.5}
  - {t: 1.5, fault: encoder_glitch, motor: micro, counts: 200}        # one sample
  - {t: 1.8, fault: back_emf_noise, motor: micro, noise_std: 0.3, duration: 0.5}
  - {t: 2.8, fault: feedback_loss, probability: 0.2, duration: 0.5}
  - {t: 3.5, goal_deg: 120, duration: 1.5}
  - {t: 4.0, fault: payload_drop, mass: 0.35}                          # mid-move
  - {t: 6.0, goal_deg: 60, duration: 1.5}
  - {t: 6.5, fault: stuck_motor, motor: micro, duration: 0.4}          # supervisor: stop
  - {t: 7.5, reset: supervisor}
  - {t: 8.0, goal_deg: 90, duration: 1.0}
  - {t: 8.3, fault: encoder_dropout, motor: micro, duration: 0.3}      # supervisor: zero
  - {t: 9.5, reset: supervisor}
  - {t: 10.0, goal_deg: 70, duration: 1.0}
  - {t: 10.3, fault: overcurrent_trip, motor: micro}                  # mid-move: stop
  - {t: 12.5, reset: all}
  - {t: 13.5, goal_deg: 100, duration: 1.0}
record:
  enabled: true
