<?xml version="1.0"?>
<!--
  PILZ PRBT 6 with a parallel gripper and an eye-in-hand stereo rig, written for stereo-servo.

  Kinematics: the joint origins, axes and limits are the manufacturer's public ROS description
  (SPEC.md section 2). The vendor's meshes are not ours to ship, so every link is drawn with simple
  cylinders and boxes sized like the real arm; the same shapes serve as collision geometry.

  Tool: a parallel gripper the size of a Schunk PG70. The tool centre point `tcp` is 0.10 m along the
  flange's z axis; the two fingers close along the flange's x axis.

  Stereo rig: `rig` sits 0.055 m along the flange's -y axis and 0.04 m out along its z axis, with the
  flange's orientation, so both optical axes are parallel to the tool axis. Why there: beside the
  gripper body (half-width 0.025 m in y) the cameras look past it, and the fingers and the body stay
  outside both fields of view (they subtend more than 35 degrees off-axis, the half field of view of the
  default 640x480, f=600 px camera is 28 degrees vertically); a cube 0.2 m in front of the tcp then
  lands in the lower half of both images. Baseline 0.10 m along the rig's x axis: `left_camera` at
  x = -0.05, `right_camera` at x = +0.05 (OpenCV optical frames: x right, y down, z forward).
-->
<robot name="prbt">
  <material name="prbt_blue"><color rgba="0.10 0.28 0.62 1"/></material>
  <material name="prbt_white"><color rgba="0.88 0.88 0.86 1"/></material>
  <material name="gripper_grey"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="camera_black"><color rgba="0.08 0.08 0.09 1"/></material>

  <link name="base_link">
    <visual>
      <origin xyz="0 0 0.1302" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.2604"/></geometry>
      <material name="prbt_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1302" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.2604"/></geometry>
    </collision>
  </link>

  <joint name="prbt_joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="prbt_link_1"/>
    <origin xyz="0 0 0.2604" rpy="0 0 -3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" effort="370" velocity="1.57"/>
  </joint>

  <link name="prbt_link_1">
    <!-- shoulder housing around joint 2's axis (the link's -y axis) -->
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.075" length="0.17"/></geometry>
      <material name="prbt_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.075" length="0.17"/></geometry>
    </collision>
  </link>

  <joint name="prbt_joint_2" type="revolute">
    <parent link="prbt_link_1"/>
    <child link="prbt_link_2"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.53073" upper="2.53073" effort="370" velocity="1.57"/>
  </joint>

  <link name="prbt_link_2">
    <!-- upper arm: 0.35 m along the link's +y axis, then the elbow housing around joint 3 -->
    <visual>
      <origin xyz="0 0.175 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.055" length="0.35"/></geometry>
      <material name="prbt_white"/>
    </visual>
    <visual>
      <origin xyz="0 0.35 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.14"/></geometry>
      <material name="prbt_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0.175 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.055" length="0.35"/></geometry>
    </collision>
  </link>

  <joint name="prbt_joint_3" type="revolute">
    <parent link="prbt_link_2"/>
    <child link="prbt_link_3"/>
    <origin xyz="0 0.35 0" rpy="0 3.141592653589793 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.35620" upper="2.35620" effort="176" velocity="1.57"/>
  </joint>

  <link name="prbt_link_3">
    <!-- elbow: the forearm starts along the link's +y axis -->
    <visual>
      <origin xyz="0 0.04 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.05" length="0.08"/></geometry>
      <material name="prbt_white"/>
    </visual>
  </link>

  <joint name="prbt_joint_4" type="revolute">
    <parent link="prbt_link_3"/>
    <child link="prbt_link_4"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 3.141592653589793 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" effort="41.6" velocity="1.57"/>
  </joint>

  <link name="prbt_link_4">
    <!-- forearm: 0.307 m along the link's +z axis -->
    <visual>
      <origin xyz="0 0 0.1735" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.267"/></geometry>
      <material name="prbt_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1735" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.267"/></geometry>
    </collision>
  </link>

  <joint name="prbt_joint_5" type="revolute">
    <parent link="prbt_link_4"/>
    <child link="prbt_link_5"/>
    <origin xyz="0 0 0.307" rpy="1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" effort="20.1" velocity="1.57"/>
  </joint>

  <link name="prbt_link_5">
    <!-- wrist housing around joint 5 (the link's z axis), then 0.084 m along +y to the flange -->
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
      <material name="prbt_blue"/>
    </visual>
    <visual>
      <origin xyz="0 0.05 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.04" length="0.06"/></geometry>
      <material name="prbt_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.1"/></geometry>
    </collision>
  </link>

  <joint name="prbt_joint_6" type="revolute">
    <parent link="prbt_link_5"/>
    <child link="prbt_flange"/>
    <origin xyz="0 0.084 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.12414" upper="3.12414" effort="20.1" velocity="1.57"/>
  </joint>

  <link name="prbt_flange">
    <!-- gripper body (PG70-sized), on the flange face -->
    <visual>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><box size="0.09 0.05 0.06"/></geometry>
      <material name="gripper_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><box size="0.09 0.05 0.06"/></geometry>
    </collision>
  </link>

  <joint name="prbt_finger_left_joint" type="fixed">
    <parent link="prbt_flange"/>
    <child link="prbt_finger_left"/>
    <origin xyz="-0.035 0 0.06" rpy="0 0 0"/>
  </joint>
  <link name="prbt_finger_left">
    <visual>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><box size="0.01 0.02 0.05"/></geometry>
      <material name="gripper_grey"/>
    </visual>
  </link>

  <joint name="prbt_finger_right_joint" type="fixed">
    <parent link="prbt_flange"/>
    <child link="prbt_finger_right"/>
    <origin xyz="0.035 0 0.06" rpy="0 0 0"/>
  </joint>
  <link name="prbt_finger_right">
    <visual>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><box size="0.01 0.02 0.05"/></geometry>
      <material name="gripper_grey"/>
    </visual>
  </link>

  <joint name="prbt_tcp_joint" type="fixed">
    <parent link="prbt_flange"/>
    <child link="tcp"/>
    <origin xyz="0 0 0.10" rpy="0 0 0"/>
  </joint>
  <link name="tcp"/>

  <joint name="rig_joint" type="fixed">
    <parent link="prbt_flange"/>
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
