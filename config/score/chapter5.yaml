name: score_chapter5
scenario: ../scenarios/report_chapter5.yaml
grid:
  seed: [0, 1]
