# The standard scoring suite of `mm_arm score` (docs/scoreboard.md). Versioned: a change of
# any case here or in the files it names is a new version, and scores of different versions
# are not compared. Every controller runs every case with the same seeds; the plant has its
# sensor noise (back-EMF 0.02 V, current 5 mA) and 512-count encoders on, and the payload is
# unknown at the start (the estimate starts at 0.35 kg).
name: standard
version: 1
sweeps:            # ROS-free on the sweeps engine (process pool)
  - moves.yaml            # 18 moves: 1.5 s and 3 s, three targets, payloads 0.35..2 kg
  - chapter5.yaml         # the report's chapter-5 move, two noise seeds
  - pick_and_place.yaml   # the README's pick and place
  - mismatch.yaml         # the mismatch twin (config/scenarios/mismatch.yaml), three seeds
graph:             # in the lockstep graph (real nodes: faults and the safety supervisor)
  - fault_encoder_dropout.yaml
