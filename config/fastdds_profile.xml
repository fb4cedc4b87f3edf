<?xml version="1.0" encoding="UTF-8" ?>
<!--
  SPDX-License-Identifier: Apache-2.0

  Optional Fast DDS profile for ujoint_node: about a fifth less CPU at 1 kHz (benchmarks/) with
  event_thread_batch:=false; with event_thread_batch (the default) nothing more for the node
  (1.01 x in make bench, 2026-12-17), as both spare the event thread the same wake-ups.
  Use it for the node's process only:

    FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix ujoint_ros)/share/ujoint_ros/config/fastdds_profile.xml \
      ros2 run ujoint_ros ujoint_node

  Why: with Fast DDS's default nack suppression of 0 s, every sample a reliable writer sends
  schedules an event at once on the participant's event thread (dds.ev), which then waits for
  the writer's lock that the publishing thread still holds: a wake-up and a lock hand-off per
  sample and matched reader. With 5 ms, one event serves all the samples sent within 5 ms.
  What it changes: for 5 ms after a sample is sent, a NACK for that sample is ignored; the
  reader asks again after a later heartbeat of the writer, so a lost sample is repaired later,
  not never. Every ROS QoS (reliability, history, depth) still comes from the node's parameters:
  rmw_fastrtps applies them over this default profile.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="ujoint_ros default data writer" is_default_profile="true">
    <times>
      <nackSupressionDuration>
        <sec>0</sec>
        <nanosec>5000000</nanosec>
      </nackSupressionDuration>
    </times>
  </data_writer>
</profiles>
