# 4m arm parameter set: the conventional structure of Salvucci and Koseki, "Design Proposal for Reducing
# Actuator Redundancy in Intrinsically Compliant Manipulators", Fig. 1(a) and eq. 1-12: two antagonistic
# VSAs, a flexor/extensor pair of motors on each joint, each in series with a quadratic spring (four motors,
# four non-linear springs). SI units throughout.
#
# Table I is one table for both structures, and the paper says which values they share: "Every pulley
# radii, as well every maximum motor torque, have been chosen with same value" (r_m = r1 = r2, 10 N m), the
# quadratic springs are the same law for every antagonistic spring (eq. 5-8 against eq. 17-18), and both
# structures are compared at the same minimum (5 N) and maximum (100 N) co-contraction (section III). The
# links are the same arm (L1 = L2 = 1 m). What the paper does not give for either structure is the same
# assumption as in salvucci2013: the link masses and inertias (the URDF) and, in the hardware file, the
# motors' dynamics. The 4m arm has no SEA (no k3, no sea_arrangement) and no free pulley about joint 1 (no
# r12): its pair on joint 2 acts on joint 2 alone (eq. 3-4, 9).
name: salvucci2013_4m
mechanism: arm_4m
# The same two-link arm as the 1m2b (link lengths, masses and inertias from this URDF).
urdf: arm_2link.urdf

links:
  L1: 1.0                    # m
  L2: 1.0                    # m

pulleys:                     # m; r_m = r1 = r2 (Table I)
  r_m: 0.1                   # motor pulleys
  r1: 0.1                    # joint 1 (the pair phi1 / epsilon1)
  r2: 0.1                    # joint 2 (the pair phi2 / epsilon2)

springs:
  # Quadratic springs of both antagonistic pairs, f = k2 dl^2 + k1 dl + k0 (eq. 5-8).
  k0: 2.0                    # N
  k1: -200.0                 # N/m
  k2: 1.0e5                  # N/m^2

motors:
  tau_max: 10.0              # N m, every motor

co_contraction:              # antagonistic co-contraction force of both pairs, N: the end-effector stiffness level
  min: 5.0                   # minimum stiffness
  max: 100.0                 # maximum stiffness

reported:                    # the paper's results
  tau_pair_max: 9.5          # N m, each antagonistic pair at the minimum co-contraction (tau_mu1, tau_mu2)
