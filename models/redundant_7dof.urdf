<?xml version="1.0"?>
<!--
  Redundant 7-DOF free-floating space robot: a KUKA LBR iiwa 14 arm on a cuboid satellite base.

  Sources of the numbers:
    Arm (iiwa_link_0 .. iiwa_link_7, joints iiwa_joint_1 .. iiwa_joint_7): every joint origin
      (xyz, rpy), joint axis, link mass, centre of mass and inertia is copied unchanged from
      Drake's manipulation/models/iiwa_description/urdf/iiwa14_no_collision.urdf
      (github.com/RobotLocomotion/drake, read at commits 007f5fc9322b48985b40574638e0e6b5697668f7
      and 966464ebfb524ca78d7b360bb7ef50cc3c47b818, whose kinematics and inertias agree; that file
      notes some masses differ from KUKA's CAD values). Arm mass: 5 (link 0) + 5.76 + 6.35 + 3.5 +
      3.5 + 3.5 + 1.8 + 1.2 = 30.61 kg.
    What differs from that file, on purpose:
      * joints are type="continuous" with no <limit> and no <dynamics> (the source has
        revolute limits and damping 0.5): like the paper's model, no joint limits, effort limits
        or damping. Drake's continuous-time plant would not enforce position limits anyway. No
        <limit> also means no effort limit: Drake gives the actuators an infinite effort limit
        (a zero effort limit would make Drake skip the transmission).
      * one SimpleTransmission per joint (the source's form; EffortJointInterface since the
        controller commands torques): Drake's URDF parser creates an actuator only from a
        <transmission>, in the order the transmissions appear here, iiwa_joint_1 .. 7.
      * visual geometry: plain cylinders from each joint to the next (no meshes, no package://
        URIs); no collision geometry.
      * iiwa_link_0 is welded to the satellite (fixed joint iiwa_mount) instead of to the world;
        base_link has no joint to the world, so Drake makes it the one free (floating) body.
      * tool: a massless link welded to iiwa_link_7 at the flange, xyz = (0, 0, 0.045), same
        orientation as iiwa_link_7 (z along the tool axis): the source's iiwa_link_ee_kuka
        (rpy = (pi, pi, pi) there, which is the identity rotation).
    Satellite base (base_link; chosen here, not from a source): a solid cuboid 0.8 x 0.8 x 0.8 m
      of 150 kg with its mass centre at the origin, Ixx = Iyy = Izz = 150 (0.8^2 + 0.8^2) / 12 =
      16 kg m^2. 150 kg is a small-satellite bus about 5 times the arm's 30.61 kg (the paper's
      base is 35/3 ~ 12 times its arm): heavy enough that the base stays a base, light enough
      that its reaction motion matters, as in the paper.
      The arm's iiwa_link_0 sits on the top face at (0.2, 0, 0.4), its z axis along the base's +Z.
  Total mass: 150 + 30.61 = 180.61 kg.
-->
<robot name="redundant_7dof">
  <material name="grey"><color rgba="0.4 0.4 0.4 1"/></material>
  <material name="orange"><color rgba="1.0 0.4235 0.0392 1"/></material>
  <material name="satellite"><color rgba="0.75 0.75 0.8 1"/></material>
  <material name="red"><color rgba="0.9 0.1 0.1 1"/></material>

  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="150"/>
      <!-- 150 * (0.8^2 + 0.8^2) / 12 -->
      <inertia ixx="16" ixy="0" ixz="0" iyy="16" iyz="0" izz="16"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.8 0.8 0.8"/></geometry>
      <material name="satellite"/>
    </visual>
  </link>

  <joint name="iiwa_mount" type="fixed">
    <parent link="base_link"/>
    <child link="iiwa_link_0"/>
    <origin xyz="0.2 0 0.4" rpy="0 0 0"/>
  </joint>
  <link name="iiwa_link_0">
    <inertial>
      <origin xyz="-0.1 0 0.07" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.07875" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="0.1575"/></geometry>
      <material name="grey"/>
    </visual>
  </link>

  <joint name="iiwa_joint_1" type="continuous">
    <parent link="iiwa_link_0"/>
    <child link="iiwa_link_1"/>
    <origin xyz="0 0 0.1575" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="iiwa_link_1">
    <inertial>
      <origin xyz="0 -0.03 0.12" rpy="0 0 0"/>
      <mass value="5.76"/>
      <inertia ixx="0.033" ixy="0" ixz="0" iyy="0.0333" iyz="0" izz="0.0123"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2025"/></geometry>
      <material name="orange"/>
    </visual>
  </link>

  <joint name="iiwa_joint_2" type="continuous">
    <parent link="iiwa_link_1"/>
    <child link="iiwa_link_2"/>
    <origin xyz="0 0 0.2025" rpy="1.570796326794897 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="iiwa_link_2">
    <inertial>
      <origin xyz="0.0003 0.059 0.042" rpy="0 0 0"/>
      <mass value="6.35"/>
      <inertia ixx="0.0305" ixy="0" ixz="0" iyy="0.0304" iyz="0" izz="0.011"/>
    </inertial>
    <visual>
      <origin xyz="0 0.10225 0" rpy="1.570796326794897 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2045"/></geometry>
      <material name="orange"/>
    </visual>
  </link>

  <joint name="iiwa_joint_3" type="continuous">
    <parent link="iiwa_link_2"/>
    <child link="iiwa_link_3"/>
    <origin xyz="0 0.2045 0" rpy="1.570796326794897 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="iiwa_link_3">
    <inertial>
      <origin xyz="0 0.03 0.13" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.025" ixy="0" ixz="0" iyy="0.0238" iyz="0" izz="0.0076"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10775" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.2155"/></geometry>
      <material name="orange"/>
    </visual>
  </link>

  <joint name="iiwa_joint_4" type="continuous">
    <parent link="iiwa_link_3"/>
    <child link="iiwa_link_4"/>
    <origin xyz="0 0 0.2155" rpy="1.570796326794897 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="iiwa_link_4">
    <inertial>
      <origin xyz="0 0.067 0.034" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.017" ixy="0" ixz="0" iyy="0.0164" iyz="0" izz="0.006"/>
    </inertial>
    <visual>
      <origin xyz="0 0.09225 0" rpy="1.570796326794897 0 0"/>
      <geometry><cylinder radius="0.065" length="0.1845"/></geometry>
      <material name="orange"/>
    </visual>
  </link>

  <joint name="iiwa_joint_5" type="continuous">
    <parent link="iiwa_link_4"/>
    <child link="iiwa_link_5"/>
    <origin xyz="0 0.1845 0" rpy="-1.570796326794897 3.141592653589793 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="iiwa_link_5">
    <inertial>
      <origin xyz="0.0001 0.021 0.076" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.0087" iyz="0" izz="0.00449"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10775" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2155"/></geometry>
      <material name="orange"/>
    </visual>
  </link>

  <joint name="iiwa_joint_6" type="continuous">
    <parent link="iiwa_link_5"/>
    <child link="iiwa_link_6"/>
    <origin xyz="0 0 0.2155" rpy="1.570796326794897 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="iiwa_link_6">
    <inertial>
      <origin xyz="0 0.0006 0.0004" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.0049" ixy="0" ixz="0" iyy="0.0047" iyz="0" izz="0.0036"/>
    </inertial>
    <visual>
      <origin xyz="0 0.0405 0" rpy="1.570796326794897 0 0"/>
      <geometry><cylinder radius="0.06" length="0.081"/></geometry>
      <material name="orange"/>
    </visual>
  </link>

  <joint name="iiwa_joint_7" type="continuous">
    <parent link="iiwa_link_6"/>
    <child link="iiwa_link_7"/>
    <origin xyz="0 0.081 0" rpy="-1.570796326794897 3.141592653589793 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="iiwa_link_7">
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.045"/></geometry>
      <material name="grey"/>
    </visual>
  </link>

  <joint name="tool_weld" type="fixed">
    <parent link="iiwa_link_7"/>
    <child link="tool"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
  </joint>
  <!-- massless: no <inertial>; Drake accepts a massless body welded to a massive one -->
  <link name="tool">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.03"/></geometry>
      <material name="red"/>
    </visual>
  </link>

  <transmission name="iiwa_tran_1">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_1">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="iiwa_motor_1">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="iiwa_tran_2">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_2">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="iiwa_motor_2">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="iiwa_tran_3">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_3">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="iiwa_motor_3">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="iiwa_tran_4">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_4">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="iiwa_motor_4">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="iiwa_tran_5">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_5">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="iiwa_motor_5">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="iiwa_tran_6">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_6">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="iiwa_motor_6">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
  <transmission name="iiwa_tran_7">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="iiwa_joint_7">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="iiwa_motor_7">
      <hardwareInterface>EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction>
    </actuator>
  </transmission>
</robot>
