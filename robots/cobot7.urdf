<?xml version='1.0' encoding='utf-8'?>
<!-- compiled by projik.model.urdf from the DH table of 'cobot7'; digest f7326a2d09ccd2d809b4d9c1208ed0ddbbf441a3c94e78ccde59aa95cc717012 -->
<robot name="cobot7">
  <link name="base_link">
    <visual name="base_link_joint">
      <geometry>
        <sphere radius="0.06899999999999999"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="projik_dark">
        <color rgba="0.25 0.27 0.3 1.0"/>
      </material>
    </visual>
    <collision name="base_link_joint">
      <geometry>
        <sphere radius="0.06899999999999999"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="joint1_link">
    <inertial>
      <origin xyz="0.0 0.0 0.14" rpy="0.0 -0.0 0.0"/>
      <mass value="3.0"/>
      <inertia ixx="0.022300000000000004" ixy="0.0" ixz="0.0" iyy="0.022300000000000004" iyz="0.0" izz="0.0054"/>
    </inertial>
    <visual name="joint1_link_joint">
      <geometry>
        <sphere radius="0.06899999999999999"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="projik_dark">
        <color rgba="0.25 0.27 0.3 1.0"/>
      </material>
    </visual>
    <visual name="joint1_link_body">
      <geometry>
        <cylinder radius="0.06" length="0.28"/>
      </geometry>
      <origin xyz="0.0 0.0 0.14" rpy="0.0 -0.0 0.0"/>
      <material name="projik_accent">
        <color rgba="0.95 0.55 0.15 1.0"/>
      </material>
    </visual>
    <collision name="joint1_link_joint">
      <geometry>
        <sphere radius="0.06899999999999999"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
    <collision name="joint1_link_body">
      <geometry>
        <cylinder radius="0.06" length="0.28"/>
      </geometry>
      <origin xyz="0.0 0.0 0.14" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="joint2_link">
    <inertial>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 -0.0 0.0"/>
      <mass value="3.0"/>
      <inertia ixx="0.005200000000000001" ixy="0.0" ixz="0.0" iyy="0.005200000000000001" iyz="0.0" izz="0.0054"/>
    </inertial>
    <visual name="joint2_link_joint">
      <geometry>
        <sphere radius="0.06899999999999999"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="projik_dark">
        <color rgba="0.25 0.27 0.3 1.0"/>
      </material>
    </visual>
    <visual name="joint2_link_body">
      <geometry>
        <cylinder radius="0.06" length="0.1"/>
      </geometry>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 -0.0 0.0"/>
      <material name="projik_light">
        <color rgba="0.82 0.84 0.86 1.0"/>
      </material>
    </visual>
    <collision name="joint2_link_joint">
      <geometry>
        <sphere radius="0.06899999999999999"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
    <collision name="joint2_link_body">
      <geometry>
        <cylinder radius="0.06" length="0.1"/>
      </geometry>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="joint3_link">
    <inertial>
      <origin xyz="0.0 0.0 0.165" rpy="0.0 -0.0 0.0"/>
      <mass value="2.5"/>
      <inertia ixx="0.024250000000000004" ixy="0.0" ixz="0.0" iyy="0.024250000000000004" iyz="0.0" izz="0.0031250000000000006"/>
    </inertial>
    <visual name="joint3_link_joint">
      <geometry>
        <sphere radius="0.057499999999999996"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="projik_dark">
        <color rgba="0.25 0.27 0.3 1.0"/>
      </material>
    </visual>
    <visual name="joint3_link_body">
      <geometry>
        <cylinder radius="0.05" length="0.33"/>
      </geometry>
      <origin xyz="0.0 0.0 0.165" rpy="0.0 -0.0 0.0"/>
      <material name="projik_accent">
        <color rgba="0.95 0.55 0.15 1.0"/>
      </material>
    </visual>
    <collision name="joint3_link_joint">
      <geometry>
        <sphere radius="0.057499999999999996"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
    <collision name="joint3_link_body">
      <geometry>
        <cylinder radius="0.05" length="0.33"/>
      </geometry>
      <origin xyz="0.0 0.0 0.165" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="joint4_link">
    <inertial>
      <origin xyz="0.0 0.0 -0.05" rpy="0.0 -0.0 0.0"/>
      <mass value="2.5"/>
      <inertia ixx="0.003645833333333334" ixy="0.0" ixz="0.0" iyy="0.003645833333333334" iyz="0.0" izz="0.0031250000000000006"/>
    </inertial>
    <visual name="joint4_link_joint">
      <geometry>
        <sphere radius="0.057499999999999996"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="projik_dark">
        <color rgba="0.25 0.27 0.3 1.0"/>
      </material>
    </visual>
    <visual name="joint4_link_body">
      <geometry>
        <cylinder radius="0.05" length="0.1"/>
      </geometry>
      <origin xyz="0.0 0.0 -0.05" rpy="3.141592653589793 -0.0 0.0"/>
      <material name="projik_light">
        <color rgba="0.82 0.84 0.86 1.0"/>
      </material>
    </visual>
    <collision name="joint4_link_joint">
      <geometry>
        <sphere radius="0.057499999999999996"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
    <collision name="joint4_link_body">
      <geometry>
        <cylinder radius="0.05" length="0.1"/>
      </geometry>
      <origin xyz="0.0 0.0 -0.05" rpy="3.141592653589793 -0.0 0.0"/>
    </collision>
  </link>
  <link name="joint5_link">
    <inertial>
      <origin xyz="0.0 0.0 0.16" rpy="0.0 -0.0 0.0"/>
      <mass value="2.0"/>
      <inertia ixx="0.018079166666666667" ixy="0.0" ixz="0.0" iyy="0.018079166666666667" iyz="0.0" izz="0.002025"/>
    </inertial>
    <visual name="joint5_link_joint">
      <geometry>
        <sphere radius="0.05175"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="projik_dark">
        <color rgba="0.25 0.27 0.3 1.0"/>
      </material>
    </visual>
    <visual name="joint5_link_body">
      <geometry>
        <cylinder radius="0.045" length="0.32"/>
      </geometry>
      <origin xyz="0.0 0.0 0.16" rpy="0.0 -0.0 0.0"/>
      <material name="projik_accent">
        <color rgba="0.95 0.55 0.15 1.0"/>
      </material>
    </visual>
    <collision name="joint5_link_joint">
      <geometry>
        <sphere radius="0.05175"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
    <collision name="joint5_link_body">
      <geometry>
        <cylinder radius="0.045" length="0.32"/>
      </geometry>
      <origin xyz="0.0 0.0 0.16" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="joint6_link">
    <inertial>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 -0.0 0.0"/>
      <mass value="1.5"/>
      <inertia ixx="0.0018500000000000003" ixy="0.0" ixz="0.0" iyy="0.0018500000000000003" iyz="0.0" izz="0.0012000000000000001"/>
    </inertial>
    <visual name="joint6_link_joint">
      <geometry>
        <sphere radius="0.046"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="projik_dark">
        <color rgba="0.25 0.27 0.3 1.0"/>
      </material>
    </visual>
    <visual name="joint6_link_body">
      <geometry>
        <cylinder radius="0.04" length="0.1"/>
      </geometry>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 -0.0 0.0"/>
      <material name="projik_light">
        <color rgba="0.82 0.84 0.86 1.0"/>
      </material>
    </visual>
    <collision name="joint6_link_joint">
      <geometry>
        <sphere radius="0.046"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
    <collision name="joint6_link_body">
      <geometry>
        <cylinder radius="0.04" length="0.1"/>
      </geometry>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="joint7_link">
    <inertial>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 -0.0 0.0"/>
      <mass value="0.5"/>
      <inertia ixx="0.0005697916666666668" ixy="0.0" ixz="0.0" iyy="0.0005697916666666668" iyz="0.0" izz="0.00030625000000000004"/>
    </inertial>
    <visual name="joint7_link_joint">
      <geometry>
        <sphere radius="0.04025"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="projik_dark">
        <color rgba="0.25 0.27 0.3 1.0"/>
      </material>
    </visual>
    <visual name="joint7_link_body">
      <geometry>
        <cylinder radius="0.035" length="0.1"/>
      </geometry>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 -0.0 0.0"/>
      <material name="projik_accent">
        <color rgba="0.95 0.55 0.15 1.0"/>
      </material>
    </visual>
    <collision name="joint7_link_joint">
      <geometry>
        <sphere radius="0.04025"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
    <collision name="joint7_link_body">
      <geometry>
        <cylinder radius="0.035" length="0.1"/>
      </geometry>
      <origin xyz="0.0 0.0 0.05" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="ee">
    <visual name="ee_tip">
      <geometry>
        <sphere radius="0.0175"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="projik_dark">
        <color rgba="0.25 0.27 0.3 1.0"/>
      </material>
    </visual>
    <collision name="ee_tip">
      <geometry>
        <sphere radius="0.0175"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="joint1_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="176.0" velocity="1.710422666954443" lower="-2.9670597283903604" upper="2.9670597283903604"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="joint1_link"/>
    <child link="joint2_link"/>
    <origin xyz="0.0 0.0 0.28" rpy="1.5707963267948966 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="176.0" velocity="1.710422666954443" lower="-2.0943951023931953" upper="2.0943951023931953"/>
  </joint>
  <joint name="joint3" type="revolute">
    <parent link="joint2_link"/>
    <child link="joint3_link"/>
    <origin xyz="0.0 0.0 0.1" rpy="1.5707963267948966 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="110.0" velocity="1.7453292519943295" lower="-2.9670597283903604" upper="2.9670597283903604"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="joint3_link"/>
    <child link="joint4_link"/>
    <origin xyz="0.0 0.0 0.33" rpy="-1.5707963267948966 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="110.0" velocity="2.2689280275926285" lower="-2.0943951023931953" upper="2.0943951023931953"/>
  </joint>
  <joint name="joint5" type="revolute">
    <parent link="joint4_link"/>
    <child link="joint5_link"/>
    <origin xyz="0.0 0.0 -0.1" rpy="1.5707963267948966 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="110.0" velocity="2.443460952792061" lower="-2.9670597283903604" upper="2.9670597283903604"/>
  </joint>
  <joint name="joint6" type="revolute">
    <parent link="joint5_link"/>
    <child link="joint6_link"/>
    <origin xyz="0.0 0.0 0.32" rpy="-1.5707963267948966 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="40.0" velocity="3.141592653589793" lower="-2.0943951023931953" upper="2.0943951023931953"/>
  </joint>
  <joint name="joint7" type="revolute">
    <parent link="joint6_link"/>
    <child link="joint7_link"/>
    <origin xyz="0.0 0.0 0.1" rpy="1.5707963267948966 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="40.0" velocity="3.141592653589793" lower="-3.0543261909900763" upper="3.0543261909900763"/>
  </joint>
  <joint name="ee_fixed" type="fixed">
    <parent link="joint7_link"/>
    <child link="ee"/>
    <origin xyz="0.0 0.0 0.1" rpy="0.0 -0.0 0.0"/>
  </joint>
  <material name="projik_light">
    <color rgba="0.82 0.84 0.86 1.0"/>
  </material>
  <material name="projik_accent">
    <color rgba="0.95 0.55 0.15 1.0"/>
  </material>
  <material name="projik_dark">
    <color rgba="0.25 0.27 0.3 1.0"/>
  </material>
</robot>
