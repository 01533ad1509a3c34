rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 1800000000000
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 10801
  topics_with_message_count:
  - topic_metadata:
      name: /clock
      type: rosgraph_msgs/msg/Clock
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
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
      type_description_hash: RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
    message_count: 1800
  - topic_metadata:
      name: /hrsg/truth
      type: hrsg_msgs/msg/PlantTruth
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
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
      type_description_hash: RIHS01_d8ac99e1fa81813f97f68b3db691e1266aa474144169e38cfbfee57d0ce9a912
    message_count: 1801
  - topic_metadata:
      name: /hrsg/measurement
      type: hrsg_msgs/msg/PlantMeasurement
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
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
      type_description_hash: RIHS01_c46ae1ac7f4ee4c5be62e6eeca7ce2df9dd1af50dbf91e110c4320f6e6102bd6
    message_count: 1800
  - topic_metadata:
      name: /hrsg/state_estimate
      type: hrsg_msgs/msg/StateEstimate
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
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
      type_description_hash: RIHS01_c154bcb1a90d5e13e09c979027282a288c607569089779a0ba124e029c1222a8
    message_count: 1800
  - topic_metadata:
      name: /hrsg/fault_estimate
      type: hrsg_msgs/msg/FaultEstimate
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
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
      type_description_hash: RIHS01_0160c50298d098518274c5dfb617b313ea52c6d5b2896f7afe772b2b3f88cc6b
    message_count: 1800
  - topic_metadata:
      name: /hrsg/valve_command
      type: hrsg_msgs/msg/ValveCommand
      serialization_format: cdr
      offered_qos_profiles:
      - history: unknown
        depth: 0
        reliability: reliable
        durability: transient_local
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
      type_description_hash: RIHS01_f71de65086f49273f79aeae8abc106c079879e1ccde0c091608e9a71f806898a
    message_count: 1800
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - abrupt_571_0.mcap
  files:
  - path: abrupt_571_0.mcap
    starting_time:
      nanoseconds_since_epoch: 0
    duration:
      nanoseconds: 1800000000000
    message_count: 10801
  custom_data:
    hrsg_synthetic: 'true'
    hrsg_data: SYNTHETIC reconstruction of a Pareh-sar event by the hrsg-ftc simulator
      (config/scenarios); NOT plant data
    hrsg_scenario: abrupt_571
    hrsg_controller: smc
    hrsg_formulation: default
    hrsg_estimator: pinn
    hrsg_n_samples: '1800'
    hrsg_dt_s: '1.0'
    hrsg_generator: python -m hrsg_bringup.tools.make_bags --only abrupt_571
    hrsg_reason: 'PlantMeasurement gained x2_c, the measured attemperator-outlet temperature
      (schema 3; NaN here: these plants have no x2 transmitter)'
    hrsg_inputs_sha256: 6b849dbd8c189acf0c188c919a8304f0e3eb3e657bf14e540eb1ebad9efa3698
  ros_distro: jazzy
