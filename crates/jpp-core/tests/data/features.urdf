<?xml version="1.0"?>
<!-- Exercises what users' URDFs contain: continuous, prismatic, mimic and
     fixed joints, rpy origins, package:// and relative meshes, and tags
     jpp ignores (gazebo, transmission). -->
<robot name="features">
  <link name="base"/>
  <link name="turntable">
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><mesh filename="package://demo_pkg/meshes/link.stl" scale="1 1 2"/></geometry>
    </collision>
  </link>
  <link name="slider">
    <collision><geometry><mesh filename="pkgs/demo_pkg/meshes/link.stl"/></geometry></collision>
  </link>
  <link name="finger_a"/>
  <link name="finger_b"/>
  <joint name="spin" type="continuous">
    <parent link="base"/><child link="turntable"/>
    <origin xyz="0 0 0.1" rpy="0 0 0.3"/>
    <axis xyz="0 0 1"/>
  </joint>
  <joint name="lift" type="prismatic">
    <parent link="turntable"/><child link="slider"/>
    <origin xyz="0.2 0 0" rpy="0.1 0.2 0.3"/>
    <axis xyz="0 0 1"/>
    <limit lower="0" upper="0.5" effort="1" velocity="1"/>
  </joint>
  <joint name="grip" type="revolute">
    <parent link="slider"/><child link="finger_a"/>
    <origin xyz="0 0.02 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <joint name="grip_mirror" type="revolute">
    <parent link="finger_a"/><child link="finger_b"/>
    <origin xyz="0 0.05 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/>
    <mimic joint="grip" multiplier="-2" offset="0.1"/>
  </joint>
  <gazebo reference="slider"><material>Gazebo/Grey</material></gazebo>
  <transmission name="t"><type>transmission_interface/SimpleTransmission</type></transmission>
</robot>
