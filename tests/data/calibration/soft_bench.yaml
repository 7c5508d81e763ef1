# Plant file "soft_bench": rdja-calibrate's second mismatched plant (the first is the shipped `realistic`).
# The RDJ-DA of nagai2011 built otherwise than `realistic` in every respect the calibration identifies: springs
# at the soft end of their tolerance, a heavier output, lighter rotors, torque constants off the other way,
# more gearhead friction on motor 1 and less on motor 2, a stiffer output bearing. SI units; nonideal as in
# rdja_description.rdja.plant_file. (The nominal controller on this plant would see the soft springs' positive
# feedback, see realistic.yaml; the calibration does not use the controller.)
name: soft_bench
mechanism: rdja
urdf: soft_bench.urdf          # beside this file: M_J0 +8 %, M_A01 +10 %, M_A02 -5 %

design:
  alpha: 0.6666666666666666
  beta: 1.0
  N1: 60.0
  N2: 24.0

motor:
  tau_max: 0.692
  speed_max: 4050.0
  power_max: 50.0
  J_rotor: 1.06e-6             # kg m^2, -5.8 % of 1.125e-6
  J_stage: 1.07e-7             # kg m^2, +10 % of 9.72e-8
  stage_ratio_max: 6.0
  # M_A1 = 1.1e-4 + 3600 (1.06e-6 + 3 1.07e-7) = 5.082e-3 (-2.3 %), M_A2 = 1.9e-4 + 576 (1.06e-6 + 2 1.07e-7) = 9.238e-4 (-3.8 %)

springs:
  K: 1.85e5                    # N/m, -3.6 % of 192 N/mm: K_r = 427.7 N m/rad
  count: 2
  R_k: 0.034
  L_s: 0.0225

impedance:
  Kd_min: 50.0
  Kd_max: 500.0
  zeta: 0.7
  zeta1: 0.7

sweep:
  i_first: 1
  i_last: 53
  amplitude: 50.0
  omega_corner: 1.0
  exponent: -1.0

nonideal:
  friction:
    motor1: {coulomb: 0.008, static: 0.011, stribeck_velocity: 5.0, viscous: 3.0e-6}
    motor2: {coulomb: 0.003, static: 0.005, stribeck_velocity: 20.0, viscous: 1.0e-6}
    output: {coulomb: 0.1, static: 0.13, stribeck_velocity: 0.1, viscous: 5.0e-3}
  torque_gain: [0.96, 1.04]
  encoder_noise: [0.7, 0.3]
  seed: 7
