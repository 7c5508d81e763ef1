"""Control and design of the RDJ-DA of Nagai et al. as a ROS-free library (numpy only).

The mechanics (model, dynamics, limits) live in :mod:`rdja_description.rdja`; here: impedance (the law of
eq. 28/42), prediction (transport-delay compensation), closed_loop (the sampled loop, step responses),
admittance (eq. 51-52), sweep (eq. 43-47), design (section IV: design evaluation and search), paper_check
(the paper's figures against the model), observer (external torque and velocity estimation).
"""
