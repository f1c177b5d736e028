# The report's chapter-3 comparison (table 3-5) on our emulator: the same 3 s move with a
# 2 kg payload under the three linear schemes (table 3-4 gains), plus the report's chapter-5
# controller, each recorded to OUT_DIR/<variant>/bag and printed side by side.
name: schemes_comparison
duration: 10.0
seed: 0
controller_config: controllers.yaml
plant:
  payload_mass: 2.0
  initial_link_angle_deg: 60
  initial_nut_position: 0.032206572769953055
events:
  - {t: 0.0, goal_deg: 90, duration: 3.0}
variants:
  - name: balancing_tracking
    controller: {law: linear, scheme: balancing_tracking, estimator.kind: none, initial_mass_estimate: 2.0}
  - name: tracking_compensating
    controller: {law: linear, scheme: tracking_compensating, estimator.kind: none, initial_mass_estimate: 2.0}
  - name: tracking_tracking
    controller: {law: linear, scheme: tracking_tracking, estimator.kind: none, initial_mass_estimate: 2.0}
  - name: feedback_linearization_sliding_mode
    controller_config: report_chapter5.yaml
