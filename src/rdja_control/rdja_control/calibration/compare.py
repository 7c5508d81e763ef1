"""The identified joint against the plant file a simulated bag was recorded on: per parameter the plant's value,
the nominal one, the identified one and the error (``rdja-calibrate fit --compare PLANT``).

Only a simulation has such a file (a real bench has no ground truth): the comparison validates the
experiment and the fit, it takes no part in them. The bounds are the calibration's acceptance: every spring
and inertia value within :data:`BOUNDS` ``["spring"]`` / ``["inertia"]`` (3 %), every friction value within
15 %, the torque gains within 1 %. ROS-free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rdja_control.calibration.identified import Identification
from rdja_description.rdja.model import RdjaModel
from rdja_description.rdja.plant_file import FRICTION_POINTS, PlantFile

__all__ = ["BOUNDS", "COMPARED", "Comparison", "compare", "comparison_table", "plant_values"]

#: The largest relative error accepted per group of parameters.
BOUNDS = {"spring": 0.03, "inertia": 0.03, "gain": 0.01, "friction": 0.15}
#: The parameters compared, in table order.
COMPARED = ("K_r", "K", "M_A1", "M_A2", "M_J0", "M", "g1", "g2",
            *(f"{p}.{k}" for p in FRICTION_POINTS for k in ("coulomb", "static", "stribeck_velocity", "viscous")))


def plant_values(plant: PlantFile) -> dict[str, float]:
    """The plant file's values under the names of :attr:`Identification.estimates`."""
    p = plant.params
    m = RdjaModel.from_params(p)
    ni = plant.nonideal
    out = {"K_r": float(m.K_r), "K": p.springs.K if p.springs is not None else math.nan, "M_A1": p.M_A1,
           "M_A2": p.M_A2, "M_J0": p.M_J0, "M": float(m.M), "g1": float(ni.torque_gain[0]),
           "g2": float(ni.torque_gain[1])}
    for point, f in zip(FRICTION_POINTS, (*ni.motor_friction, ni.output_friction), strict=True):
        out.update({f"{point}.coulomb": f.coulomb, f"{point}.static": f.static,
                    f"{point}.stribeck_velocity": f.stribeck_velocity, f"{point}.viscous": f.viscous})
    return out


@dataclass(frozen=True)
class Comparison:
    """One parameter: the plant's, nominal and identified values, the relative error, its bound, whether met."""

    name: str
    group: str
    plant: float
    nominal: float
    identified: float
    ci: float
    unit: str
    error: float
    bound: float

    @property
    def met(self) -> bool:
        return abs(self.error) <= self.bound

    def to_dict(self) -> dict[str, object]:
        return {"plant": self.plant, "nominal": self.nominal, "identified": self.identified, "ci95": self.ci,
                "unit": self.unit, "error": self.error, "bound": self.bound, "met": self.met}


def compare(ident: Identification, plant: PlantFile) -> list[Comparison]:
    """Every parameter of :data:`COMPARED` the plant has (a Stribeck velocity only where it has a breakaway)."""
    truth = plant_values(plant)
    out = []
    for name in COMPARED:
        e = ident.estimates[name]
        value = truth[name]
        if name.endswith(".stribeck_velocity") and truth[name.replace("stribeck_velocity", "static")] <= \
                truth[name.replace("stribeck_velocity", "coulomb")]:
            continue
        error = e.value / value - 1.0 if value != 0.0 else (math.inf if e.value != 0.0 else 0.0)
        out.append(Comparison(name, e.group, value, e.nominal if e.nominal is not None else math.nan, e.value,
                              e.ci, e.unit, error, BOUNDS[e.group]))
    return out


def comparison_table(rows: list[Comparison], plant: str) -> str:
    """The comparison as a text table (plant, nominal, identified ± 95 %, error, bound)."""
    lines = [f"against the plant file {plant} (simulation only):",
             f"{'parameter':28s} {'plant':>12s} {'nominal':>12s} {'identified':>12s} {'± 95 %':>10s} "
             f"{'error':>8s} {'bound':>6s}"]
    for r in rows:
        lines.append(f"{r.name:28s} {r.plant:12.6g} {r.nominal:12.6g} {r.identified:12.6g} {r.ci:10.3g} "
                     f"{100 * r.error:+7.2f}% {100 * r.bound:5.0f}%" + ("" if r.met else "  NOT MET"))
    missed = [r.name for r in rows if not r.met]
    lines.append("every parameter within its bound" if not missed else f"beyond the bound: {', '.join(missed)}")
    return "\n".join(lines)
