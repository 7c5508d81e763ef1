"""Offline validation of a controlled RDJ-DA joint from recorded data (ROS-free: numpy, scipy, rosbags).

* :mod:`.cdr`: lean decoding of the JointState / WrenchStamped fields the validation needs, block-wise
  with numpy (checked against rosbags' ``deserialize_cdr``, which decodes whatever the lean path does not).
* :mod:`.bagdata`: time series of the contract's topics read from a rosbag2 bag, and the controller
  parameters ``rdja-bag record`` stores in the bag metadata.
* :mod:`.frf`: the measured output admittance q/tau_E: stepped-sine least squares per dwell, or an H1
  estimate with coherence for broadband input.
* :mod:`.identify`: the fit of M, D, Kd (eq. 1) with the sampling and delay of the data accounted for.
* :mod:`.limits`: the recorded motor torques, speeds, powers and spring stroke against eq. 44-47.
* :mod:`.excitation`: stepped-sine excitations (the eq. 43 sweep or any other) to drive and analyse.
* :mod:`.report`: everything together: :func:`~.report.validate_bag` -> :class:`~.report.ValidationReport`.
"""
