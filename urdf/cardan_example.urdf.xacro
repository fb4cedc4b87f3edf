<?xml version="1.0"?>
<!-- SPDX-License-Identifier: Apache-2.0 -->
<!--
  A Cardan joint alone, for RViz and for the tests: the cardan_joint macro at the origin of a
  fixed `world` link.

    xacro cardan_example.urdf.xacro shaft_angle:=0.35 yoke_phase:=0.0 prefix:=

  Arguments (the node's parameters of the same meaning; pass the same values to both):
    shaft_angle  bend angle a (rad), 0 <= a < pi/2 (default 30 deg)
    yoke_phase   angle beta of the input-yoke pin at input angle 0 (rad, default 0)
    prefix       begins every link and joint name of the joint: the node's urdf_prefix
                 (default empty)

  Links: world, PREFIXujoint_base (fixed), PREFIXujoint_input_shaft, PREFIXujoint_cross,
  PREFIXujoint_output_shaft; movable joints PREFIXinput_shaft_joint (about +z of
  PREFIXujoint_base; the node's input_joint), PREFIXcross_joint and PREFIXoutput_pin_joint (the
  node's cross_joint_states). Every parameter of the macro is documented in
  cardan_joint.urdf.xacro.
-->
<robot name="cardan_example" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="shaft_angle" default="0.5235987755982988"/>
  <xacro:arg name="yoke_phase" default="0.0"/>
  <xacro:arg name="prefix" default=""/>

  <!-- Relative to this file: found in the source tree and in share/ujoint_ros/urdf alike -->
  <xacro:include filename="cardan_joint.urdf.xacro"/>

  <link name="world"/>
  <xacro:cardan_joint prefix="$(arg prefix)" parent="world"
                      shaft_angle="$(arg shaft_angle)" yoke_phase="$(arg yoke_phase)">
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </xacro:cardan_joint>
</robot>
