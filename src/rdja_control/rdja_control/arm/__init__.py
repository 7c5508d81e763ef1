"""The 1m2b and 4m two-link arms of Salvucci and Koseki as a ROS-free library (numpy only).

- ``kinematics``: forward/inverse kinematics, Jacobian ([1m2b] eq. 29), static force mapping
- ``springs``: quadratic and SEA spring laws (eq. 5-8, 16-18)
- ``torque``: elongations, spring forces, joint torque, joint stiffness, motor loads (eq. 1-27, corrected)
- ``stiffness``: Cartesian stiffness and its condition number (eq. 28, 30)
- ``force``: exact maximum end-effector force sets and |FSmin| (Fig. 2-3, Appendix A)
- ``inverse``: motor set-points for an equilibrium and a co-contraction force
- ``analysis``: the theta2 sweep, the isotropy comparison of Table II, the paper checks
"""
