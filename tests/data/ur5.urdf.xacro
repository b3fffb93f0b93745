<?xml version="1.0"?>
<!-- The shipped UR5 (urdf/ur5.urdf) written as xacro: properties, a link and a joint macro,
     and two arguments (a prefix of every name, the length of the tool flange). -->
<robot xmlns:xacro="http://www.ros.org/wiki/xacro" name="ur5">
  <xacro:arg name="prefix" default=""/>
  <xacro:arg name="tool_length" default="0.0823"/>
  <xacro:property name="prefix" value="$(arg prefix)"/>
  <xacro:property name="half_pi" value="1.570796325"/>
  <xacro:property name="mesh_dir" value="package://example-robot-data/robots/ur_description/meshes/ur5/visual"/>

  <xacro:macro name="ur_link" params="name mesh mass z ixx izz">
    <link name="${prefix}${name}">
      <visual>
        <geometry>
          <mesh filename="${mesh_dir}/${mesh}.dae"/>
        </geometry>
      </visual>
      <inertial>
        <mass value="${mass}"/>
        <origin xyz="0 0 ${z}" rpy="0 0 0"/>
        <inertia ixx="${ixx}" ixy="0.0" ixz="0.0" iyy="${ixx}" iyz="0.0" izz="${izz}"/>
      </inertial>
    </link>
  </xacro:macro>

  <xacro:macro name="ur_joint" params="name parent child xyz rpy axis effort velocity">
    <joint name="${prefix}${name}" type="revolute">
      <parent link="${prefix}${parent}"/>
      <child link="${prefix}${child}"/>
      <origin xyz="${xyz}" rpy="${rpy}"/>
      <axis xyz="${axis}"/>
      <limit lower="-3.14159265" upper="3.14159265" effort="${effort}" velocity="${velocity}"/>
    </joint>
  </xacro:macro>

  <link name="${prefix}world"/>
  <joint name="${prefix}world_joint" type="fixed">
    <parent link="${prefix}world"/>
    <child link="${prefix}base_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <xacro:ur_link name="base_link" mesh="base" mass="4.0" z="0" ixx="0.00443333156" izz="0.0072"/>
  <xacro:ur_joint name="shoulder_pan_joint" parent="base_link" child="shoulder_link"
                  xyz="0 0 0.089159" rpy="0 0 0" axis="0 0 1" effort="150" velocity="3.15"/>
  <xacro:ur_link name="shoulder_link" mesh="shoulder" mass="3.7" z="0" ixx="0.010267495893" izz="0.00666"/>
  <xacro:ur_joint name="shoulder_lift_joint" parent="shoulder_link" child="upper_arm_link"
                  xyz="0 0.13585 0" rpy="0 ${half_pi} 0" axis="0 1 0" effort="150" velocity="3.15"/>
  <xacro:ur_link name="upper_arm_link" mesh="upperarm" mass="8.393" z="0.28" ixx="0.22689067591" izz="0.0151074"/>
  <xacro:ur_joint name="elbow_joint" parent="upper_arm_link" child="forearm_link"
                  xyz="0 -0.1197 0.425" rpy="0 0 0" axis="0 1 0" effort="150" velocity="3.15"/>
  <xacro:ur_link name="forearm_link" mesh="forearm" mass="2.275" z="0.25" ixx="0.049443313556" izz="0.004095"/>
  <xacro:ur_joint name="wrist_1_joint" parent="forearm_link" child="wrist_1_link"
                  xyz="0 0 0.39225" rpy="0 ${half_pi} 0" axis="0 1 0" effort="28" velocity="3.2"/>
  <xacro:ur_link name="wrist_1_link" mesh="wrist1" mass="1.219" z="0" ixx="0.111172755531" izz="0.21942"/>
  <xacro:ur_joint name="wrist_2_joint" parent="wrist_1_link" child="wrist_2_link"
                  xyz="0 0.093 0" rpy="0 0 0" axis="0 0 1" effort="28" velocity="3.2"/>
  <xacro:ur_link name="wrist_2_link" mesh="wrist2" mass="1.219" z="0" ixx="0.111172755531" izz="0.21942"/>
  <xacro:ur_joint name="wrist_3_joint" parent="wrist_2_link" child="wrist_3_link"
                  xyz="0 0 0.09465" rpy="0 0 0" axis="0 1 0" effort="28" velocity="3.2"/>
  <xacro:ur_link name="wrist_3_link" mesh="wrist3" mass="0.1879" z="0" ixx="0.0171364731454" izz="0.033822"/>
  <joint name="${prefix}ee_fixed_joint" type="fixed">
    <parent link="${prefix}wrist_3_link"/>
    <child link="${prefix}ee_link"/>
    <origin xyz="0 $(arg tool_length) 0" rpy="0 0 ${half_pi}"/>
  </joint>
  <link name="${prefix}ee_link"/>
</robot>
