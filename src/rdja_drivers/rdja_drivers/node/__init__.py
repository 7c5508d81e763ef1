"""The parts of the ``can_motor_driver`` node (:mod:`rdja_drivers.driver_node`): its parameters, diagnostics,
services, and the simulation it hosts."""
