name: score_pick_and_place
scenario: ../scenarios/pick_and_place.yaml
grid:
  seed: [0]
