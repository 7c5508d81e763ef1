"""Speed of the arm library: the calls the 1 kHz arm controller makes, and the rdja-arm sweep.

Targets: each per-cycle call well inside a 1 ms control period (<= 100 µs, a tenth of it); the full
theta2 = 1…179° sweep of rdja-arm (both structures, two stiffness levels) under 1 s.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from rdja_control.arm.analysis import compare_isotropy, sweep_theta2
from rdja_control.arm.force import fsmin
from rdja_description.arm.inverse import equilibrium_setpoints
from rdja_description.arm.kinematics import end_effector_force
from rdja_description.arm.torque import joint_stiffness_1m2b, joint_torque_1m2b
from rdja_description.params import load_arm


def _per_call(fn: Callable[[], object], n: int) -> float:
    """Median over 5 rounds of the mean time per call, s."""
    rounds = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        rounds.append((time.perf_counter() - t0) / n)
    return float(np.median(rounds))


def main() -> int:
    p = load_arm()
    theta, m = equilibrium_setpoints(p, (1.2, 0.8), 20.0)
    m_off = m + np.array([0.02, 0.01, -0.01])
    rows: list[tuple[str, float, float, str]] = []

    def wrench() -> object:
        return end_effector_force(p, theta, joint_torque_1m2b(p, theta, m_off))

    for name, fn in (("equilibrium_setpoints (IK + motor angles)", lambda: equilibrium_setpoints(p, (1.2, 0.8), 20.0)),
                     ("joint_torque_1m2b", lambda: joint_torque_1m2b(p, theta, m_off)),
                     ("joint_stiffness_1m2b", lambda: joint_stiffness_1m2b(p, theta, m_off)),
                     ("end-effector force from spring torque", wrench),
                     ("fsmin (1m2b)", lambda: fsmin(p, theta, "1m2b"))):
        t = _per_call(fn, 2000)
        rows.append((name, t * 1e6, 100.0, "µs"))
    t0 = time.perf_counter()
    sweep_theta2(p)
    rows.append(("sweep_theta2, 179 poses", (time.perf_counter() - t0) * 1e3, 1000.0, "ms"))
    t0 = time.perf_counter()
    compare_isotropy(p, "min")
    rows.append(("compare_isotropy (grid + Brent)", (time.perf_counter() - t0) * 1e3, 1000.0, "ms"))
    width = max(len(r[0]) for r in rows)
    print(f"{'call':<{width}}  {'measured':>10}  {'target':>10}  verdict")
    for name, value, target, unit in rows:
        verdict = "ok" if value <= target else "SLOW"
        print(f"{name:<{width}}  {value:>7.1f} {unit:<2}  {'<= ' + format(target, 'g'):>7} {unit:<2}  {verdict}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
