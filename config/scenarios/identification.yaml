# A recording plan for system identification (docs/identification.md, "The designed
# experiment"): the shipped controllers and planner, nothing added to them, so the same file
# runs on the real arm. 10 s in two payload segments (identify with --segment 0:4.95
# --segment 5.05:10); each part is there for a parameter:
#   - large moves at several speeds across 45..135 deg: the spring's pull on the nut varies as
#     k (a - r cos phi) (spring stiffness), the motors run fast (viscous damping, back-EMF
#     against resistance)
#   - quick small reversals (a chirp of +-4 deg moves, 0.4 s down to 0.2 s): accelerations
#     (rotor inertias) and many changes of the rates' sign (Coulomb friction)
#   - a pick in the middle (0.5 kg -> 1.5 kg): the payload's m l^2 / k_g^2 adds to the micro
#     rotor's inertia; two payloads with one rotor separate the two, and the nut's move to the
#     new balance point exercises the spring and the macro motor at high current
# Everything stays within the supervisor's bounds and the amplifiers' ratings
# (mm_arm run config/scenarios/identification.yaml; the analysis checks the limits).
name: identification
duration: 10.0
seed: 3
controller_config: controllers.yaml
plant:
  payload_mass: 0.5
  initial_link_angle_deg: 90
  initial_nut_position: balance
  electrical_model: inductive
events:
  - {t: 0.2, goal_deg: 50, duration: 1.0}
  - {t: 1.3, goal_deg: 135, duration: 1.2}
  - {t: 2.6, goal_deg: 131, duration: 0.4}
  - {t: 3.0, goal_deg: 135, duration: 0.35}
  - {t: 3.35, goal_deg: 131, duration: 0.3}
  - {t: 3.65, goal_deg: 135, duration: 0.25}
  - {t: 3.9, goal_deg: 131, duration: 0.2}
  - {t: 4.1, goal_deg: 135, duration: 0.2}
  - {t: 5.0, payload: 1.5}
  - {t: 5.4, goal_deg: 45, duration: 1.4}
  - {t: 7.0, goal_deg: 100, duration: 0.8}
  - {t: 7.9, goal_deg: 96, duration: 0.4}
  - {t: 8.3, goal_deg: 100, duration: 0.35}
  - {t: 8.65, goal_deg: 96, duration: 0.3}
  - {t: 8.95, goal_deg: 100, duration: 0.25}
  - {t: 9.2, goal_deg: 96, duration: 0.2}
  - {t: 9.4, goal_deg: 100, duration: 0.2}
record:
  enabled: true
