# mm_plant parameters (ros2 run mm_arm mm_plant --ros-args --params-file config/plant.yaml).
# The "/**/" prefix matches the node in any namespace (e.g. /joint4/mm_plant).
/**/mm_plant:
  ros__parameters:
    payload_mass: 2.0            # kg, true payload; settable at run time (pick / place)
    initial_link_angle: 1.0471975511965976   # rad (60 deg); 0 = upright, pi/2 = horizontal
    initial_nut_position: 0.0322066          # m: the 0.35 kg balance point m g l / (k r)
    electrical_model: inductive  # inductive | quasi_static
    control_period: 0.001        # s
    mode: lockstep               # lockstep | realtime
    seed: 0                      # sensor-noise seed
    duration: 0.0                # s of plant time; 0 = until shut down
    counts_per_turn: 512         # encoder counts per motor turn
    back_emf_noise_std: 0.02     # V on the back-EMF measurement; 0 = off
    velocity_filter_time_constant: 0.002   # s; 0 = off
    current_noise_std: 0.005     # A; 0 = off
    # wait_for_peers: default true in lockstep, false in realtime (publish from the start)
    startup_timeout: 0.0         # s; 0 = wait for peers forever
    min_feedback_subscribers: 1  # wait for this many feedback subscribers before sample 0
    start_delay: 0.25            # s wall: let discovery settle after the peers are found
    peer_timeout: 10.0           # s wall: lockstep error when a command is this late
    resend_period: 0.2           # s wall: re-send an unanswered sample
    watchdog_timeout: 0.05       # s: realtime amplifier watchdog
    overcurrent_trip_current: 0.0  # A: a period ending above it trips the bridge; 0 = never
    # Faults (README "Faults"): a YAML list of mappings, scheduled in plant time, e.g.
    #   "[{kind: encoder_glitch, t: 2.0, motor: micro, counts: 200}]"
    faults: ""
    # At run time (a string parameter: the inner quotes keep ros2 param set from reading the
    # mapping as YAML; docs/faults.md):
    #   ros2 param set /mm_plant inject_fault "'{kind: feedback_loss, probability: 0.2}'"
    inject_fault: ""
