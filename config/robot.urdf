<?xml version="1.0"?>
<!-- Generated from robot.yaml by head_kinematics.description: edit the YAML, not this file. -->
<robot name="active_vision_head">
  <link name="base_link">
    <visual><origin xyz="0 0 0.2"/><geometry><box size="0.5 0.36 0.2"/></geometry><material name="chassis"><color rgba="0.25 0.25 0.3 1"/></material></visual>
    <collision><origin xyz="0 0 0.2"/><geometry><box size="0.5 0.36 0.2"/></geometry></collision>
    <visual><origin xyz="0 0 0.625"/><geometry><cylinder radius="0.03" length="0.8500000000000001"/></geometry><material name="column"><color rgba="0.6 0.6 0.6 1"/></material></visual>
    <inertial><origin xyz="0 0 0.2"/><mass value="20.0"/><inertia ixx="0.282667" ixy="0" ixz="0" iyy="0.483333" iyz="0" izz="0.632667"/></inertial>
  </link>
  <link name="left_wheel_link">
    <visual><origin rpy="1.5707963268 0 0"/><geometry><cylinder radius="0.075" length="0.04"/></geometry><material name="tyre"><color rgba="0.05 0.05 0.05 1"/></material></visual>
    <collision><origin rpy="1.5707963268 0 0"/><geometry><cylinder radius="0.075" length="0.04"/></geometry></collision>
    <inertial><mass value="1.0"/><inertia ixx="0.00200833" ixy="0" ixz="0" iyy="0.00375" iyz="0" izz="0.00200833"/></inertial>
  </link>
  <joint name="left_wheel" type="continuous">
    <parent link="base_link"/>
    <child link="left_wheel_link"/>
    <origin xyz="0 0.2 0.075"/>
    <axis xyz="0 1 0"/>
    <limit effort="20" velocity="13.3"/>
  </joint>
  <link name="right_wheel_link">
    <visual><origin rpy="1.5707963268 0 0"/><geometry><cylinder radius="0.075" length="0.04"/></geometry><material name="tyre"><color rgba="0.05 0.05 0.05 1"/></material></visual>
    <collision><origin rpy="1.5707963268 0 0"/><geometry><cylinder radius="0.075" length="0.04"/></geometry></collision>
    <inertial><mass value="1.0"/><inertia ixx="0.00200833" ixy="0" ixz="0" iyy="0.00375" iyz="0" izz="0.00200833"/></inertial>
  </link>
  <joint name="right_wheel" type="continuous">
    <parent link="base_link"/>
    <child link="right_wheel_link"/>
    <origin xyz="0 -0.2 0.075"/>
    <axis xyz="0 1 0"/>
    <limit effort="20" velocity="13.3"/>
  </joint>
  <link name="front_caster_link">
    <collision><geometry><sphere radius="0.03"/></geometry></collision>
    <visual><geometry><sphere radius="0.03"/></geometry></visual>
    <inertial><mass value="0.1"/><inertia ixx="6e-05" ixy="0" ixz="0" iyy="6e-05" iyz="0" izz="6e-05"/></inertial>
  </link>
  <joint name="front_caster" type="fixed"><parent link="base_link"/><child link="front_caster_link"/><origin xyz="0.2 0 0.03"/></joint>
  <link name="rear_caster_link">
    <collision><geometry><sphere radius="0.03"/></geometry></collision>
    <visual><geometry><sphere radius="0.03"/></geometry></visual>
    <inertial><mass value="0.1"/><inertia ixx="6e-05" ixy="0" ixz="0" iyy="6e-05" iyz="0" izz="6e-05"/></inertial>
  </link>
  <joint name="rear_caster" type="fixed"><parent link="base_link"/><child link="rear_caster_link"/><origin xyz="-0.2 0 0.03"/></joint>
  <link name="neck_pan_link">
    <visual><origin xyz="0.0 0.0 -0.03"/><geometry><box size="0.04 0.04 0.04"/></geometry><material name="neck_pan_link_mat"><color rgba="0.5 0.5 0.55 1.0"/></material></visual>
    <inertial><mass value="1.5"/><inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.0004"/></inertial>
  </link>
  <joint name="neck_pan" type="revolute">
    <parent link="base_link"/>
    <child link="neck_pan_link"/>
    <origin xyz="0.0 0.0 1.05" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-0.5235987755982988" upper="0.5235987755982988" effort="5" velocity="0.7539822368615503"/>
  </joint>
  <link name="neck_tilt_link">
    <visual><origin xyz="0.0 0.0 0.17"/><geometry><box size="0.08 0.42 0.06"/></geometry><material name="neck_tilt_link_mat"><color rgba="0.8 0.8 0.8 1.0"/></material></visual>
    <inertial><mass value="1.0"/><inertia ixx="0.015" ixy="0" ixz="0" iyy="0.000833333" iyz="0" izz="0.0152333"/></inertial>
  </link>
  <joint name="neck_tilt" type="revolute">
    <parent link="neck_pan_link"/>
    <child link="neck_tilt_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.5235987755982988" upper="0.5235987755982988" effort="5" velocity="0.7539822368615503"/>
  </joint>
  <link name="left_eye_pan_link">
    <visual><origin xyz="0.0 0.0 -0.03"/><geometry><box size="0.04 0.04 0.04"/></geometry><material name="left_eye_pan_link_mat"><color rgba="0.4 0.4 0.45 1.0"/></material></visual>
    <inertial><mass value="0.3"/><inertia ixx="8e-05" ixy="0" ixz="0" iyy="8e-05" iyz="0" izz="8e-05"/></inertial>
  </link>
  <joint name="left_eye_pan" type="revolute">
    <parent link="neck_tilt_link"/>
    <child link="left_eye_pan_link"/>
    <origin xyz="0.0 0.15 0.2" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-0.7853981633974483" upper="0.7853981633974483" effort="5" velocity="3.490658503988659"/>
  </joint>
  <link name="left_eye_tilt_link">
    <visual><origin xyz="0.0 0.0 0.0"/><geometry><box size="0.05 0.04 0.04"/></geometry><material name="left_eye_tilt_link_mat"><color rgba="0.15 0.15 0.2 1.0"/></material></visual>
    <inertial><mass value="0.2"/><inertia ixx="5.33333e-05" ixy="0" ixz="0" iyy="6.83333e-05" iyz="0" izz="6.83333e-05"/></inertial>
  </link>
  <joint name="left_eye_tilt" type="revolute">
    <parent link="left_eye_pan_link"/>
    <child link="left_eye_tilt_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.7853981633974483" upper="0.7853981633974483" effort="5" velocity="3.490658503988659"/>
  </joint>
  <link name="right_eye_pan_link">
    <visual><origin xyz="0.0 0.0 -0.03"/><geometry><box size="0.04 0.04 0.04"/></geometry><material name="right_eye_pan_link_mat"><color rgba="0.4 0.4 0.45 1.0"/></material></visual>
    <inertial><mass value="0.3"/><inertia ixx="8e-05" ixy="0" ixz="0" iyy="8e-05" iyz="0" izz="8e-05"/></inertial>
  </link>
  <joint name="right_eye_pan" type="revolute">
    <parent link="neck_tilt_link"/>
    <child link="right_eye_pan_link"/>
    <origin xyz="0.0 -0.15 0.2" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-0.7853981633974483" upper="0.7853981633974483" effort="5" velocity="3.490658503988659"/>
  </joint>
  <link name="right_eye_tilt_link">
    <visual><origin xyz="0.0 0.0 0.0"/><geometry><box size="0.05 0.04 0.04"/></geometry><material name="right_eye_tilt_link_mat"><color rgba="0.15 0.15 0.2 1.0"/></material></visual>
    <inertial><mass value="0.2"/><inertia ixx="5.33333e-05" ixy="0" ixz="0" iyy="6.83333e-05" iyz="0" izz="6.83333e-05"/></inertial>
  </link>
  <joint name="right_eye_tilt" type="revolute">
    <parent link="right_eye_pan_link"/>
    <child link="right_eye_tilt_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.7853981633974483" upper="0.7853981633974483" effort="5" velocity="3.490658503988659"/>
  </joint>
  <link name="left_camera_optical_frame">
    <inertial><mass value="0.01"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="left_camera_optical_joint" type="fixed">
    <parent link="left_eye_tilt_link"/>
    <child link="left_camera_optical_frame"/>
    <origin xyz="0.03 0.0 0.0" rpy="-1.570796326795 0.0 -1.570796326795"/>
  </joint>
  <link name="right_camera_optical_frame">
    <inertial><mass value="0.01"/><inertia ixx="1e-6" ixy="0" ixz="0" iyy="1e-6" iyz="0" izz="1e-6"/></inertial>
  </link>
  <joint name="right_camera_optical_joint" type="fixed">
    <parent link="right_eye_tilt_link"/>
    <child link="right_camera_optical_frame"/>
    <origin xyz="0.03 0.0 0.0" rpy="-1.570796326795 0.0 -1.570796326795"/>
  </joint>
  <ros2_control name="active_vision_head" type="system">
    <hardware>
      <plugin>mock_components/GenericSystem</plugin>
      <param name="calculate_dynamics">true</param>
    </hardware>
    <joint name="neck_pan">
      <command_interface name="position">
        <param name="min">-0.5235987755982988</param>
        <param name="max">0.5235987755982988</param>
      </command_interface>
      <state_interface name="position">
        <param name="initial_value">0.0</param>
      </state_interface>
    </joint>
    <joint name="neck_tilt">
      <command_interface name="position">
        <param name="min">-0.5235987755982988</param>
        <param name="max">0.5235987755982988</param>
      </command_interface>
      <state_interface name="position">
        <param name="initial_value">0.0</param>
      </state_interface>
    </joint>
    <joint name="left_eye_pan">
      <command_interface name="position">
        <param name="min">-0.7853981633974483</param>
        <param name="max">0.7853981633974483</param>
      </command_interface>
      <state_interface name="position">
        <param name="initial_value">0.0</param>
      </state_interface>
    </joint>
    <joint name="left_eye_tilt">
      <command_interface name="position">
        <param name="min">-0.7853981633974483</param>
        <param name="max">0.7853981633974483</param>
      </command_interface>
      <state_interface name="position">
        <param name="initial_value">0.0</param>
      </state_interface>
    </joint>
    <joint name="right_eye_pan">
      <command_interface name="position">
        <param name="min">-0.7853981633974483</param>
        <param name="max">0.7853981633974483</param>
      </command_interface>
      <state_interface name="position">
        <param name="initial_value">0.0</param>
      </state_interface>
    </joint>
    <joint name="right_eye_tilt">
      <command_interface name="position">
        <param name="min">-0.7853981633974483</param>
        <param name="max">0.7853981633974483</param>
      </command_interface>
      <state_interface name="position">
        <param name="initial_value">0.0</param>
      </state_interface>
    </joint>
    <joint name="left_wheel">
      <command_interface name="position"/>
      <state_interface name="position">
        <param name="initial_value">0.0</param>
      </state_interface>
      <state_interface name="velocity">
        <param name="initial_value">0.0</param>
      </state_interface>
    </joint>
    <joint name="right_wheel">
      <command_interface name="position"/>
      <state_interface name="position">
        <param name="initial_value">0.0</param>
      </state_interface>
      <state_interface name="velocity">
        <param name="initial_value">0.0</param>
      </state_interface>
    </joint>
  </ros2_control>
</robot>
