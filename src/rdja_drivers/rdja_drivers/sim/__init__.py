"""Simulation the driver can host: CiA 402 drive emulators (``drive``: the project's CANopen layer;
``canopen_drive``: the ``canopen`` library's LocalNode; both over the CiA 402 application of ``device``,
with the vendor choices of ``profile``), the plant physics (``plant``), the simulated hardware that ties
them to a CAN bus (``simulated_hardware``), and for tests a bus of emulated drives without the plant
(``drive_host``) and a frame-by-frame client (``probe``)."""
