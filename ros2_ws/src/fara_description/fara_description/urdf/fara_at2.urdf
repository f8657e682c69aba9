<?xml version="1.0"?>
<!--
  Samsung FARA-AT2, used as a 3-DOF arm: joints 4-6 blocked (paper Sec. 6.1).

  THE SINGLE SOURCE OF THE ROBOT MODEL. No public parameter set of the FARA-AT2 exists; every
  number below is derived and documented in docs/robot_model.md:
  * kinematics: DH parameters of the related Samsung Faraman AS2
    (d1 = 0.475, a1 = 0.150, a2 = 0.350, a3 = 0.100, d4 = 0.350 m); flange distance d6 = 0.080 m
    is an assumption (wrist centre to tool flange);
  * zero configuration q = 0: upper arm vertical, forearm horizontal pointing along +x
    (Samsung / industrial convention); joint 1 about +z, joints 2 and 3 about +y, so that
    q2 > 0 tilts the upper arm forward and q3 > 0 lowers the forearm;
  * inertials: masses allotted per component (aluminium castings, servo motors + reducers, the
    blocked wrist motors 4-6 lumped into link_3), COMs and inertia tensors composed from the
    boxes/cylinders listed in docs/robot_model.md (tests/core/test_robot_model.py recomputes them);
  * limits: effort = typical peak motor torque (config/drive_train.yaml) x gear ratio (the
    <transmission> elements below); velocity = typical 5000 rpm maximum motor speed / gear ratio;
  * friction: Eq. 44 of the paper, Coulomb 0.2 N m, viscous 0.3 N m s/rad on every joint.
  Link frames coincide with the joint frames (URDF convention); link_3 is the last link frame in
  which payloads are expressed.
-->
<robot name="fara_at2">

  <material name="casting"><color rgba="0.85 0.85 0.88 1.0"/></material>
  <material name="motor"><color rgba="0.15 0.15 0.15 1.0"/></material>

  <!-- Pedestal, fixed to the world; its inertia has no dynamic effect (fixed base). -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.1125" rpy="0 0 0"/>
      <mass value="15.0"/>
      <inertia ixx="0.117281" ixy="0" ixz="0" iyy="0.117281" iyz="0" izz="0.108"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.12" length="0.225"/></geometry>
      <material name="casting"/>
    </visual>
  </link>

  <!-- Joint 1: base yaw; frame at shoulder height d1 on the vertical axis. -->
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0.475" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" velocity="4.363323" effort="229.2"/>
    <dynamics damping="0.3" friction="0.2"/>
  </joint>

  <!-- Turret: column casting + shoulder housing + joint-2 motor and reducer (side mounted). -->
  <link name="link_1">
    <inertial>
      <origin xyz="0.058696 -0.036957 -0.052174" rpy="0 0 0"/>
      <mass value="11.5"/>
      <inertia ixx="0.174505" ixy="0.038804" ixz="-0.035217"
               iyy="0.161007" iyz="0.022174" izz="0.16559"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.10" rpy="0 0 0"/>
      <geometry><cylinder radius="0.11" length="0.30"/></geometry>
      <material name="casting"/>
    </visual>
    <visual>
      <origin xyz="0.10 0 0" rpy="0 0 0"/>
      <geometry><box size="0.20 0.18 0.20"/></geometry>
      <material name="casting"/>
    </visual>
    <visual>
      <origin xyz="0.15 -0.17 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.045" length="0.18"/></geometry>
      <material name="motor"/>
    </visual>
  </link>

  <!-- Joint 2: shoulder pitch, offset a1 forward of the base axis. -->
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.150 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.570796" upper="1.919862" velocity="4.363323" effort="229.2"/>
    <dynamics damping="0.3" friction="0.2"/>
  </joint>

  <!-- Upper arm: one casting, vertical at q = 0. -->
  <link name="link_2">
    <inertial>
      <origin xyz="0 0 0.175" rpy="0 0 0"/>
      <mass value="6.0"/>
      <inertia ixx="0.11105" ixy="0" ixz="0" iyy="0.10625" iyz="0" izz="0.0148"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.175" rpy="0 0 0"/>
      <geometry><box size="0.10 0.14 0.45"/></geometry>
      <material name="casting"/>
    </visual>
  </link>

  <!-- Joint 3: elbow pitch, a2 above the shoulder at q = 0. -->
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 0 0.350" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.356194" upper="1.396263" velocity="5.235988" effort="95.0"/>
    <dynamics damping="0.3" friction="0.2"/>
  </joint>

  <!-- Forearm + blocked wrist (joints 4-6) + flange as one rigid body: elbow housing, joint-3
       motor and reducer (side mounted on the elbow axis), joint-4 motor at the rear, forearm
       tube (axis a3 above the elbow axis), wrist unit with the joint-5/6 motors at the wrist
       centre (d4), tool flange. -->
  <link name="link_3">
    <inertial>
      <origin xyz="0.109941 0.029647 0.067059" rpy="0 0 0"/>
      <mass value="8.5"/>
      <inertia ixx="0.060045" ixy="0.027705" ixz="-0.030784"
               iyy="0.268423" iyz="0.016899" izz="0.281882"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.16 0.14 0.18"/></geometry>
      <material name="casting"/>
    </visual>
    <visual>
      <origin xyz="0 0.14 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.04" length="0.14"/></geometry>
      <material name="motor"/>
    </visual>
    <visual>
      <origin xyz="-0.10 0 0.10" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.035" length="0.12"/></geometry>
      <material name="motor"/>
    </visual>
    <visual>
      <origin xyz="0.175 0 0.10" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.045" length="0.25"/></geometry>
      <material name="casting"/>
    </visual>
    <visual>
      <origin xyz="0.35 0 0.10" rpy="0 0 0"/>
      <geometry><box size="0.12 0.10 0.12"/></geometry>
      <material name="casting"/>
    </visual>
    <visual>
      <origin xyz="0.415 0 0.10" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.04" length="0.03"/></geometry>
      <material name="motor"/>
    </visual>
  </link>

  <!-- Tool flange: wrist centre (d4 forward, a3 up) + assumed d6 = 0.080 m; default payload point. -->
  <joint name="flange_joint" type="fixed">
    <parent link="link_3"/>
    <child link="flange"/>
    <origin xyz="0.430 0 0.100" rpy="0 0 0"/>
  </joint>
  <link name="flange"/>

  <!-- Drive train (paper Sec. 6.1), ros2_control / transmission_interface style. Gear ratios live
       here only; motor and encoder data URDF has no tag for are in config/drive_train.yaml. -->
  <transmission name="transmission_1">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_1">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="motor_1">
      <!-- CSMP 200 W servo, CSMP-02BB driver -->
      <mechanicalReduction>120</mechanicalReduction>
    </actuator>
  </transmission>

  <transmission name="transmission_2">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_2">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="motor_2">
      <!-- CSMP 200 W servo, CSMP-02BB driver -->
      <mechanicalReduction>120</mechanicalReduction>
    </actuator>
  </transmission>

  <transmission name="transmission_3">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint_3">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="motor_3">
      <!-- CSMP 100 W servo, CSMP-01BB driver -->
      <mechanicalReduction>100</mechanicalReduction>
    </actuator>
  </transmission>

</robot>
