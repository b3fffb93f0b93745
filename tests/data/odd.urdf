<?xml version="1.0"?>
<!-- A test tree that exercises what the shipped arms do not: a non-axis-aligned revolute axis,
     a prismatic joint, a fixed joint in the middle of the chain, a continuous joint about a
     negative axis, off-diagonal inertias, centres of mass off the joint axes, and a branch. -->
<robot name="odd">
  <link name="world"/>
  <joint name="anchor" type="fixed">
    <parent link="world"/>
    <child link="base"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.1 0.2 0.3"/>
  </joint>
  <link name="base">
    <inertial>
      <mass value="2.0"/>
      <origin xyz="0 0 0.05"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.01"/>
    </inertial>
  </link>
  <joint name="tilted" type="revolute">
    <parent link="base"/>
    <child link="link1"/>
    <origin xyz="0 0 0.2" rpy="0 0 0.4"/>
    <axis xyz="0.48 0.6 0.64"/>
    <limit lower="-2.5" upper="2.0" effort="80" velocity="2.0"/>
  </joint>
  <link name="link1">
    <inertial>
      <mass value="3.0"/>
      <origin xyz="0.05 0.02 0.15" rpy="0.3 -0.2 0.1"/>
      <inertia ixx="0.06" ixy="0.004" ixz="-0.003" iyy="0.05" iyz="0.002" izz="0.02"/>
    </inertial>
  </link>
  <joint name="slide" type="prismatic">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.05 0 0.3" rpy="0 0.5 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.1" upper="0.4" effort="200" velocity="0.5"/>
  </joint>
  <link name="link2">
    <inertial>
      <mass value="1.5"/>
      <origin xyz="0.1 -0.03 0.02"/>
      <inertia ixx="0.01" ixy="-0.001" ixz="0.0005" iyy="0.012" iyz="0.0008" izz="0.008"/>
    </inertial>
  </link>
  <joint name="midchain" type="fixed">
    <parent link="link2"/>
    <child link="link2b"/>
    <origin xyz="0.2 0.05 -0.02" rpy="0.7 0 -0.3"/>
  </joint>
  <link name="link2b">
    <inertial>
      <mass value="0.7"/>
      <origin xyz="0.02 0.01 0.03"/>
      <inertia ixx="0.003" ixy="0.0002" ixz="0" iyy="0.004" iyz="-0.0003" izz="0.002"/>
    </inertial>
  </link>
  <joint name="spin" type="continuous">
    <parent link="link2b"/>
    <child link="link3"/>
    <origin xyz="0 0.1 0.05" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit effort="30" velocity="4.0"/>
  </joint>
  <link name="link3">
    <inertial>
      <mass value="1.1"/>
      <origin xyz="0.03 0.12 -0.04"/>
      <inertia ixx="0.008" ixy="0.001" ixz="-0.0007" iyy="0.004" iyz="0.0006" izz="0.009"/>
    </inertial>
  </link>
  <joint name="wrist" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0.25 0" rpy="-0.4 0.2 0"/>
    <axis xyz="0 0.6 -0.8"/>
    <limit lower="-1.5" upper="1.5" effort="10" velocity="3.0"/>
  </joint>
  <link name="link4">
    <inertial>
      <mass value="0.5"/>
      <origin xyz="0.01 0.04 0.02"/>
      <inertia ixx="0.001" ixy="0.0001" ixz="0.0001" iyy="0.0012" iyz="-0.0001" izz="0.0009"/>
    </inertial>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="link4"/>
    <child link="tool"/>
    <origin xyz="0.02 0.08 0.01" rpy="0 0 1.2"/>
  </joint>
  <link name="tool"/>
  <joint name="branch" type="revolute">
    <parent link="link1"/>
    <child link="side"/>
    <origin xyz="-0.1 0.05 0.1" rpy="0.3 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="20" velocity="2.0"/>
  </joint>
  <link name="side">
    <inertial>
      <mass value="0.9"/>
      <origin xyz="-0.05 0.02 0.03"/>
      <inertia ixx="0.002" ixy="0.0003" ixz="0" iyy="0.003" iyz="0" izz="0.0025"/>
    </inertial>
  </link>
</robot>
