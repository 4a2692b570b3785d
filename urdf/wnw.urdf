<?xml version="1.0"?>
<robot name="designrl_wnw">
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
  <joint name="front_left_wheel_pitch" type="revolute">
    <parent link="chassis"/>
    <child link="front_left_wheel_arm"/>
    <origin xyz="0.221282 0.128 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="60" velocity="9"/>
  </joint>
  <link name="front_left_wheel_arm">
    <inertial>
      <origin xyz="0 0 -0.0975" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="0.00152" ixy="0" ixz="0" iyy="0.00152" iyz="0" izz="0.000188"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.0975" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.195"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 -0.0975" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.195"/></geometry>
    </collision>
  </link>
  <joint name="front_left_wheel_drive" type="continuous">
    <parent link="front_left_wheel_arm"/>
    <child link="front_left_wheel"/>
    <origin xyz="0 0.045 -0.195" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0" effort="9" velocity="15"/>
  </joint>
  <link name="front_left_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000554" ixy="0" ixz="0" iyy="0.0009" iyz="0" izz="0.000554"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.570796 0 0"/>
      <geometry><cylinder radius="0.06" length="0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.570796 0 0"/>
      <geometry><cylinder radius="0.06" length="0.05"/></geometry>
    </collision>
  </link>
  <joint name="back_left_wheel_pitch" type="revolute">
    <parent link="chassis"/>
    <child link="back_left_wheel_arm"/>
    <origin xyz="-0.221282 0.128 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="60" velocity="9"/>
  </joint>
  <link name="back_left_wheel_arm">
    <inertial>
      <origin xyz="0 0 -0.0975" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="0.00152" ixy="0" ixz="0" iyy="0.00152" iyz="0" izz="0.000188"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.0975" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.195"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 -0.0975" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.195"/></geometry>
    </collision>
  </link>
  <joint name="back_left_wheel_drive" type="continuous">
    <parent link="back_left_wheel_arm"/>
    <child link="back_left_wheel"/>
    <origin xyz="0 0.045 -0.195" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0" effort="9" velocity="15"/>
  </joint>
  <link name="back_left_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000554" ixy="0" ixz="0" iyy="0.0009" iyz="0" izz="0.000554"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.570796 0 0"/>
      <geometry><cylinder radius="0.06" length="0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.570796 0 0"/>
      <geometry><cylinder radius="0.06" length="0.05"/></geometry>
    </collision>
  </link>
  <joint name="front_right_wheel_pitch" type="revolute">
    <parent link="chassis"/>
    <child link="front_right_wheel_arm"/>
    <origin xyz="0.221282 -0.128 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="60" velocity="9"/>
  </joint>
  <link name="front_right_wheel_arm">
    <inertial>
      <origin xyz="0 0 -0.0975" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="0.00152" ixy="0" ixz="0" iyy="0.00152" iyz="0" izz="0.000188"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.0975" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.195"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 -0.0975" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.195"/></geometry>
    </collision>
  </link>
  <joint name="front_right_wheel_drive" type="continuous">
    <parent link="front_right_wheel_arm"/>
    <child link="front_right_wheel"/>
    <origin xyz="0 -0.045 -0.195" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0" effort="9" velocity="15"/>
  </joint>
  <link name="front_right_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000554" ixy="0" ixz="0" iyy="0.0009" iyz="0" izz="0.000554"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.570796 0 0"/>
      <geometry><cylinder radius="0.06" length="0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.570796 0 0"/>
      <geometry><cylinder radius="0.06" length="0.05"/></geometry>
    </collision>
  </link>
  <joint name="back_right_wheel_pitch" type="revolute">
    <parent link="chassis"/>
    <child link="back_right_wheel_arm"/>
    <origin xyz="-0.221282 -0.128 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="60" velocity="9"/>
  </joint>
  <link name="back_right_wheel_arm">
    <inertial>
      <origin xyz="0 0 -0.0975" rpy="0 0 0"/>
      <mass value="0.45"/>
      <inertia ixx="0.00152" ixy="0" ixz="0" iyy="0.00152" iyz="0" izz="0.000188"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.0975" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.195"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 -0.0975" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.195"/></geometry>
    </collision>
  </link>
  <joint name="back_right_wheel_drive" type="continuous">
    <parent link="back_right_wheel_arm"/>
    <child link="back_right_wheel"/>
    <origin xyz="0 -0.045 -0.195" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0" effort="9" velocity="15"/>
  </joint>
  <link name="back_right_wheel">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0.000554" ixy="0" ixz="0" iyy="0.0009" iyz="0" izz="0.000554"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.570796 0 0"/>
      <geometry><cylinder radius="0.06" length="0.05"/></geometry>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.570796 0 0"/>
      <geometry><cylinder radius="0.06" length="0.05"/></geometry>
    </collision>
  </link>
</robot>
