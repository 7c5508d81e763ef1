"""The RDJ-DA test bench URDF: body inertias through Pinocchio, the pulley loop from its transmissions.

The bench's four bodies are independent revolute joints in the URDF tree; the closed pulley loop is the
linear map ``[q, q_I] = Q q_A`` recorded in the ``<transmission>`` elements (eq. 31-33), so the
actuator-space inertia of eq. 13 is ``Q_fullᵀ M_q Q_full`` with ``M_q`` Pinocchio's joint-space mass matrix.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

__all__ = ["BenchInfo", "bench_actuator_inertia", "load_bench_model", "read_rdja_bench"]

#: Joint names of the bench URDF.
ACTUATOR_JOINTS = ("actuator1", "actuator2")
OUTPUT_JOINT = "output"
PULLEY_I_JOINT = "pulley_I"


@dataclass(frozen=True)
class BenchInfo:
    """What the bench URDF says: inertias about the joint axes (kg m^2) and the ratios."""

    M_A01: float
    M_A02: float
    M_J0: float
    M_I0: float
    r1: float     # R1 / R_I1
    r2: float     # R2 / R_I2
    N1: float     # motor-1 reduction
    N2: float     # motor-2 reduction

    @property
    def alpha(self) -> float:
        """alpha = r2 / (r1 + r2) (eq. 33)."""
        return self.r2 / (self.r1 + self.r2)


def load_bench_model(urdf: Path) -> object:
    """The bench as a Pinocchio model (import deferred so that Pinocchio is needed only here)."""
    import pinocchio as pin

    return pin.buildModelFromUrdf(str(urdf))


def _axis_inertias(urdf: Path) -> dict[str, float]:
    """Inertia of each joint's child body about the joint axis, from Pinocchio's mass matrix at q = 0."""
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    M = pin.crba(model, data, pin.neutral(model))
    out = {}
    for jid in range(1, model.njoints):
        name = model.names[jid]
        idx = model.joints[jid].idx_v
        col = np.asarray(M)[:, idx].copy()
        col[idx] = 0.0
        if np.any(np.abs(col) > 1e-12):
            raise ValueError(f"joint {name} is dynamically coupled to another in the tree; expected independent bodies")
        out[name] = float(M[idx, idx])
    return out


def _child(elem: ET.Element, tag: str, where: str) -> ET.Element:
    found = elem.find(tag)
    if found is None or found.text is None:
        raise ValueError(f"{where}: missing <{tag}>")
    return found


def _float(elem: ET.Element, tag: str, where: str) -> float:
    text = _child(elem, tag, where).text or ""
    try:
        value = float(text)
    except ValueError as exc:
        raise ValueError(f"{where}: <{tag}> is not a number: {text!r}") from exc
    if not np.isfinite(value) or value <= 0.0:
        raise ValueError(f"{where}: <{tag}> must be finite and > 0, got {value}")
    return value


def read_rdja_bench(urdf: Path) -> BenchInfo:
    """Read the inertias (Pinocchio) and the ratios (transmissions) of an RDJ-DA bench URDF."""
    inertias = _axis_inertias(urdf)
    for name in (*ACTUATOR_JOINTS, OUTPUT_JOINT, PULLEY_I_JOINT):
        if name not in inertias:
            raise ValueError(f"no joint named {name!r}")
        if not np.isfinite(inertias[name]) or inertias[name] < 0.0:
            raise ValueError(f"joint {name!r}: inertia about its axis must be finite and >= 0, got {inertias[name]}")
    if inertias[OUTPUT_JOINT] <= 0.0:
        raise ValueError(f"joint {OUTPUT_JOINT!r}: the output link inertia M_J0 must be > 0")
    root = ET.parse(urdf).getroot()
    reductions: dict[str, float] = {}
    ratios: dict[str, float] = {}
    for tr in root.iter("transmission"):
        kind = (tr.findtext("type") or "").strip()
        where = f"transmission {tr.get('name')!r}"
        if kind.endswith("SimpleTransmission"):
            joint = tr.find("joint")
            actuator = tr.find("actuator")
            if joint is None or actuator is None:
                raise ValueError(f"{where}: needs a <joint> and an <actuator>")
            reductions[joint.get("name", "")] = _float(actuator, "mechanicalReduction", where)
        elif kind == "rdja_description/PulleyDifferential":
            for act in tr.iter("actuator"):
                ratios[act.get("name", "")] = _float(act, "pulleyRatio", where)
    for name in ACTUATOR_JOINTS:
        if name not in reductions:
            raise ValueError(f"no SimpleTransmission drives joint {name!r}")
        if name not in ratios:
            raise ValueError(f"the PulleyDifferential transmission gives no pulleyRatio for {name!r}")
    return BenchInfo(
        M_A01=inertias["actuator1"], M_A02=inertias["actuator2"],
        M_J0=inertias[OUTPUT_JOINT], M_I0=inertias[PULLEY_I_JOINT],
        r1=ratios["actuator1"], r2=ratios["actuator2"],
        N1=reductions["actuator1"], N2=reductions["actuator2"],
    )


def bench_actuator_inertia(urdf: Path, r1: float, r2: float,
                           M_01: float, M_02: float) -> npt.NDArray[np.float64]:
    """M_A of eq. 13 from the URDF through Pinocchio: Qᵀ M_q Q + diag(M_01, M_02), kg m^2.

    ``Q`` maps q_A to the URDF joints (actuator1, actuator2, output, pulley_I) by eq. 31-32;
    ``M_01``, ``M_02`` are the motor + gearhead inertias reflected to q_A space.
    """
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    M_q = np.asarray(pin.crba(model, data, pin.neutral(model)))
    s = r1 + r2
    rows = {"actuator1": (1.0, 0.0), "actuator2": (0.0, 1.0),
            OUTPUT_JOINT: (r1 / s, r2 / s), PULLEY_I_JOINT: (r1 * r2 / s, -r1 * r2 / s)}
    Q = np.zeros((model.nv, 2))
    for jid in range(1, model.njoints):
        Q[model.joints[jid].idx_v] = rows[model.names[jid]]
    return Q.T @ M_q @ Q + np.diag([M_01, M_02])
