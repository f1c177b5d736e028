# The report's chapter-5 controller, as the report gives it: feedback linearization,
# Kp = diag(49, 16), Kd = diag(14, 8), lambda = (1, 0.1); the sliding-mode relay switches the
# model's payload between the estimator's bounds (0.35 kg when s*Y > 0, else 2 kg), filtered
# by 10/(s+10), the filtered estimate used by both laws; no boundary layer; the nut target
# stepped to m_hat g l / (k r). Our variant: report_chapter5_tuned.yaml (docs/controllers.md).
# (a test keeps this file equal to mm_control.laws.controller_config.report_chapter5_config()).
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
        bandwidth: 20.0
        max_speed: 0.3
        max_accel: 3.0
        nut_margin: 0.002
        filtered: false
    estimator:
      kind: sliding_mode
      mass_min: 0.35
      mass_max: 2.0
      sm_filter_bandwidth: 10.0
      sm_switching_amplitude: 1.65
      sm_boundary_layer: 0.0
      sm_relay: bounds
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
