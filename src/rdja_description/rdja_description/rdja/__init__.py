"""RDJ-DA mechanics of Nagai et al. (ROS-free, numpy only).

model (constants, eq. 3-16, 29, 39, 44-47), dynamics (eq. 40-41 and the state-space form), limits (the one
implementation of the motor and spring limits, eq. 44-47).
"""
