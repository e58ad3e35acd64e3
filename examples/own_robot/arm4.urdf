<?xml version="1.0"?>
<!--
  arm4: a small free-floating space robot written for the README's "bring your own robot"
  example (examples/own_robot/). Every number is made up for the example (round values, no
  source): a box satellite with a 4-joint arm (yaw, pitch, pitch, pitch), links as uniform thin
  rods like the paper's (eq. 13: m l^2 / 12 across the rod, 0 about its own axis, centre of mass
  at mid-length), zero gravity, no joint limits, no damping.

    bus     : the free-floating base, a solid 0.6 m cube of 60 kg, origin at its mass centre,
              Ixx = Iyy = Izz = 60 (0.6^2 + 0.6^2) / 12 = 3.6 kg m^2.
    yaw     : revolute about bus +Z at (0.2, 0, 0.3) (the top face) -> link1, a 0.2 m post along
              +Z, 3 kg (the shoulder's motors): Ixx = Iyy = 3 * 0.2^2 / 12 = 0.01 kg m^2,
              Izz = 0.
    pitch1  : revolute about link1 +Y at the top of the post (0, 0, 0.2) -> link2, a 0.8 m rod
              along +X, 3 kg: Iyy = Izz = 3 * 0.8^2 / 12 = 0.16 kg m^2, Ixx = 0.
    pitch2  : revolute about link2 +Y at its tip (0.8, 0, 0) -> link3, a 0.8 m rod along +X,
              1.5 kg: Iyy = Izz = 1.5 * 0.8^2 / 12 = 0.08 kg m^2, Ixx = 0.
    pitch3  : revolute about link3 +Y at its tip (0.8, 0, 0) -> link4, a 0.4 m rod along +X,
              0.75 kg: Iyy = Izz = 0.75 * 0.4^2 / 12 = 0.01 kg m^2, Ixx = 0.
    gripper : a massless link welded at the tip of link4 (0.4, 0, 0), same orientation.

  A positive pitch angle tips the next link down (+X towards -Z, a right-handed turn about +Y).
  At all joints 0 the arm stands on its post and points straight out along +X (stretched: a
  singular posture; the scenario file starts it bent). Reach from the yaw joint: 0.2 + 0.8 +
  0.8 + 0.4 = 2.2 m. Arm mass 3 + 3 + 1.5 + 0.75 = 8.25 kg; total mass 68.25 kg.

  URDF specifics: the joints are type="continuous" (revolute without limits); no <limit> means
  no effort limit either. Drake's URDF parser creates an actuator only from a <transmission>:
  one SimpleTransmission per joint, in the order yaw, pitch1, pitch2, pitch3 (the order of the
  torques u). bus has no joint to the world, so Drake makes it the one free (floating) body.
  Visuals: plain boxes and cylinders (no meshes, no package:// URIs); no collision geometry.
-->
<robot name="arm4">
  <material name="bus"><color rgba="0.75 0.75 0.8 1"/></material>
  <material name="blue"><color rgba="0.2 0.4 0.9 1"/></material>
  <material name="orange"><color rgba="1.0 0.55 0.1 1"/></material>
  <material name="red"><color rgba="0.9 0.1 0.1 1"/></material>

  <link name="bus">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="60"/>
      <!-- 60 * (0.6^2 + 0.6^2) / 12 -->
      <inertia ixx="3.6" ixy="0" ixz="0" iyy="3.6" iyz="0" izz="3.6"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.6 0.6 0.6"/></geometry>
      <material name="bus"/>
    </visual>
    <!-- a solar panel on each side: visual only (no mass) -->
    <visual>
      <origin xyz="0 0.7 0" rpy="0 0 0"/>
      <geometry><box size="0.5 0.8 0.02"/></geometry>
      <material name="blue"/>
    </visual>
    <visual>
      <origin xyz="0 -0.7 0" rpy="0 0 0"/>
      <geometry><box size="0.5 0.8 0.02"/></geometry>
      <material name="blue"/>
    </visual>
  </link>

  <joint name="yaw" type="continuous">
    <parent link="bus"/>
    <child link="link1"/>
    <origin xyz="0.2 0 0.3" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <mass value="3"/>
      <!-- thin rod: 3 * 0.2^2 / 12 across, 0 about its axis -->
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.2"/></geometry>
      <material name="orange"/>
    </visual>
  </link>

  <joint name="pitch1" type="continuous">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.4 0 0" rpy="0 0 0"/>
      <mass value="3"/>
      <!-- thin rod: 3 * 0.8^2 / 12 across, 0 about its axis -->
      <inertia ixx="0" ixy="0" ixz="0" iyy="0.16" iyz="0" izz="0.16"/>
    </inertial>
    <visual>
      <origin xyz="0.4 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.03" length="0.8"/></geometry>
      <material name="orange"/>
    </visual>
  </link>

  <joint name="pitch2" type="continuous">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.8 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.4 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <!-- thin rod: 1.5 * 0.8^2 / 12 across, 0 about its axis -->
      <inertia ixx="0" ixy="0" ixz="0" iyy="0.08" iyz="0" izz="0.08"/>
    </inertial>
    <visual>
      <origin xyz="0.4 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.03" length="0.8"/></geometry>
      <material name="orange"/>
    </visual>
  </link>

  <joint name="pitch3" type="continuous">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.8 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="0.75"/>
      <!-- thin rod: 0.75 * 0.4^2 / 12 across, 0 about its axis -->
      <inertia ixx="0" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <origin xyz="0.2 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.03" length="0.4"/></geometry>
      <material name="orange"/>
    </visual>
  </link>

  <joint name="gripper_weld" type="fixed">
    <parent link="link4"/>
    <child link="gripper"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
  </joint>
  <!-- massless: no <inertial>; Drake accepts a massless body welded to a massive one -->
  <link name="gripper">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.04"/></geometry>
      <material name="red"/>
    </visual>
  </link>

  <transmission name="yaw_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="yaw">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="yaw_motor">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="pitch1_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="pitch1">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="pitch1_motor">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="pitch2_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="pitch2">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="pitch2_motor">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="pitch3_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="pitch3">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="pitch3_motor">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
</robot>
