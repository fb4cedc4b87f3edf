# SPDX-License-Identifier: Apache-2.0
rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 5998000000
  files:
  - duration:
      nanoseconds: 5998000000
    message_count: 3000
    path: two_encoders.mcap
    starting_time:
      nanoseconds_since_epoch: 1735689600000000000
  message_count: 3000
  relative_file_paths:
  - two_encoders.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1735689600000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 3000
    topic_metadata:
      name: /joint_states
      offered_qos_profiles: []
      serialization_format: cdr
      type: sensor_msgs/msg/JointState
      type_description_hash: 
        RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e
  version: 9
