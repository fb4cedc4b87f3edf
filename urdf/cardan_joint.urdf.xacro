<?xml version="1.0"?>
<!-- SPDX-License-Identifier: Apache-2.0 -->
<!--
  A Cardan (Hooke, universal) joint for a robot description: xacro macro `cardan_joint`.

  Include it with
    <xacro:include filename="$(find ujoint_ros)/urdf/cardan_joint.urdf.xacro"/>
  and call it as
    <xacro:cardan_joint prefix="rear_" parent="chassis" shaft_angle="0.35" yoke_phase="0.0">
      <origin xyz="0.8 0 0.2" rpy="0 1.5708 0"/>
    </xacro:cardan_joint>

  URDF cannot close a loop, so the mechanism is cut at the output shaft's bearing and described
  as a tree (frames of ujoint_ros's model, doc/urdf.md):

    PARENT ==fixed, origin==> PREFIXujoint_base                        (the node's base_frame)
      PREFIXinput_shaft_joint  continuous about z, position phi1   -> PREFIXujoint_input_shaft
      PREFIXcross_joint        origin Rz(yoke_phase), continuous about x, position gamma
                                                                  -> PREFIXujoint_cross
      PREFIXoutput_pin_joint   origin rpy (-pi/2, -k, 0), continuous about the output-yoke pin
                               (sin k, -cos k, 0), position eta  -> PREFIXujoint_output_shaft

  with k = atan2(sin(yoke_phase) cos(shaft_angle), cos(yoke_phase)). Moved by the input's
  joint state and by ujoint_node's `cross_joint_states` (the two joints PREFIXcross_joint and
  PREFIXoutput_pin_joint, node parameter urdf_prefix = PREFIX), the frames are those of the
  closed mechanism: PREFIXujoint_input_shaft is Rz(phi1) in PREFIXujoint_base,
  PREFIXujoint_cross is the node's cross_frame (its pose in the base is cross_orientation), and
  PREFIXujoint_output_shaft has its z axis along the output shaft d = (0, sin a, cos a) and the
  orientation Rx(-a) Rz(phi2), phi2 the node's output position. The bend angle itself is no
  joint of the tree: the chain carries it, so shaft_angle enters the tree only through k
  (not at all with yoke_phase = 0).

  Parameters (angles in rad, lengths in m, masses in kg, inertias in kg*m^2):
    prefix          begins every link, joint and material name; the node's urdf_prefix.
                    Letters, digits, '_', '.', '-', '/', not starting with a digit, '.', '-'
                    or '/'. May be empty.
    parent          link the joint's base is fixed to (by the origin block). Ignored when
                    input_shaft is given.
    *origin         <origin xyz rpy> block: pose of the joint's base frame (its centre; z along
                    the input shaft, from the input side through the centre; x normal to the
                    plane of the two shafts) in `parent`, or, with input_shaft, the pose of this
                    joint's input shaft frame at the joint's centre in the input_shaft link.
    shaft_angle     bend angle a between the shafts, 0 <= a < pi/2: the node's shaft_angle.
    yoke_phase      angle beta of the input-yoke pin from x at input angle 0, about +z: the
                    node's yoke_phase (pi/2 for the second joint of a double Cardan shaft).
    input_shaft     (default '') an existing link that is this joint's input shaft, such as
                    the output shaft PREFIXujoint_output_shaft of another cardan_joint (a double
                    Cardan shaft). Then no base link and no input_shaft_joint are made: a fixed
                    joint PREFIXinput_shaft_fixed puts PREFIXujoint_input_shaft at the origin
                    block in that link, and this joint's input angle is that link's angle (the
                    other joint's output position). Its base frame, the node's base_frame, is
                    PREFIXujoint_input_shaft at input angle 0.
    shaft_length    (0.2) length of each shaft's drawn cylinder, beyond its yoke.
    shaft_radius    (0.012) radius of the shafts.
    yoke_radius     (0.04) distance from the centre to each yoke arm; half the span of the
                    cross's pins.
    yoke_length     (0.05) length of the yoke arms along their shaft.
    yoke_thickness  (0.012) square section of the yoke arms and of the yoke's bridge.
    pin_radius      (0.007) radius of the cross's two pins.
    cross_mass      (0.1) mass of the cross.
    cross_inertia   ('2.0e-4 3.8e-4 2.0e-4') principal inertias "I1 I2 I3" of the cross about
                    its input-yoke pin (x), its normal (y) and its output-yoke pin (z): the
                    node's cross_inertia. The cross's inertial is at its centre, on these axes.
    shaft_mass      (0.5) mass of each shaft with its yoke, inertial of a solid cylinder of
                    shaft_length and shaft_radius at the cylinder's middle; 0 leaves the shafts
                    without an inertial (a simulator then ignores them).
-->
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">

  <xacro:macro name="cardan_joint"
      params="prefix parent:='' *origin shaft_angle yoke_phase input_shaft:=''
              shaft_length:=0.2 shaft_radius:=0.012 yoke_radius:=0.04 yoke_length:=0.05
              yoke_thickness:=0.012 pin_radius:=0.007 cross_mass:=0.1
              cross_inertia:='2.0e-4 3.8e-4 2.0e-4' shaft_mass:=0.5">

    <!-- k: the output yoke's angle at input zero, which the node's output position leaves out -->
    <xacro:property name="k" value="${atan2(sin(yoke_phase) * cos(shaft_angle), cos(yoke_phase))}"/>
    <xacro:property name="inertias" value="${[float(v) for v in str(cross_inertia).split()]}"/>
    <xacro:property name="shaft_middle" value="${yoke_length + 0.5 * shaft_length}"/>

    <material name="${prefix}ujoint_input_steel"><color rgba="0.35 0.45 0.75 1.0"/></material>
    <material name="${prefix}ujoint_cross_steel"><color rgba="0.85 0.55 0.15 1.0"/></material>
    <material name="${prefix}ujoint_output_steel"><color rgba="0.35 0.7 0.4 1.0"/></material>

    <xacro:if value="${input_shaft == ''}">
      <link name="${prefix}ujoint_base"/>
      <joint name="${prefix}ujoint_base_joint" type="fixed">
        <parent link="${parent}"/>
        <child link="${prefix}ujoint_base"/>
        <xacro:insert_block name="origin"/>
      </joint>
      <joint name="${prefix}input_shaft_joint" type="continuous">
        <parent link="${prefix}ujoint_base"/>
        <child link="${prefix}ujoint_input_shaft"/>
        <origin xyz="0 0 0" rpy="0 0 0"/>
        <axis xyz="0 0 1"/>
      </joint>
    </xacro:if>
    <xacro:unless value="${input_shaft == ''}">
      <joint name="${prefix}input_shaft_fixed" type="fixed">
        <parent link="${input_shaft}"/>
        <child link="${prefix}ujoint_input_shaft"/>
        <xacro:insert_block name="origin"/>
      </joint>
    </xacro:unless>

    <!-- Input shaft, frame at the centre, the shaft along -z; its yoke's pin along Rz(beta) x -->
    <link name="${prefix}ujoint_input_shaft">
      <xacro:if value="${input_shaft == ''}">
        <visual>
          <origin xyz="0 0 ${-shaft_middle}" rpy="0 0 0"/>
          <geometry><cylinder radius="${shaft_radius}" length="${shaft_length}"/></geometry>
          <material name="${prefix}ujoint_input_steel"/>
        </visual>
        <xacro:if value="${shaft_mass > 0}">
          <inertial>
            <origin xyz="0 0 ${-shaft_middle}" rpy="0 0 0"/>
            <mass value="${shaft_mass}"/>
            <inertia ixx="${shaft_mass * (3 * shaft_radius**2 + shaft_length**2) / 12}"
                     iyy="${shaft_mass * (3 * shaft_radius**2 + shaft_length**2) / 12}"
                     izz="${shaft_mass * shaft_radius**2 / 2}" ixy="0" ixz="0" iyz="0"/>
          </inertial>
        </xacro:if>
      </xacro:if>
      <visual>
        <origin xyz="0 0 ${-yoke_length}" rpy="0 0 ${yoke_phase}"/>
        <geometry>
          <box size="${2 * yoke_radius + yoke_thickness} ${yoke_thickness} ${yoke_thickness}"/>
        </geometry>
        <material name="${prefix}ujoint_input_steel"/>
      </visual>
      <visual>
        <origin xyz="${1.0 * yoke_radius * cos(yoke_phase)} ${1.0 * yoke_radius * sin(yoke_phase)} ${-0.5 * yoke_length}"
              rpy="0 0 ${yoke_phase}"/>
        <geometry><box size="${yoke_thickness} ${yoke_thickness} ${yoke_length}"/></geometry>
        <material name="${prefix}ujoint_input_steel"/>
      </visual>
      <visual>
        <origin xyz="${-1.0 * yoke_radius * cos(yoke_phase)} ${-1.0 * yoke_radius * sin(yoke_phase)} ${-0.5 * yoke_length}"
              rpy="0 0 ${yoke_phase}"/>
        <geometry><box size="${yoke_thickness} ${yoke_thickness} ${yoke_length}"/></geometry>
        <material name="${prefix}ujoint_input_steel"/>
      </visual>
    </link>

    <joint name="${prefix}cross_joint" type="continuous">
      <parent link="${prefix}ujoint_input_shaft"/>
      <child link="${prefix}ujoint_cross"/>
      <origin xyz="0 0 0" rpy="0 0 ${yoke_phase}"/>
      <axis xyz="1 0 0"/>
    </joint>

    <!-- Cross: x the input-yoke pin, z the output-yoke pin, y their normal -->
    <link name="${prefix}ujoint_cross">
      <visual>
        <origin xyz="0 0 0" rpy="0 ${0.5 * pi} 0"/>
        <geometry><cylinder radius="${pin_radius}" length="${2 * yoke_radius}"/></geometry>
        <material name="${prefix}ujoint_cross_steel"/>
      </visual>
      <visual>
        <origin xyz="0 0 0" rpy="0 0 0"/>
        <geometry><cylinder radius="${pin_radius}" length="${2 * yoke_radius}"/></geometry>
        <material name="${prefix}ujoint_cross_steel"/>
      </visual>
      <inertial>
        <origin xyz="0 0 0" rpy="0 0 0"/>
        <mass value="${cross_mass}"/>
        <inertia ixx="${inertias[0]}" iyy="${inertias[1]}" izz="${inertias[2]}"
                 ixy="0" ixz="0" iyz="0"/>
      </inertial>
    </link>

    <joint name="${prefix}output_pin_joint" type="continuous">
      <parent link="${prefix}ujoint_cross"/>
      <child link="${prefix}ujoint_output_shaft"/>
      <origin xyz="0 0 0" rpy="${-0.5 * pi} ${-k} 0"/>
      <axis xyz="${sin(k)} ${-cos(k)} 0"/>
    </joint>

    <!-- Output shaft, frame at the centre, the shaft along +z; its yoke's pin along
         (sin k, -cos k, 0) = Rz(k - pi/2) x -->
    <link name="${prefix}ujoint_output_shaft">
      <visual>
        <origin xyz="0 0 ${shaft_middle}" rpy="0 0 0"/>
        <geometry><cylinder radius="${shaft_radius}" length="${shaft_length}"/></geometry>
        <material name="${prefix}ujoint_output_steel"/>
      </visual>
      <visual>
        <origin xyz="0 0 ${yoke_length}" rpy="0 0 ${k - 0.5 * pi}"/>
        <geometry>
          <box size="${2 * yoke_radius + yoke_thickness} ${yoke_thickness} ${yoke_thickness}"/>
        </geometry>
        <material name="${prefix}ujoint_output_steel"/>
      </visual>
      <visual>
        <origin xyz="${1.0 * yoke_radius * sin(k)} ${-1.0 * yoke_radius * cos(k)} ${0.5 * yoke_length}"
              rpy="0 0 ${k - 0.5 * pi}"/>
        <geometry><box size="${yoke_thickness} ${yoke_thickness} ${yoke_length}"/></geometry>
        <material name="${prefix}ujoint_output_steel"/>
      </visual>
      <visual>
        <origin xyz="${-1.0 * yoke_radius * sin(k)} ${1.0 * yoke_radius * cos(k)} ${0.5 * yoke_length}"
              rpy="0 0 ${k - 0.5 * pi}"/>
        <geometry><box size="${yoke_thickness} ${yoke_thickness} ${yoke_length}"/></geometry>
        <material name="${prefix}ujoint_output_steel"/>
      </visual>
      <xacro:if value="${shaft_mass > 0}">
        <inertial>
          <origin xyz="0 0 ${shaft_middle}" rpy="0 0 0"/>
          <mass value="${shaft_mass}"/>
          <inertia ixx="${shaft_mass * (3 * shaft_radius**2 + shaft_length**2) / 12}"
                   iyy="${shaft_mass * (3 * shaft_radius**2 + shaft_length**2) / 12}"
                   izz="${shaft_mass * shaft_radius**2 / 2}" ixy="0" ixz="0" iyz="0"/>
        </inertial>
      </xacro:if>
    </link>
  </xacro:macro>

</robot>
