# Replay regression session of impedance_controller (tests/test_replay_regression.py).
# Written by: python -m rdja_control.tools.record_regression (run it again when the control law
# changes on purpose, then commit this directory). Format: rdja_control/tools/regression.py.
description: '2217 samples of the simulated nagai2011 joint at 1 kHz (lockstep): t
  = 0.2 s torque 3; t = 0.6 s reference 0.05; t = 1 s Kd 150; t = 1.5 s torque -2'
bag: bag
namespace: /
controller: impedance_controller
samples: 2217
first_stamp_ns: 6000000
last_stamp_ns: 2222000000
tolerance: 1.0e-09
replay_overrides:
  input_timeout: 10.0
  diagnostic_period: 0.05
events:
- stamp_ns: 612000000
  kind: reference
  position: 0.05
  velocity: 0.0
- stamp_ns: 1028000000
  kind: parameter
  name: Kd
  value: 150.0
recorded_with:
  driver:
    simulate: true
    lockstep: true
    lockstep_wait: 5.0
  controller:
    input_timeout: 2.0
  script:
  - t: 0.2
    kind: torque
    value: 3.0
  - t: 0.6
    kind: reference
    value: 0.05
  - t: 1.0
    kind: Kd
    value: 150.0
  - t: 1.5
    kind: torque
    value: -2.0
  - t: 2.0
    kind: end
    value: 0.0
  recorded_at: '2026-12-12 08:54:12'
  tool: python -m rdja_control.tools.record_regression
