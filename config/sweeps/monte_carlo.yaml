# 200 sampled cases of model mismatch and sensor-noise seeds: the plant's spring, link length,
# micro winding resistance and Coulomb friction drawn around the report's values while the
# controllers keep the nominal model; the chapter-5 move of the default scenario with a
# payload drawn in 0.35..2 kg. The same file gives the same cases (seed: 1).
#   mm_arm sweep config/sweeps/monte_carlo.yaml -o results/monte_carlo
name: monte_carlo
scenario: config/scenarios/default_controller.yaml
samples: 200
seed: 1
random:
  payload: {uniform: [0.35, 2.0]}
  plant.link.spring_stiffness: {relative: {normal: [1.0, 0.05], clip: [0.85, 1.15]}}
  plant.link.link_length: {relative: {uniform: [0.95, 1.05]}}
  plant.micro.resistance: {relative: {uniform: [0.8, 1.2]}}
  plant.micro.coulomb_friction: {uniform: [0.0, 0.0007]}   # N m: up to 10 % of the rating
  plant.macro.coulomb_friction: {uniform: [0.0, 0.001]}
  seed: {integers: [0, 999]}
plots:
  histograms: [max_error_deg, end_error_deg, estimate_error_pct, nut_error_true_mm]
