# The report's figure 3-3 region (link angle 30..150 deg x payload 0.35..2 kg: where the
# chapter-3 PD's poles move, and with them its overshoot and settling time) in the time
# domain: a 5 deg step at each operating angle after the controllers met an unknown payload
# (config/scenarios/step_5deg.yaml played at angle_deg), for both shipped controllers.
# Feedback linearization should make the step's response the same everywhere. The error rule
# reads the step's own error (the payload's transient at the start is another question: see
# payload_by_move_time.yaml).
#   mm_arm sweep config/sweeps/report_figure_3_3.yaml -o results/report_figure_3_3
name: report_figure_3_3
scenario: config/scenarios/step_5deg.yaml
grid:
  angle_deg: [30, 45, 60, 75, 90, 105, 120, 135, 145]   # the step ends 5 deg higher (<= 150)
  payload: [0.35, 0.7, 1.0, 1.35, 1.7, 2.0]
  controller_config: [controllers.yaml, report_chapter5.yaml]
spec:
  error_metric: move1_max_error_deg
plots:
  heatmap:
    - {metric: move1_max_error_deg, x: angle_deg, y: payload}
    - {metric: move1_settling_time_s, x: angle_deg, y: payload}
    - {metric: move1_overshoot_pct, x: angle_deg, y: payload}
