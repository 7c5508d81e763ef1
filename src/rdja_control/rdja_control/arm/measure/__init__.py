"""The paper's claims measured on an arm: stiffness from pushes, the maximum force from yields (ROS-free).

The measurements run against a :class:`~rdja_control.arm.measure.rig.Rig`, the arm under test as the
measurement sees it (its time, its end-effector positions, forces applied to it, its equilibrium and
stiffness level): the simulated arm through the node graph (``rdja-arm measure``), or a synthetic arm in
the tests.

- ``profiles``: smooth force profiles in the arm's time (transitions, the yield ramp)
- ``rig``: the arm under test (a protocol) and the record of its positions
- ``stiffness``: Cartesian stiffness from ±F pushes along two directions (eq. 28, 30)
- ``yielding``: the maximum end-effector force along a direction, from where the arm yields
- ``polygon``: the measured force polygon and its |FSmin| (Fig. 2-3)
- ``session``: a structure measured over the poses and stiffness levels, beside the analysis
- ``table2``: Table II from the measurements of both structures
"""
