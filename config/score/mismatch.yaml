name: score_mismatch
scenario: ../scenarios/mismatch.yaml
grid:
  seed: [0, 1, 2]
