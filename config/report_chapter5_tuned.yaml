# The report's chapter-5 gains, tuned for the twin: the relay centred on the estimate
# (m_hat -+ 1.65 kg), a boundary layer sat(s Y / 500) on it, and a nut reference filter
# (10 rad/s, 0.45 m/s, 5 m/s^2). How and why it differs from report_chapter5.yaml:
# docs/controllers.md. (a test keeps this file equal to
# mm_control.laws.controller_config.report_chapter5_tuned_config()).
/**:
  ros__parameters:
    law: feedback_linearization
    scheme: balancing_tracking
    tracking:
      gains:
        kp: 49.0
        kd: 14.0
        lam: 1.0
    balancing:
      gains:
        kp: 16.0
        kd: 8.0
        lam: 0.1
      reference:
        bandwidth: 10.0
        max_speed: 0.45
        max_accel: 5.0
        nut_margin: 0.002
        filtered: true
    estimator:
      kind: sliding_mode
      mass_min: 0.35
      mass_max: 2.0
      sm_filter_bandwidth: 10.0
      sm_switching_amplitude: 1.65
      sm_boundary_layer: 500.0
      sm_relay: centred
      ls_filter_bandwidth: 200.0
      ls_initial_covariance: 10.0
      ls_max_covariance: 10.0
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
