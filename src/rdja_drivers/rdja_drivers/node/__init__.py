"""The parts of the ``can_motor_driver`` node (:mod:`rdja_drivers.driver_node`): parameters, diagnostics."""
