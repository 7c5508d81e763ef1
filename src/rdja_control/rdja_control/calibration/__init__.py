"""rdja-calibrate's ROS-free part: the experiment, the bag's data, the regression of eq. 40-41 and its fit.

* :mod:`.experiment` – the phases that make each parameter observable, and the tracking law that drives them;
* :mod:`.signals` – their reference signals (multisines, constant-speed sweeps, sinusoids);
* :mod:`.data` – the bag's samples and known load (:func:`~.data.read_calibration_bag`);
* :mod:`.regression` – eq. 40-41 integrated over windows: rows linear in every parameter but v_S;
* :mod:`.fit` – weighted least squares, the Stribeck velocities, intervals, the excitation checks;
* :mod:`.identified` – the fit as a parameter set's physical values (K_r, K, M_A1, M_A2, M_J0, M, friction);
* :mod:`.mechanism_file` – the calibrated parameter set (and its bench URDF) the nodes load;
* :mod:`.compare` – a simulated bag's result against the plant file it was recorded on.

**Identifiability.** The joint moves by M_A q_A'' = G tau_r + tau_Ak + Jᵀ tau_E - F_A(q_A') (eq. 40-41,
tau_Ak = [0, -K_r q_A2e], G = diag(g1, g2) the torque gains applied / reported, F_A each motor's and the
output's friction). From the drives alone (q_A, the reported tau_r) every term is linear in (M_A, K_r, G,
F_A): multiplying them all by one factor leaves the motion for the same reported torques unchanged, so
inertias, spring and gains are separable only *relative to a known reference*. Three references serve:

1. a known output torque tau_E (a calibrated weight on a lever, a reference torque sensor; in simulation the
   plant's ``sim/external_wrench``): its rows' right-hand side Jᵀ tau_E is in newton metres, and everything
   is absolute — the default when the bag has the load topic;
2. the spring's K_r measured on a spring tester (``--reference spring``, ``--reference-value``): K_r
   is then given, M_A, G and F_A relative to it;
3. the data sheet's torque constants, g1 = g2 = 1 (``--reference gains``).

Within that scale: the three entries of M_A (eq. 13) need accelerations of both actuators that are not
proportional (a multisine on interleaved lines); K_r needs the spring deflected at frequencies where its
torque is not K_r/w² times the inertia's (static to beyond the spring mode); Coulomb against viscous
friction needs several constant speeds of one sign; a breakaway (F_S, v_S) speeds below and around v_S;
the output's friction apart from a motor's needs the output's speed J q_A' to differ from that motor's
(one actuator moving while the other oscillates or holds). M_A has three entries for four bodies
(M_A1, M_A2, M_J0, M_I0): pulley I's M_I0, 1 % of them, stays nominal; of a motor's J_rotor and J_stage only
the reflected sum is observable (:mod:`.mechanism_file`). Per spring K follows from K_r = 2 R_k² K (eq. 39)
with the drawing's R_k. Encoder noise is not identified. Where the record does not determine a parameter
the fit says which and why (its column's rows, variance inflation, the regressor's condition number, the
width of its interval: :class:`~.fit.ExcitationError`).

Importing it (before numpy is loaded, as ``rdja-calibrate`` does) asks OpenBLAS for one thread unless
``OPENBLAS_NUM_THREADS`` is set: the fit's products of tall, thin matrices (10^5 rows, 17 columns) take 2 ms
on one thread and up to a second in OpenBLAS's thread pool on a busy two-core host.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
