<?xml version="1.0"?>
<!--
  The 2-link planar arm of Zhang et al., Section IV.A, eqs 68-71.
  Two point masses at the link tips (m1 = 0.5 kg at r1 = 1.0 m, m2 = 1.5 kg at r2 = 0.8 m);
  the rotor inertias J1 = J2 = 5.0 kg m^2 come from paper_2dof.srdf (Pinocchio armature).
  The arm moves in the vertical x-z plane: joints turn about -y, so q = 0 points the link
  along +x (horizontal) and q > 0 raises it, as eq 70 measures angles from the horizontal.
-->
<robot name="paper_2dof">
  <material name="link"><color rgba="0.25 0.45 0.80 1"/></material>
  <material name="joint"><color rgba="0.85 0.35 0.15 1"/></material>
  <material name="mass"><color rgba="0.20 0.20 0.20 1"/></material>

  <link name="base_link">
    <visual>
      <geometry><box size="0.2 0.2 0.1"/></geometry>
      <origin xyz="0 0 -0.08"/>
      <material name="mass"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="200" velocity="10"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="1.0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.5 0 0" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.03" length="1.0"/></geometry>
      <material name="link"/>
    </visual>
    <visual>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="joint"/>
    </visual>
    <visual>
      <origin xyz="1.0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
      <material name="mass"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159265358979" upper="3.14159265358979" effort="200" velocity="10"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.8 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.4 0 0" rpy="0 1.5707963267949 0"/>
      <geometry><cylinder radius="0.03" length="0.8"/></geometry>
      <material name="link"/>
    </visual>
    <visual>
      <geometry><sphere radius="0.06"/></geometry>
      <material name="joint"/>
    </visual>
    <visual>
      <origin xyz="0.8 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="mass"/>
    </visual>
  </link>
</robot>
