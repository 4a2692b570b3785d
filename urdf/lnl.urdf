<?xml version="1.0"?>
<robot name="designrl_lnl">
  <link name="chassis">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.4"/>
      <inertia ixx="0.036522" ixy="0" ixz="0" iyy="0.027313" iyz="0" izz="0.060208"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.3 0.35 0.08"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.3 0.35 0.08"/></geometry>
    </collision>
  </link>
  <joint name="front_left_hip_yaw" type="revolute">
    <parent link="chassis"/>
    <child link="front_left_hip"/>
    <origin xyz="0.152 0.088 0" rpy="0 0 0.523599"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.2" upper="1.2" effort="15" velocity="9"/>
  </joint>
  <link name="front_left_hip">
    <inertial>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="0.000278" ixy="0" ixz="0" iyy="0.000398" iyz="0" izz="0.000488"/>
    </inertial>
    <visual>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <geometry><box size="0.09 0.07 0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <geometry><box size="0.09 0.07 0.05"/></geometry>
    </collision>
  </link>
  <joint name="front_left_shoulder" type="revolute">
    <parent link="front_left_hip"/>
    <child link="front_left_femur"/>
    <origin xyz="0.09 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.8" upper="1.8" effort="25" velocity="9"/>
  </joint>
  <link name="front_left_femur">
    <inertial>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="0.000188" ixy="0" ixz="0" iyy="0.002437" iyz="0" izz="0.002437"/>
    </inertial>
    <visual>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <geometry><box size="0.25 0.05 0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <geometry><box size="0.25 0.05 0.05"/></geometry>
    </collision>
  </link>
  <joint name="front_left_knee" type="revolute">
    <parent link="front_left_femur"/>
    <child link="front_left_tibia"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="2.6" effort="25" velocity="9"/>
  </joint>
  <link name="front_left_tibia">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.00003" ixy="0" ixz="0" iyy="0.001515" iyz="0" izz="0.001515"/>
    </inertial>
    <visual>
      <origin xyz="0.1375 0 0" rpy="0 0 0"/>
      <geometry><box size="0.275 0.03 0.03"/></geometry>
    </visual>
    <visual>
      <origin xyz="0.3 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.025"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.1375 0 0" rpy="0 0 0"/>
      <geometry><box size="0.275 0.03 0.03"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.3 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.025"/></geometry>
    </collision>
  </link>
  <joint name="back_left_hip_yaw" type="revolute">
    <parent link="chassis"/>
    <child link="back_left_hip"/>
    <origin xyz="-0.152 0.088 0" rpy="0 0 2.617994"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.2" upper="1.2" effort="15" velocity="9"/>
  </joint>
  <link name="back_left_hip">
    <inertial>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="0.000278" ixy="0" ixz="0" iyy="0.000398" iyz="0" izz="0.000488"/>
    </inertial>
    <visual>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <geometry><box size="0.09 0.07 0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <geometry><box size="0.09 0.07 0.05"/></geometry>
    </collision>
  </link>
  <joint name="back_left_shoulder" type="revolute">
    <parent link="back_left_hip"/>
    <child link="back_left_femur"/>
    <origin xyz="0.09 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.8" upper="1.8" effort="25" velocity="9"/>
  </joint>
  <link name="back_left_femur">
    <inertial>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="0.000188" ixy="0" ixz="0" iyy="0.002437" iyz="0" izz="0.002437"/>
    </inertial>
    <visual>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <geometry><box size="0.25 0.05 0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <geometry><box size="0.25 0.05 0.05"/></geometry>
    </collision>
  </link>
  <joint name="back_left_knee" type="revolute">
    <parent link="back_left_femur"/>
    <child link="back_left_tibia"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="2.6" effort="25" velocity="9"/>
  </joint>
  <link name="back_left_tibia">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.00003" ixy="0" ixz="0" iyy="0.001515" iyz="0" izz="0.001515"/>
    </inertial>
    <visual>
      <origin xyz="0.1375 0 0" rpy="0 0 0"/>
      <geometry><box size="0.275 0.03 0.03"/></geometry>
    </visual>
    <visual>
      <origin xyz="0.3 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.025"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.1375 0 0" rpy="0 0 0"/>
      <geometry><box size="0.275 0.03 0.03"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.3 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.025"/></geometry>
    </collision>
  </link>
  <joint name="front_right_hip_yaw" type="revolute">
    <parent link="chassis"/>
    <child link="front_right_hip"/>
    <origin xyz="0.152 -0.088 0" rpy="0 0 -0.523599"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.2" upper="1.2" effort="15" velocity="9"/>
  </joint>
  <link name="front_right_hip">
    <inertial>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="0.000278" ixy="0" ixz="0" iyy="0.000398" iyz="0" izz="0.000488"/>
    </inertial>
    <visual>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <geometry><box size="0.09 0.07 0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <geometry><box size="0.09 0.07 0.05"/></geometry>
    </collision>
  </link>
  <joint name="front_right_shoulder" type="revolute">
    <parent link="front_right_hip"/>
    <child link="front_right_femur"/>
    <origin xyz="0.09 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.8" upper="1.8" effort="25" velocity="9"/>
  </joint>
  <link name="front_right_femur">
    <inertial>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="0.000188" ixy="0" ixz="0" iyy="0.002437" iyz="0" izz="0.002437"/>
    </inertial>
    <visual>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <geometry><box size="0.25 0.05 0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <geometry><box size="0.25 0.05 0.05"/></geometry>
    </collision>
  </link>
  <joint name="front_right_knee" type="revolute">
    <parent link="front_right_femur"/>
    <child link="front_right_tibia"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="2.6" effort="25" velocity="9"/>
  </joint>
  <link name="front_right_tibia">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.00003" ixy="0" ixz="0" iyy="0.001515" iyz="0" izz="0.001515"/>
    </inertial>
    <visual>
      <origin xyz="0.1375 0 0" rpy="0 0 0"/>
      <geometry><box size="0.275 0.03 0.03"/></geometry>
    </visual>
    <visual>
      <origin xyz="0.3 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.025"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.1375 0 0" rpy="0 0 0"/>
      <geometry><box size="0.275 0.03 0.03"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.3 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.025"/></geometry>
    </collision>
  </link>
  <joint name="back_right_hip_yaw" type="revolute">
    <parent link="chassis"/>
    <child link="back_right_hip"/>
    <origin xyz="-0.152 -0.088 0" rpy="0 0 -2.617994"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.2" upper="1.2" effort="15" velocity="9"/>
  </joint>
  <link name="back_right_hip">
    <inertial>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="0.000278" ixy="0" ixz="0" iyy="0.000398" iyz="0" izz="0.000488"/>
    </inertial>
    <visual>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <geometry><box size="0.09 0.07 0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.045 0 0" rpy="0 0 0"/>
      <geometry><box size="0.09 0.07 0.05"/></geometry>
    </collision>
  </link>
  <joint name="back_right_shoulder" type="revolute">
    <parent link="back_right_hip"/>
    <child link="back_right_femur"/>
    <origin xyz="0.09 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.8" upper="1.8" effort="25" velocity="9"/>
  </joint>
  <link name="back_right_femur">
    <inertial>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="0.000188" ixy="0" ixz="0" iyy="0.002437" iyz="0" izz="0.002437"/>
    </inertial>
    <visual>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <geometry><box size="0.25 0.05 0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.125 0 0" rpy="0 0 0"/>
      <geometry><box size="0.25 0.05 0.05"/></geometry>
    </collision>
  </link>
  <joint name="back_right_knee" type="revolute">
    <parent link="back_right_femur"/>
    <child link="back_right_tibia"/>
    <origin xyz="0.25 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="2.6" effort="25" velocity="9"/>
  </joint>
  <link name="back_right_tibia">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.00003" ixy="0" ixz="0" iyy="0.001515" iyz="0" izz="0.001515"/>
    </inertial>
    <visual>
      <origin xyz="0.1375 0 0" rpy="0 0 0"/>
      <geometry><box size="0.275 0.03 0.03"/></geometry>
    </visual>
    <visual>
      <origin xyz="0.3 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.025"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.1375 0 0" rpy="0 0 0"/>
      <geometry><box size="0.275 0.03 0.03"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.3 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.025"/></geometry>
    </collision>
  </link>
</robot>
