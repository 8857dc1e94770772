<?xml version="1.0"?>
<!-- Fairino FR5, kinematics only: joint origins, axes and limits from FAIR-INNOVATION/frcobot_ros2 fairino_description/urdf/fairino5_v6.urdf @e748582. The URDF has no tool flange joint: the tip is wrist3_link (add the flange offset from the controller's DH compensation as a tool transform). -->
<robot name="fr5">
  <link name="base_link"/>
  <link name="shoulder_link"/>
  <link name="upperarm_link"/>
  <link name="forearm_link"/>
  <link name="wrist1_link"/>
  <link name="wrist2_link"/>
  <link name="wrist3_link"/>
  <joint name="j1" type="revolute">
    <parent link="base_link"/>
    <child link="shoulder_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543" upper="3.0543" effort="150" velocity="3.15"/>
  </joint>
  <joint name="j2" type="revolute">
    <parent link="shoulder_link"/>
    <child link="upperarm_link"/>
    <origin xyz="0 0 0.152" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.6251" upper="1.4835" effort="150" velocity="3.15"/>
  </joint>
  <joint name="j3" type="revolute">
    <parent link="upperarm_link"/>
    <child link="forearm_link"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8274" upper="2.8274" effort="150" velocity="3.15"/>
  </joint>
  <joint name="j4" type="revolute">
    <parent link="forearm_link"/>
    <child link="wrist1_link"/>
    <origin xyz="-0.39501 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.6251" upper="1.4835" effort="28" velocity="3.2"/>
  </joint>
  <joint name="j5" type="revolute">
    <parent link="wrist1_link"/>
    <child link="wrist2_link"/>
    <origin xyz="0 0 0.1021" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543" upper="3.0543" effort="28" velocity="3.2"/>
  </joint>
  <joint name="j6" type="revolute">
    <parent link="wrist2_link"/>
    <child link="wrist3_link"/>
    <origin xyz="0 0 0.102" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543" upper="3.0543" effort="28" velocity="3.2"/>
  </joint>
</robot>
