# Plant file "realistic": the RDJ-DA of nagai2011 as a built bench would be, for the simulated plant
# (the driver's sim_plant, `--plant realistic`). The estimator and the controller keep their nominal
# parameter set (nagai2011); what differs here is what they do not know. The design (alpha, N1, N2),
# the motor limits, the spring geometry and the impedance targets are nagai2011's; each value that
# differs says by how much and why. SI units. The section `nonideal` (rdja_description.rdja.plant_file)
# adds what eq. 40-41 leave out. As a parameter set the file is valid too (the nodes accept it: the
# nominal model with the bench's inertias and spring).
name: realistic
mechanism: rdja
# The bench's bodies a few % heavier than designed (rdja_bench_realistic.urdf says which and why).
urdf: rdja_bench_realistic.urdf

design:                      # nagai2011's design: the gear ratios are tooth counts, the pulley ratios
  alpha: 0.6666666666666666  # machined radii (their tolerance is well below the inertias' here)
  beta: 1.0
  N1: 60.0
  N2: 24.0

motor:                       # the same 50 W motors and gearheads, as delivered:
  tau_max: 0.692             # N m, nagai2011 (the drives' limit, 0x6072)
  speed_max: 4050.0          # rad/s, nagai2011
  power_max: 50.0            # W, nagai2011
  J_rotor: 1.18e-6           # kg m^2, +4.9 % of 1.125e-6: the data sheet's nominal rotor; delivered
                             # rotors spread by several % (magnet and winding mass)
  J_stage: 1.03e-7           # kg m^2, +6 % of 9.72e-8: the gear stages' inertia, the least known value
                             # of the motor + gearhead model (the paper gives none)
  stage_ratio_max: 6.0       # nagai2011 (the stage count is the gearhead's build)
  # With the URDF's pulleys: M_A1 = 5.47e-3 (+5.1 %), M_A2 = 1.01e-3 kg m^2 (+4.8 %), M = 1.25e-2 kg m^2 (+3.3 %, eq. 15).

springs:
  K: 1.99e5                  # N/m, +3.6 % of 192 N/mm: compression springs are sold within +-5 % of their
                             # rate (DIN 2095 quality grade 2), and these two sit at the stiff end.
                             # K_r = 2 R_k^2 K = 460.1 N m/rad (eq. 39) against 444 nominal. (The soft end
                             # is the harder case for the nominal controller: at Kd = 50 N m/rad eq. 42
                             # cancels the nominal spring torque K_r q_A2e, and a spring 2 % softer than
                             # that leaves a positive feedback that doubles the spring deflection at the
                             # demo's first dwell, 21 N m, and saturates motor 2: the controller's
                             # saturation stop ends the run.)
  count: 2                   # nagai2011
  R_k: 0.034                 # m, nagai2011
  L_s: 0.0225                # m, nagai2011 (the stroke, eq. 44)

impedance:                   # nagai2011's targets (what the controller is asked for)
  Kd_min: 50.0
  Kd_max: 500.0
  zeta: 0.7
  zeta1: 0.7

sweep:                       # nagai2011's eq. 43
  i_first: 1
  i_last: 53
  amplitude: 50.0
  omega_corner: 1.0
  exponent: -1.0

nonideal:
  friction:
    # Each motor with its gearhead, at the motor shaft, against the drives' rated torque 0.346 N m (0x6076;
    # half the 0.692 N m limit): Coulomb 5 mN m = 1.4 %, breakaway 7 mN m = 2.0 % (the no-load current of a
    # 50 W brushless motor times its torque constant, a few mN m, plus the gearhead's seals), falling to the
    # Coulomb level within a few hundred rpm; viscous 1.5e-6 N m s/rad (3 mN m = 0.9 % at 2000 rad/s).
    # Through N1 = 60 and N2 = 24 the breakaway is 0.42 and 0.17 N m on the actuators: the eq. 43 sweep's
    # torques above about 100 rad/s (50 / w N m at the output, 0.5 N m and less) do not break the
    # actuators away, and the joint stands still there where the model's would move.
    motor1: {coulomb: 0.005, static: 0.007, stribeck_velocity: 10.0, viscous: 1.5e-6}
    motor2: {coulomb: 0.005, static: 0.007, stribeck_velocity: 10.0, viscous: 1.5e-6}
    # The output's ball bearings and seals, at the output: 0.05 N m Coulomb, breakaway 0.07 N m (0.1 % of
    # the 62 N m the drives hold there at their rated torque, N1 0.346 N m / J1); viscous 2e-3 N m s/rad.
    output: {coulomb: 0.05, static: 0.07, stribeck_velocity: 0.05, viscous: 2.0e-3}
  # Applied / commanded torque: each motor's torque constant off its data sheet by 3 %, within the +-5 %
  # brushless motors are specified to; motor 1 strong and motor 2 weak, so the error is not common to both.
  torque_gain: [1.03, 0.97]
  # The encoders' interpolation and edge jitter, 0.5 counts RMS beyond the count itself (16384 counts a
  # revolution: 0.19 mrad at the motor, 3.2 urad at actuator 1); seeded, so each run reads the same noise.
  encoder_noise: [0.5, 0.5]
  seed: 2011
