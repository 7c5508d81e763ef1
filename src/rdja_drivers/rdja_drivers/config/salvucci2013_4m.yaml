# Hardware file of the 4m two-link arm (Salvucci and Koseki, Fig. 1(a)): four CiA 402 drives in cyclic
# synchronous position on one 1 Mbit/s CAN bus, a flexor and an extensor motor on each joint, plus two joint
# encoders read through the flexors' additional position input (0x60E4). As in salvucci2013 (the 1m2b arm)
# the motor torque limit (10 N m) comes from the parameter set, the motors turn the pulleys r_m directly
# (gear ratio 1), and the values the paper does not give are the same assumptions, marked "assumption".
# SI units.
name: salvucci2013_4m
mechanism: arm4m
parameter_set: salvucci2013_4m
mode: csp                    # 0x6060 = 8: the arm controller commands motor angles

rpdo_timeout: 0.25           # s, RPDO deadline monitoring (see nagai2011.yaml)

# SYNC every 2 ms: four drives with 32-bit positions both ways do not fit a 1 ms cycle on 1 Mbit/s (at
# 1 ms the mapping below is 97.5 % of the bus before the event-driven TPDO2; the 1m2b's three drives are
# 76.4 %). The arm's modes are below 2 Hz and the drives' position loop at 50 Hz, so 500 set-points a
# second lose nothing (the 1m2b controller moves a motor by at most 4 mrad a SYNC at 2 rad/s).
sync_period: 0.002           # s

motor:                       # assumption (as salvucci2013): the paper gives only the 10 N m torque limit
  speed_max: 20.0            # rad/s at the pulley (2 m/s of cable on r_m = 0.1 m)
  power_max: 200.0           # W (10 N m at 20 rad/s)

# PDO mapping, sized for a 2 ms SYNC on 1 Mbit/s (worst-case bit stuffing, 11-bit ids):
#   SYNC 55 + 4 x RPDO1 (4 bytes) 95 + 4 x TPDO1 (8 bytes) 135 = 975 bit per cycle, plus the event-driven
#   TPDO2 of flexor1 and flexor2 (4 bytes, 95 bit) every 10 ms: 506.5 kbit/s = 50.7 % of the bus.
# The flexors' TPDO1 carry the motor position and the joint encoder (8 bytes); their statusword and torque
# go in TPDO2, sent on a change of the statusword and every 10 ms. The extensors have no joint encoder, so
# their TPDO1 holds position, torque and statusword.
drives:
  flexor1:
    node_id: 1
    counts_per_rev: 65536    # assumption: 16-bit absolute encoder on the motor
    rated_torque: 5.0        # N m, 0x6076 (assumption: half the limit, 0x6072 = 2000 thousandths)
    direction: 1
    zero_offset: 0
    rpdo1: [target_position]
    eds: cia402_generic.eds  # the generic CiA 402 drive (a vendor's EDS/DCF on hardware)
    tpdo1: [position_actual, additional_position]
    tpdo2: [statusword, torque_actual]
    tpdo2_event_timer: 0.01  # s
  extensor1:
    node_id: 2
    counts_per_rev: 65536    # assumption: 16-bit absolute encoder on the motor
    rated_torque: 5.0        # N m, 0x6076 (assumption: half the limit, 0x6072 = 2000 thousandths)
    direction: 1
    zero_offset: 0
    rpdo1: [target_position]
    eds: cia402_generic.eds  # the generic CiA 402 drive (a vendor's EDS/DCF on hardware)
    tpdo1: [position_actual, torque_actual, statusword]
  flexor2:
    node_id: 3
    counts_per_rev: 65536    # assumption: 16-bit absolute encoder on the motor
    rated_torque: 5.0        # N m, 0x6076 (assumption: half the limit, 0x6072 = 2000 thousandths)
    direction: 1
    zero_offset: 0
    rpdo1: [target_position]
    eds: cia402_generic.eds  # the generic CiA 402 drive (a vendor's EDS/DCF on hardware)
    tpdo1: [position_actual, additional_position]
    tpdo2: [statusword, torque_actual]
    tpdo2_event_timer: 0.01  # s
  extensor2:
    node_id: 4
    counts_per_rev: 65536    # assumption: 16-bit absolute encoder on the motor
    rated_torque: 5.0        # N m, 0x6076 (assumption: half the limit, 0x6072 = 2000 thousandths)
    direction: 1
    zero_offset: 0
    rpdo1: [target_position]
    eds: cia402_generic.eds  # the generic CiA 402 drive (a vendor's EDS/DCF on hardware)
    tpdo1: [position_actual, torque_actual, statusword]

joint_encoders:              # assumption: 19-bit absolute encoders on the joints
  joint1:
    drive: flexor1
    counts_per_rev: 524288
    direction: 1
    zero_offset: 0
  joint2:
    drive: flexor2
    counts_per_rev: 524288
    direction: 1
    zero_offset: 0

sim:
  # Assumptions, the same as the 1m2b arm's (the paper gives no motor dynamics): a geared motor of
  # 2e-3 kg m^2 at the pulley and the drives' position loop at about 50 Hz (kp = J w^2, kd = 2 zeta J w with zeta = 0.7, integral corner
  # 10 rad/s); light viscous friction in motors and joints.
  motor_inertia: 2.0e-3      # kg m^2
  motor_damping: 1.0e-3      # N m s/rad
  kp: 200.0                  # N m/rad
  ki: 2000.0                 # N m/(rad s)
  kd: 0.9                    # N m s/rad
  joint_damping: 0.5         # N m s/rad
  theta0: [0.0, 1.5707963267948966]   # rad: upper arm along x, elbow at 90 deg
  f_cc0: 5.0                 # N: the initial motor angles hold the minimum co-contraction at theta0
  # Mechanical end stops of both joints (assumption, as salvucci2013), a little beyond the URDF limits
  # (joint1 +-3.1416, joint2 0...3.1416 rad): a stiff, damped contact that only pushes back.
  end_stop_margin: 0.05      # rad beyond each URDF limit
  end_stop_stiffness: 1.0e4  # N m/rad
  end_stop_damping: 50.0     # N m s/rad
