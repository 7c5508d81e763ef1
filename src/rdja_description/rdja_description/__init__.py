"""URDF models of the RDJ-DA joint bench and the two-link 1m2b arm, the nagai2011 and salvucci2013
parameter sets, and their loaders (Pinocchio).
"""
