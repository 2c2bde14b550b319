rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 83038299799
  starting_time:
    nanoseconds_since_epoch: 1767225600000000000
  message_count: 11017
  topics_with_message_count:
    - topic_metadata:
        name: /softarm/tendon_tensions
        type: sensor_msgs/msg/JointState
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 10
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
      message_count: 4097
    - topic_metadata:
        name: /tracker/tip_pose
        type: geometry_msgs/msg/PoseStamped
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 10
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8
      message_count: 3460
    - topic_metadata:
        name: /tracker/markers
        type: geometry_msgs/msg/PoseArray
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 10
            reliability: reliable
            durability: volatile
            deadline:
              sec: 9223372036
              nsec: 854775807
            lifespan:
              sec: 9223372036
              nsec: 854775807
            liveliness: automatic
            liveliness_lease_duration:
              sec: 9223372036
              nsec: 854775807
            avoid_ros_namespace_conventions: false
        type_description_hash: RIHS01_af0cc36d190e104d546d168d6b39df04fa4b4ccecf59cb4c9ed328d3d5004aa0
      message_count: 3460
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - soromox_0.mcap
  files:
    - path: soromox_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1767225600000000000
      duration:
        nanoseconds: 83038299799
      message_count: 11017
  custom_data:
    softarm.synthetic: "false"
    softarm.label: MEASURED
    softarm.description: "MEASURED: SoRoMoX soft tentacle (github.com/tud-phi/soromox, paper_results/secVa_system_identification, commit 4f03054a; MIT licence, see LICENSE-soromox.txt), the 14 static identification cases from 2 recording sessions (session_a, session_b). Tensions are the commanded values (file value / 0.0325). Tip tracker = M4, markers = M1, M2, M3; orientation was not measured. Stamps are invented."
    softarm.metadata: "{\"cases\": [{\"case\": \"m1_u01\", \"end_s\": 5.78, \"session\": \"session_a\", \"start_s\": 0.0, \"tensions_n\": [3.076923, 0.0]}, {\"case\": \"m1_u015\", \"end_s\": 12.42, \"session\": \"session_a\", \"start_s\": 6.8, \"tensions_n\": [4.615385, 0.0]}, {\"case\": \"m1_u02\", \"end_s\": 19.82, \"session\": \"session_a\", \"start_s\": 13.44, \"tensions_n\": [6.153846, 0.0]}, {\"case\": \"m1_u025\", \"end_s\": 26.76, \"session\": \"session_a\", \"start_s\": 20.84, \"tensions_n\": [7.692308, 0.0]}, {\"case\": \"m2_u01\", \"end_s\": 33.48, \"session\": \"session_a\", \"start_s\": 27.78, \"tensions_n\": [0.0, 3.076923]}, {\"case\": \"m2_u015\", \"end_s\": 40.74, \"session\": \"session_a\", \"start_s\": 34.5, \"tensions_n\": [0.0, 4.615385]}, {\"case\": \"m2_u02\", \"end_s\": 48.08, \"session\": \"session_a\", \"start_s\": 41.76, \"tensions_n\": [0.0, 6.153846]}, {\"case\": \"m2_u025\", \"end_s\": 55.46, \"session\": \"session_a\", \"start_s\": 49.1, \"tensions_n\": [0.0, 7.692308]}, {\"case\": \"m1_u005\", \"end_s\": 60.0425, \"session\": \"session_b\", \"start_s\": 56.48, \"tensions_n\": [1.538462, 0.0]}, {\"case\": \"m1_u012\", \"end_s\": 64.5208, \"session\": \"session_b\", \"start_s\": 61.0625, \"tensions_n\": [3.692308, 0.0]}, {\"case\": \"m1_u018\", \"end_s\": 69.6658, \"session\": \"session_b\", \"start_s\": 65.5408, \"tensions_n\": [5.538462, 0.0]}, {\"case\": \"m2_u005\", \"end_s\": 74.2483, \"session\": \"session_b\", \"start_s\": 70.6858, \"tensions_n\": [0.0, 1.538462]}, {\"case\": \"m2_u012\", \"end_s\": 78.81, \"session\": \"session_b\", \"start_s\": 75.2683, \"tensions_n\": [0.0, 3.692308]}, {\"case\": \"m2_u018\", \"end_s\": 83.0383, \"session\": \"session_b\", \"start_s\": 79.83, \"tensions_n\": [0.0, 5.538462]}], \"frame\": \"softarm_base: x_sa = -z, y_sa = x, z_sa = -y of the authors\", \"licence\": \"MIT (Copyright (c) 2025-2026 SoRoMoX contributors)\", \"markers\": [\"M1\", \"M2\", \"M3\"], \"sessions\": [\"session_a\", \"session_b\"], \"source\": \"SoRoMoX, tud-phi/soromox @ 4f03054a, MIT licence\", \"tip_tracker\": \"M4\"}"
    softarm.tracker_orientation: unmeasured
  ros_distro: jazzy
