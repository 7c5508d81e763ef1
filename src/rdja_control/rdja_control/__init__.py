"""The RDJ-DA and 1m2b models as a ROS-free library; the spring-deflection estimator, impedance
controller and 1m2b arm controller nodes; the design, arm-analysis, validation and stack tools.
"""
