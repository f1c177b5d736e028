# Passivity-based adaptive tracking (Slotine-Li) with payload adaptation, as a plug-in law
# (mm_control/laws/passivity.py; docs/write_a_controller.md): lambda = 100 1/s, K_D = 0.3 V s/rad,
# Gamma = 0.2 kg^2/(V rad), the estimate in 0.1..3 kg. The balancing axis is the default's
# (every parameter not given here: config/controllers.yaml's). Its score: docs/scoreboard.md.
/**:
  ros__parameters:
    law: mm_control.laws.passivity:SlotineLiTracking
    law_parameters:
      lam: 100.0
      kd: 0.3
      gamma: 0.2
      mass_min: 0.1
      mass_max: 3.0
