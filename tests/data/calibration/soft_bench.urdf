<?xml version="1.0"?>
<!--
  The bench of the test plant file soft_bench.yaml (rdja-calibrate's second mismatched plant): rdja_bench.urdf
  with other inertias, as another build of the bench might weigh. SI units. Kinematics and limits are the
  design's (r1 = 0.5, r2 = 1.0, N1 = 60, N2 = 24):
    output     M_J0  = 1.08e-2 kg m^2  (+8 %: a heavier output link with a tool flange)
    pulley_I   M_I0  = 9.58e-5 kg m^2  (nominal)
    pulley_A1  M_A01 = 1.10e-4 kg m^2  (+10 %)
    pulley_A2  M_A02 = 1.90e-4 kg m^2  (-5 %: a lighter spring pulley)
-->
<robot name="soft_bench">
  <link name="base_link"/>

  <link name="pulley_A1">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.20"/>
      <inertia ixx="1.1e-4" ixy="0" ixz="0" iyy="1.1e-4" iyz="0" izz="1.1e-4"/>
    </inertial>
  </link>
  <joint name="actuator1" type="revolute">
    <parent link="base_link"/>
    <child link="pulley_A1"/>
    <origin xyz="-0.08 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="41.52" velocity="67.5"/>
  </joint>

  <link name="pulley_A2">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.30"/>
      <inertia ixx="1.9e-4" ixy="0" ixz="0" iyy="1.9e-4" iyz="0" izz="1.9e-4"/>
    </inertial>
  </link>
  <joint name="actuator2" type="revolute">
    <parent link="base_link"/>
    <child link="pulley_A2"/>
    <origin xyz="0.08 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- the spring stroke: |q_A2| <= L_s / (2 R_k) = 0.0225 / 0.068 rad (eq. 44) -->
    <limit lower="-0.33088" upper="0.33088" effort="16.608" velocity="168.75"/>
  </joint>

  <link name="pulley_I">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="9.58e-5" ixy="0" ixz="0" iyy="9.58e-5" iyz="0" izz="9.58e-5"/>
    </inertial>
  </link>
  <joint name="pulley_I" type="revolute">
    <parent link="base_link"/>
    <child link="pulley_I"/>
    <origin xyz="0 0 0.05" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.2832" upper="6.2832" effort="100" velocity="100"/>
  </joint>

  <link name="output_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.50"/>
      <inertia ixx="1.08e-2" ixy="0" ixz="0" iyy="1.08e-2" iyz="0" izz="1.08e-2"/>
    </inertial>
  </link>
  <joint name="output" type="revolute">
    <parent link="base_link"/>
    <child link="output_link"/>
    <origin xyz="0 0 0.10" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1416" upper="3.1416" effort="100" velocity="40"/>
  </joint>

  <!-- Motor 1 through a three-stage reduction N1 = 60 onto pulley A1 (eq. 34-35). -->
  <transmission name="drive1">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="actuator1">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="motor1">
      <mechanicalReduction>60</mechanicalReduction>
    </actuator>
  </transmission>

  <!-- Motor 2 through a two-stage reduction N2 = 24 onto pulley A2 (eq. 34-35). -->
  <transmission name="drive2">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="actuator2">
      <hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface>
    </joint>
    <actuator name="motor2">
      <mechanicalReduction>24</mechanicalReduction>
    </actuator>
  </transmission>

  <!-- The pulley loop: pulley ratios r1 = R1/R_I1 and r2 = R2/R_I2 (eq. 31-33). -->
  <transmission name="pulley_loop">
    <type>rdja_description/PulleyDifferential</type>
    <joint name="output"/>
    <joint name="pulley_I"/>
    <actuator name="actuator1">
      <pulleyRatio>0.5</pulleyRatio>
    </actuator>
    <actuator name="actuator2">
      <pulleyRatio>1.0</pulleyRatio>
    </actuator>
  </transmission>
</robot>
