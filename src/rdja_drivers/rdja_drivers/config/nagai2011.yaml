# Hardware file of the RDJ-DA joint (Nagai et al.): two CiA 402 drives in cyclic synchronous torque on
# one 1 Mbit/s CAN bus. Gear ratios (N1 = 60, N2 = 24), motor limits (0.692 N m, 4050 rad/s, 50 W) and
# the spring stroke come from the parameter set named here; this file holds the bus level only.
# SI units; the bus level's own choices are marked "assumption".
name: nagai2011
mechanism: rdja
parameter_set: nagai2011
mode: cst                    # 0x6060 = 10: the impedance controller commands actuator torques

# RPDO deadline monitoring (0x1400 sub 5): a drive that hears no RPDO1 for this long faults (EMCY
# 0x8250) and removes torque by itself, so a dead master does not leave a motor driving. Assumption:
# 0.25 s, because a Python master on a shared, non-real-time host sees scheduling stalls of up to
# ~150 ms; on a real-time host 3-5 SYNC periods are usual. (The master's command_timeout, 0.1 s by
# default, stops the drives much sooner when the controller falls silent.)
rpdo_timeout: 0.25

# PDO mapping per drive, sized for a 1 ms SYNC on 1 Mbit/s (worst-case bit stuffing, 11-bit ids):
#   SYNC 55 + 2 x RPDO1 (2 bytes) 75 + 2 x TPDO1 (8 bytes) 135 = 475 bit per cycle = 47.5 % of the bus.
# The controlword travels in the event-driven RPDO2 only when it changes. The master differentiates the
# velocity from positions over the SYNC period, so 0x606C is not mapped.
drives:
  actuator1:
    node_id: 1
    counts_per_rev: 16384    # assumption: 4096-line quadrature encoder at the motor shaft
    rated_torque: 0.346      # N m, 0x6076 (assumption: continuous rating half the 0.692 N m limit, so
                             # 0x6072 = 2000 thousandths; one unit of 0x6071 is 0.346 mN m at the motor)
    direction: 1
    zero_offset: 0           # counts at q_A1 = 0
    rpdo1: [target_torque]
    eds: cia402_generic.eds  # the generic CiA 402 drive (a vendor's EDS/DCF on hardware)
    tpdo1: [statusword, position_actual, torque_actual]
    # How the drive holds in a stop. The project's drives hold in Quick stop active with their own
    # position loop (their "manual": rdja_drivers.sim); a drive whose Quick stop active applies zero
    # torque once stopped needs csp (the default: the master holds it in cyclic synchronous position).
    hold: quick_stop
    homing: absolute         # the encoder's zero is known at power-up (zero_offset); else a homing method
  actuator2:
    node_id: 2
    counts_per_rev: 16384
    rated_torque: 0.346
    direction: 1
    zero_offset: 0           # counts at q_A2 = 0, the spring zero
    rpdo1: [target_torque]
    eds: cia402_generic.eds  # the generic CiA 402 drive (a vendor's EDS/DCF on hardware)
    tpdo1: [statusword, position_actual, torque_actual]
    hold: quick_stop
    homing: absolute

sim:
  # The hard stop at the spring stroke |q_A2| = L_s / (2 R_k) = 0.331 rad (eq. 44), about pulley A2.
  # Assumption: a stiff contact, 45 K_r, with light damping (contact damping ratio about 0.1).
  stop_stiffness: 2.0e4      # N m/rad
  stop_damping: 2.0          # N m s/rad
  # The output's mechanical end stops, 0.05 rad beyond its URDF limits +-3.1416 rad (rdja_bench.urdf; of the
  # plant's own URDF with sim_plant). Assumption: a steel stop with a polymer bumper, 2e4 N m/rad at the
  # output, damping ratio 0.5 on the output inertia M = 1.2e-2 kg m^2 (eq. 15): 2 x 0.5 sqrt(2e4 M) = 15.
  # At 1.3e3 rad/s its contact mode takes 50 of the plant's 0.1 ms substeps a period. A load the motors
  # cannot hold (above 125 N m, actuator 1's 41.5 N m through J1 = 1/3) ends here: 500 N m compress it
  # 25 mrad. These three keys are optional (these values are the defaults).
  end_stop_margin: 0.05      # rad
  end_stop_stiffness: 2.0e4  # N m/rad
  end_stop_damping: 15.0     # N m s/rad
