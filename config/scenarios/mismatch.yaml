# The default controller on an arm that is not its model (the twin's mismatch set): the
# plant's spring 10 % softer, its link 5 % longer, the micro motor's resistance 20 % higher,
# Coulomb friction on both motor shafts (micro 0.5 mN m, macro 3 mN m); the controllers keep
# the nominal (report) model. The chapter-5 start (2 kg unknown, the estimate and the nut at
# 0.35 kg), three 1.5 s moves, a place in between. The analysis measures the nut against the
# true balance point m g l/(k r) of this arm (the plant reports its physics in the bag).
name: mismatch
duration: 10.0
seed: 0
controller_config: controllers.yaml
plant:
  payload_mass: 2.0
  initial_link_angle_deg: 60
  initial_nut_position: 0.032206572769953055   # 0.35 kg's balance point of the nominal model
  physics:
    link.spring_stiffness: 511.2     # 568 N/m - 10 %
    link.link_length: 0.42           # 0.4 m + 5 %
    micro.resistance: 25.2           # 21 ohm + 20 %
    micro.coulomb_friction: 0.0005   # N m at the micro motor shaft
    macro.coulomb_friction: 0.003    # N m at the macro motor shaft
events:
  - {t: 0.0, goal_deg: 90, duration: 1.5}
  - {t: 3.0, goal_deg: 30, duration: 1.5}
  - {t: 6.0, payload: 0.35}
  - {t: 7.0, goal_deg: 120, duration: 1.5}
record:
  enabled: true
