<?xml version="1.0"?>
<robot name="chain15">
  <link name="base"/>
  <joint name="joint_1" type="revolute">
    <parent link="base"/><child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="10" velocity="5"/>
  </joint>
  <link name="link_1">
    <inertial>
      <origin xyz="0.05 0 0"/><mass value="0.5"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.000466667" iyz="0" izz="0.000466667"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/><child link="link_2"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="10" velocity="5"/>
  </joint>
  <link name="link_2">
    <inertial>
      <origin xyz="0.05 0 0"/><mass value="0.5"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.000466667" iyz="0" izz="0.000466667"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/><child link="link_3"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="10" velocity="5"/>
  </joint>
  <link name="link_3">
    <inertial>
      <origin xyz="0.05 0 0"/><mass value="0.5"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.000466667" iyz="0" izz="0.000466667"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="joint_4" type="revolute">
    <parent link="link_3"/><child link="link_4"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="10" velocity="5"/>
  </joint>
  <link name="link_4">
    <inertial>
      <origin xyz="0.05 0 0"/><mass value="0.5"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.000466667" iyz="0" izz="0.000466667"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/><child link="link_5"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="10" velocity="5"/>
  </joint>
  <link name="link_5">
    <inertial>
      <origin xyz="0.05 0 0"/><mass value="0.5"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.000466667" iyz="0" izz="0.000466667"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/><child link="link_6"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="10" velocity="5"/>
  </joint>
  <link name="link_6">
    <inertial>
      <origin xyz="0.05 0 0"/><mass value="0.5"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.000466667" iyz="0" izz="0.000466667"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="joint_7" type="revolute">
    <parent link="link_6"/><child link="link_7"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="10" velocity="5"/>
  </joint>
  <link name="link_7">
    <inertial>
      <origin xyz="0.05 0 0"/><mass value="0.5"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.000466667" iyz="0" izz="0.000466667"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="joint_8" type="revolute">
    <parent link="link_7"/><child link="link_8"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="10" velocity="5"/>
  </joint>
  <link name="link_8">
    <inertial>
      <origin xyz="0.05 0 0"/><mass value="0.5"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.000466667" iyz="0" izz="0.000466667"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="joint_9" type="revolute">
    <parent link="link_8"/><child link="link_9"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="10" velocity="5"/>
  </joint>
  <link name="link_9">
    <inertial>
      <origin xyz="0.05 0 0"/><mass value="0.5"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.000466667" iyz="0" izz="0.000466667"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="joint_10" type="revolute">
    <parent link="link_9"/><child link="link_10"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="10" velocity="5"/>
  </joint>
  <link name="link_10">
    <inertial>
      <origin xyz="0.05 0 0"/><mass value="0.5"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.000466667" iyz="0" izz="0.000466667"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="joint_11" type="revolute">
    <parent link="link_10"/><child link="link_11"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="10" velocity="5"/>
  </joint>
  <link name="link_11">
    <inertial>
      <origin xyz="0.05 0 0"/><mass value="0.5"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.000466667" iyz="0" izz="0.000466667"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="joint_12" type="revolute">
    <parent link="link_11"/><child link="link_12"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="10" velocity="5"/>
  </joint>
  <link name="link_12">
    <inertial>
      <origin xyz="0.05 0 0"/><mass value="0.5"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.000466667" iyz="0" izz="0.000466667"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="joint_13" type="revolute">
    <parent link="link_12"/><child link="link_13"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="10" velocity="5"/>
  </joint>
  <link name="link_13">
    <inertial>
      <origin xyz="0.05 0 0"/><mass value="0.5"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.000466667" iyz="0" izz="0.000466667"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="joint_14" type="revolute">
    <parent link="link_13"/><child link="link_14"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="10" velocity="5"/>
  </joint>
  <link name="link_14">
    <inertial>
      <origin xyz="0.05 0 0"/><mass value="0.5"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.000466667" iyz="0" izz="0.000466667"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="joint_15" type="revolute">
    <parent link="link_14"/><child link="link_15"/>
    <origin xyz="0.1 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="10" velocity="5"/>
  </joint>
  <link name="link_15">
    <inertial>
      <origin xyz="0.05 0 0"/><mass value="0.5"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.000466667" iyz="0" izz="0.000466667"/>
    </inertial>
    <visual>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </visual>
    <collision>
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.02" length="0.1"/></geometry>
    </collision>
  </link>
  <joint name="tip_joint" type="fixed">
    <parent link="link_15"/><child link="tip"/><origin xyz="0.1 0 0"/>
  </joint>
  <link name="tip"/>
</robot>
