<?xml version="1.0"?>
<robot name="coupled_ik_left_hand">
  <link name="palm_link"/>
  <link name="thumb_knuckle_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="thumb_proximal_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.0075" length="0.05415"/>
      </geometry>
      <origin xyz="0.0 0.0 0.027075" rpy="-0.0 -0.0 -1.5707963267948966"/>
      <material name="bone"/>
    </visual>
  </link>
  <link name="thumb_middle_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.0075" length="0.03803"/>
      </geometry>
      <origin xyz="0.0 0.0 0.019015" rpy="-0.0 -0.0 -1.5707963267948966"/>
      <material name="bone"/>
    </visual>
  </link>
  <link name="thumb_distal_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.0075" length="0.032388269481403296"/>
      </geometry>
      <origin xyz="-0.0025 0.0 0.016" rpy="0.154996741923941 -0.0 -1.5707963267948966"/>
      <material name="bone"/>
    </visual>
  </link>
  <link name="thumb_ee_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="index_knuckle_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="index_proximal_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.0075" length="0.046"/>
      </geometry>
      <origin xyz="0.0 0.0 0.023" rpy="-0.0 -0.0 -1.5707963267948966"/>
      <material name="bone"/>
    </visual>
  </link>
  <link name="index_middle_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.0075" length="0.027"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0135" rpy="-0.0 -0.0 -1.5707963267948966"/>
      <material name="bone"/>
    </visual>
  </link>
  <link name="index_distal_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.0075" length="0.02613981637272917"/>
      </geometry>
      <origin xyz="-0.0 0.00135 0.013" rpy="0.0 -0.1034752576297781 -1.5707963267948966"/>
      <material name="bone"/>
    </visual>
  </link>
  <link name="index_ee_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="middle_knuckle_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="middle_proximal_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.0075" length="0.0495"/>
      </geometry>
      <origin xyz="0.0 0.0 0.02475" rpy="-0.0 -0.0 -1.5707963267948966"/>
      <material name="bone"/>
    </visual>
  </link>
  <link name="middle_middle_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.0075" length="0.033"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0165" rpy="-0.0 -0.0 -1.5707963267948966"/>
      <material name="bone"/>
    </visual>
  </link>
  <link name="middle_distal_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.0075" length="0.02763222756130964"/>
      </geometry>
      <origin xyz="-0.0 0.00135 0.01375" rpy="0.0 -0.0978681502956326 -1.5707963267948966"/>
      <material name="bone"/>
    </visual>
  </link>
  <link name="middle_ee_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="ring_knuckle_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="ring_proximal_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.0075" length="0.048"/>
      </geometry>
      <origin xyz="0.0 0.0 0.024" rpy="-0.0 -0.0 -1.5707963267948966"/>
      <material name="bone"/>
    </visual>
  </link>
  <link name="ring_middle_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.0075" length="0.033"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0165" rpy="-0.0 -0.0 -1.5707963267948966"/>
      <material name="bone"/>
    </visual>
  </link>
  <link name="ring_distal_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.0075" length="0.027134664177026403"/>
      </geometry>
      <origin xyz="-0.0 0.00135 0.0135" rpy="0.0 -0.09966865249116202 -1.5707963267948966"/>
      <material name="bone"/>
    </visual>
  </link>
  <link name="ring_ee_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="little_knuckle_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <link name="little_proximal_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.0065" length="0.037"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0185" rpy="-0.0 -0.0 -1.5707963267948966"/>
      <material name="bone"/>
    </visual>
  </link>
  <link name="little_middle_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.0065" length="0.0215"/>
      </geometry>
      <origin xyz="0.0 0.0 0.01075" rpy="-0.0 -0.0 -1.5707963267948966"/>
      <material name="bone"/>
    </visual>
  </link>
  <link name="little_distal_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
    <visual>
      <geometry>
        <cylinder radius="0.0065" length="0.0246483265152018"/>
      </geometry>
      <origin xyz="-0.0 0.00135 0.01225" rpy="0.0 -0.10976116406604572 -1.5707963267948966"/>
      <material name="bone"/>
    </visual>
  </link>
  <link name="little_ee_link">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="0.01"/>
      <inertia ixx="1e-06" ixy="0.0" ixz="0.0" iyy="1e-06" iyz="0.0" izz="1e-06"/>
    </inertial>
  </link>
  <joint name="thumb_abduction_joint" type="revolute">
    <parent link="palm_link"/>
    <child link="thumb_knuckle_link"/>
    <origin xyz="-0.02475 -0.0125 0.0125" rpy="0.0 -0.624 0.0"/>
    <axis xyz="1.0 -0.0 -0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-0.5410520681182421" upper="1.0681415022205298"/>
  </joint>
  <joint name="thumb_proximal_joint" type="revolute">
    <parent link="thumb_knuckle_link"/>
    <child link="thumb_proximal_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 1.0 -0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-0.46984263463687354" upper="0.45989425790050587"/>
  </joint>
  <joint name="thumb_middle_joint" type="revolute">
    <parent link="thumb_proximal_link"/>
    <child link="thumb_middle_link"/>
    <origin xyz="0.0 0.0 0.05415" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 1.0 -0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-0.07679448708775051" upper="1.0471975511965976"/>
  </joint>
  <joint name="thumb_distal_joint" type="revolute">
    <parent link="thumb_middle_link"/>
    <child link="thumb_distal_link"/>
    <origin xyz="0.0 0.0 0.03803" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 1.0 -0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-0.20943951023931956" upper="1.53588974175501"/>
  </joint>
  <joint name="thumb_ee_joint" type="fixed">
    <parent link="thumb_distal_link"/>
    <child link="thumb_ee_link"/>
    <origin xyz="-0.005 0.0 0.032" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="index_abduction_joint" type="revolute">
    <parent link="palm_link"/>
    <child link="index_knuckle_link"/>
    <origin xyz="-0.02175 -0.002 0.099" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 1.0 -0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-0.3490658503988659" upper="0.3490658503988659"/>
  </joint>
  <joint name="index_proximal_joint" type="revolute">
    <parent link="index_knuckle_link"/>
    <child link="index_proximal_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 -0.0 -0.0"/>
    <limit effort="1.0" velocity="10.0" lower="0.0" upper="1.5707963267948966"/>
  </joint>
  <joint name="index_middle_joint" type="revolute">
    <parent link="index_proximal_link"/>
    <child link="index_middle_link"/>
    <origin xyz="0.0 0.0 0.046" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 -0.0 -0.0"/>
    <limit effort="1.0" velocity="10.0" lower="0.0" upper="2.181661564992912"/>
  </joint>
  <joint name="index_distal_joint" type="revolute">
    <parent link="index_middle_link"/>
    <child link="index_distal_link"/>
    <origin xyz="0.0 0.0 0.027" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 -0.0 -0.0"/>
    <limit effort="1.0" velocity="10.0" lower="0.0" upper="1.5707963267948966"/>
  </joint>
  <joint name="index_ee_joint" type="fixed">
    <parent link="index_distal_link"/>
    <child link="index_ee_link"/>
    <origin xyz="-0.0 0.0027 0.026" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="middle_abduction_joint" type="revolute">
    <parent link="palm_link"/>
    <child link="middle_knuckle_link"/>
    <origin xyz="0.002 0.0015 0.0955" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 1.0 -0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-0.3490658503988659" upper="0.3490658503988659"/>
  </joint>
  <joint name="middle_proximal_joint" type="revolute">
    <parent link="middle_knuckle_link"/>
    <child link="middle_proximal_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 -0.0 -0.0"/>
    <limit effort="1.0" velocity="10.0" lower="0.0" upper="1.5707963267948966"/>
  </joint>
  <joint name="middle_middle_joint" type="revolute">
    <parent link="middle_proximal_link"/>
    <child link="middle_middle_link"/>
    <origin xyz="0.0 0.0 0.0495" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 -0.0 -0.0"/>
    <limit effort="1.0" velocity="10.0" lower="0.0" upper="2.181661564992912"/>
  </joint>
  <joint name="middle_distal_joint" type="revolute">
    <parent link="middle_middle_link"/>
    <child link="middle_distal_link"/>
    <origin xyz="0.0 0.0 0.033" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 -0.0 -0.0"/>
    <limit effort="1.0" velocity="10.0" lower="0.0" upper="1.5707963267948966"/>
  </joint>
  <joint name="middle_ee_joint" type="fixed">
    <parent link="middle_distal_link"/>
    <child link="middle_ee_link"/>
    <origin xyz="-0.0 0.0027 0.0275" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="ring_abduction_joint" type="revolute">
    <parent link="palm_link"/>
    <child link="ring_knuckle_link"/>
    <origin xyz="0.02225 0.001 0.09" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 1.0 -0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-0.3490658503988659" upper="0.3490658503988659"/>
  </joint>
  <joint name="ring_proximal_joint" type="revolute">
    <parent link="ring_knuckle_link"/>
    <child link="ring_proximal_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 -0.0 -0.0"/>
    <limit effort="1.0" velocity="10.0" lower="0.0" upper="1.5707963267948966"/>
  </joint>
  <joint name="ring_middle_joint" type="revolute">
    <parent link="ring_proximal_link"/>
    <child link="ring_middle_link"/>
    <origin xyz="0.0 0.0 0.048" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 -0.0 -0.0"/>
    <limit effort="1.0" velocity="10.0" lower="0.0" upper="2.181661564992912"/>
  </joint>
  <joint name="ring_distal_joint" type="revolute">
    <parent link="ring_middle_link"/>
    <child link="ring_distal_link"/>
    <origin xyz="0.0 0.0 0.033" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 -0.0 -0.0"/>
    <limit effort="1.0" velocity="10.0" lower="0.0" upper="1.5707963267948966"/>
  </joint>
  <joint name="ring_ee_joint" type="fixed">
    <parent link="ring_distal_link"/>
    <child link="ring_ee_link"/>
    <origin xyz="-0.0 0.0027 0.027" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="little_abduction_joint" type="revolute">
    <parent link="palm_link"/>
    <child link="little_knuckle_link"/>
    <origin xyz="0.04175 -0.003 0.079" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 1.0 -0.0"/>
    <limit effort="1.0" velocity="10.0" lower="-0.3490658503988659" upper="0.3490658503988659"/>
  </joint>
  <joint name="little_proximal_joint" type="revolute">
    <parent link="little_knuckle_link"/>
    <child link="little_proximal_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 -0.0 -0.0"/>
    <limit effort="1.0" velocity="10.0" lower="0.0" upper="1.5707963267948966"/>
  </joint>
  <joint name="little_middle_joint" type="revolute">
    <parent link="little_proximal_link"/>
    <child link="little_middle_link"/>
    <origin xyz="0.0 0.0 0.037" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 -0.0 -0.0"/>
    <limit effort="1.0" velocity="10.0" lower="0.0" upper="2.181661564992912"/>
  </joint>
  <joint name="little_distal_joint" type="revolute">
    <parent link="little_middle_link"/>
    <child link="little_distal_link"/>
    <origin xyz="0.0 0.0 0.0215" rpy="0.0 -0.0 0.0"/>
    <axis xyz="1.0 -0.0 -0.0"/>
    <limit effort="1.0" velocity="10.0" lower="0.0" upper="1.5707963267948966"/>
  </joint>
  <joint name="little_ee_joint" type="fixed">
    <parent link="little_distal_link"/>
    <child link="little_ee_link"/>
    <origin xyz="-0.0 0.0027 0.0245" rpy="0.0 -0.0 0.0"/>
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
