"""The demo on a plant that is not the model (``--plant FILE``): how the simulated joint differs from the
parameter set the estimator and the controller use, for the report.

The controller is designed on its parameter set (eq. 42 with M_d = M of eq. 15); a plant file gives the
simulated joint its own springs and inertias (:mod:`rdja_description.rdja.plant_file`) and non-ideal effects.
The identified Kd, zeta, M against the targets then say what the nominal parameters cost on that plant.
"""

from __future__ import annotations

from typing import Any

from rdja_description.params import RdjaParams
from rdja_description.rdja.model import RdjaModel
from rdja_description.rdja.plant_file import PlantFile

__all__ = ["plant_differences", "plant_document", "plant_text"]


def plant_differences(plant: PlantFile, nominal: RdjaParams) -> dict[str, tuple[float, float]]:
    """{name: (plant value, nominal value)} of the figures the admittance depends on (SI)."""
    p, n = RdjaModel.from_params(plant.params), RdjaModel.from_params(nominal)
    return {"K_r": (p.K_r, n.K_r), "M_A1": (plant.params.M_A1, nominal.M_A1), "M_A2": (plant.params.M_A2, nominal.M_A2),
            "M_J0": (plant.params.M_J0, nominal.M_J0), "M": (p.M, n.M), "alpha": (p.alpha, n.alpha)}


def plant_text(plant: PlantFile, nominal: RdjaParams) -> str:
    """The report's ``plant`` lines: the plant against the model, and its non-ideal effects."""
    units = {"K_r": "N m/rad", "M_A1": "kg m^2", "M_A2": "kg m^2", "M_J0": "kg m^2", "M": "kg m^2", "alpha": ""}
    parts = []
    for key, (mine, theirs) in plant_differences(plant, nominal).items():
        change = f"{(mine / theirs - 1.0) * 100:+.1f} %" if mine != theirs else "the same"
        parts.append(f"{key} {mine:.4g} {units[key]} ({change})".replace("  ", " "))
    return (f"plant    {plant.name} ({plant.source}): the simulated joint is not the model {nominal.name} that the "
            f"estimator and the controller use\n         " + ", ".join(parts)
            + f"\n         non-ideal: {plant.nonideal.describe()}")


def plant_document(plant: PlantFile, nominal: RdjaParams) -> dict[str, Any]:
    """``report.json``'s ``plant``: its name, file, the figures against the model's, the non-ideal effects."""
    n = plant.nonideal
    return {"name": plant.name, "source": plant.source, "model": nominal.name,
            "against_model": {k: {"plant": a, "model": b, "error": a / b - 1.0}
                              for k, (a, b) in plant_differences(plant, nominal).items()},
            "nonideal": {"motor_friction": [vars(f) for f in n.motor_friction],
                         "output_friction": vars(n.output_friction), "torque_gain": list(n.torque_gain),
                         "encoder_noise": list(n.encoder_noise), "seed": n.seed}}
