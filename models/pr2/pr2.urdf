<?xml version="1.0"?>
<!--
  tai_drake PR2: our own PR2 model for Drake, primitives only (boxes, cylinders, spheres, capsules).
  Kinematics (joint origins, axes, limits, velocities) follow the public PR2 figures in
  shared/reference/pr2_kinematics.md; masses follow the same reference (casters folded into base_link);
  inertias are box approximations. The gripper is a parallel-jaw simplification (two prismatic fingers,
  r finger mimics l finger). Weld base_origin to the world; x / y / theta move the base on the floor.
  Generated once by a script and then maintained by hand; see models/pr2/README.md.
-->
<robot name="pr2" xmlns:drake="http://drake.mit.edu">

  <material name="base_grey"><color rgba="0.30 0.31 0.33 1"/></material>
  <material name="grey"><color rgba="0.62 0.63 0.65 1"/></material>
  <material name="light_grey"><color rgba="0.80 0.81 0.82 1"/></material>
  <material name="white"><color rgba="0.93 0.93 0.92 1"/></material>
  <material name="pr2_blue"><color rgba="0.16 0.38 0.72 1"/></material>
  <material name="black"><color rgba="0.08 0.08 0.09 1"/></material>
  <material name="pad_red"><color rgba="0.70 0.16 0.12 1"/></material>

  <!-- Root; scenarios weld it to the world (add_weld parent: world child: pr2::base_origin). -->
  <link name="base_origin">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1.66667e-08" ixy="0" ixz="0" iyy="1.66667e-08" iyz="0" izz="1.66667e-08"/>
    </inertial>
  </link>
  <link name="base_x_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1.66667e-08" ixy="0" ixz="0" iyy="1.66667e-08" iyz="0" izz="1.66667e-08"/>
    </inertial>
  </link>
  <link name="base_y_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1.66667e-08" ixy="0" ixz="0" iyy="1.66667e-08" iyz="0" izz="1.66667e-08"/>
    </inertial>
  </link>
  <!-- On the floor, under the base centre; the base's planar pose is this frame. -->
  <link name="base_footprint">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1.66667e-08" ixy="0" ixz="0" iyy="1.66667e-08" iyz="0" izz="1.66667e-08"/>
    </inertial>
  </link>
  <joint name="x" type="prismatic">
    <parent link="base_origin"/>
    <child link="base_x_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-50" upper="50" effort="1000" velocity="1.0"/>
  </joint>
  <joint name="y" type="prismatic">
    <parent link="base_x_link"/>
    <child link="base_y_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-50" upper="50" effort="1000" velocity="1.0"/>
  </joint>
  <joint name="theta" type="continuous">
    <parent link="base_y_link"/>
    <child link="base_footprint"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="1000" velocity="1.0"/>
  </joint>

  <!-- Mobile base; frame 0.051 m above the floor. Mass includes the four casters and wheels. -->
  <link name="base_link">
    <inertial>
      <origin xyz="-0.061 0 0.293" rpy="0 0 0"/>
      <mass value="133.412"/>
      <inertia ixx="6.7398" ixy="0" ixz="0" iyy="6.7398" iyz="0" izz="9.92194"/>
    </inertial>
    <visual name="base_body">
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><box size="0.668 0.668 0.3"/></geometry>
      <material name="base_grey"/>
    </visual>
    <collision name="base_body">
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><box size="0.668 0.668 0.3"/></geometry>
    </collision>
    <visual name="base_spine">
      <origin xyz="-0.197 0 0.5" rpy="0 0 0"/>
      <geometry><box size="0.274 0.26 0.4"/></geometry>
      <material name="grey"/>
    </visual>
    <collision name="base_spine">
      <origin xyz="-0.197 0 0.5" rpy="0 0 0"/>
      <geometry><box size="0.274 0.26 0.4"/></geometry>
    </collision>
    <visual name="base_top_trim">
      <origin xyz="0 0 0.306" rpy="0 0 0"/>
      <geometry><box size="0.64 0.64 0.012"/></geometry>
      <material name="light_grey"/>
    </visual>
    <visual name="fl_caster_wheels">
      <origin xyz="0.2246 0.2246 0.0282" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.074" length="0.09"/></geometry>
      <material name="black"/>
    </visual>
    <visual name="fr_caster_wheels">
      <origin xyz="0.2246 -0.2246 0.0282" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.074" length="0.09"/></geometry>
      <material name="black"/>
    </visual>
    <visual name="bl_caster_wheels">
      <origin xyz="-0.2246 0.2246 0.0282" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.074" length="0.09"/></geometry>
      <material name="black"/>
    </visual>
    <visual name="br_caster_wheels">
      <origin xyz="-0.2246 -0.2246 0.0282" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.074" length="0.09"/></geometry>
      <material name="black"/>
    </visual>
  </link>
  <joint name="base_footprint_joint" type="fixed">
    <parent link="base_footprint"/>
    <child link="base_link"/>
    <origin xyz="0 0 0.051" rpy="0 0 0"/>
  </joint>
  <!-- Base laser scanner frame (no collision; it sits in a slot of the base). -->
  <link name="base_laser_link">
    <visual name="base_laser">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.05"/></geometry>
      <material name="black"/>
    </visual>
  </link>
  <joint name="base_laser_joint" type="fixed">
    <parent link="base_link"/>
    <child link="base_laser_link"/>
    <origin xyz="0.275 0 0.252" rpy="0 0 0"/>
  </joint>

  <!-- Torso: slides 0..0.31 m up out of the base; shoulders and head mount on it. -->
  <link name="torso_lift_link">
    <inertial>
      <origin xyz="-0.1 0 -0.09" rpy="0 0 0"/>
      <mass value="36.248"/>
      <inertia ixx="2.20509" ixy="0" ixz="0" iyy="2.38029" iyz="0" izz="0.523179"/>
    </inertial>
    <visual name="torso_column">
      <origin xyz="-0.119 0 -0.096" rpy="0 0 0"/>
      <geometry><box size="0.338 0.2 0.82"/></geometry>
      <material name="white"/>
    </visual>
    <collision name="torso_column">
      <origin xyz="-0.119 0 -0.096" rpy="0 0 0"/>
      <geometry><box size="0.338 0.2 0.82"/></geometry>
    </collision>
    <visual name="torso_stripe">
      <origin xyz="0.0505 0 0" rpy="0 0 0"/>
      <geometry><box size="0.01 0.16 0.5"/></geometry>
      <material name="pr2_blue"/>
    </visual>
  </link>
  <joint name="torso_lift_joint" type="prismatic">
    <parent link="base_link"/>
    <child link="torso_lift_link"/>
    <origin xyz="-0.05 0 0.739675" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="0.31" effort="10000" velocity="0.013"/>
    <dynamics damping="20000.0"/>
  </joint>
  <!-- Tilting laser housing between the shoulders (fixed here). -->
  <link name="laser_tilt_mount_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="6.20833e-05" ixy="0" ixz="0" iyy="3.54167e-05" iyz="0" izz="5.66667e-05"/>
    </inertial>
    <visual name="laser_tilt">
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><box size="0.06 0.1 0.07"/></geometry>
      <material name="black"/>
    </visual>
    <collision name="laser_tilt">
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><box size="0.06 0.1 0.07"/></geometry>
    </collision>
  </link>
  <joint name="laser_tilt_mount_joint" type="fixed">
    <parent link="torso_lift_link"/>
    <child link="laser_tilt_mount_link"/>
    <origin xyz="0.09893 0 0.227" rpy="0 0 0"/>
  </joint>

  <link name="head_pan_link">
    <inertial>
      <origin xyz="0.016 0 0.006" rpy="0 0 0"/>
      <mass value="1.611"/>
      <inertia ixx="0.0165698" ixy="0" ixz="0" iyy="0.0118979" iyz="0" izz="0.0228225"/>
    </inertial>
    <collision name="head_pan">
      <origin xyz="0.016 0 0.0065" rpy="0 0 0"/>
      <geometry><box size="0.258 0.32 0.145"/></geometry>
    </collision>
    <visual name="head_pan_neck">
      <origin xyz="0 0 -0.005" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.12"/></geometry>
      <material name="grey"/>
    </visual>
    <visual name="head_pan_yoke">
      <origin xyz="0.02 0 0.045" rpy="0 0 0"/>
      <geometry><box size="0.2 0.3 0.03"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <joint name="head_pan_joint" type="revolute">
    <parent link="torso_lift_link"/>
    <child link="head_pan_link"/>
    <origin xyz="-0.01707 0 0.38145" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.007" upper="3.007" effort="2.645" velocity="6"/>
    <dynamics damping="1.0"/>
  </joint>
  <!-- Sensor head (stereo cameras, Kinect-style projector, high-def camera). -->
  <link name="head_tilt_link">
    <inertial>
      <origin xyz="-0.05 0 0.1" rpy="0 0 0"/>
      <mass value="1.75"/>
      <inertia ixx="0.0143379" ixy="0" ixz="0" iyy="0.0118966" iyz="0" izz="0.0227693"/>
    </inertial>
    <collision name="head_tilt">
      <origin xyz="-0.051 0 0.1005" rpy="0 0 0"/>
      <geometry><box size="0.264 0.294 0.109"/></geometry>
    </collision>
    <visual name="head_shell">
      <origin xyz="-0.051 0 0.1005" rpy="0 0 0"/>
      <geometry><box size="0.264 0.294 0.109"/></geometry>
      <material name="white"/>
    </visual>
    <visual name="head_face">
      <origin xyz="0.082 0 0.1005" rpy="0 0 0"/>
      <geometry><box size="0.01 0.26 0.08"/></geometry>
      <material name="black"/>
    </visual>
  </link>
  <joint name="head_tilt_joint" type="revolute">
    <parent link="head_pan_link"/>
    <child link="head_tilt_link"/>
    <origin xyz="0.068 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.471238" upper="1.39626" effort="15" velocity="5"/>
    <dynamics damping="1.0"/>
  </joint>
  <link name="head_plate_frame"/>
  <joint name="head_plate_frame_joint" type="fixed">
    <parent link="head_tilt_link"/>
    <child link="head_plate_frame"/>
    <origin xyz="0.0232 0 0.0645" rpy="0 0 0"/>
  </joint>
  <link name="high_def_frame"/>
  <joint name="high_def_frame_joint" type="fixed">
    <parent link="head_plate_frame"/>
    <child link="high_def_frame"/>
    <origin xyz="0 -0.109 0.035" rpy="0 0 0"/>
  </joint>
  <link name="high_def_optical_frame"/>
  <joint name="high_def_optical_frame_joint" type="fixed">
    <parent link="high_def_frame"/>
    <child link="high_def_optical_frame"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>
  <link name="wide_stereo_optical_frame"/>
  <joint name="wide_stereo_optical_frame_joint" type="fixed">
    <parent link="head_plate_frame"/>
    <child link="wide_stereo_optical_frame"/>
    <origin xyz="0 0.03 0.0335" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>

  <!-- ===================== Right arm ===================== -->
  <!-- Shoulder head plus the counterbalance housing hanging 0.49 m below it. -->
  <link name="r_shoulder_pan_link">
    <inertial>
      <origin xyz="0 0 -0.2" rpy="0 0 0"/>
      <mass value="25.799"/>
      <inertia ixx="0.992006" ixy="0" ixz="0" iyy="0.992006" iyz="0" izz="0.277408"/>
    </inertial>
    <visual name="r_shoulder_housing">
      <origin xyz="0 0 -0.2155" rpy="0 0 0"/>
      <geometry><cylinder radius="0.127" length="0.551"/></geometry>
      <material name="light_grey"/>
    </visual>
    <collision name="r_shoulder_housing">
      <origin xyz="0 0 -0.2155" rpy="0 0 0"/>
      <geometry><cylinder radius="0.127" length="0.551"/></geometry>
    </collision>
    <visual name="r_shoulder_bracket">
      <origin xyz="0.177 0 0.005" rpy="0 0 0"/>
      <geometry><box size="0.1 0.17 0.17"/></geometry>
      <material name="light_grey"/>
    </visual>
    <collision name="r_shoulder_bracket">
      <origin xyz="0.177 0 0.005" rpy="0 0 0"/>
      <geometry><box size="0.1 0.17 0.17"/></geometry>
    </collision>
    <visual name="r_shoulder_cap">
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.127" length="0.08"/></geometry>
      <material name="pr2_blue"/>
    </visual>
  </link>
  <joint name="r_shoulder_pan_joint" type="revolute">
    <parent link="torso_lift_link"/>
    <child link="r_shoulder_pan_link"/>
    <origin xyz="0 -0.188 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.2853981634" upper="0.714601836603" effort="30" velocity="2.088"/>
    <dynamics damping="10.0"/>
  </joint>
  <link name="r_shoulder_lift_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.75"/>
      <inertia ixx="0.00973958" ixy="0" ixz="0" iyy="0.00774583" iyz="0" izz="0.00973958"/>
    </inertial>
    <visual name="r_shoulder_lift">
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.065" length="0.12"/></geometry>
      <material name="grey"/>
    </visual>
    <collision name="r_shoulder_lift">
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.065" length="0.12"/></geometry>
    </collision>
  </link>
  <joint name="r_shoulder_lift_joint" type="revolute">
    <parent link="r_shoulder_pan_link"/>
    <child link="r_shoulder_lift_link"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.5236" upper="1.3963" effort="30" velocity="2.082"/>
    <dynamics damping="10.0"/>
  </joint>
  <link name="r_upper_arm_roll_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="4.16667e-05" ixy="0" ixz="0" iyy="4.16667e-05" iyz="0" izz="4.16667e-05"/>
    </inertial>
  </link>
  <joint name="r_upper_arm_roll_joint" type="revolute">
    <parent link="r_shoulder_lift_link"/>
    <child link="r_upper_arm_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.9" upper="0.8" effort="30" velocity="3.27"/>
    <dynamics damping="0.1"/>
  </joint>
  <!-- Upper arm: 0.4 m from the shoulder lift axis to the elbow. -->
  <link name="r_upper_arm_link">
    <inertial>
      <origin xyz="0.22 0 0" rpy="0 0 0"/>
      <mass value="6.018"/>
      <inertia ixx="0.0241221" ixy="0" ixz="0" iyy="0.138213" iyz="0" izz="0.136659"/>
    </inertial>
    <visual name="r_upper_arm">
      <origin xyz="0.215 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><drake:capsule radius="0.075" length="0.27"/></geometry>
      <material name="grey"/>
    </visual>
    <collision name="r_upper_arm">
      <origin xyz="0.215 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><drake:capsule radius="0.075" length="0.27"/></geometry>
    </collision>
    <visual name="r_elbow">
      <origin xyz="0.4 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.083"/></geometry>
      <material name="pr2_blue"/>
    </visual>
    <collision name="r_elbow">
      <origin xyz="0.4 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.083"/></geometry>
    </collision>
  </link>
  <joint name="r_upper_arm_joint" type="fixed">
    <parent link="r_upper_arm_roll_link"/>
    <child link="r_upper_arm_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="r_elbow_flex_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.903"/>
      <inertia ixx="0.00317167" ixy="0" ixz="0" iyy="0.00317167" iyz="0" izz="0.00317167"/>
    </inertial>
  </link>
  <joint name="r_elbow_flex_joint" type="revolute">
    <parent link="r_upper_arm_link"/>
    <child link="r_elbow_flex_link"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.3213" upper="0.0" effort="30" velocity="3.3"/>
    <dynamics damping="1.0"/>
  </joint>
  <link name="r_forearm_roll_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="4.16667e-05" ixy="0" ixz="0" iyy="4.16667e-05" iyz="0" izz="4.16667e-05"/>
    </inertial>
  </link>
  <joint name="r_forearm_roll_joint" type="continuous">
    <parent link="r_elbow_flex_link"/>
    <child link="r_forearm_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="30" velocity="3.6"/>
    <dynamics damping="0.1"/>
  </joint>
  <!-- Forearm: 0.321 m from the elbow to the wrist. -->
  <link name="r_forearm_link">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="2.58"/>
      <inertia ixx="0.006192" ixy="0" ixz="0" iyy="0.01763" iyz="0" izz="0.01763"/>
    </inertial>
    <visual name="r_forearm">
      <origin xyz="0.19 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><drake:capsule radius="0.06" length="0.15"/></geometry>
      <material name="white"/>
    </visual>
    <collision name="r_forearm">
      <origin xyz="0.19 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><drake:capsule radius="0.06" length="0.15"/></geometry>
    </collision>
    <visual name="r_wrist">
      <origin xyz="0.321 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.048"/></geometry>
      <material name="grey"/>
    </visual>
    <collision name="r_wrist">
      <origin xyz="0.321 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.048"/></geometry>
    </collision>
  </link>
  <joint name="r_forearm_joint" type="fixed">
    <parent link="r_forearm_roll_link"/>
    <child link="r_forearm_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="r_wrist_flex_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.614"/>
      <inertia ixx="0.0003684" ixy="0" ixz="0" iyy="0.0003684" iyz="0" izz="0.0003684"/>
    </inertial>
  </link>
  <joint name="r_wrist_flex_joint" type="revolute">
    <parent link="r_forearm_link"/>
    <child link="r_wrist_flex_link"/>
    <origin xyz="0.321 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094" upper="0.0" effort="10" velocity="3.078"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="r_wrist_roll_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="4.16667e-05" ixy="0" ixz="0" iyy="4.16667e-05" iyz="0" izz="4.16667e-05"/>
    </inertial>
  </link>
  <joint name="r_wrist_roll_joint" type="continuous">
    <parent link="r_wrist_flex_link"/>
    <child link="r_wrist_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="10" velocity="3.6"/>
    <dynamics damping="0.1"/>
  </joint>
  <!-- Palm; x = approach axis, fingers slide along +-y. -->
  <link name="r_gripper_palm_link">
    <inertial>
      <origin xyz="0.078 0 0" rpy="0 0 0"/>
      <mass value="0.58"/>
      <inertia ixx="0.000618908" ixy="0" ixz="0" iyy="0.000570817" iyz="0" izz="0.000957628"/>
    </inertial>
    <visual name="r_gripper_palm">
      <origin xyz="0.0775 0 0" rpy="0 0 0"/>
      <geometry><box size="0.097 0.102 0.049"/></geometry>
      <material name="grey"/>
    </visual>
    <collision name="r_gripper_palm">
      <origin xyz="0.0775 0 0" rpy="0 0 0"/>
      <geometry><box size="0.097 0.102 0.049"/></geometry>
    </collision>
    <visual name="r_gripper_led">
      <origin xyz="0.0513 0 0.0255" rpy="0 0 0"/>
      <geometry><box size="0.01 0.02 0.004"/></geometry>
      <material name="pr2_blue"/>
    </visual>
  </link>
  <joint name="r_gripper_palm_joint" type="fixed">
    <parent link="r_wrist_roll_link"/>
    <child link="r_gripper_palm_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <!-- Grasp point: centre between the finger pads. -->
  <link name="r_gripper_tool_frame">
  </link>
  <joint name="r_gripper_tool_joint" type="fixed">
    <parent link="r_gripper_palm_link"/>
    <child link="r_gripper_tool_frame"/>
    <origin xyz="0.18 0 0" rpy="0 0 0"/>
  </joint>
  <!-- Frame at the tool point; the pad's inner face is at y = 0 of this frame. -->
  <link name="r_gripper_l_finger_link">
    <inertial>
      <origin xyz="-0.02 0.008 0" rpy="0 0 0"/>
      <mass value="0.215"/>
      <inertia ixx="1.27029e-05" ixy="0" ixz="0" iyy="0.000123338" iyz="0" izz="0.000118698"/>
    </inertial>
    <visual name="r_gripper_l_pad">
      <origin xyz="0 0.0045 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.009 0.022"/></geometry>
      <material name="pad_red"/>
    </visual>
    <collision name="r_gripper_l_pad">
      <origin xyz="0 0.0045 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.009 0.022"/></geometry>
      <drake:proximity_properties>
        <drake:mu_dynamic value="1.0"/><drake:mu_static value="1.0"/>
      </drake:proximity_properties>
    </collision>
    <visual name="r_gripper_l_finger">
      <origin xyz="-0.041 0.011 0" rpy="0 0 0"/>
      <geometry><box size="0.042 0.012 0.02"/></geometry>
      <material name="light_grey"/>
    </visual>
    <collision name="r_gripper_l_finger">
      <origin xyz="-0.041 0.011 0" rpy="0 0 0"/>
      <geometry><box size="0.042 0.012 0.02"/></geometry>
    </collision>
  </link>
  <joint name="r_gripper_l_finger_joint" type="prismatic">
    <parent link="r_gripper_palm_link"/>
    <child link="r_gripper_l_finger_link"/>
    <origin xyz="0.18 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.045" effort="100" velocity="0.1"/>
    <dynamics damping="0.2"/>
  </joint>
  <!-- Frame at the tool point; the pad's inner face is at y = 0 of this frame. -->
  <link name="r_gripper_r_finger_link">
    <inertial>
      <origin xyz="-0.02 -0.008 0" rpy="0 0 0"/>
      <mass value="0.215"/>
      <inertia ixx="1.27029e-05" ixy="0" ixz="0" iyy="0.000123338" iyz="0" izz="0.000118698"/>
    </inertial>
    <visual name="r_gripper_r_pad">
      <origin xyz="0 -0.0045 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.009 0.022"/></geometry>
      <material name="pad_red"/>
    </visual>
    <collision name="r_gripper_r_pad">
      <origin xyz="0 -0.0045 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.009 0.022"/></geometry>
      <drake:proximity_properties>
        <drake:mu_dynamic value="1.0"/><drake:mu_static value="1.0"/>
      </drake:proximity_properties>
    </collision>
    <visual name="r_gripper_r_finger">
      <origin xyz="-0.041 -0.011 0" rpy="0 0 0"/>
      <geometry><box size="0.042 0.012 0.02"/></geometry>
      <material name="light_grey"/>
    </visual>
    <collision name="r_gripper_r_finger">
      <origin xyz="-0.041 -0.011 0" rpy="0 0 0"/>
      <geometry><box size="0.042 0.012 0.02"/></geometry>
    </collision>
  </link>
  <joint name="r_gripper_r_finger_joint" type="prismatic">
    <parent link="r_gripper_palm_link"/>
    <child link="r_gripper_r_finger_link"/>
    <origin xyz="0.18 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.045" effort="100" velocity="0.1"/>
    <dynamics damping="0.2"/>
    <mimic joint="r_gripper_l_finger_joint" multiplier="1" offset="0"/>
  </joint>

  <!-- ===================== Left arm ===================== -->
  <!-- Shoulder head plus the counterbalance housing hanging 0.49 m below it. -->
  <link name="l_shoulder_pan_link">
    <inertial>
      <origin xyz="0 0 -0.2" rpy="0 0 0"/>
      <mass value="25.799"/>
      <inertia ixx="0.992006" ixy="0" ixz="0" iyy="0.992006" iyz="0" izz="0.277408"/>
    </inertial>
    <visual name="l_shoulder_housing">
      <origin xyz="0 0 -0.2155" rpy="0 0 0"/>
      <geometry><cylinder radius="0.127" length="0.551"/></geometry>
      <material name="light_grey"/>
    </visual>
    <collision name="l_shoulder_housing">
      <origin xyz="0 0 -0.2155" rpy="0 0 0"/>
      <geometry><cylinder radius="0.127" length="0.551"/></geometry>
    </collision>
    <visual name="l_shoulder_bracket">
      <origin xyz="0.177 0 0.005" rpy="0 0 0"/>
      <geometry><box size="0.1 0.17 0.17"/></geometry>
      <material name="light_grey"/>
    </visual>
    <collision name="l_shoulder_bracket">
      <origin xyz="0.177 0 0.005" rpy="0 0 0"/>
      <geometry><box size="0.1 0.17 0.17"/></geometry>
    </collision>
    <visual name="l_shoulder_cap">
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><cylinder radius="0.127" length="0.08"/></geometry>
      <material name="pr2_blue"/>
    </visual>
  </link>
  <joint name="l_shoulder_pan_joint" type="revolute">
    <parent link="torso_lift_link"/>
    <child link="l_shoulder_pan_link"/>
    <origin xyz="0 0.188 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.714601836603" upper="2.2853981634" effort="30" velocity="2.088"/>
    <dynamics damping="10.0"/>
  </joint>
  <link name="l_shoulder_lift_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.75"/>
      <inertia ixx="0.00973958" ixy="0" ixz="0" iyy="0.00774583" iyz="0" izz="0.00973958"/>
    </inertial>
    <visual name="l_shoulder_lift">
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.065" length="0.12"/></geometry>
      <material name="grey"/>
    </visual>
    <collision name="l_shoulder_lift">
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.065" length="0.12"/></geometry>
    </collision>
  </link>
  <joint name="l_shoulder_lift_joint" type="revolute">
    <parent link="l_shoulder_pan_link"/>
    <child link="l_shoulder_lift_link"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.5236" upper="1.3963" effort="30" velocity="2.082"/>
    <dynamics damping="10.0"/>
  </joint>
  <link name="l_upper_arm_roll_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="4.16667e-05" ixy="0" ixz="0" iyy="4.16667e-05" iyz="0" izz="4.16667e-05"/>
    </inertial>
  </link>
  <joint name="l_upper_arm_roll_joint" type="revolute">
    <parent link="l_shoulder_lift_link"/>
    <child link="l_upper_arm_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.8" upper="3.9" effort="30" velocity="3.27"/>
    <dynamics damping="0.1"/>
  </joint>
  <!-- Upper arm: 0.4 m from the shoulder lift axis to the elbow. -->
  <link name="l_upper_arm_link">
    <inertial>
      <origin xyz="0.22 0 0" rpy="0 0 0"/>
      <mass value="6.018"/>
      <inertia ixx="0.0241221" ixy="0" ixz="0" iyy="0.138213" iyz="0" izz="0.136659"/>
    </inertial>
    <visual name="l_upper_arm">
      <origin xyz="0.215 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><drake:capsule radius="0.075" length="0.27"/></geometry>
      <material name="grey"/>
    </visual>
    <collision name="l_upper_arm">
      <origin xyz="0.215 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><drake:capsule radius="0.075" length="0.27"/></geometry>
    </collision>
    <visual name="l_elbow">
      <origin xyz="0.4 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.083"/></geometry>
      <material name="pr2_blue"/>
    </visual>
    <collision name="l_elbow">
      <origin xyz="0.4 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.083"/></geometry>
    </collision>
  </link>
  <joint name="l_upper_arm_joint" type="fixed">
    <parent link="l_upper_arm_roll_link"/>
    <child link="l_upper_arm_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="l_elbow_flex_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.903"/>
      <inertia ixx="0.00317167" ixy="0" ixz="0" iyy="0.00317167" iyz="0" izz="0.00317167"/>
    </inertial>
  </link>
  <joint name="l_elbow_flex_joint" type="revolute">
    <parent link="l_upper_arm_link"/>
    <child link="l_elbow_flex_link"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.3213" upper="0.0" effort="30" velocity="3.3"/>
    <dynamics damping="1.0"/>
  </joint>
  <link name="l_forearm_roll_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="4.16667e-05" ixy="0" ixz="0" iyy="4.16667e-05" iyz="0" izz="4.16667e-05"/>
    </inertial>
  </link>
  <joint name="l_forearm_roll_joint" type="continuous">
    <parent link="l_elbow_flex_link"/>
    <child link="l_forearm_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="30" velocity="3.6"/>
    <dynamics damping="0.1"/>
  </joint>
  <!-- Forearm: 0.321 m from the elbow to the wrist. -->
  <link name="l_forearm_link">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="2.58"/>
      <inertia ixx="0.006192" ixy="0" ixz="0" iyy="0.01763" iyz="0" izz="0.01763"/>
    </inertial>
    <visual name="l_forearm">
      <origin xyz="0.19 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><drake:capsule radius="0.06" length="0.15"/></geometry>
      <material name="white"/>
    </visual>
    <collision name="l_forearm">
      <origin xyz="0.19 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><drake:capsule radius="0.06" length="0.15"/></geometry>
    </collision>
    <visual name="l_wrist">
      <origin xyz="0.321 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.048"/></geometry>
      <material name="grey"/>
    </visual>
    <collision name="l_wrist">
      <origin xyz="0.321 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.048"/></geometry>
    </collision>
  </link>
  <joint name="l_forearm_joint" type="fixed">
    <parent link="l_forearm_roll_link"/>
    <child link="l_forearm_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="l_wrist_flex_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.614"/>
      <inertia ixx="0.0003684" ixy="0" ixz="0" iyy="0.0003684" iyz="0" izz="0.0003684"/>
    </inertial>
  </link>
  <joint name="l_wrist_flex_joint" type="revolute">
    <parent link="l_forearm_link"/>
    <child link="l_wrist_flex_link"/>
    <origin xyz="0.321 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094" upper="0.0" effort="10" velocity="3.078"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="l_wrist_roll_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="4.16667e-05" ixy="0" ixz="0" iyy="4.16667e-05" iyz="0" izz="4.16667e-05"/>
    </inertial>
  </link>
  <joint name="l_wrist_roll_joint" type="continuous">
    <parent link="l_wrist_flex_link"/>
    <child link="l_wrist_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit effort="10" velocity="3.6"/>
    <dynamics damping="0.1"/>
  </joint>
  <!-- Palm; x = approach axis, fingers slide along +-y. -->
  <link name="l_gripper_palm_link">
    <inertial>
      <origin xyz="0.078 0 0" rpy="0 0 0"/>
      <mass value="0.58"/>
      <inertia ixx="0.000618908" ixy="0" ixz="0" iyy="0.000570817" iyz="0" izz="0.000957628"/>
    </inertial>
    <visual name="l_gripper_palm">
      <origin xyz="0.0775 0 0" rpy="0 0 0"/>
      <geometry><box size="0.097 0.102 0.049"/></geometry>
      <material name="grey"/>
    </visual>
    <collision name="l_gripper_palm">
      <origin xyz="0.0775 0 0" rpy="0 0 0"/>
      <geometry><box size="0.097 0.102 0.049"/></geometry>
    </collision>
    <visual name="l_gripper_led">
      <origin xyz="0.0513 0 0.0255" rpy="0 0 0"/>
      <geometry><box size="0.01 0.02 0.004"/></geometry>
      <material name="pr2_blue"/>
    </visual>
  </link>
  <joint name="l_gripper_palm_joint" type="fixed">
    <parent link="l_wrist_roll_link"/>
    <child link="l_gripper_palm_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <!-- Grasp point: centre between the finger pads. -->
  <link name="l_gripper_tool_frame">
  </link>
  <joint name="l_gripper_tool_joint" type="fixed">
    <parent link="l_gripper_palm_link"/>
    <child link="l_gripper_tool_frame"/>
    <origin xyz="0.18 0 0" rpy="0 0 0"/>
  </joint>
  <!-- Frame at the tool point; the pad's inner face is at y = 0 of this frame. -->
  <link name="l_gripper_l_finger_link">
    <inertial>
      <origin xyz="-0.02 0.008 0" rpy="0 0 0"/>
      <mass value="0.215"/>
      <inertia ixx="1.27029e-05" ixy="0" ixz="0" iyy="0.000123338" iyz="0" izz="0.000118698"/>
    </inertial>
    <visual name="l_gripper_l_pad">
      <origin xyz="0 0.0045 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.009 0.022"/></geometry>
      <material name="pad_red"/>
    </visual>
    <collision name="l_gripper_l_pad">
      <origin xyz="0 0.0045 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.009 0.022"/></geometry>
      <drake:proximity_properties>
        <drake:mu_dynamic value="1.0"/><drake:mu_static value="1.0"/>
      </drake:proximity_properties>
    </collision>
    <visual name="l_gripper_l_finger">
      <origin xyz="-0.041 0.011 0" rpy="0 0 0"/>
      <geometry><box size="0.042 0.012 0.02"/></geometry>
      <material name="light_grey"/>
    </visual>
    <collision name="l_gripper_l_finger">
      <origin xyz="-0.041 0.011 0" rpy="0 0 0"/>
      <geometry><box size="0.042 0.012 0.02"/></geometry>
    </collision>
  </link>
  <joint name="l_gripper_l_finger_joint" type="prismatic">
    <parent link="l_gripper_palm_link"/>
    <child link="l_gripper_l_finger_link"/>
    <origin xyz="0.18 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.045" effort="100" velocity="0.1"/>
    <dynamics damping="0.2"/>
  </joint>
  <!-- Frame at the tool point; the pad's inner face is at y = 0 of this frame. -->
  <link name="l_gripper_r_finger_link">
    <inertial>
      <origin xyz="-0.02 -0.008 0" rpy="0 0 0"/>
      <mass value="0.215"/>
      <inertia ixx="1.27029e-05" ixy="0" ixz="0" iyy="0.000123338" iyz="0" izz="0.000118698"/>
    </inertial>
    <visual name="l_gripper_r_pad">
      <origin xyz="0 -0.0045 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.009 0.022"/></geometry>
      <material name="pad_red"/>
    </visual>
    <collision name="l_gripper_r_pad">
      <origin xyz="0 -0.0045 0" rpy="0 0 0"/>
      <geometry><box size="0.04 0.009 0.022"/></geometry>
      <drake:proximity_properties>
        <drake:mu_dynamic value="1.0"/><drake:mu_static value="1.0"/>
      </drake:proximity_properties>
    </collision>
    <visual name="l_gripper_r_finger">
      <origin xyz="-0.041 -0.011 0" rpy="0 0 0"/>
      <geometry><box size="0.042 0.012 0.02"/></geometry>
      <material name="light_grey"/>
    </visual>
    <collision name="l_gripper_r_finger">
      <origin xyz="-0.041 -0.011 0" rpy="0 0 0"/>
      <geometry><box size="0.042 0.012 0.02"/></geometry>
    </collision>
  </link>
  <joint name="l_gripper_r_finger_joint" type="prismatic">
    <parent link="l_gripper_palm_link"/>
    <child link="l_gripper_r_finger_link"/>
    <origin xyz="0.18 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.045" effort="100" velocity="0.1"/>
    <dynamics damping="0.2"/>
    <mimic joint="l_gripper_l_finger_joint" multiplier="1" offset="0"/>
  </joint>

  <!-- Actuators: one SimpleTransmission per actuated joint (22). The r finger follows by <mimic>. -->
  <transmission name="x_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="x"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="x_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="y_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="y"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="y_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="theta_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="theta"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="theta_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="torso_lift_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="torso_lift_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="torso_lift_joint_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="head_pan_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="head_pan_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="head_pan_joint_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="head_tilt_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="head_tilt_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="head_tilt_joint_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="r_shoulder_pan_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="r_shoulder_pan_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="r_shoulder_pan_joint_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="r_shoulder_lift_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="r_shoulder_lift_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="r_shoulder_lift_joint_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="r_upper_arm_roll_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="r_upper_arm_roll_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="r_upper_arm_roll_joint_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="r_elbow_flex_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="r_elbow_flex_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="r_elbow_flex_joint_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="r_forearm_roll_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="r_forearm_roll_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="r_forearm_roll_joint_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="r_wrist_flex_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="r_wrist_flex_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="r_wrist_flex_joint_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="r_wrist_roll_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="r_wrist_roll_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="r_wrist_roll_joint_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="r_gripper_l_finger_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="r_gripper_l_finger_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="r_gripper_l_finger_joint_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="l_shoulder_pan_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="l_shoulder_pan_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="l_shoulder_pan_joint_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="l_shoulder_lift_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="l_shoulder_lift_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="l_shoulder_lift_joint_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="l_upper_arm_roll_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="l_upper_arm_roll_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="l_upper_arm_roll_joint_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="l_elbow_flex_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="l_elbow_flex_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="l_elbow_flex_joint_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="l_forearm_roll_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="l_forearm_roll_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="l_forearm_roll_joint_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="l_wrist_flex_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="l_wrist_flex_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="l_wrist_flex_joint_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="l_wrist_roll_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="l_wrist_roll_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="l_wrist_roll_joint_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission name="l_gripper_l_finger_joint_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="l_gripper_l_finger_joint"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="l_gripper_l_finger_joint_motor"><mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>

  <!-- Collision filters: each group ignores itself (pairs that touch or nest by construction). -->
  <!-- The torso slides inside the base; the shoulder housings hang beside the torso into the base. -->
  <drake:collision_filter_group name="body_core">
    <drake:member link="base_link"/>
    <drake:member link="torso_lift_link"/>
    <drake:member link="laser_tilt_mount_link"/>
    <drake:member link="r_shoulder_pan_link"/>
    <drake:member link="l_shoulder_pan_link"/>
    <!-- the shoulder-lift housings sit in the torso's shoulder bay: their primitives graze the torso column -->
    <drake:member link="r_shoulder_lift_link"/>
    <drake:member link="l_shoulder_lift_link"/>
    <drake:ignored_collision_filter_group name="body_core"/>
  </drake:collision_filter_group>
  <!-- Head links nest into each other and sit on the torso. -->
  <drake:collision_filter_group name="head">
    <drake:member link="torso_lift_link"/>
    <drake:member link="head_pan_link"/>
    <drake:member link="head_tilt_link"/>
    <drake:member link="head_plate_frame"/>
    <drake:ignored_collision_filter_group name="head"/>
  </drake:collision_filter_group>
  <!-- Shoulder mechanism and the upper arm root. -->
  <drake:collision_filter_group name="r_shoulder">
    <drake:member link="r_shoulder_pan_link"/>
    <drake:member link="r_shoulder_lift_link"/>
    <drake:member link="r_upper_arm_roll_link"/>
    <drake:member link="r_upper_arm_link"/>
    <drake:ignored_collision_filter_group name="r_shoulder"/>
  </drake:collision_filter_group>
  <!-- Elbow: the upper arm end and the forearm overlap when bent. -->
  <drake:collision_filter_group name="r_elbow">
    <drake:member link="r_upper_arm_link"/>
    <drake:member link="r_elbow_flex_link"/>
    <drake:member link="r_forearm_roll_link"/>
    <drake:member link="r_forearm_link"/>
    <drake:ignored_collision_filter_group name="r_elbow"/>
  </drake:collision_filter_group>
  <!-- Wrist and gripper: the palm pivots at the forearm end, the fingers slide on the palm and meet. -->
  <drake:collision_filter_group name="r_gripper">
    <drake:member link="r_forearm_link"/>
    <drake:member link="r_wrist_flex_link"/>
    <drake:member link="r_wrist_roll_link"/>
    <drake:member link="r_gripper_palm_link"/>
    <drake:member link="r_gripper_l_finger_link"/>
    <drake:member link="r_gripper_r_finger_link"/>
    <drake:member link="r_gripper_tool_frame"/>
    <drake:ignored_collision_filter_group name="r_gripper"/>
  </drake:collision_filter_group>
  <!-- Shoulder mechanism and the upper arm root. -->
  <drake:collision_filter_group name="l_shoulder">
    <drake:member link="l_shoulder_pan_link"/>
    <drake:member link="l_shoulder_lift_link"/>
    <drake:member link="l_upper_arm_roll_link"/>
    <drake:member link="l_upper_arm_link"/>
    <drake:ignored_collision_filter_group name="l_shoulder"/>
  </drake:collision_filter_group>
  <!-- Elbow: the upper arm end and the forearm overlap when bent. -->
  <drake:collision_filter_group name="l_elbow">
    <drake:member link="l_upper_arm_link"/>
    <drake:member link="l_elbow_flex_link"/>
    <drake:member link="l_forearm_roll_link"/>
    <drake:member link="l_forearm_link"/>
    <drake:ignored_collision_filter_group name="l_elbow"/>
  </drake:collision_filter_group>
  <!-- Wrist and gripper: the palm pivots at the forearm end, the fingers slide on the palm and meet. -->
  <drake:collision_filter_group name="l_gripper">
    <drake:member link="l_forearm_link"/>
    <drake:member link="l_wrist_flex_link"/>
    <drake:member link="l_wrist_roll_link"/>
    <drake:member link="l_gripper_palm_link"/>
    <drake:member link="l_gripper_l_finger_link"/>
    <drake:member link="l_gripper_r_finger_link"/>
    <drake:member link="l_gripper_tool_frame"/>
    <drake:ignored_collision_filter_group name="l_gripper"/>
  </drake:collision_filter_group>
</robot>
