# Parameters of the RDJ-DA graph for rdja-stack (ROS 2 parameter-file format):
#   rdja-stack --mechanism rdja --sim --params stack_rdja.yaml
# Every value shown is the node's default; edit what you need. SI units.
can_motor_driver:
  ros__parameters:
    hardware: nagai2011            # hardware file of rdja_drivers (drives, PDO mapping)
    command_timeout: 0.1           # s without a fresh command before the drives stop (stop_reaction: hold)

spring_deflection_estimator:
  ros__parameters:
    mechanism: rdja
    parameter_set: nagai2011
    spring_zero: 0.0               # rad, q_A2 with the springs relaxed (~/calibrate_spring_zero sets it)
    observer_bandwidth: 2000.0     # rad/s, external-torque observer (ten times omega_n,max = 203 rad/s)
    velocity_cutoff: 250.0         # Hz, model-based velocity filter (0: none)
    velocity_source: difference    # the drives' velocity is a position difference over the SYNC interval
    torque_sensor_topic: ""        # WrenchStamped topic of an output torque sensor; empty: the observer
    input_timeout: 0.5             # s without actuator_states before the diagnostics say stale

impedance_controller:
  ros__parameters:
    parameter_set: nagai2011       # alpha, limits and inertias of the joint; alpha must match it
    Kd: 50.0                       # N m/rad, desired output stiffness, [Kd_min, Kd_max] = [50, 500]
    zeta: 0.7                      # output damping ratio, (0, 2]
    zeta1: 0.7                     # actuator-1 damping ratio, (0, 2]
    ramp_time: 0.25                # s, a live gain change takes this long (smoothstep)
    input_timeout: 0.1             # s without estimator samples before the command is zeroed
    delay_compensation: true       # apply eq. 42 to the state predicted 1.5 SYNC periods ahead
