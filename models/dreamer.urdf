<?xml version="1.0"?>
<!--
  Dreamer (Meka MT3 torso + A2 right arm on the HCRL "Trikey" omni-wheel base):
  the 19-DoF control model of Sentis, Petersen and Philippsen (2013).

  Plain URDF (primitive shapes only, no simulator-specific tags) so that Drake,
  Pinocchio and MuJoCo load the same file.  This file is the single source of every
  robot dimension in dreamer_drake: the simulation model adds only the passive omni
  rollers to it (dreamer_drake/model/omni_rollers.py), reading the wheel radius and
  mass from here.

  Sources (see shared MODEL_DATA.md): controlit_models trikey/xacro (base, wheels),
  controlit_models dreamer/xacro and Meka M3 configs (pan plate, torso),
  meka_description A2R3_r_arm_defs and the Meka M3 DH table (arm).

  Figures NOT in the sources, chosen here (plausible values, stated):
  - wheel axle height = wheel radius 0.101 m (the sheet says 0.10 m), so that the base
    frame origin lies exactly on the ground plane with all wheels touching it;
  - wheel link = hub 0.666 kg, inertia (0.0016, 0.0016, 0.0028), plus its 18 passive
    rollers, 18 x 0.01 kg = 0.18 kg on a 0.08 m ring about the axle: 0.846 kg; the
    controller's model has no rollers, so their mass is lumped into the wheel; the
    simulation model splits it back into hub and rollers (same total);
  - pan plate: the sheet puts the plate 0.80 m above the ground and the waist axis
    0.1678 m above the plate, but also gives the resulting waist height as ~0.92 m.
    We mount the plate on top of the base column (0.752 m), which reproduces the
    waist/hip (0.92 m), thorax (1.06 m) and shoulder (1.29 m) heights of the sheet,
    and put the plate's 8 kg centre of mass at 0.80 m. Plate inertia: a 0.25 m x
    0.04 m disc (the source's placeholder 0.8 I is not physical for 8 kg);
  - head 3.5 kg (not published), a sphere 0.31 m above the thorax axis;
  - inertias of waist, hip, head and arm links (not published): solid boxes or
    cylinders of the link's size; arm link centres of mass at the link midpoints;
  - effort limits of the wheels (30 N m) and torso (waist 40 N m, hip 150 N m): the
    sources give only the arm's; the hip must hold the whole upper body (~20 kg at
    ~0.3 m, 50 N m at 50 deg lean) with margin;
  - CHANGED FROM THE SHEET: the base link's centre of mass is at y = +0.048 m (sheet:
    +0.0025 m, Trikey base). With the sheet's figure the right arm puts the robot's CoM
    2.1 cm to the right of the centre of the wheel contacts in the paper's nominal pose
    (elbow at 90 deg), and the torso has no roll joint: a nonlinear program over the 9
    upper-body joints (dreamer_drake/analysis/static_pose.py) finds the CoM over the
    centroid reachable only with the waist twisted ~70 deg and the arm across the chest,
    which is not how the paper's robot stood. The paper's robot (whose base is not
    exactly the Trikey base, MODEL_DATA.md) did hold its CoM over the centroid; we take
    the sheet's own warning that the base's mass distribution is its least certain
    figure and shift the base's CoM 4.55 cm to the left (batteries and electronics
    placed to balance the arm) so that the nominal pose is balanced: the same total
    mass, the lateral CoM of the nominal pose moves from -0.0213 m to 0.0000 m;
  - velocity limits: the sheet's conservative hardware settings for arm and torso;
    wheels 20 rad/s (2 m/s at the rim).
-->
<robot name="dreamer">
  <material name="base_grey"><color rgba="0.55 0.57 0.60 1"/></material>
  <material name="dark"><color rgba="0.12 0.12 0.14 1"/></material>
  <material name="meka_blue"><color rgba="0.20 0.38 0.70 1"/></material>
  <material name="silver"><color rgba="0.80 0.80 0.82 1"/></material>
  <material name="skin"><color rgba="0.95 0.93 0.88 1"/></material>
  <material name="orange"><color rgba="0.95 0.55 0.15 1"/></material>

  <!-- ================= base (floating) ================= -->
  <!-- Frame origin on the ground plane at the base centre, z up, x forward. -->
  <link name="base_link">
    <inertial>
      <!-- CoM y changed from the sheet's 0.0025 to 0.048: see the header. -->
      <origin xyz="-0.003 0.048 0.414" rpy="0 0 0"/>
      <mass value="32.7"/>
      <inertia ixx="1.747" ixy="0" ixz="0" iyy="1.747" iyz="0" izz="1.192"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.426" rpy="0 0 0"/>
      <geometry><cylinder radius="0.27" length="0.65"/></geometry>
      <material name="base_grey"/>
    </visual>
    <visual>
      <origin xyz="0.27 0 0.60" rpy="0 0 0"/>
      <geometry><box size="0.02 0.10 0.05"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.426" rpy="0 0 0"/>
      <geometry><cylinder radius="0.27" length="0.65"/></geometry>
    </collision>
  </link>

  <!-- ================= omni wheels ================= -->
  <!-- Centres 0.24 m from the base centre at 0, +120, -120 deg; each wheel frame has
       z along the (radial) axle: rpy = (0, pi/2, yaw). -->
  <link name="wheel_0_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.846"/>
      <inertia ixx="0.002176" ixy="0" ixz="0" iyy="0.002176" iyz="0" izz="0.003952"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.101" length="0.045"/></geometry>
      <material name="dark"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.01"/></geometry>
      <material name="orange"/>
    </visual>
  </link>
  <joint name="wheel_0" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_0_link"/>
    <origin xyz="0.24 0 0.101" rpy="0 1.5707963267948966 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="30" velocity="20"/>
  </joint>

  <link name="wheel_1_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.846"/>
      <inertia ixx="0.002176" ixy="0" ixz="0" iyy="0.002176" iyz="0" izz="0.003952"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.101" length="0.045"/></geometry>
      <material name="dark"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.01"/></geometry>
      <material name="orange"/>
    </visual>
  </link>
  <joint name="wheel_1" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_1_link"/>
    <origin xyz="-0.12 0.207846096908265 0.101" rpy="0 1.5707963267948966 2.0943951023931953"/>
    <axis xyz="0 0 1"/>
    <limit effort="30" velocity="20"/>
  </joint>

  <link name="wheel_2_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.846"/>
      <inertia ixx="0.002176" ixy="0" ixz="0" iyy="0.002176" iyz="0" izz="0.003952"/>
    </inertial>
    <visual>
      <geometry><cylinder radius="0.101" length="0.045"/></geometry>
      <material name="dark"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.01"/></geometry>
      <material name="orange"/>
    </visual>
  </link>
  <joint name="wheel_2" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_2_link"/>
    <origin xyz="-0.12 -0.207846096908265 0.101" rpy="0 1.5707963267948966 -2.0943951023931953"/>
    <axis xyz="0 0 1"/>
    <limit effort="30" velocity="20"/>
  </joint>

  <!-- ================= pan plate (fixed) ================= -->
  <link name="pan_plate">
    <inertial>
      <origin xyz="0 0 0.048" rpy="0 0 0"/>
      <mass value="8.0"/>
      <inertia ixx="0.126" ixy="0" ixz="0" iyy="0.126" iyz="0" izz="0.25"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.25" length="0.04"/></geometry>
      <material name="silver"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.105" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.13"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <joint name="pan_plate_mount" type="fixed">
    <parent link="base_link"/>
    <child link="pan_plate"/>
    <origin xyz="0 0 0.752" rpy="0 0 0"/>
  </joint>

  <!-- ================= torso (Meka MT3) ================= -->
  <link name="waist_link">
    <inertial>
      <origin xyz="0.0001 0.0038 -0.0523" rpy="0 0 0"/>
      <mass value="4.411"/>
      <inertia ixx="0.020" ixy="0" ixz="0" iyy="0.020" iyz="0" izz="0.015"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.06"/></geometry>
      <material name="meka_blue"/>
    </visual>
  </link>
  <joint name="waist_yaw" type="revolute">
    <parent link="pan_plate"/>
    <child link="waist_link"/>
    <origin xyz="0 0 0.1678" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="40" velocity="0.4363323129985824"/>
  </joint>

  <link name="hip_link">
    <inertial>
      <origin xyz="0.0012 -0.0030 0.0463" rpy="0 0 0"/>
      <mass value="4.934"/>
      <inertia ixx="0.030" ixy="0" ixz="0" iyy="0.025" iyz="0" izz="0.020"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><box size="0.14 0.20 0.14"/></geometry>
      <material name="silver"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.035" length="0.24"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <joint name="hip_pitch" type="revolute">
    <parent link="waist_link"/>
    <child link="hip_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.3665191429188092" upper="0.8726646259971648" effort="150" velocity="0.17453292519943295"/>
  </joint>

  <!-- thorax_pitch is not actuated: the hip-thorax wire drives it, q_hip = q_thorax. -->
  <link name="thorax_link">
    <inertial>
      <origin xyz="0.0087 0.0115 0.1297" rpy="0 0 0"/>
      <mass value="6.534"/>
      <inertia ixx="0.0698" ixy="0" ixz="0" iyy="0.0480" iyz="0" izz="0.0406"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.13" rpy="0 0 0"/>
      <geometry><box size="0.18 0.30 0.26"/></geometry>
      <material name="meka_blue"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.035" length="0.24"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <joint name="thorax_pitch" type="revolute">
    <parent link="hip_link"/>
    <child link="thorax_link"/>
    <origin xyz="0 0 0.1397" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.3665191429188092" upper="0.8726646259971648" effort="0" velocity="0.17453292519943295"/>
  </joint>

  <link name="head_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.014" ixy="0" ixz="0" iyy="0.014" iyz="0" izz="0.014"/>
    </inertial>
    <visual>
      <geometry><sphere radius="0.10"/></geometry>
      <material name="skin"/>
    </visual>
    <visual>
      <origin xyz="0.085 0.035 0.02" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.022" length="0.03"/></geometry>
      <material name="dark"/>
    </visual>
    <visual>
      <origin xyz="0.085 -0.035 0.02" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.022" length="0.03"/></geometry>
      <material name="dark"/>
    </visual>
    <visual>
      <origin xyz="0 0 -0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.08"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <joint name="head_mount" type="fixed">
    <parent link="thorax_link"/>
    <child link="head_link"/>
    <origin xyz="0 0 0.31" rpy="0 0 0"/>
  </joint>

  <!-- ================= right arm (Meka A2) ================= -->
  <link name="right_shoulder_link">
    <inertial>
      <origin xyz="0 -0.02 0" rpy="0 0 0"/>
      <mass value="2.031"/>
      <inertia ixx="0.0045" ixy="0" ixz="0" iyy="0.0045" iyz="0" izz="0.0045"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.01 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.07"/></geometry>
      <material name="silver"/>
    </visual>
  </link>
  <joint name="right_j0" type="revolute">
    <parent link="thorax_link"/>
    <child link="right_shoulder_link"/>
    <origin xyz="0 -0.18465 0.2337" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.3962634015954636" upper="3.490658503988659" effort="40" velocity="0.5235987755982988"/>
  </joint>

  <link name="right_abductor_link">
    <inertial>
      <origin xyz="0 -0.02 -0.03" rpy="0 0 0"/>
      <mass value="0.566"/>
      <inertia ixx="0.0008" ixy="0" ixz="0" iyy="0.0008" iyz="0" izz="0.0006"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.03 -0.03" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.08"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <joint name="right_j1" type="revolute">
    <parent link="right_shoulder_link"/>
    <child link="right_abductor_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-0.4188790204786391" upper="2.6179938779914944" effort="40" velocity="0.5235987755982988"/>
  </joint>

  <!-- The rotator's frame sits at the elbow end of the upper arm; the upper arm
       (its link) extends 0.279 m back up towards the shoulder. -->
  <link name="right_upper_arm_link">
    <inertial>
      <origin xyz="0 0 0.14" rpy="0 0 0"/>
      <mass value="2.296"/>
      <inertia ixx="0.0158" ixy="0" ixz="0" iyy="0.0158" iyz="0" izz="0.0018"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.14" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.22"/></geometry>
      <material name="meka_blue"/>
    </visual>
  </link>
  <joint name="right_j2" type="revolute">
    <parent link="right_abductor_link"/>
    <child link="right_upper_arm_link"/>
    <origin xyz="0 -0.03175 -0.27857" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-1.4835298641951802" upper="1.4835298641951802" effort="20" velocity="0.8726646259971648"/>
  </joint>

  <link name="right_elbow_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.223"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.035" length="0.08"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <joint name="right_j3" type="revolute">
    <parent link="right_upper_arm_link"/>
    <child link="right_elbow_link"/>
    <origin xyz="0.00502 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-0.005235987755982988" upper="2.3177972466484698" effort="20" velocity="0.8726646259971648"/>
  </joint>

  <!-- The wrist rotator's frame sits at the wrist; the forearm extends 0.277 m back
       towards the elbow. -->
  <link name="right_forearm_link">
    <inertial>
      <origin xyz="0 0 0.13" rpy="0 0 0"/>
      <mass value="1.468"/>
      <inertia ixx="0.0090" ixy="0" ixz="0" iyy="0.0090" iyz="0" izz="0.0009"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.14" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.22"/></geometry>
      <material name="meka_blue"/>
    </visual>
  </link>
  <joint name="right_j4" type="revolute">
    <parent link="right_elbow_link"/>
    <child link="right_forearm_link"/>
    <origin xyz="0 0 -0.27747" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="-0.8621926504851988" upper="4.0037853040749924" effort="4" velocity="2.6179938779914944"/>
  </joint>

  <link name="right_wrist_pitch_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.278"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.025" length="0.06"/></geometry>
      <material name="dark"/>
    </visual>
  </link>
  <joint name="right_j5" type="revolute">
    <parent link="right_forearm_link"/>
    <child link="right_wrist_pitch_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.0262536001726656" upper="1.0262536001726656" effort="8" velocity="0.6981317007977318"/>
  </joint>

  <link name="right_wrist_yaw_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.093"/>
      <inertia ixx="0.00005" ixy="0" ixz="0" iyy="0.00005" iyz="0" izz="0.00005"/>
    </inertial>
  </link>
  <joint name="right_j6" type="revolute">
    <parent link="right_wrist_pitch_link"/>
    <child link="right_wrist_yaw_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <limit lower="-1.0471975511965976" upper="1.0471975511965976" effort="8" velocity="0.6981317007977318"/>
  </joint>

  <!-- Hand: the tool point ("hand midpoint") 0.044 m beyond the wrist along the
       forearm, carrying the 0.84 kg hand lumped at that point. -->
  <link name="hand">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.84"/>
      <inertia ixx="0.0012" ixy="0" ixz="0" iyy="0.0012" iyz="0" izz="0.0008"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.09 0.10"/></geometry>
      <material name="skin"/>
    </visual>
  </link>
  <joint name="hand_mount" type="fixed">
    <parent link="right_wrist_yaw_link"/>
    <child link="hand"/>
    <origin xyz="0 0 -0.044" rpy="0 0 0"/>
  </joint>

  <!-- ================= actuators (12) ================= -->
  <transmission name="wheel_0_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="wheel_0"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="wheel_0_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="wheel_1_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="wheel_1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="wheel_1_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="wheel_2_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="wheel_2"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="wheel_2_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="waist_yaw_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="waist_yaw"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="waist_yaw_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="hip_pitch_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="hip_pitch"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="hip_pitch_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="right_j0_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="right_j0"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="right_j0_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="right_j1_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="right_j1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="right_j1_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="right_j2_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="right_j2"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="right_j2_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="right_j3_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="right_j3"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="right_j3_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="right_j4_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="right_j4"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="right_j4_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="right_j5_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="right_j5"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="right_j5_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="right_j6_trans"><type>transmission_interface/SimpleTransmission</type>
    <joint name="right_j6"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="right_j6_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
</robot>
