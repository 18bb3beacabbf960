<?xml version="1.0"?>
<!--
  The 1-DOF link of Zhang et al., Section V (experiment): g(q) = 1.14 cos(q) N m.
  The paper gives only the gravity torque, so the physical parameters are ours: a point mass
  m = 0.5 kg at r = 0.232653 m (m g r = 0.5 * 9.8 * 0.232653 = 1.14 N m) and a rotor inertia
  J = 0.05 kg m^2 (paper_1dof.srdf), total inertia J + m r^2 = 0.07706 kg m^2.
-->
<robot name="paper_1dof">
  <material name="link"><color rgba="0.25 0.45 0.80 1"/></material>
  <material name="joint"><color rgba="0.85 0.35 0.15 1"/></material>
  <link name="base_link">
    <visual>
      <geometry><box size="0.1 0.1 0.05"/></geometry>
      <origin xyz="0 0 -0.05"/>
      <material name="joint"/>
    </visual>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="10" velocity="10"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.232653 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.116327 0 0" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.015" length="0.232653"/></geometry>
      <material name="link"/>
    </visual>
    <visual>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="joint"/>
    </visual>
    <visual>
      <origin xyz="0.232653 0 0"/>
      <geometry><sphere radius="0.035"/></geometry>
      <material name="link"/>
    </visual>
  </link>
</robot>
