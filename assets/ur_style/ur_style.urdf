<?xml version="1.0"?>
<!--
  A UR-style six-axis arm with a parallel gripper and an eye-in-hand stereo rig, written for
  stereo-servo: the second robot the simulator renders in the loop, and the one drawn from meshes.

  Kinematics: a UR5's published standard DH parameters (a2 = -0.425, a3 = -0.39225, d1 = 0.089159,
  d4 = 0.10915, d5 = 0.09465, d6 = 0.0823 m; alpha = pi/2, 0, 0, pi/2, -pi/2, 0), written as joint
  origins between DH frames: each link's frame is its DH frame, its joint turns about its z axis.
  Limits: +-2 pi on every joint but the elbow (+-pi), pi rad/s each (a UR5's 180 deg/s).

  Visuals: meshes written by the example program ur_style_meshes (our own, no vendor file), in
  the three formats descriptions use: binary STL and OBJ coloured by this file's materials, and
  COLLADA files that carry their own colour. The first are named package://ur_style/..., found
  through the folder above this file; the others relative to this file.

  Tool and rig: the PRBT description's, on this arm's flange: the tool centre point `tcp` 0.10 m
  along the flange's z axis, fingers closing along its x axis, `rig` 0.055 m along its -y axis and
  0.04 m out, cameras at x = -+0.05 m (OpenCV optical frames: x right, y down, z forward).
-->
<robot name="ur_style">
  <material name="ur_grey"><color rgba="0.62 0.68 0.74 1"/></material>
  <material name="ur_dark"><color rgba="0.16 0.18 0.21 1"/></material>
  <material name="ur_blue"><color rgba="0.20 0.45 0.72 1"/></material>
  <material name="gripper_grey"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="camera_black"><color rgba="0.08 0.08 0.09 1"/></material>

  <link name="base_link">
    <visual>
      <geometry><mesh filename="package://ur_style/meshes/base.stl"/></geometry>
      <material name="ur_dark"/>
    </visual>
  </link>

  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185" upper="6.283185" effort="150" velocity="3.14159"/>
  </joint>
  <link name="shoulder_link">
    <visual>
      <geometry><mesh filename="package://ur_style/meshes/shoulder.obj"/></geometry>
      <material name="ur_blue"/>
    </visual>
  </link>

  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upper_arm_link"/>
    <origin xyz="0 0 0.089159" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185" upper="6.283185" effort="150" velocity="3.14159"/>
  </joint>
  <link name="upper_arm_link">
    <visual>
      <geometry><mesh filename="package://ur_style/meshes/upper_arm.obj"/></geometry>
      <material name="ur_grey"/>
    </visual>
  </link>

  <joint name="elbow_joint" type="revolute">
    <parent link="upper_arm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141593" upper="3.141593" effort="150" velocity="3.14159"/>
  </joint>
  <link name="forearm_link">
    <visual>
      <geometry><mesh filename="meshes/forearm.dae"/></geometry>
    </visual>
  </link>

  <joint name="wrist_1_joint" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist_1_link"/>
    <origin xyz="-0.39225 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185" upper="6.283185" effort="28" velocity="3.14159"/>
  </joint>
  <link name="wrist_1_link">
    <visual>
      <geometry><mesh filename="package://ur_style/meshes/wrist_1.stl"/></geometry>
      <material name="ur_blue"/>
    </visual>
  </link>

  <joint name="wrist_2_joint" type="revolute">
    <parent link="wrist_1_link"/>
    <child link="wrist_2_link"/>
    <origin xyz="0 0 0.10915" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185" upper="6.283185" effort="28" velocity="3.14159"/>
  </joint>
  <link name="wrist_2_link">
    <visual>
      <geometry><mesh filename="package://ur_style/meshes/wrist_2.stl"/></geometry>
      <material name="ur_blue"/>
    </visual>
  </link>

  <joint name="wrist_3_joint" type="revolute">
    <parent link="wrist_2_link"/>
    <child link="wrist_3_link"/>
    <origin xyz="0 0 0.09465" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283185" upper="6.283185" effort="28" velocity="3.14159"/>
  </joint>
  <link name="wrist_3_link">
    <visual>
      <geometry><mesh filename="package://ur_style/meshes/wrist_3.obj"/></geometry>
      <material name="ur_dark"/>
    </visual>
  </link>

  <joint name="flange_joint" type="fixed">
    <parent link="wrist_3_link"/>
    <child link="flange"/>
    <origin xyz="0 0 0.0823" rpy="0 0 0"/>
  </joint>
  <link name="flange">
    <!-- gripper body (PG70-sized), on the flange face; its colour is the file's -->
    <visual>
      <geometry><mesh filename="meshes/gripper.dae"/></geometry>
    </visual>
  </link>

  <joint name="finger_left_joint" type="fixed">
    <parent link="flange"/>
    <child link="finger_left"/>
    <origin xyz="-0.035 0 0.06" rpy="0 0 0"/>
  </joint>
  <link name="finger_left">
    <visual>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><box size="0.01 0.02 0.05"/></geometry>
      <material name="gripper_grey"/>
    </visual>
  </link>

  <joint name="finger_right_joint" type="fixed">
    <parent link="flange"/>
    <child link="finger_right"/>
    <origin xyz="0.035 0 0.06" rpy="0 0 0"/>
  </joint>
  <link name="finger_right">
    <visual>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><box size="0.01 0.02 0.05"/></geometry>
      <material name="gripper_grey"/>
    </visual>
  </link>

  <joint name="tcp_joint" type="fixed">
    <parent link="flange"/>
    <child link="tcp"/>
    <origin xyz="0 0 0.10" rpy="0 0 0"/>
  </joint>
  <link name="tcp"/>

  <joint name="rig_joint" type="fixed">
    <parent link="flange"/>
    <child link="rig"/>
    <origin xyz="0 -0.055 0.04" rpy="0 0 0"/>
  </joint>
  <link name="rig">
    <!-- camera bar, kept behind the optical centres so it never enters a view -->
    <visual>
      <origin xyz="0 0 -0.016" rpy="0 0 0"/>
      <geometry><box size="0.14 0.03 0.03"/></geometry>
      <material name="camera_black"/>
    </visual>
  </link>

  <joint name="left_camera_joint" type="fixed">
    <parent link="rig"/>
    <child link="left_camera"/>
    <origin xyz="-0.05 0 0" rpy="0 0 0"/>
  </joint>
  <link name="left_camera"/>

  <joint name="right_camera_joint" type="fixed">
    <parent link="rig"/>
    <child link="right_camera"/>
    <origin xyz="0.05 0 0" rpy="0 0 0"/>
  </joint>
  <link name="right_camera"/>
</robot>
