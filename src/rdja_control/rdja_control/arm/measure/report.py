"""A structure's measurement beside the analysis at the same pose and level, with the errors (JSON-ready).

Errors are relative, measured / analysis − 1: per stiffness eigenvalue, of the condition number, of K
(Frobenius), of each direction's maximum force and of |FSmin|; principal directions and the FSmin direction
as angles in degrees. The summary gives the largest error of each against the tolerances of the project's
acceptance (|FSmin| 3 %, condition numbers and eigenvalues 5 %).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt

from rdja_control.arm.analysis import equilibrium_stiffness
from rdja_control.arm.force import fsmin, max_force_along, max_force_polygon
from rdja_control.arm.measure.session import PoseMeasurement, StructureMeasurement
from rdja_control.arm.measure.stiffness import StiffnessResult
from rdja_description.arm.inputs import Structure
from rdja_description.arm.structure import arm_structure
from rdja_description.params import ArmParams

__all__ = ["TOLERANCES", "pose_json", "structure_json"]

Vec = npt.NDArray[np.float64]

#: The largest relative errors that pass.
TOLERANCES = {"fsmin": 0.03, "condition_number": 0.05, "eigenvalues": 0.05}


def _angle_gap(a: Vec, b: Vec) -> float:
    """Angle (deg, 0…90) between the lines along unit vectors a and b."""
    c = min(1.0, abs(float(a @ b)))
    return math.degrees(math.acos(c))


def stiffness_entry(p: ArmParams, structure: Structure, theta: Vec, f_cc: float, measured: StiffnessResult,
                    paper_f_cc: float | None = None) -> dict[str, Any]:
    """The measured stiffness at f_cc beside the analysis (eq. 28) and the errors."""
    a = StiffnessResult.of(equilibrium_stiffness(p, theta, structure, f_cc))
    out: dict[str, Any] = {
        "f_cc": f_cc, "measured": measured.as_json(), "analysis": a.as_json(),
        "error": {"eigenvalues": (measured.eigenvalues / a.eigenvalues - 1.0).tolist(),
                  "condition_number": measured.condition_number / a.condition_number - 1.0,
                  "K": float(np.linalg.norm(measured.K - a.K) / np.linalg.norm(a.K)),
                  "principal_angle_deg": _angle_gap(measured.directions[:, 0], a.directions[:, 0])}}
    if paper_f_cc is not None and paper_f_cc != f_cc:
        out["analysis_at_paper_level"] = {"f_cc": paper_f_cc, **StiffnessResult.of(
            equilibrium_stiffness(p, theta, structure, paper_f_cc)).as_json()}
    return out


def force_entry(p: ArmParams, structure: Structure, pose: PoseMeasurement) -> dict[str, Any]:
    """The measured forces along each direction and |FSmin| beside the analysis (section III, f_cc_min)."""
    theta = pose.theta
    angles = [math.atan2(y.direction[1], y.direction[0]) for y in pose.yields]
    analysis = max_force_along(p, theta, angles, structure)
    measured = np.array([y.force for y in pose.yields])
    out: dict[str, Any] = {
        "f_cc": p.f_cc_min,
        "directions_deg": [math.degrees(a) for a in angles],
        "measured": measured.tolist(), "analysis": analysis.tolist(),
        "error": (measured / analysis - 1.0).tolist(),
        "yields": [y.as_json() for y in pose.yields],
        "skipped": [{"direction_deg": deg, "stability_margin": m} for deg, m in pose.skipped],
        "analysis_polygon": max_force_polygon(p, theta, structure).tolist()}
    if pose.polygon is not None:
        out["measured_polygon"] = pose.polygon.as_json()
    mag, vec = fsmin(p, theta, structure)
    entry: dict[str, Any] = {"analysis": mag, "analysis_direction_deg": math.degrees(math.atan2(vec[1], vec[0]))}
    if pose.fsmin is not None:
        m = pose.fsmin
        d = np.array(m.direction)
        entry.update({"measured": m.force, "direction_deg": m.angle_deg, "yielded": m.yielded,
                      "error": m.force / mag - 1.0,
                      "direction_gap_deg": _angle_gap(d, vec / np.linalg.norm(vec)),
                      "analysis_along_measured_direction": float(max_force_along(
                          p, theta, [math.atan2(d[1], d[0])], structure)[0]),
                      "yield": m.as_json()})
        if pose.polygon is not None:
            entry["hull_distance"] = pose.polygon.nearest_edge()[0]
    out["fsmin"] = entry
    return out


def pose_json(p: ArmParams, structure: Structure, pose: PoseMeasurement) -> dict[str, Any]:
    """One pose's entry of the report."""
    out: dict[str, Any] = {
        "theta_deg": np.degrees(pose.theta).tolist(), "theta2_deg": math.degrees(float(pose.theta[1])),
        "xy": pose.xy.tolist(),
        "stiffness": {level: stiffness_entry(p, structure, pose.theta, f_cc, K,
                                             paper_f_cc=p.f_cc_max if level == "max" else None)
                      for level, (f_cc, K) in pose.stiffness.items()},
        "equilibrium_shift_m": pose.rest_shift, "move_speed_rad_s": pose.move_speed,
        "repeated_yields": [{"first": a.as_json(), "again": b.as_json()} for a, b in pose.repeated],
        "recoveries": list(pose.recoveries), "error": pose.error}
    if pose.yields:
        out["force"] = force_entry(p, structure, pose)
    return out


def _worst(values: list[float]) -> float:
    finite = [abs(v) for v in values if math.isfinite(v)]
    return max(finite) if finite else math.nan


def structure_json(m: StructureMeasurement) -> dict[str, Any]:
    """The report of one structure: per pose and level, measured beside the analysis, and the summary."""
    p = m.params
    poses = [pose_json(p, m.structure, pose) for pose in m.poses]
    eig, cn, fs = [], [], []
    for entry in poses:
        for level in entry["stiffness"].values():
            eig += level["error"]["eigenvalues"]
            cn.append(level["error"]["condition_number"])
        f = entry.get("force", {}).get("fsmin", {})
        if "error" in f:
            fs.append(f["error"])
    worst = {"fsmin": _worst(fs), "condition_number": _worst(cn), "eigenvalues": _worst(eig)}
    return {
        "structure": m.structure, "parameter_set": p.name, "actuators": arm_structure(m.structure).n_motors,
        "levels": m.plan.levels(p),
        "paper_levels": {"min": p.f_cc_min, "max": p.f_cc_max},
        "poses": poses,
        "summary": {"worst_error": worst, "tolerance": dict(TOLERANCES),
                    "passed": {k: bool(math.isfinite(v) and v <= TOLERANCES[k]) for k, v in worst.items()},
                    "fsmin_measured": [e.get("force", {}).get("fsmin", {}).get("measured") for e in poses],
                    "theta2_deg": [e["theta2_deg"] for e in poses]}}
