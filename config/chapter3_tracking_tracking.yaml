# The report's chapter-3 linear scheme tracking_tracking with table 3-4's gains (PID on the linearised
# model), the payload observable (known: 2 kg, no estimator) as in the report's comparison
# (table 3-5; config/scenarios/schemes_comparison.yaml). Scored in docs/scoreboard.md.
/**:
  ros__parameters:
    law: linear
    scheme: tracking_tracking
    estimator:
      kind: none
    initial_mass_estimate: 2.0
