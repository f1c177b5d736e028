name: score_chapter5_quick
scenario: ../scenarios/report_chapter5.yaml
duration: 4.5
grid:
  seed: [0]
