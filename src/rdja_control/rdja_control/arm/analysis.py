"""The comparison of the 1m2b and 4m structures over the workspace ([1m2b] section IV, Fig. 3, 5, Table II).

The sweep runs theta2 = 1…179° at theta1 = 0 (theta1 only rotates the force and stiffness sets). At each
pose: |FSmin| of both structures at the minimum co-contraction, and the condition numbers of the
Cartesian stiffness at the minimum (f_cc_min) and maximum (f_cc_max) co-contraction, each at the
equilibrium of that pose (zero joint torque, zero end-effector force).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt
from scipy.optimize import brentq

from rdja_control.arm.force import actuator_torque_limits, fsmin
from rdja_description.arm import inputs
from rdja_description.arm.inputs import Structure, vector
from rdja_description.arm.inverse import motor_angles_1m2b, motor_angles_4m
from rdja_description.arm.kinematics import jacobian
from rdja_description.arm.stiffness import cartesian_stiffness, condition_number
from rdja_description.arm.torque import (
    joint_stiffness_1m2b,
    joint_stiffness_4m,
    joint_torque_1m2b,
    joint_torque_4m,
)
from rdja_description.params import ArmParams

__all__ = [
    "THETA2_DEG",
    "ArmSweep",
    "IsotropyComparison",
    "PaperCheck",
    "compare_isotropy",
    "equilibrium_joint_stiffness",
    "equilibrium_stiffness",
    "paper_checks",
    "sweep_theta2",
]

Vec = npt.NDArray[np.float64]
Level = Literal["min", "max"]

#: The paper's sweep of theta2, deg (Fig. 3, 5).
THETA2_DEG: Vec = np.arange(1.0, 180.0)


def equilibrium_joint_stiffness(p: ArmParams, theta: npt.ArrayLike, structure: Structure, f_cc: float) -> Vec:
    """Joint stiffness Kj, N m/rad, of a structure holding its equilibrium at theta with co-contraction f_cc."""
    if inputs.structure_of(p, structure) == "1m2b":
        return joint_stiffness_1m2b(p, theta, motor_angles_1m2b(p, theta, f_cc))
    return joint_stiffness_4m(p, theta, motor_angles_4m(p, theta, f_cc))


def equilibrium_stiffness(p: ArmParams, theta: npt.ArrayLike, structure: Structure, f_cc: float) -> Vec:
    """Cartesian stiffness K, N/m, at the equilibrium theta with co-contraction f_cc (eq. 28, |F| = 0)."""
    return cartesian_stiffness(equilibrium_joint_stiffness(p, theta, structure, f_cc), jacobian(p, theta))


def _f_cc(p: ArmParams, level: Level) -> float:
    if level not in ("min", "max"):
        raise ValueError(f"level: must be 'min' or 'max', got {level!r}")
    return p.f_cc_min if level == "min" else p.f_cc_max


@dataclass(frozen=True)
class ArmSweep:
    """|FSmin| (N) and stiffness condition numbers of both structures over theta2 (deg) at theta1 (rad)."""

    theta1: float
    theta2_deg: Vec
    fsmin_1m2b: Vec
    fsmin_4m: Vec
    cn_min_1m2b: Vec
    cn_max_1m2b: Vec
    cn_min_4m: Vec
    cn_max_4m: Vec

    def as_json(self) -> dict[str, list[float]]:
        """The ``rdja-arm --json`` keys of the interface contract, as lists of floats."""
        return {key: [float(x) for x in getattr(self, key)]
                for key in ("theta2_deg", "fsmin_1m2b", "fsmin_4m", "cn_min_1m2b", "cn_max_1m2b",
                            "cn_min_4m", "cn_max_4m")}


def sweep_theta2(p: ArmParams, theta2_deg: npt.ArrayLike | None = None, theta1: float = 0.0) -> ArmSweep:
    """The workspace sweep of Fig. 3 and 5 (default theta2 = 1…179°, theta1 = 0)."""
    t2 = THETA2_DEG.copy() if theta2_deg is None else np.asarray(theta2_deg, dtype=float).reshape(-1)
    if t2.size == 0 or not np.all(np.isfinite(t2)):
        raise ValueError(f"theta2_deg: expected finite angles, got {t2.tolist()}")
    t1 = inputs.finite(theta1, "theta1")
    out: dict[str, list[float]] = {k: [] for k in ("fs1", "fs4", "c1n", "c1x", "c4n", "c4x")}
    for deg in t2:
        theta = np.array([t1, math.radians(float(deg))])
        out["fs1"].append(fsmin(p, theta, "1m2b")[0])
        out["fs4"].append(fsmin(p, theta, "4m")[0])
        out["c1n"].append(condition_number(equilibrium_stiffness(p, theta, "1m2b", p.f_cc_min)))
        out["c1x"].append(condition_number(equilibrium_stiffness(p, theta, "1m2b", p.f_cc_max)))
        out["c4n"].append(condition_number(equilibrium_stiffness(p, theta, "4m", p.f_cc_min)))
        out["c4x"].append(condition_number(equilibrium_stiffness(p, theta, "4m", p.f_cc_max)))
    a = {k: np.array(v) for k, v in out.items()}
    return ArmSweep(theta1=t1, theta2_deg=t2, fsmin_1m2b=a["fs1"], fsmin_4m=a["fs4"], cn_min_1m2b=a["c1n"],
                    cn_max_1m2b=a["c1x"], cn_min_4m=a["c4n"], cn_max_4m=a["c4x"])


@dataclass(frozen=True)
class IsotropyComparison:
    """Where the 1m2b arm's Cartesian stiffness is more isotropic (lower cn) than the 4m arm's (Table II).

    ``crossings_deg``: theta2 (deg) where both condition numbers are equal; ``lower_1m2b_deg``: the theta2
    intervals (deg) inside the compared range where 1m2b's is lower.
    """

    level: Level
    f_cc: float
    range_deg: tuple[float, float]
    crossings_deg: tuple[float, ...]
    lower_1m2b_deg: tuple[tuple[float, float], ...]

    @property
    def agrees_with_paper(self) -> bool:
        """Table II: 1m2b more isotropic when stretched, 4m when bent — one crossing, 1m2b lower below it."""
        lo = self.range_deg[0]
        return (len(self.crossings_deg) == 1 and len(self.lower_1m2b_deg) == 1
                and self.lower_1m2b_deg[0] == (lo, self.crossings_deg[0]))

    def describe(self) -> str:
        """Short text: the theta2 intervals (deg) where 1m2b is the more isotropic."""
        if not self.lower_1m2b_deg:
            return "1m2b lower nowhere"
        return "1m2b lower on " + ", ".join(f"[{a:.1f}, {b:.1f}]" for a, b in self.lower_1m2b_deg) + " deg"


def _log_cn_gap(p: ArmParams, theta1: float, deg: float, f_cc: float) -> float:
    theta = np.array([theta1, math.radians(deg)])
    c1 = condition_number(equilibrium_stiffness(p, theta, "1m2b", f_cc))
    c4 = condition_number(equilibrium_stiffness(p, theta, "4m", f_cc))
    return math.log(c1) - math.log(c4)


def compare_isotropy(p: ArmParams, level: Level = "min", theta1: float = 0.0,
                     range_deg: tuple[float, float] = (1.0, 179.0), step_deg: float = 0.5) -> IsotropyComparison:
    """Find where cn(1m2b) < cn(4m) over theta2 in range_deg, crossings to 1e-9 deg (grid + Brent's method)."""
    f_cc = _f_cc(p, level)
    t1 = inputs.finite(theta1, "theta1")
    lo, hi = (float(x) for x in vector(range_deg, 2, "range_deg"))
    if not 0.0 < lo < hi < 180.0:
        raise ValueError(f"range_deg: must satisfy 0 < lo < hi < 180, got {range_deg}")
    if not (math.isfinite(step_deg) and step_deg > 0.0):
        raise ValueError(f"step_deg: must be > 0, got {step_deg}")
    grid = np.linspace(lo, hi, max(2, math.ceil((hi - lo) / step_deg) + 1))
    gap = np.array([_log_cn_gap(p, t1, float(d), f_cc) for d in grid])
    crossings: list[float] = []
    for i in range(len(grid) - 1):
        a, b = gap[i], gap[i + 1]
        if a == 0.0 and i > 0:
            crossings.append(float(grid[i]))
        elif a * b < 0.0:
            crossings.append(float(brentq(lambda d: _log_cn_gap(p, t1, d, f_cc), grid[i], grid[i + 1],
                                          xtol=1e-9)))
    edges = [lo, *crossings, hi]
    lower: list[tuple[float, float]] = []
    for a_deg, b_deg in itertools.pairwise(edges):
        if _log_cn_gap(p, t1, 0.5 * (a_deg + b_deg), f_cc) < 0.0:
            lower.append((a_deg, b_deg))
    return IsotropyComparison(level=level, f_cc=f_cc, range_deg=(lo, hi), crossings_deg=tuple(crossings),
                              lower_1m2b_deg=tuple(lower))


@dataclass(frozen=True)
class PaperCheck:
    """One result of the paper recomputed: what it is, the value computed, the value expected, verdict."""

    quantity: str
    computed: str
    expected: str
    passed: bool
    rel_error: float | None = None


def _number_check(quantity: str, values: Vec, expected: float, rtol: float) -> PaperCheck:
    err = float(np.max(np.abs(values - expected)) / abs(expected))
    lo, hi = float(values.min()), float(values.max())
    computed = f"{lo:.4g}" if math.isclose(lo, hi, rel_tol=1e-9) else f"{lo:.4g} … {hi:.4g}"
    return PaperCheck(quantity, computed, f"{expected:.4g}", err <= rtol, err)


def paper_checks(p: ArmParams, sweep: ArmSweep | None = None, rtol: float = 1e-3) -> list[PaperCheck]:
    """Each arm result of the paper against this model: the numbers of ``p.reported`` and Table II.

    Numbers missing from ``p.reported`` (a parameter set of one's own) are skipped; the relations
    (force isotropy, Table II, independent equilibrium and stiffness) are always checked.
    """
    s = sweep_theta2(p) if sweep is None else sweep
    rep = p.reported
    checks: list[PaperCheck] = []
    pair = np.array([actuator_torque_limits(p, "1m2b")[1], *actuator_torque_limits(p, "4m")])
    sea = np.array([actuator_torque_limits(p, "1m2b")[0]])
    if "tau_pair_max" in rep:
        checks.append(_number_check(f"pair torque limit at {p.f_cc_min:g} N (beta, mu1, mu2), N m",
                                    pair, rep["tau_pair_max"], rtol))
    if "tau_sea_max" in rep:
        checks.append(_number_check("SEA torque limit tau_alpha, N m", sea, rep["tau_sea_max"], rtol))
    if "fsmin_1m2b" in rep:
        checks.append(_number_check(f"|FSmin| 1m2b, theta2 = {s.theta2_deg[0]:g}…{s.theta2_deg[-1]:g} deg, N",
                                    s.fsmin_1m2b, rep["fsmin_1m2b"], rtol))
    margin = float(np.min(s.fsmin_1m2b - s.fsmin_4m))
    checks.append(PaperCheck("force isotropy: min(|FSmin| 1m2b - 4m), N", f"{margin:.3g}", ">= 0",
                             margin >= -1e-9 * float(s.fsmin_1m2b.max())))
    for level in ("min", "max"):
        cmp = compare_isotropy(p, level, theta1=s.theta1)
        checks.append(PaperCheck(
            f"Table II: {level}imum stiffness isotropy (cn at {cmp.f_cc:g} N)", cmp.describe(),
            "1m2b lower stretched, 4m bent", cmp.agrees_with_paper))
    worst = 0.0
    for deg in s.theta2_deg:
        theta = np.array([s.theta1, math.radians(float(deg))])
        for f_cc in (p.f_cc_min, p.f_cc_max):
            worst = max(worst,
                        float(np.abs(joint_torque_1m2b(p, theta, motor_angles_1m2b(p, theta, f_cc))).max()),
                        float(np.abs(joint_torque_4m(p, theta, motor_angles_4m(p, theta, f_cc))).max()))
    checks.append(PaperCheck("equilibrium kept for every f_cc: max |T|, N m", f"{worst:.2g}", "0",
                             worst <= 1e-9 * p.tau_motor_max))
    theta_mid = np.array([s.theta1, math.pi / 2])
    ratio = float(np.trace(equilibrium_stiffness(p, theta_mid, "1m2b", p.f_cc_max))
                  / np.trace(equilibrium_stiffness(p, theta_mid, "1m2b", p.f_cc_min)))
    checks.append(PaperCheck("stiffness level: tr K(f_cc max) / tr K(f_cc min), 1m2b, 90 deg", f"{ratio:.3g}",
                             "> 1", ratio > 1.0))
    return checks
