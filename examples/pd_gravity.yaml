# A controller config naming a plug-in law by import path (docs/write_a_controller.md):
# the tracking axis is examples/pd_gravity.py's PD + gravity compensation; the balancing axis
# keeps the shipped law (every parameter not given here: config/controllers.yaml's defaults).
#   mm_arm run examples/pd_gravity_scenario.yaml      (the lockstep graph: real nodes)
#   mm_arm score examples/pd_gravity.yaml config/controllers.yaml --suite quick
/**:
  ros__parameters:
    law: examples.pd_gravity:PdGravityTracking
    law_parameters:
      kp: 300.0
      kd: 15.0
      payload_mass: 1.0
