"""Analysis of the 1m2b and 4m two-link arms of Salvucci and Koseki (ROS-free, numpy only).

The mechanics (kinematics, springs, torques, stiffness, the inverse problem) live in
:mod:`rdja_description.arm`; here:

- ``force``: exact maximum end-effector force sets and |FSmin| (Fig. 2-3, Appendix A)
- ``analysis``: the theta2 sweep, the isotropy comparison of Table II, the paper checks
"""
