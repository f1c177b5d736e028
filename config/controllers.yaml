# Our best controller: the built-in defaults of mm_tracking_controller and
# mm_balancing_controller (a test keeps this file equal to
# mm_control.laws.controller_config.default_config()).
# Feedback linearization (micro Kp 2500, Kd 100; macro Kp 400, Kd 40 behind a 20 rad/s nut
# reference filter) with least-squares payload estimation (200/(s+200), 0.2 s forgetting,
# P(0) = 100) of the effective payload, bounded to 0.1..3 kg: wider than the 0.35..2 kg
# payloads, since on an arm whose spring or link differ from the model the estimate absorbs
# the difference and the nut still goes to the true balance point (docs/controllers.md).
#   ros2 run mm_arm mm_tracking_controller --ros-args --params-file config/controllers.yaml
# "/**" applies the section to both controller nodes, in any namespace.
/**:
  ros__parameters:
    law: feedback_linearization
    scheme: balancing_tracking
    tracking:
      gains:
        kp: 2500.0
        kd: 100.0
        lam: 0.0
    balancing:
      gains:
        kp: 400.0
        kd: 40.0
        lam: 0.0
      reference:
        bandwidth: 20.0
        max_speed: 0.3
        max_accel: 3.0
        nut_margin: 0.002
        filtered: true
    estimator:
      kind: least_squares
      mass_min: 0.1
      mass_max: 3.0
      sm_filter_bandwidth: 10.0
      sm_switching_amplitude: 1.65
      sm_boundary_layer: 0.0
      sm_relay: centred
      ls_filter_bandwidth: 200.0
      ls_initial_covariance: 100.0
      ls_max_covariance: 100.0
      ls_forgetting_time: 0.2
      ls_reset_threshold: 1.0
      ls_velocity_lag: 0.002
    measurement:
      velocity_source: back_emf
      back_emf_filter_time_constant: 0.0
      encoder_filter_time_constant: 0.003
      max_motor_speed: 4000.0
      resync_after: 10
    initial_mass_estimate: 0.35
    supervisor:
      enabled: true
      range_margin: 0.08726646259971647
      max_tracking_error: 0.08726646259971647
      dead_encoder_window: 0.1
      dead_encoder_speed: 30.0
      stop_timeout: 0.5
    control_period: 0.001
    counts_per_turn: 512
