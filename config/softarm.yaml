softarm_shape:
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
