/**/softarm_shape:
  ros__parameters:
    length: 0.15
    tendon_offset: 0.03
    mass: 0.14
    nodes: 16
    tolerance: 1.0e-10
    max_iterations: 30
    mu: 0.0
    payload_mass: 0.0
    base_tilt: 0.0
    base_tilt_y: 0.0
    ei_scale: 1.0
    sensor_offset: 0.0
    time_offset: 0.0
    tension_bias: 0.0
    direction_threshold: 0.3
    gravity: [9.81, 0.0]
    ei:
      coefficients: [0.0013, 0.025]
      calibrated_range: [0.0, 11.0]
    ae:
      coefficients: [0.0026, -0.17, 3.5, -20.0, 81.0, 42.0]
      calibrated_range: [0.0, 11.0]
    # --- shape_node only (docs/node.md); the model keys above are shared with every tool ---
    frame_id: softarm_base
    tendon_names: [tendon_1, tendon_2]        # JointState names: tendon 1 (+y side), tendon 2
    # tendon_topics: [tendon_1/tension, tendon_2/tension]  # one std_msgs/Float64 per tendon
    path_points: 0                            # poses in shape (0: one per solver node)
    markers:
      enabled: true
      max_rate: 30.0                          # Hz (0: with every output)
      line_width: 0.004                       # m
    tf:
      enabled: true                           # softarm_base -> softarm_tip on /tf
    diagnostics_period: 1.0                   # s
    input_timeout: 1.0                        # s without valid input -> diagnostics WARN
    negative_tolerance: 0.15                  # N: tensions in [-tol, 0) read as 0 (5 sigma)
    stamp_reset_count: 50                     # backwards stamps in a row -> new time line
    stamp_future_tolerance: 1.0               # s: stamps further ahead of the clock rejected
    stamp_jump: 1.0                           # s: a stamp this far back -> new time line
    jacobian:
      enabled: true                           # publish tip_jacobian with each shape
    goals:                                    # tip_goal -> tension_setpoint (docs/control.md)
      enabled: false                          # read at startup
      max_age: 0.5                            # s: goals stamped longer ago are rejected
      use_orientation: false                  # also reach the goal's tip angle
      min_tension: 0.0                        # N, every tendon
      max_tension: 0.0                        # N (0: upper end of the AE calibrated range)
    online:                                   # the live loop (docs/node.md, issue 23)
      # parameters: [ei_scale]                # tracked from /tracker/tip_pose (unset: off)
      tracker_noise: 0.0005                   # m per axis: the health's noise floor
      tension_noise: 0.03                     # N per tendon, into tip_pose_cov
      freeze_after_s: 5.0                     # s of health ERROR that freeze the estimates
      max_age_s: 1.0                          # s: older tracker samples are stale
      save_path: softarm_online_params.yaml   # where ~/save_params writes
    qos:                                      # read at startup
      input:
        reliability: best_effort
        history: keep_last
        depth: 1
      output:
        reliability: reliable
        history: keep_last
        depth: 1
        durability: volatile
