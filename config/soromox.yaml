# The SoRoMoX soft tentacle (../shared/data/soromox/geometry.md, MIT licence, cite the
# project): hanging, tapered, two tendons 120 deg apart over segment 1, a passive tip segment.
# Frame softarm_base: x down the undeformed axis (gravity), tendon angles from +y toward +z.
/**/softarm_shape:
  ros__parameters:
    length: 0.36
    nodes: 41
    tolerance: 1.0e-10
    max_iterations: 50
    sensor_offset: 0.008                    # M4 sits 8 mm beyond the tip along the axis
    gravity: [9.81, 0.0, 0.0]
    body:                                   # EI = E pi r^4 / 4, AE = E pi r^2, rho pi r^2
      stations: [0.0, 0.305, 0.36]          # segment 1 (tendons), segment 2 (passive)
      radius: [0.01541, 0.00642, 0.0048]    # m, linear between stations
      youngs_modulus: 315000.0              # Pa, identified by the authors
      density: 1318.0                       # kg/m^3
      poisson_ratio: 0.45
    tendons:                                # d(s) = 0.0114 - 0.0295 s, anchored at 0.305 m
      names: [tendon_1, tendon_2]
      tendon_1: {angle: -1.0471975511965976, offset: 0.0114, offset_slope: -0.0295,
                 anchor: 0.305}             # -60 deg: pulls toward +y, -z
      tendon_2: {angle: 1.0471975511965976, offset: 0.0114, offset_slope: -0.0295,
                 anchor: 0.305}             # +60 deg
    marker_points:                          # arc length, offset in the section frame
      names: [M1, M2, M3, M4]
      M1: {s: 0.1291, offset: [0.0, 0.025, 0.0]}
      M2: {s: 0.2195, offset: [0.0, -0.021, 0.0]}
      M3: {s: 0.28, offset: [0.0, 0.02, 0.0]}
      M4: {s: 0.36, offset: [0.008, 0.0, 0.0]}
    frame_id: softarm_base
