"""Mechanics of the 1m2b and 4m two-link arms of Salvucci and Koseki (ROS-free, numpy; the URDF through Pinocchio).

- ``urdf``: the arm URDF through Pinocchio (link data, Jacobian, mass matrix, dynamics)
- ``inputs``: argument checks and the structures of the two arms
- ``constants``: the constants the per-sample (scalar) model reads, gathered once
- ``kinematics``: forward/inverse kinematics, Jacobian ([1m2b] eq. 29), static force mapping
- ``springs``: quadratic and SEA spring laws (eq. 5-8, 16-18)
- ``torque``: elongations, spring forces, joint torque, joint stiffness, motor loads (eq. 1-27, corrected)
- ``stiffness``: Cartesian stiffness and its condition number (eq. 28, 30)
- ``inverse``: motor set-points for an equilibrium and a co-contraction force, also under a load
- ``structure``: the 1m2b and 4m structures behind one interface (motors, springs, model functions)
"""
