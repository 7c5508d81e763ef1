# Parameters of the 1m2b arm graph for rdja-stack (ROS 2 parameter-file format):
#   rdja-stack --mechanism arm --sim --params stack_arm.yaml
# Every value shown is the node's default; edit what you need. SI units.
can_motor_driver:
  ros__parameters:
    hardware: salvucci2013         # hardware file of rdja_drivers: three drives in cyclic synchronous position
    command_timeout: 0.1           # s without a fresh set-point before the drives hold where they are

spring_deflection_estimator:
  ros__parameters:
    mechanism: arm
    parameter_set: salvucci2013
    pair_tolerance: 0.0002         # s, largest stamp difference between arm/actuator_states and arm/joint_states

arm_1m2b_controller:
  ros__parameters:
    parameter_set: salvucci2013
    co_contraction: 5.0            # N, [5, 100]: the end-effector stiffness level (live)
    elbow: positive                # inverse-kinematics branch: theta2 > 0
    max_motor_speed: 2.0           # rad/s, largest set-point speed of any motor (one set-point per drive sample)
