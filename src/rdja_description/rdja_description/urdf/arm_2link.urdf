<?xml version="1.0"?>
<!--
  Two-link planar arm of Salvucci and Koseki (1m2b, Fig. 1), moving in the horizontal x-y plane
  (gravity along -z does no work on it). L1 = L2 = 1 m (Table I). SI units.

  The paper gives no masses. Assumed here: link 1 is a 1.2 kg aluminium tube carrying the joint-2
  pulleys, link 2 a 0.8 kg tube; both are modelled as uniform rods (I_zz = m L^2 / 12 about the centre).
  Joint axes are +z; theta = 0 points link 1 along +x.
-->
<robot name="arm_2link">
  <link name="base_link"/>

  <link name="link1">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="1.0e-3" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/>
    </inertial>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="20" velocity="6"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.5 0 0" rpy="0 0 0"/>
      <mass value="0.8"/>
      <inertia ixx="6.0e-4" ixy="0" ixz="0" iyy="0.0666667" iyz="0" izz="0.0666667"/>
    </inertial>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.0" upper="3.1416" effort="20" velocity="6"/>
  </joint>

  <link name="end_effector"/>
  <joint name="end_effector_fixed" type="fixed">
    <parent link="link2"/>
    <child link="end_effector"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
  </joint>
</robot>
