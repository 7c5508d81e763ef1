# RDJ-DA parameter set: Nagai, Dake, Shiigi, Loureiro and Harwin, "Design of Redundant Drive Joints with
# Double Actuation Using Springs in the Second Actuator to Avoid Excessive Active Torques",
# section IV (design problem and solution) and section V (prototype). SI units throughout.
# Values the paper does not give are marked "assumption" and explained.
name: nagai2011
mechanism: rdja
# Bodies of the bench (M_J0, M_I0, pulley inertias) and the pulley ratios come from this URDF.
urdf: rdja_bench.urdf

design:                      # section IV-B: the obtained design parameters
  alpha: 0.6666666666666666  # velocity ratio of actuator 2, eq. 3-4
  beta: 1.0                  # pulley build, eq. 31-33
  N1: 60.0                   # three-stage reduction of motor 1
  N2: 24.0                   # two-stage reduction of motor 2

motor:                       # two identical 50 W brushless DC motors, eq. 45-47
  tau_max: 0.692             # N m, tau_mimax
  speed_max: 4050.0          # rad/s, qdot_mimax (motor side)
  power_max: 50.0            # W, P_mimax
  # Motor + gearhead inertia model (assumption; the paper gives only the results gamma = 0.18,
  # M1 = 4.68e-2 and M2 = 2.16e-3). Actuator inertia in q_A space:
  #   M_Ai = M_A0i + N_i^2 (J_rotor + stages(N_i) J_stage),  stages(N) = ceil(log N / log stage_ratio_max)
  # with M_A0i the pulley inertias of the URDF. Calibrated so that N1 = 60 (3 stages) and
  # N2 = 24 (2 stages) give M_A1 = 5.2e-3 and M_A2 = 9.6e-4 kg m^2.
  J_rotor: 1.125e-6          # kg m^2, rotor
  J_stage: 9.72222e-8        # kg m^2 per gear stage, at the motor shaft
  stage_ratio_max: 6.0       # largest reduction of one stage

springs:                     # section V prototype; eq. 36-39 and eq. 44
  K: 1.92e5                  # N/m, each of the two compression springs (192 N/mm)
  count: 2                   # K_r = count R_k^2 K (eq. 39 with two springs)
  R_k: 0.034                 # m, spring pulley radius
  L_s: 0.0225                # m, spring stroke: |q_A2| <= L_s / (2 R_k)

impedance:                   # section IV-A
  Kd_min: 50.0               # N m/rad
  Kd_max: 500.0              # N m/rad
  zeta: 0.7                  # output damping ratio
  zeta1: 0.7                 # actuator-1 damping ratio

sweep:                       # eq. 43: omega_i = 2^(-(14-i)/4), i = i_first..i_last
  i_first: 1
  i_last: 53
  amplitude: 50.0            # N m, for omega <= omega_corner
  omega_corner: 1.0          # rad/s
  exponent: -1.0             # epsilon: tau_E = amplitude omega^epsilon above the corner (50 W of "power")

reported:                    # the paper's results, checked by the paper-check tables and the tests
  gamma: 0.18
  M1: 4.68e-2
  M2: 2.16e-3
  M2_over_M1: 4.61e-2
  M_I0: 9.58e-5
  M: 1.21e-2
  K2: 1.00e3
  K1d_max: 1.00e3
  K1d_min: 52.6
  K_r: 444.0                 # two 192 N/mm springs on R_k = 34 mm
  wn_min: 64.38
  wn_max: 203.46
  wn1_min: 33.55
  wn1_max: 146.22
