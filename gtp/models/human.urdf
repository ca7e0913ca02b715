<?xml version="1.0"?>
<!-- A simple kinematic human (1.75 m) for the GTP: a rigid body (legs and chest), a head that
     turns, and two 4-DOF arms (shoulder yaw, pitch, roll; elbow). Zero pose: arms straight
     forward. The scene's base pose (x, y, theta) places base_footprint. Primitives only. -->
<robot name="human">
  <link name="base_footprint"/>
  <link name="torso">
    <!-- legs and hips -->
    <collision>
      <origin xyz="0 0 -0.45" rpy="0 0 0"/>
      <geometry><box size="0.20 0.32 0.88"/></geometry>
    </collision>
    <!-- chest -->
    <collision>
      <origin xyz="0 0 0.28" rpy="0 0 0"/>
      <geometry><box size="0.24 0.36 0.55"/></geometry>
    </collision>
  </link>
  <joint name="torso_joint" type="fixed">
    <parent link="base_footprint"/>
    <child link="torso"/>
    <origin xyz="0 0 0.92" rpy="0 0 0"/>
  </joint>

  <link name="head">
    <collision>
      <origin xyz="0 0 0.11" rpy="0 0 0"/>
      <geometry><sphere radius="0.11"/></geometry>
    </collision>
  </link>
  <joint name="head_pan_joint" type="revolute">
    <parent link="torso"/>
    <child link="head"/>
    <origin xyz="0 0 0.6" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.3" upper="1.3" effort="1" velocity="2"/>
  </joint>

  <!-- Right arm -->
  <link name="r_shoulder_yaw_link"/>
  <joint name="r_shoulder_yaw_joint" type="revolute">
    <parent link="torso"/>
    <child link="r_shoulder_yaw_link"/>
    <origin xyz="0 -0.24 0.48" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.6" upper="0.9" effort="1" velocity="2"/>
  </joint>
  <link name="r_shoulder_pitch_link"/>
  <joint name="r_shoulder_pitch_joint" type="revolute">
    <parent link="r_shoulder_yaw_link"/>
    <child link="r_shoulder_pitch_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="1.55" effort="1" velocity="2"/>
  </joint>
  <link name="r_upper_arm">
    <collision>
      <origin xyz="0.16 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.045" length="0.22"/></geometry>
    </collision>
  </link>
  <joint name="r_shoulder_roll_joint" type="revolute">
    <parent link="r_shoulder_pitch_link"/>
    <child link="r_upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.6" upper="1.6" effort="1" velocity="2"/>
  </joint>
  <link name="r_forearm">
    <collision>
      <origin xyz="0.14 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.04" length="0.20"/></geometry>
    </collision>
  </link>
  <joint name="r_elbow_joint" type="revolute">
    <parent link="r_upper_arm"/>
    <child link="r_forearm"/>
    <origin xyz="0.30 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="0.0" effort="1" velocity="2"/>
  </joint>
  <link name="r_hand">
    <collision>
      <origin xyz="0.06 0 0" rpy="0 0 0"/>
      <geometry><box size="0.12 0.03 0.08"/></geometry>
    </collision>
  </link>
  <joint name="r_wrist_joint" type="fixed">
    <parent link="r_forearm"/>
    <child link="r_hand"/>
    <origin xyz="0.26 0 0" rpy="0 0 0"/>
  </joint>

  <!-- Left arm (mirror) -->
  <link name="l_shoulder_yaw_link"/>
  <joint name="l_shoulder_yaw_joint" type="revolute">
    <parent link="torso"/>
    <child link="l_shoulder_yaw_link"/>
    <origin xyz="0 0.24 0.48" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.9" upper="1.6" effort="1" velocity="2"/>
  </joint>
  <link name="l_shoulder_pitch_link"/>
  <joint name="l_shoulder_pitch_joint" type="revolute">
    <parent link="l_shoulder_yaw_link"/>
    <child link="l_shoulder_pitch_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="1.55" effort="1" velocity="2"/>
  </joint>
  <link name="l_upper_arm">
    <collision>
      <origin xyz="0.16 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.045" length="0.22"/></geometry>
    </collision>
  </link>
  <joint name="l_shoulder_roll_joint" type="revolute">
    <parent link="l_shoulder_pitch_link"/>
    <child link="l_upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.6" upper="1.6" effort="1" velocity="2"/>
  </joint>
  <link name="l_forearm">
    <collision>
      <origin xyz="0.14 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.04" length="0.20"/></geometry>
    </collision>
  </link>
  <joint name="l_elbow_joint" type="revolute">
    <parent link="l_upper_arm"/>
    <child link="l_forearm"/>
    <origin xyz="0.30 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.5" upper="0.0" effort="1" velocity="2"/>
  </joint>
  <link name="l_hand">
    <collision>
      <origin xyz="0.06 0 0" rpy="0 0 0"/>
      <geometry><box size="0.12 0.03 0.08"/></geometry>
    </collision>
  </link>
  <joint name="l_wrist_joint" type="fixed">
    <parent link="l_forearm"/>
    <child link="l_hand"/>
    <origin xyz="0.26 0 0" rpy="0 0 0"/>
  </joint>
</robot>
