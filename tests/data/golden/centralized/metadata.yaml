
rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 1678412794
  starting_time:
    nanoseconds_since_epoch: 1797316927965614623
  message_count: 5100
  topics_with_message_count:
    - topic_metadata:
        name: /coordinator1/measurements
        type: wncs_msgs/msg/Measurement
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 4096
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
        type_description_hash: RIHS01_43839e3ee256310778f42a7a7f0b31f7663f8fc298f8879da1175199067844f2
      message_count: 1200
    - topic_metadata:
        name: /fe/mcu/estimate
        type: wncs_msgs/msg/FaultEstimate
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 4096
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
        type_description_hash: RIHS01_fcc6360fc067e7c0b8dbbf3ecdc78ac1dcc2a668790b5d1d73c91715c34cb5de
      message_count: 1200
    - topic_metadata:
        name: /mcu/command
        type: wncs_msgs/msg/Command
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 4096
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
        type_description_hash: RIHS01_7eecbbbdabfd20a99627de4bcaf66ea2cd22da51ade6684ab91f40ee7788464c
      message_count: 300
    - topic_metadata:
        name: /pump1/command
        type: wncs_msgs/msg/Command
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 4096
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
        type_description_hash: RIHS01_7eecbbbdabfd20a99627de4bcaf66ea2cd22da51ade6684ab91f40ee7788464c
      message_count: 300
    - topic_metadata:
        name: /pump2/command
        type: wncs_msgs/msg/Command
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 4096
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
        type_description_hash: RIHS01_7eecbbbdabfd20a99627de4bcaf66ea2cd22da51ade6684ab91f40ee7788464c
      message_count: 300
    - topic_metadata:
        name: /tank1/level
        type: wncs_msgs/msg/Measurement
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 4096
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
        type_description_hash: RIHS01_43839e3ee256310778f42a7a7f0b31f7663f8fc298f8879da1175199067844f2
      message_count: 900
    - topic_metadata:
        name: /tank2/level
        type: wncs_msgs/msg/Measurement
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 4096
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
        type_description_hash: RIHS01_43839e3ee256310778f42a7a7f0b31f7663f8fc298f8879da1175199067844f2
      message_count: 600
    - topic_metadata:
        name: /tank3/level
        type: wncs_msgs/msg/Measurement
        serialization_format: cdr
        offered_qos_profiles:
          - history: keep_last
            depth: 4096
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
        type_description_hash: RIHS01_43839e3ee256310778f42a7a7f0b31f7663f8fc298f8879da1175199067844f2
      message_count: 300
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - centralized_0.mcap
  files:
    - path: centralized_0.mcap
      starting_time:
        nanoseconds_since_epoch: 1797316927965614623
      duration:
        nanoseconds: 1678412794
      message_count: 5100
  custom_data: ~
  ros_distro: kilted
