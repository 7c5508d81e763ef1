# 1m2b arm parameter set: Salvucci and Koseki, "Design Proposal for Reducing Actuator Redundancy in
# Intrinsically Compliant Manipulators", Table I and section III. SI units throughout.
name: salvucci2013
mechanism: arm_1m2b
# Link lengths, masses and inertias of the two-link arm come from this URDF.
urdf: arm_2link.urdf

links:
  L1: 1.0                    # m
  L2: 1.0                    # m

pulleys:                     # m; r_m = r1 = r2 = r12 (Table I)
  r_m: 0.1                   # motor pulleys
  r1: 0.1                    # joint 1
  r2: 0.1                    # joint 2
  r12: 0.1                   # free pulley about joint 1 (bi-articular path)

springs:
  # Quadratic springs of the antagonistic pairs, f = k2 dl^2 + k1 dl + k0 (eq. 5-8, 17-18).
  k0: 2.0                    # N
  k1: -200.0                 # N/m
  k2: 1.0e5                  # N/m^2
  # Linear springs of the mono-articular SEA (eq. 16).
  k3: 500.0                  # N/m
  # How k3 is meant. The paper's eq. 16/20 treat k3 as the resultant of the two linear springs (SEA joint
  # stiffness k3 r1^2), its eq. 23/27 as the stiffness of each spring (2 k3 r1^2). This stack makes it
  # explicit: "pair" = two pre-tensioned springs of k3 each acting antagonistically, net force 2 k3 dl,
  # joint stiffness 2 k3 r1^2 (the figure shows two springs); "resultant" = one equivalent spring k3.
  sea_arrangement: pair

motors:
  tau_max: 10.0              # N m, every motor

co_contraction:              # antagonistic co-contraction force, N: the end-effector stiffness level
  min: 5.0                   # minimum stiffness
  max: 100.0                 # maximum stiffness

reported:                    # the paper's results
  tau_pair_max: 9.5          # N m, each antagonistic pair at the minimum co-contraction
  tau_sea_max: 10.0          # N m, the SEA
  fsmin_1m2b: 9.5            # N, at every non-singular theta2 (Appendix A)
