<?xml version="1.0"?>
<!-- KUKA LBR iiwa 7 R800 with a ReFlex-TakkTile-2-like three-finger hand. See README.md for sources and frames. -->
<robot name="iiwa7_reflex">
  <link name="iiwa_link_0">
    <collision>
      <origin xyz="0 0 0.0775" rpy="0 0 0"/>
      <geometry><cylinder radius="0.11" length="0.155"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link_1">
    <collision>
      <origin xyz="0 0 0.25" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.19"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link_2">
    <collision>
      <origin xyz="0 -0.1 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link_3">
    <collision>
      <origin xyz="0 0 0.3" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link_4">
    <collision>
      <origin xyz="0 0.1 0" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.065" length="0.2"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link_5">
    <collision>
      <origin xyz="0 0 0.3" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link_6">
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link_7">
    <collision>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.09"/></geometry>
    </collision>
  </link>
  <link name="iiwa_link_ee"/>
  <joint name="iiwa_joint_1" type="revolute">
    <parent link="iiwa_link_0"/>
    <child link="iiwa_link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="300" velocity="1.7"/>
  </joint>
  <joint name="iiwa_joint_2" type="revolute">
    <parent link="iiwa_link_1"/>
    <child link="iiwa_link_2"/>
    <origin xyz="0 0 0.34" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" effort="300" velocity="1.7"/>
  </joint>
  <joint name="iiwa_joint_3" type="revolute">
    <parent link="iiwa_link_2"/>
    <child link="iiwa_link_3"/>
    <origin xyz="0 0 0.0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="300" velocity="1.7"/>
  </joint>
  <joint name="iiwa_joint_4" type="revolute">
    <parent link="iiwa_link_3"/>
    <child link="iiwa_link_4"/>
    <origin xyz="0 0 0.4" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" effort="300" velocity="1.7"/>
  </joint>
  <joint name="iiwa_joint_5" type="revolute">
    <parent link="iiwa_link_4"/>
    <child link="iiwa_link_5"/>
    <origin xyz="0 0 0.0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" effort="300" velocity="1.7"/>
  </joint>
  <joint name="iiwa_joint_6" type="revolute">
    <parent link="iiwa_link_5"/>
    <child link="iiwa_link_6"/>
    <origin xyz="0 0 0.4" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951023931953" upper="2.0943951023931953" effort="300" velocity="1.7"/>
  </joint>
  <joint name="iiwa_joint_7" type="revolute">
    <parent link="iiwa_link_6"/>
    <child link="iiwa_link_7"/>
    <origin xyz="0 0 0.0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543261909900767" upper="3.0543261909900767" effort="300" velocity="1.7"/>
  </joint>
  <joint name="iiwa_joint_ee" type="fixed">
    <parent link="iiwa_link_7"/>
    <child link="iiwa_link_ee"/>
    <origin xyz="0 0 0.126" rpy="0 0 0"/>
  </joint>
  <link name="reflex_palm">
    <collision>
      <origin xyz="0.0375 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.062" length="0.075"/></geometry>
    </collision>
  </link>
  <joint name="reflex_mount" type="fixed">
    <parent link="iiwa_link_ee"/>
    <child link="reflex_palm"/>
    <origin xyz="0 0 0" rpy="0 -1.5707963267948966 0"/>
  </joint>
  <link name="reflex_tcp"/>
  <joint name="reflex_tcp_joint" type="fixed">
    <parent link="reflex_palm"/>
    <child link="reflex_tcp"/>
    <origin xyz="0.12 0 0" rpy="0 0 0"/>
  </joint>
  <link name="reflex_finger_1_base"/>
  <joint name="reflex_preshape" type="revolute">
    <parent link="reflex_palm"/>
    <child link="reflex_finger_1_base"/>
    <origin xyz="0.075 0.03 0.05" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.5707963267948966" effort="10" velocity="1"/>
  </joint>
  <link name="reflex_proximal_1">
    <collision>
      <origin xyz="0.028 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><box size="0.018 0.024 0.056"/></geometry>
    </collision>
  </link>
  <joint name="reflex_flex_1" type="revolute">
    <parent link="reflex_finger_1_base"/>
    <child link="reflex_proximal_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="2.8" effort="10" velocity="2"/>
  </joint>
  <link name="reflex_distal_1">
    <collision>
      <origin xyz="0.0225 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><box size="0.016 0.022 0.045"/></geometry>
    </collision>
  </link>
  <joint name="reflex_distal_flex_1" type="revolute">
    <parent link="reflex_proximal_1"/>
    <child link="reflex_distal_1"/>
    <origin xyz="0.056 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="1.68" effort="10" velocity="2"/>
    <mimic joint="reflex_flex_1" multiplier="0.6" offset="0"/>
  </joint>
  <link name="reflex_finger_2_base"/>
  <joint name="reflex_preshape_2" type="revolute">
    <parent link="reflex_palm"/>
    <child link="reflex_finger_2_base"/>
    <origin xyz="0.075 -0.03 0.05" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.5707963267948966" upper="0" effort="10" velocity="1"/>
    <mimic joint="reflex_preshape" multiplier="-1" offset="0"/>
  </joint>
  <link name="reflex_proximal_2">
    <collision>
      <origin xyz="0.028 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><box size="0.018 0.024 0.056"/></geometry>
    </collision>
  </link>
  <joint name="reflex_flex_2" type="revolute">
    <parent link="reflex_finger_2_base"/>
    <child link="reflex_proximal_2"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="2.8" effort="10" velocity="2"/>
  </joint>
  <link name="reflex_distal_2">
    <collision>
      <origin xyz="0.0225 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><box size="0.016 0.022 0.045"/></geometry>
    </collision>
  </link>
  <joint name="reflex_distal_flex_2" type="revolute">
    <parent link="reflex_proximal_2"/>
    <child link="reflex_distal_2"/>
    <origin xyz="0.056 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="1.68" effort="10" velocity="2"/>
    <mimic joint="reflex_flex_2" multiplier="0.6" offset="0"/>
  </joint>
  <link name="reflex_finger_3_base"/>
  <joint name="reflex_finger_3_mount" type="fixed">
    <parent link="reflex_palm"/>
    <child link="reflex_finger_3_base"/>
    <origin xyz="0.075 0 -0.05" rpy="3.141592653589793 0 0"/>
  </joint>
  <link name="reflex_proximal_3">
    <collision>
      <origin xyz="0.028 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><box size="0.018 0.024 0.056"/></geometry>
    </collision>
  </link>
  <joint name="reflex_flex_3" type="revolute">
    <parent link="reflex_finger_3_base"/>
    <child link="reflex_proximal_3"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="2.8" effort="10" velocity="2"/>
  </joint>
  <link name="reflex_distal_3">
    <collision>
      <origin xyz="0.0225 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><box size="0.016 0.022 0.045"/></geometry>
    </collision>
  </link>
  <joint name="reflex_distal_flex_3" type="revolute">
    <parent link="reflex_proximal_3"/>
    <child link="reflex_distal_3"/>
    <origin xyz="0.056 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="1.68" effort="10" velocity="2"/>
    <mimic joint="reflex_flex_3" multiplier="0.6" offset="0"/>
  </joint>
</robot>
