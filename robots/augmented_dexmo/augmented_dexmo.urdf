<?xml version="1.0"?>
<robot name="augmented_dexmo_right">
  <link name="glove_base"/>
  <link name="thumb_rotate_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="thumb_split_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="thumb_top_bar_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.003" length="0.09"/>
      </geometry>
      <origin xyz="0.0 0.0 0.045" rpy="-0.0 -0.0 -1.5707963267948966"/>
      <material name="glove"/>
    </visual>
  </link>
  <link name="thumb_rod_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.003" length="0.07"/>
      </geometry>
      <origin xyz="0.0 0.0 0.035" rpy="-0.0 -0.0 -1.5707963267948966"/>
      <material name="sensor"/>
    </visual>
  </link>
  <link name="thumb_mount_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.003" length="0.02"/>
      </geometry>
      <origin xyz="-0.006 0.0 0.008" rpy="0.6435011087932844 -0.0 -1.5707963267948966"/>
      <material name="sensor"/>
    </visual>
  </link>
  <link name="thumbtip">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="index_split_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="index_top_bar_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.003" length="0.1"/>
      </geometry>
      <origin xyz="0.0 0.0 0.05" rpy="-0.0 -0.0 -1.5707963267948966"/>
      <material name="glove"/>
    </visual>
  </link>
  <link name="index_rod_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.003" length="0.08"/>
      </geometry>
      <origin xyz="0.0 0.0 0.04" rpy="-0.0 -0.0 -1.5707963267948966"/>
      <material name="sensor"/>
    </visual>
  </link>
  <link name="index_mount_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.003" length="0.01769180601295413"/>
      </geometry>
      <origin xyz="0.0 -0.006 0.0065" rpy="0.0 0.7454194762741583 -1.5707963267948966"/>
      <material name="sensor"/>
    </visual>
  </link>
  <link name="indextip">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="middle_split_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="middle_top_bar_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.003" length="0.1"/>
      </geometry>
      <origin xyz="0.0 0.0 0.05" rpy="-0.0 -0.0 -1.5707963267948966"/>
      <material name="glove"/>
    </visual>
  </link>
  <link name="middle_rod_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.003" length="0.09"/>
      </geometry>
      <origin xyz="0.0 0.0 0.045" rpy="-0.0 -0.0 -1.5707963267948966"/>
      <material name="sensor"/>
    </visual>
  </link>
  <link name="middle_mount_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.003" length="0.018439088914585774"/>
      </geometry>
      <origin xyz="0.0 -0.006 0.007" rpy="0.0 0.7086262721276703 -1.5707963267948966"/>
      <material name="sensor"/>
    </visual>
  </link>
  <link name="middletip">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="ring_split_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="ring_top_bar_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.003" length="0.1"/>
      </geometry>
      <origin xyz="0.0 0.0 0.05" rpy="-0.0 -0.0 -1.5707963267948966"/>
      <material name="glove"/>
    </visual>
  </link>
  <link name="ring_rod_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.003" length="0.09"/>
      </geometry>
      <origin xyz="0.0 0.0 0.045" rpy="-0.0 -0.0 -1.5707963267948966"/>
      <material name="sensor"/>
    </visual>
  </link>
  <link name="ring_mount_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.003" length="0.01769180601295413"/>
      </geometry>
      <origin xyz="0.0 -0.006 0.0065" rpy="0.0 0.7454194762741583 -1.5707963267948966"/>
      <material name="sensor"/>
    </visual>
  </link>
  <link name="ringtip">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="little_split_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="little_top_bar_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.003" length="0.09"/>
      </geometry>
      <origin xyz="0.0 0.0 0.045" rpy="-0.0 -0.0 -1.5707963267948966"/>
      <material name="glove"/>
    </visual>
  </link>
  <link name="little_rod_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.003" length="0.08"/>
      </geometry>
      <origin xyz="0.0 0.0 0.04" rpy="-0.0 -0.0 -1.5707963267948966"/>
      <material name="sensor"/>
    </visual>
  </link>
  <link name="little_mount_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.003" length="0.01697056274847714"/>
      </geometry>
      <origin xyz="0.0 -0.006 0.006" rpy="0.0 0.7853981633974483 -1.5707963267948966"/>
      <material name="sensor"/>
    </visual>
  </link>
  <link name="littletip">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <joint name="thumb_rotate_joint" type="revolute">
    <parent link="glove_base"/>
    <child link="thumb_rotate_link"/>
    <origin xyz="0.041196 -0.026 -0.045723" rpy="0.0 0.624 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="1.0" velocity="10.0" lower="-0.7853981633974483" upper="0.7853981633974483"/>
  </joint>
  <joint name="thumb_split_joint" type="revolute">
    <parent link="thumb_rotate_link"/>
    <child link="thumb_split_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-0.7853981633974483" upper="1.4835298641951802"/>
  </joint>
  <joint name="thumb_bend_joint" type="revolute">
    <parent link="thumb_split_link"/>
    <child link="thumb_top_bar_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-1.5707963267948966" upper="1.0471975511965976"/>
  </joint>
  <joint name="thumb_f_joint" type="revolute">
    <parent link="thumb_top_bar_link"/>
    <child link="thumb_rod_link"/>
    <origin xyz="0.0 0.0 0.09" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit effort="1.0" velocity="10.0" lower="0.0" upper="3.0543261909900767"/>
  </joint>
  <joint name="thumb_t_joint" type="revolute">
    <parent link="thumb_rod_link"/>
    <child link="thumb_mount_link"/>
    <origin xyz="0.0 0.0 0.07" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-2.0943951023931953" upper="1.5707963267948966"/>
  </joint>
  <joint name="thumb_tip_joint" type="fixed">
    <parent link="thumb_mount_link"/>
    <child link="thumbtip"/>
    <origin xyz="-0.012 0.0 0.016" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="index_split_joint" type="revolute">
    <parent link="glove_base"/>
    <child link="index_split_link"/>
    <origin xyz="0.02375 0.0095 0.0035" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-0.6981317007977318" upper="0.6981317007977318"/>
  </joint>
  <joint name="index_bend_joint" type="revolute">
    <parent link="index_split_link"/>
    <child link="index_top_bar_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-1.0471975511965976" upper="1.3089969389957472"/>
  </joint>
  <joint name="index_f_joint" type="revolute">
    <parent link="index_top_bar_link"/>
    <child link="index_rod_link"/>
    <origin xyz="0.0 0.0 0.1" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="1.0" velocity="10.0" lower="0.0" upper="3.0543261909900767"/>
  </joint>
  <joint name="index_t_joint" type="revolute">
    <parent link="index_rod_link"/>
    <child link="index_mount_link"/>
    <origin xyz="0.0 0.0 0.08" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-1.7453292519943295" upper="2.0943951023931953"/>
  </joint>
  <joint name="index_tip_joint" type="fixed">
    <parent link="index_mount_link"/>
    <child link="indextip"/>
    <origin xyz="0.0 -0.012 0.013" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="middle_split_joint" type="revolute">
    <parent link="glove_base"/>
    <child link="middle_split_link"/>
    <origin xyz="0.0 0.013 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-0.6981317007977318" upper="0.6981317007977318"/>
  </joint>
  <joint name="middle_bend_joint" type="revolute">
    <parent link="middle_split_link"/>
    <child link="middle_top_bar_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-1.0471975511965976" upper="1.3089969389957472"/>
  </joint>
  <joint name="middle_f_joint" type="revolute">
    <parent link="middle_top_bar_link"/>
    <child link="middle_rod_link"/>
    <origin xyz="0.0 0.0 0.1" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="1.0" velocity="10.0" lower="0.0" upper="3.0543261909900767"/>
  </joint>
  <joint name="middle_t_joint" type="revolute">
    <parent link="middle_rod_link"/>
    <child link="middle_mount_link"/>
    <origin xyz="0.0 0.0 0.09" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-1.7453292519943295" upper="2.0943951023931953"/>
  </joint>
  <joint name="middle_tip_joint" type="fixed">
    <parent link="middle_mount_link"/>
    <child link="middletip"/>
    <origin xyz="0.0 -0.012 0.014" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="ring_split_joint" type="revolute">
    <parent link="glove_base"/>
    <child link="ring_split_link"/>
    <origin xyz="-0.02025 0.0125 -0.0055" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-0.6981317007977318" upper="0.6981317007977318"/>
  </joint>
  <joint name="ring_bend_joint" type="revolute">
    <parent link="ring_split_link"/>
    <child link="ring_top_bar_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-1.0471975511965976" upper="1.3089969389957472"/>
  </joint>
  <joint name="ring_f_joint" type="revolute">
    <parent link="ring_top_bar_link"/>
    <child link="ring_rod_link"/>
    <origin xyz="0.0 0.0 0.1" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="1.0" velocity="10.0" lower="0.0" upper="3.0543261909900767"/>
  </joint>
  <joint name="ring_t_joint" type="revolute">
    <parent link="ring_rod_link"/>
    <child link="ring_mount_link"/>
    <origin xyz="0.0 0.0 0.09" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-1.7453292519943295" upper="2.0943951023931953"/>
  </joint>
  <joint name="ring_tip_joint" type="fixed">
    <parent link="ring_mount_link"/>
    <child link="ringtip"/>
    <origin xyz="0.0 -0.012 0.013" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="little_split_joint" type="revolute">
    <parent link="glove_base"/>
    <child link="little_split_link"/>
    <origin xyz="-0.03975 0.0085 -0.0165" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-0.6981317007977318" upper="0.6981317007977318"/>
  </joint>
  <joint name="little_bend_joint" type="revolute">
    <parent link="little_split_link"/>
    <child link="little_top_bar_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-1.0471975511965976" upper="1.3089969389957472"/>
  </joint>
  <joint name="little_f_joint" type="revolute">
    <parent link="little_top_bar_link"/>
    <child link="little_rod_link"/>
    <origin xyz="0.0 0.0 0.09" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="1.0" velocity="10.0" lower="0.0" upper="3.0543261909900767"/>
  </joint>
  <joint name="little_t_joint" type="revolute">
    <parent link="little_rod_link"/>
    <child link="little_mount_link"/>
    <origin xyz="0.0 0.0 0.08" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-1.7453292519943295" upper="2.0943951023931953"/>
  </joint>
  <joint name="little_tip_joint" type="fixed">
    <parent link="little_mount_link"/>
    <child link="littletip"/>
    <origin xyz="0.0 -0.012 0.012" rpy="0.0 -0.0 0.0"/>
  </joint>
  <material name="bone">
    <color rgba="0.93 0.8 0.69 1.0"/>
  </material>
  <material name="glove">
    <color rgba="0.25 0.25 0.28 1.0"/>
  </material>
  <material name="sensor">
    <color rgba="0.8 0.15 0.15 1.0"/>
  </material>
</robot>
