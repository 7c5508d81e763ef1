"""Speed of the 1 kHz control step of the RDJ-DA: eq. 42, the delay predictor and the motor-torque limits.

Target (issue): one ``ImpedanceLaw.torque`` call at most 20 µs from Python, so the impedance controller's
1 kHz callback has room for messages, prediction and saturation. Prints the median and 99th percentile of
single calls, timed one by one with ``time.perf_counter_ns`` over many repetitions, against the target.
"""

from __future__ import annotations

import statistics
import sys
import time
from collections.abc import Callable

import numpy as np

from rdja_control.rdja.impedance import (
    ImpedanceGains,
    ImpedanceLaw,
    actuator_torque,
    motor_torque,
    saturate_motor_torque,
)
from rdja_control.rdja.prediction import StatePredictor
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel

TARGET_TORQUE_US = 20.0
REPEATS = 20000


def _time(fn: Callable[[], object], repeats: int = REPEATS) -> tuple[float, float]:
    """(median, p99) of single calls, µs."""
    for _ in range(1000):
        fn()
    samples = []
    clock = time.perf_counter_ns
    for _ in range(repeats):
        t0 = clock()
        fn()
        samples.append(clock() - t0)
    samples.sort()
    return statistics.median(samples) / 1e3, samples[int(0.99 * len(samples))] / 1e3


def main() -> int:
    model = RdjaModel.from_params(load_rdja())
    gains = ImpedanceGains.from_targets(model, 50.0, 0.7, 0.7)
    law = ImpedanceLaw(model, gains)
    predictor = StatePredictor(model, 1e-3)
    rng = np.random.default_rng(1)
    q1, q, q1_dot, q_dot, tau_A2k, tau_E = (float(x) for x in rng.normal(size=6) * 0.1)
    inflight = np.array([0.3, -0.2])
    tau_Am = law.torque(q1, q, q1_dot, q_dot, tau_A2k, tau_E, 0.0)
    speed_m = np.array([100.0, -50.0])

    def full_step() -> object:
        s = predictor.predict_joint(q1, q, q1_dot, q_dot, tau_A2k, inflight, tau_E)
        u = law.torque(*s, tau_E, 0.0)
        tau_m, _ = saturate_motor_torque(model, motor_torque(model, u), speed_m)
        return actuator_torque(model, tau_m)

    rows = [
        ("ImpedanceLaw.torque (eq. 42)", lambda: law.torque(q1, q, q1_dot, q_dot, tau_A2k, tau_E, 0.0, 0.0),
         TARGET_TORQUE_US),
        ("StatePredictor.predict_joint", lambda: predictor.predict_joint(q1, q, q1_dot, q_dot, tau_A2k,
                                                                         inflight, tau_E), None),
        ("saturate_motor_torque + power", lambda: saturate_motor_torque(model, motor_torque(model, tau_Am),
                                                                        speed_m), None),
        ("predict + eq. 42 + limits", full_step, None),
        ("ImpedanceLaw.set_gains", lambda: law.set_gains(gains), None),
    ]
    print(f"{'operation':<32} {'median µs':>10} {'p99 µs':>8} {'target µs':>10}  verdict")
    ok = True
    for name, fn, target in rows:
        med, p99 = _time(fn, REPEATS if target is not None else REPEATS // 4)
        verdict = ""
        if target is not None:
            verdict = "ok" if med <= target else "SLOWER THAN TARGET"
            ok = ok and med <= target
        tgt = f"{target:.0f}" if target is not None else "-"
        print(f"{name:<32} {med:>10.2f} {p99:>8.2f} {tgt:>10}  {verdict}")
    print(f"per 1 kHz cycle (1000 µs): eq. 42 {'meets' if ok else 'misses'} the {TARGET_TORQUE_US:.0f} µs target")
    return 0


if __name__ == "__main__":
    sys.exit(main())
