"""Cartesian stiffness from small ±F pushes along two directions ([1m2b] eq. 28, 30 measured).

A push of F N along the unit direction u_j deflects the end effector by δ_j(F); the pair ±F gives the
compliance column c_j = (δ_j(+F) − δ_j(−F)) / 2F (m/N), in which the deflection's first-order
nonlinearity cancels (the stiffening of a loaded spring, the geometric term −J⁻ᵀ (∂Jᵀ/∂theta F) J⁻¹ of a
force at the tip: both odd in F). With U = [u_1 u_2], the compliance is C = [c_1 c_2] U⁻¹ and the stiffness
K = C⁻¹ (N/m), made symmetric (K + Kᵀ) / 2 (Maxwell's reciprocity; the asymmetry is reported); its
eigenvalues, principal directions and condition number cn = λ_max / λ_min (eq. 30) follow.

The pushes (:class:`StiffnessPlan`) go along two directions with a force each: along x and y the stiff
direction's share of a deflection vanishes near the singular poses (cn up to ~10³), so a plan from the
expected principal directions, sized for similar deflections, gives K best conditioned; any two
independent directions give it. Each push is a C² transition long against the arm's slowest mode, a hold,
and the mean position over the hold's last part. The stiff direction's pushes come first, from rest: they
barely excite the soft mode, whose ringing after the soft pushes would blur their small deflections.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from rdja_control.arm.measure.profiles import Piecewise, Transition
from rdja_control.arm.measure.rig import Rig, mean_position

__all__ = ["Push", "StiffnessPlan", "StiffnessResult", "measure_stiffness", "stiffness_from_deflections"]

Vec = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Push:
    """±``force`` N along the unit ``direction``; a ``transition`` s long C² change, held ``hold`` s, the
    position averaged over the hold's last ``average`` s."""

    direction: tuple[float, float]
    force: float
    transition: float = 4.0
    hold: float = 2.0
    average: float = 1.6

    def __post_init__(self) -> None:
        if not math.isclose(math.hypot(*self.direction), 1.0, rel_tol=1e-9):
            raise ValueError(f"direction: must be a unit vector, got {self.direction}")
        if not (math.isfinite(self.force) and self.force > 0.0):
            raise ValueError(f"force: must be > 0 N, got {self.force}")
        if not 0.0 < self.average <= self.hold:
            raise ValueError(f"average: must be in (0, hold = {self.hold}] s, got {self.average}")


@dataclass(frozen=True)
class StiffnessPlan:
    """The two pushes of one measurement, in the order they are made."""

    pushes: tuple[Push, Push]

    def __post_init__(self) -> None:
        U = np.column_stack([p.direction for p in self.pushes])
        if abs(float(np.linalg.det(U))) < 1e-3:
            raise ValueError(f"the push directions {[p.direction for p in self.pushes]} are (nearly) parallel")

    def duration(self) -> float:
        """s of the arm's time the measurement takes."""
        return sum(3.0 * p.transition + 2.0 * p.hold for p in self.pushes)


@dataclass(frozen=True)
class StiffnessResult:
    """A Cartesian stiffness K (N/m, symmetric) with its eigenvalues (ascending), principal directions
    (columns, unit, x >= 0) and condition number; measured ones keep their pushes and deflections."""

    K: Vec
    eigenvalues: Vec
    directions: Vec
    condition_number: float
    asymmetry: float = 0.0                         # ||K_raw - K_rawᵀ|| / (2 ||K||) of a measurement
    pushes: tuple[Push, ...] = ()
    deflections: tuple[tuple[float, float], ...] = field(default=())   # per push: (δ(+F) − δ(−F)) / 2, m

    @classmethod
    def of(cls, K: npt.ArrayLike, **extra: Any) -> StiffnessResult:
        """The eigen-decomposition of a symmetric positive-definite K (ValueError otherwise)."""
        M = np.asarray(K, dtype=float)
        if M.shape != (2, 2) or not np.all(np.isfinite(M)):
            raise ValueError(f"K: expected a finite 2x2 matrix, got {M.tolist()}")
        S = 0.5 * (M + M.T)
        lam, V = np.linalg.eigh(S)
        if lam[0] <= 0.0:
            raise ValueError(f"K is not positive definite: eigenvalues {lam.tolist()}")
        V = V * np.where(V[0] < 0.0, -1.0, 1.0)[None, :]
        return cls(K=S, eigenvalues=lam, directions=V, condition_number=float(lam[1] / lam[0]), **extra)

    def as_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "K": self.K.tolist(), "eigenvalues": self.eigenvalues.tolist(),
            "directions": self.directions.T.tolist(), "condition_number": self.condition_number,
            "principal_angles_deg": [math.degrees(math.atan2(v[1], v[0])) for v in self.directions.T]}
        if self.pushes:
            out["asymmetry"] = self.asymmetry
            out["pushes"] = [{"direction": list(p.direction), "force": p.force, "deflection": list(d)}
                             for p, d in zip(self.pushes, self.deflections, strict=True)]
        return out


def stiffness_from_deflections(pushes: tuple[Push, Push], deflections: tuple[Vec, Vec]) -> StiffnessResult:
    """K from the half-differences δ_j = (δ(+F_j) − δ(−F_j)) / 2 (m) of two pushes (see the module)."""
    U = np.column_stack([p.direction for p in pushes])
    Cu = np.column_stack([d / p.force for p, d in zip(pushes, deflections, strict=True)])
    C = Cu @ np.linalg.inv(U)
    K_raw = np.linalg.inv(C)
    asym = float(np.linalg.norm(K_raw - K_raw.T) / (2.0 * np.linalg.norm(K_raw)))
    return StiffnessResult.of(K_raw, asymmetry=asym, pushes=tuple(pushes),
                              deflections=tuple((float(d[0]), float(d[1])) for d in deflections))


def measure_stiffness(rig: Rig, plan: StiffnessPlan) -> StiffnessResult:
    """The Cartesian stiffness of the arm at its equilibrium, from the plan's ±F pushes (see the module).
    The force is back at zero when it returns."""
    parts: list[Transition] = []
    windows: list[tuple[float, float]] = []
    t = rig.free_from()
    last = (0.0, 0.0)
    for push in plan.pushes:
        u = np.array(push.direction) * push.force
        for target in ((float(u[0]), float(u[1])), (-float(u[0]), -float(u[1]))):
            parts.append(Transition(last, target, t, push.transition))
            t += push.transition + push.hold
            windows.append((t - push.average, t))
            last = target
        parts.append(Transition(last, (0.0, 0.0), t, push.transition))
        t += push.transition
        last = (0.0, 0.0)
    rig.apply(Piecewise(tuple(parts)))
    rig.advance(t)
    means = [mean_position(rig, a, b) for a, b in windows]
    deflections = ((means[0] - means[1]) / 2.0, (means[2] - means[3]) / 2.0)
    return stiffness_from_deflections(plan.pushes, deflections)
