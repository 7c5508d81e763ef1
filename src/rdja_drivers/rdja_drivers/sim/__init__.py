"""Simulation the driver can host: CiA 402 drive emulators (``drive``), the plant physics (``plant``) and
the simulated hardware that ties them to a CAN bus (``simulated_hardware``)."""
