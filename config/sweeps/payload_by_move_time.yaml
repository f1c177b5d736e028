# Which payloads and move times does each shipped controller hold within the report's spec?
# The chapter-5 move (60 -> 90 deg, the payload unknown: the controllers start at 0.35 kg,
# the nut at its balance point) with payloads 0.35..2 kg and move times 0.75..3 s, for our
# controller (controllers.yaml) and the report's chapter-5 one (report_chapter5.yaml).
#   mm_arm sweep config/sweeps/payload_by_move_time.yaml -o results/payload_by_move_time
name: payload_by_move_time
scenario: config/scenarios/default_controller.yaml
duration: 5.0            # the longest move (3 s) and 2 s to settle
grid:
  payload: [0.35, 0.7, 1.0, 1.35, 1.7, 2.0]
  move_time: [0.75, 1.0, 1.5, 2.0, 2.5, 3.0]
  controller_config: [controllers.yaml, report_chapter5.yaml]
plots:
  heatmap: {metric: max_error_deg, x: payload, y: move_time}
