rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 15000000000
  starting_time:
    nanoseconds_since_epoch: 1767225600000000000
  message_count: 96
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
      message_count: 88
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
      message_count: 8
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - table1_0.mcap
  files:
    - path: table1_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1767225600000000000
      duration:
        nanoseconds: 15000000000
      message_count: 96
  custom_data:
    softarm.synthetic: "false"
    softarm.label: MEASURED
    softarm.description: "MEASURED: seed paper Table I, eight static points (tendon_1 tension, magnetic-tracker tip x_exp, y_exp; tendon_2 slack). Stamps are invented; orientation was not measured."
    softarm.metadata: "{\"source\": \"seed paper, Table I (x_exp, y_exp columns)\", \"transcription\": \"values as printed in Table I; T2 = 0 N, z = 0 m\"}"
    softarm.tracker_orientation: unmeasured
  ros_distro: jazzy
