<?xml version="1.0"?>
<!-- SPDX-License-Identifier: Apache-2.0 -->
<!--
  A driveline of Cardan joints for a robot description: xacro macro `driveline`, built from the
  same YAML file as ujoint_driveline_node (config/driveline_example.yaml):

    <xacro:include filename="$(find ujoint_ros)/urdf/driveline.urdf.xacro"/>
    <xacro:driveline prefix="" config="${xacro.load_yaml('$(find ujoint_ros)/config/driveline_example.yaml')}"/>

  URDF cannot close a loop; the tree is cut at the shafts' bearings (frames as in
  ujoint_ros/driveline.py, names as ujoint_driveline_node publishes them):

    PARENT (the file's frame unless `parent` is given)
      PREFIXshaft_K_joint   continuous about z, position phi_K     -> PREFIXshaft_K    (K = 1..n+1)
          origin: the shaft's start point, z along the shaft, x along its first yoke's pin
          (the input yoke for shaft 1, the pin of cross K-1 on shaft K for the others)
      PREFIXcross_I_joint   origin (0 0 length_I) rpy (0 0 phasing_I-1), continuous about x,
                            position gamma_I                     -> PREFIXcross_I    (I = 1..n)
          the cross: x its pin on shaft I, z its pin on shaft I+1

  Moved by the node's driveline_joint_states (every PREFIXshaft_K_joint) and cross_joint_states
  (every PREFIXcross_I_joint), each shaft and cross is where the closed mechanism has it: shaft
  K turned by phi_K about its axis, cross I with the orientation the node publishes on
  joint_I/cross_orientation (in the driveline's frame).

  Parameters (lengths in m):
    config         the mapping xacro.load_yaml gives of the driveline YAML (key `driveline`:
                   frame, points, input_yoke, phasing).
    prefix         begins every link and joint name; the node's urdf_prefix. May be empty.
    parent         (default: the file's frame) link the shafts' joints hang from.
    shaft_radius   (0.02) radius of the drawn shafts.
    cross_size     (0.06) span of the drawn cross's pins.
-->
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">

  <xacro:macro name="driveline" params="config prefix:='' parent:='' shaft_radius:=0.02
                                        cross_size:=0.06">
    <xacro:property name="line" value="${config['driveline']}"/>
    <xacro:property name="pts" value="${line['points']}"/>
    <xacro:property name="phasing" value="${line['phasing'] if 'phasing' in line else []}"/>
    <xacro:property name="frame"
                    value="${parent if parent else (line['frame'] if 'frame' in line else 'base_link')}"/>
    <!-- The input yoke's pin: input_yoke made normal to the input shaft. -->
    <xacro:property name="yoke" value="${line['input_yoke']}"/>
    <xacro:property name="l0" value="${sqrt((pts[1][0] - pts[0][0])**2 + (pts[1][1] - pts[0][1])**2 + (pts[1][2] - pts[0][2])**2)}"/>
    <xacro:property name="u0" value="${[(pts[1][0] - pts[0][0]) / l0, (pts[1][1] - pts[0][1]) / l0, (pts[1][2] - pts[0][2]) / l0]}"/>
    <xacro:property name="along" value="${yoke[0] * u0[0] + yoke[1] * u0[1] + yoke[2] * u0[2]}"/>
    <xacro:property name="across" value="${[yoke[0] - along * u0[0], yoke[1] - along * u0[1], yoke[2] - along * u0[2]]}"/>
    <xacro:property name="across_norm" value="${sqrt(across[0]**2 + across[1]**2 + across[2]**2)}"/>
    <material name="${prefix}driveline_shaft_steel"><color rgba="0.35 0.45 0.75 1.0"/></material>
    <material name="${prefix}driveline_cross_steel"><color rgba="0.85 0.55 0.15 1.0"/></material>
    <xacro:driveline_shaft prefix="${prefix}" frame="${frame}" pts="${pts}" phasing="${phasing}"
        k="0" px="${across[0] / across_norm}" py="${across[1] / across_norm}"
        pz="${across[2] / across_norm}" shaft_radius="${shaft_radius}" cross_size="${cross_size}"/>
  </xacro:macro>

  <!-- Shaft k (0-based) whose first yoke's pin is (px, py, pz), then its cross and the rest. -->
  <xacro:macro name="driveline_shaft" params="prefix frame pts phasing k px py pz shaft_radius
                                              cross_size">
    <xacro:property name="a" value="${pts[k]}"/>
    <xacro:property name="b" value="${pts[k + 1]}"/>
    <xacro:property name="length" value="${sqrt((b[0] - a[0])**2 + (b[1] - a[1])**2 + (b[2] - a[2])**2)}"/>
    <xacro:property name="ux" value="${(b[0] - a[0]) / length}"/>
    <xacro:property name="uy" value="${(b[1] - a[1]) / length}"/>
    <xacro:property name="uz" value="${(b[2] - a[2]) / length}"/>
    <!-- The shaft frame's y = u x p; its rotation [p, y, u] as URDF rpy (R = Rz Ry Rx). -->
    <xacro:property name="yx" value="${uy * pz - uz * py}"/>
    <xacro:property name="yy" value="${uz * px - ux * pz}"/>
    <xacro:property name="yz" value="${ux * py - uy * px}"/>
    <xacro:property name="cos_pitch" value="${sqrt(px * px + py * py)}"/>
    <xacro:property name="roll" value="${atan2(yz, uz) if cos_pitch > 1e-9 else 0.0}"/>
    <xacro:property name="pitch" value="${atan2(-pz, cos_pitch)}"/>
    <xacro:property name="yaw" value="${atan2(py, px) if cos_pitch > 1e-9 else atan2(-yx, yy)}"/>

    <joint name="${prefix}shaft_${k + 1}_joint" type="continuous">
      <parent link="${frame}"/>
      <child link="${prefix}shaft_${k + 1}"/>
      <origin xyz="${a[0]} ${a[1]} ${a[2]}" rpy="${roll} ${pitch} ${yaw}"/>
      <axis xyz="0 0 1"/>
    </joint>
    <link name="${prefix}shaft_${k + 1}">
      <visual>
        <origin xyz="0 0 ${0.5 * length}" rpy="0 0 0"/>
        <geometry><cylinder radius="${shaft_radius}" length="${length}"/></geometry>
        <material name="${prefix}driveline_shaft_steel"/>
      </visual>
      <visual>   <!-- the first yoke, along its pin (x) -->
        <origin xyz="0 0 0" rpy="0 0 0"/>
        <geometry><box size="${cross_size} ${0.5 * shaft_radius} ${0.5 * shaft_radius}"/></geometry>
        <material name="${prefix}driveline_shaft_steel"/>
      </visual>
    </link>

    <xacro:if value="${k &lt; len(pts) - 2}">
      <xacro:property name="phase" value="${0.0 if k == 0 else phasing[k - 1]}"/>
      <joint name="${prefix}cross_${k + 1}_joint" type="continuous">
        <parent link="${prefix}shaft_${k + 1}"/>
        <child link="${prefix}cross_${k + 1}"/>
        <origin xyz="0 0 ${length}" rpy="0 0 ${phase}"/>
        <axis xyz="1 0 0"/>
      </joint>
      <link name="${prefix}cross_${k + 1}">
        <visual>
          <origin xyz="0 0 0" rpy="0 ${0.5 * pi} 0"/>
          <geometry><cylinder radius="${0.25 * shaft_radius}" length="${cross_size}"/></geometry>
          <material name="${prefix}driveline_cross_steel"/>
        </visual>
        <visual>
          <origin xyz="0 0 0" rpy="0 0 0"/>
          <geometry><cylinder radius="${0.25 * shaft_radius}" length="${cross_size}"/></geometry>
          <material name="${prefix}driveline_cross_steel"/>
        </visual>
      </link>
      <!-- The cross's pin on this shaft p (the first pin turned by the phasing), the next
           shaft's axis v, and the cross's other pin q = p x v / |p x v|. -->
      <xacro:property name="pinx" value="${cos(phase) * px + sin(phase) * yx}"/>
      <xacro:property name="piny" value="${cos(phase) * py + sin(phase) * yy}"/>
      <xacro:property name="pinz" value="${cos(phase) * pz + sin(phase) * yz}"/>
      <xacro:property name="c" value="${pts[k + 2]}"/>
      <xacro:property name="next_length" value="${sqrt((c[0] - b[0])**2 + (c[1] - b[1])**2 + (c[2] - b[2])**2)}"/>
      <xacro:property name="vx" value="${(c[0] - b[0]) / next_length}"/>
      <xacro:property name="vy" value="${(c[1] - b[1]) / next_length}"/>
      <xacro:property name="vz" value="${(c[2] - b[2]) / next_length}"/>
      <xacro:property name="qx" value="${piny * vz - pinz * vy}"/>
      <xacro:property name="qy" value="${pinz * vx - pinx * vz}"/>
      <xacro:property name="qz" value="${pinx * vy - piny * vx}"/>
      <xacro:property name="q_norm" value="${sqrt(qx * qx + qy * qy + qz * qz)}"/>
      <xacro:driveline_shaft prefix="${prefix}" frame="${frame}" pts="${pts}" phasing="${phasing}"
          k="${k + 1}" px="${qx / q_norm}" py="${qy / q_norm}" pz="${qz / q_norm}"
          shaft_radius="${shaft_radius}" cross_size="${cross_size}"/>
    </xacro:if>
  </xacro:macro>

</robot>
