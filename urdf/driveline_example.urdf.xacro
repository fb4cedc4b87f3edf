<?xml version="1.0"?>
<!-- SPDX-License-Identifier: Apache-2.0 -->
<!-- A driveline alone: its frame as the root link, and the `driveline` macro built from the
     YAML file given as the argument `config` (required), for example
       xacro driveline_example.urdf.xacro \
           config:=$(ros2 pkg prefix ujoint_ros)/share/ujoint_ros/config/driveline_example.yaml
     and `prefix` (default ''), the node's urdf_prefix. -->
<robot name="driveline_example" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="config" default=""/>
  <xacro:arg name="prefix" default=""/>
  <xacro:include filename="driveline.urdf.xacro"/>
  <xacro:property name="config" value="${xacro.load_yaml('$(arg config)')}"/>
  <link name="${config['driveline']['frame']}"/>
  <xacro:driveline prefix="$(arg prefix)" config="${config}"/>
</robot>
