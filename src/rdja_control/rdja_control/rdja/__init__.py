"""The RDJ-DA of Nagai et al. as a ROS-free library (numpy only)."""
