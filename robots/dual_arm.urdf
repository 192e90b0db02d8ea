<?xml version="1.0"?>
<robot name="rgmp_dual_arm">
  <material name="dark"><color rgba="0.22 0.23 0.25 1"/></material>
  <material name="light"><color rgba="0.82 0.83 0.85 1"/></material>
  <material name="finger"><color rgba="0.35 0.36 0.38 1"/></material>
  <link name="world"/>
  <link name="torso">
    <inertial>
      <origin xyz="0.0000 0.0000 0.1500" rpy="0 0 0"/>
      <mass value="8.0"/>
      <inertia ixx="0.1464" ixy="0" ixz="0" iyy="0.0770667" iyz="0" izz="0.103467"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><box size="0.16 0.36 0.3"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><box size="0.16 0.36 0.3"/></geometry>
    </collision>
  </link>
  <joint name="torso_mount" type="fixed">
    <parent link="world"/>
    <child link="torso"/>
    <origin xyz="-0.12 0 0" rpy="0 0 0"/>
  </joint>
  <link name="left_base_link">
    <inertial>
      <origin xyz="0.0000 0.0000 0.0400" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.00351667" ixy="0" ixz="0" iyy="0.00351667" iyz="0" izz="0.0049"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.08"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.08"/></geometry>
    </collision>
  </link>
  <link name="left_shoulder_link">
    <inertial>
      <origin xyz="0.0000 0.0000 0.0350" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.00214687" ixy="0" ixz="0" iyy="0.00214687" iyz="0" izz="0.00226875"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.09"/></geometry>
      <material name="light"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.09"/></geometry>
    </collision>
  </link>
  <link name="left_upper_arm_link">
    <inertial>
      <origin xyz="0.0000 0.0000 0.1500" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.0160125" ixy="0" ixz="0" iyy="0.0160125" iyz="0" izz="0.002025"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.3"/></geometry>
      <material name="light"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.3"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
      <material name="light"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <link name="left_forearm_link">
    <inertial>
      <origin xyz="0.0000 0.0000 0.0600" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0016" ixy="0" ixz="0" iyy="0.0016" iyz="0" izz="0.0008"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.12"/></geometry>
      <material name="light"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.12"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
      <material name="light"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
    </collision>
  </link>
  <link name="left_wrist1_link">
    <inertial>
      <origin xyz="0.0000 0.0000 0.0800" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.00195167" ixy="0" ixz="0" iyy="0.00195167" iyz="0" izz="0.00049"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.16"/></geometry>
      <material name="light"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.16"/></geometry>
    </collision>
  </link>
  <link name="left_wrist2_link">
    <inertial>
      <origin xyz="0.0000 0.0000 0.0300" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000303125" ixy="0" ixz="0" iyy="0.000303125" iyz="0" izz="0.00030625"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.06"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.06"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.038"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.038"/></geometry>
    </collision>
  </link>
  <link name="left_gripper_base">
    <inertial>
      <origin xyz="0.0000 0.0000 0.0250" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.000563333" ixy="0" ixz="0" iyy="0.000166667" iyz="0" izz="0.000563333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><box size="0.05 0.12 0.05"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><box size="0.05 0.12 0.05"/></geometry>
    </collision>
  </link>
  <link name="left_left_finger">
    <inertial>
      <origin xyz="0.0000 0.0075 0.0350" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="2.13542e-05" ixy="0" ixz="0" iyy="2.20833e-05" iyz="0" izz="2.60417e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0.0075 0.035" rpy="0 0 0"/>
      <geometry><box size="0.02 0.015 0.07"/></geometry>
      <material name="finger"/>
    </visual>
    <collision>
      <origin xyz="0 0.0075 0.035" rpy="0 0 0"/>
      <geometry><box size="0.02 0.015 0.07"/></geometry>
    </collision>
  </link>
  <link name="left_right_finger">
    <inertial>
      <origin xyz="0.0000 -0.0075 0.0350" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="2.13542e-05" ixy="0" ixz="0" iyy="2.20833e-05" iyz="0" izz="2.60417e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.0075 0.035" rpy="0 0 0"/>
      <geometry><box size="0.02 0.015 0.07"/></geometry>
      <material name="finger"/>
    </visual>
    <collision>
      <origin xyz="0 -0.0075 0.035" rpy="0 0 0"/>
      <geometry><box size="0.02 0.015 0.07"/></geometry>
    </collision>
  </link>
  <link name="left_tcp"/>
  <joint name="left_mount" type="fixed">
    <parent link="torso"/>
    <child link="left_base_link"/>
    <origin xyz="0.12 0.22 0.0" rpy="0 0 0"/>
  </joint>
  <joint name="left_shoulder_pan" type="revolute">
    <parent link="left_base_link"/>
    <child link="left_shoulder_link"/>
    <origin xyz="0 0 0.08" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9671" upper="2.9671" velocity="3.14" effort="60"/>
  </joint>
  <joint name="left_shoulder_lift" type="revolute">
    <parent link="left_shoulder_link"/>
    <child link="left_upper_arm_link"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0944" upper="2.0944" velocity="3.14" effort="60"/>
  </joint>
  <joint name="left_elbow" type="revolute">
    <parent link="left_upper_arm_link"/>
    <child link="left_forearm_link"/>
    <origin xyz="0 0 0.30" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.618" upper="2.618" velocity="3.14" effort="40"/>
  </joint>
  <joint name="left_wrist_roll" type="revolute">
    <parent link="left_forearm_link"/>
    <child link="left_wrist1_link"/>
    <origin xyz="0 0 0.12" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9671" upper="2.9671" velocity="6.28" effort="12"/>
  </joint>
  <joint name="left_wrist_pitch" type="revolute">
    <parent link="left_wrist1_link"/>
    <child link="left_wrist2_link"/>
    <origin xyz="0 0 0.16" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.1817" upper="2.1817" velocity="6.28" effort="12"/>
  </joint>
  <joint name="left_tool_roll" type="revolute">
    <parent link="left_wrist2_link"/>
    <child link="left_gripper_base"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543" upper="3.0543" velocity="6.28" effort="12"/>
  </joint>
  <joint name="left_left_finger_joint" type="prismatic">
    <parent link="left_gripper_base"/>
    <child link="left_left_finger"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.05" velocity="0.1" effort="40"/>
  </joint>
  <joint name="left_right_finger_joint" type="prismatic">
    <parent link="left_gripper_base"/>
    <child link="left_right_finger"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.05" velocity="0.1" effort="40"/>
  </joint>
  <joint name="left_tcp_joint" type="fixed">
    <parent link="left_gripper_base"/>
    <child link="left_tcp"/>
    <origin xyz="0 0 0.105" rpy="0 0 0"/>
  </joint>
  <link name="right_base_link">
    <inertial>
      <origin xyz="0.0000 0.0000 0.0400" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.00351667" ixy="0" ixz="0" iyy="0.00351667" iyz="0" izz="0.0049"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.08"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.08"/></geometry>
    </collision>
  </link>
  <link name="right_shoulder_link">
    <inertial>
      <origin xyz="0.0000 0.0000 0.0350" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.00214687" ixy="0" ixz="0" iyy="0.00214687" iyz="0" izz="0.00226875"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.09"/></geometry>
      <material name="light"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.09"/></geometry>
    </collision>
  </link>
  <link name="right_upper_arm_link">
    <inertial>
      <origin xyz="0.0000 0.0000 0.1500" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.0160125" ixy="0" ixz="0" iyy="0.0160125" iyz="0" izz="0.002025"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.3"/></geometry>
      <material name="light"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.3"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
      <material name="light"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.05"/></geometry>
    </collision>
  </link>
  <link name="right_forearm_link">
    <inertial>
      <origin xyz="0.0000 0.0000 0.0600" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0016" ixy="0" ixz="0" iyy="0.0016" iyz="0" izz="0.0008"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.12"/></geometry>
      <material name="light"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.12"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
      <material name="light"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
    </collision>
  </link>
  <link name="right_wrist1_link">
    <inertial>
      <origin xyz="0.0000 0.0000 0.0800" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="0.00195167" ixy="0" ixz="0" iyy="0.00195167" iyz="0" izz="0.00049"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.16"/></geometry>
      <material name="light"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.16"/></geometry>
    </collision>
  </link>
  <link name="right_wrist2_link">
    <inertial>
      <origin xyz="0.0000 0.0000 0.0300" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000303125" ixy="0" ixz="0" iyy="0.000303125" iyz="0" izz="0.00030625"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.06"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.06"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.038"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.038"/></geometry>
    </collision>
  </link>
  <link name="right_gripper_base">
    <inertial>
      <origin xyz="0.0000 0.0000 0.0250" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.000563333" ixy="0" ixz="0" iyy="0.000166667" iyz="0" izz="0.000563333"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><box size="0.05 0.12 0.05"/></geometry>
      <material name="dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <geometry><box size="0.05 0.12 0.05"/></geometry>
    </collision>
  </link>
  <link name="right_left_finger">
    <inertial>
      <origin xyz="0.0000 0.0075 0.0350" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="2.13542e-05" ixy="0" ixz="0" iyy="2.20833e-05" iyz="0" izz="2.60417e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0.0075 0.035" rpy="0 0 0"/>
      <geometry><box size="0.02 0.015 0.07"/></geometry>
      <material name="finger"/>
    </visual>
    <collision>
      <origin xyz="0 0.0075 0.035" rpy="0 0 0"/>
      <geometry><box size="0.02 0.015 0.07"/></geometry>
    </collision>
  </link>
  <link name="right_right_finger">
    <inertial>
      <origin xyz="0.0000 -0.0075 0.0350" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="2.13542e-05" ixy="0" ixz="0" iyy="2.20833e-05" iyz="0" izz="2.60417e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.0075 0.035" rpy="0 0 0"/>
      <geometry><box size="0.02 0.015 0.07"/></geometry>
      <material name="finger"/>
    </visual>
    <collision>
      <origin xyz="0 -0.0075 0.035" rpy="0 0 0"/>
      <geometry><box size="0.02 0.015 0.07"/></geometry>
    </collision>
  </link>
  <link name="right_tcp"/>
  <joint name="right_mount" type="fixed">
    <parent link="torso"/>
    <child link="right_base_link"/>
    <origin xyz="0.12 -0.22 0.0" rpy="0 0 0"/>
  </joint>
  <joint name="right_shoulder_pan" type="revolute">
    <parent link="right_base_link"/>
    <child link="right_shoulder_link"/>
    <origin xyz="0 0 0.08" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9671" upper="2.9671" velocity="3.14" effort="60"/>
  </joint>
  <joint name="right_shoulder_lift" type="revolute">
    <parent link="right_shoulder_link"/>
    <child link="right_upper_arm_link"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0944" upper="2.0944" velocity="3.14" effort="60"/>
  </joint>
  <joint name="right_elbow" type="revolute">
    <parent link="right_upper_arm_link"/>
    <child link="right_forearm_link"/>
    <origin xyz="0 0 0.30" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.618" upper="2.618" velocity="3.14" effort="40"/>
  </joint>
  <joint name="right_wrist_roll" type="revolute">
    <parent link="right_forearm_link"/>
    <child link="right_wrist1_link"/>
    <origin xyz="0 0 0.12" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9671" upper="2.9671" velocity="6.28" effort="12"/>
  </joint>
  <joint name="right_wrist_pitch" type="revolute">
    <parent link="right_wrist1_link"/>
    <child link="right_wrist2_link"/>
    <origin xyz="0 0 0.16" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.1817" upper="2.1817" velocity="6.28" effort="12"/>
  </joint>
  <joint name="right_tool_roll" type="revolute">
    <parent link="right_wrist2_link"/>
    <child link="right_gripper_base"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543" upper="3.0543" velocity="6.28" effort="12"/>
  </joint>
  <joint name="right_left_finger_joint" type="prismatic">
    <parent link="right_gripper_base"/>
    <child link="right_left_finger"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.0" upper="0.05" velocity="0.1" effort="40"/>
  </joint>
  <joint name="right_right_finger_joint" type="prismatic">
    <parent link="right_gripper_base"/>
    <child link="right_right_finger"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.0" upper="0.05" velocity="0.1" effort="40"/>
  </joint>
  <joint name="right_tcp_joint" type="fixed">
    <parent link="right_gripper_base"/>
    <child link="right_tcp"/>
    <origin xyz="0 0 0.105" rpy="0 0 0"/>
  </joint>
</robot>
