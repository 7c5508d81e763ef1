"""``--plant FILE`` of ``rdja-stack`` and the demo: the simulated plant's own mechanism file, checked here.

The value becomes the driver's ``sim_plant`` parameter: a preset name of rdja_description (``realistic``) as
it is, a file as its absolute path (the driver may run in another directory). The file is loaded first
(:func:`rdja_description.rdja.plant_file.load_plant`), so a bad one is refused before any node starts, with
the loader's message naming the file and the field.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rdja_description.params import ParameterError
from rdja_description.rdja.plant_file import PlantFile, load_plant

__all__ = ["DRIVER", "PlantOptionError", "driver_plant_params", "plant_value"]

#: The node whose parameter ``sim_plant`` is.
DRIVER = "can_motor_driver"


class PlantOptionError(ValueError):
    """``--plant`` cannot be used as given (a bad file, no simulation, another mechanism)."""


def plant_value(name: str) -> tuple[str, PlantFile]:
    """The ``sim_plant`` value for ``name`` (a preset or a file) and the plant file it names."""
    try:
        plant = load_plant(name)
    except ParameterError as exc:
        raise PlantOptionError(f"--plant {name}: {exc}") from None
    path = Path(name)
    return (str(path.resolve()) if path.suffix in (".yaml", ".yml") or path.exists() else name), plant


def driver_plant_params(name: str | None, mechanism: str, sim: bool) -> dict[str, Any]:
    """The driver's parameters for ``--plant name`` (empty without it); PlantOptionError if it cannot apply."""
    if name is None:
        return {}
    if not sim:
        raise PlantOptionError("--plant is the simulated plant's mechanism: it needs --sim")
    if mechanism != "rdja":
        raise PlantOptionError(f"--plant is for the RDJ-DA's simulated plant, not the {mechanism}'s")
    value, _ = plant_value(name)
    return {"sim_plant": value}
