# The seed paper's I-Support module with three tendons 120 deg apart (docs/model3d.md).
# Angles in rad, in the cross-section's y-z plane from +y toward +z; a tendon pulled alone
# bends the arm toward its own angle. Laws: eq. (35)-(36) on the generalised drives.
/**/softarm_shape:
  ros__parameters:
    length: 0.15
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
    gj_ratio: 0.6666666666666666            # GJ / EI = 1 / (1 + nu), nu = 0.5
    gravity: [9.81, 0.0, 0.0]
    ei:
      coefficients: [0.0013, 0.025]
      calibrated_range: [0.0, 11.0]
    ae:
      coefficients: [0.0026, -0.17, 3.5, -20.0, 81.0, 42.0]
      calibrated_range: [0.0, 11.0]
    tendons:
      names: [tendon_1, tendon_2, tendon_3]
      tendon_1: {angle: 0.0, offset: 0.03, anchor: 0.15}                  # 0 deg, on +y
      tendon_2: {angle: 2.0943951023931953, offset: 0.03, anchor: 0.15}   # 120 deg
      tendon_3: {angle: 4.1887902047863905, offset: 0.03, anchor: 0.15}   # 240 deg
    frame_id: softarm_base
    online:                                   # the live loop (docs/node.md, issue 23)
      # parameters: [ei_scale]                # tracked from /tracker/tip_pose (unset: off)
      tracker_noise: 0.0005                   # m per axis: the health's noise floor
      tension_noise: 0.03                     # N per tendon, into tip_pose_cov
      freeze_after_s: 5.0                     # s of health ERROR that freeze the estimates
      max_age_s: 1.0                          # s: older tracker samples are stale
      save_path: softarm_online_params.yaml   # where ~/save_params writes
