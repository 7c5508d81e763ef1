"""The identified joint: the fit's parameters as the physical values of a parameter set, each with its 95 %
interval and the nominal value beside it.

From the fit (:mod:`.fit`, in q_A space) to the quantities of the paper and of a parameter set:

* the spring stiffness about pulley A2, K_r (eq. 39), and per spring K = K_r / (count R_k²) with the spring
  geometry (count, R_k) of the nominal set (a drawing's dimensions; only K_r enters the dynamics);
* the inertias: M_A = diag(M_A1, M_A2) + Jᵀ M_J0 J + J_Iᵀ M_I0 J_I (eq. 13) has three entries for four bodies,
  so M_I0 (pulley I, 1 % of M_A's entries) keeps its nominal value and M_J0 = (M_A12 + J_I1² M_I0) / (J1 J2),
  M_A1 = M_A11 - J1² M_J0 - J_I1² M_I0, M_A2 = M_A22 - J2² M_J0 - J_I1² M_I0; the output's M = (J M_A⁻¹ Jᵀ)⁻¹
  (eq. 15);
* the torque gains g1, g2 (applied / reported motor torque);
* friction per point in the plant file's terms (:class:`~rdja_description.rdja.plant_file.Friction`):
  Coulomb F_C, breakaway F_S = F_C + dF, Stribeck velocity v_S (none where the fit finds no breakaway above
  Coulomb), viscous b; the motors' at their shafts, the output's at the output;
* the spring zero (q_A2 where the springs are relaxed, -c2 / K_r) and actuator 1's torque offset c1.

Intervals of derived values follow the fit's covariance by the delta method (a numerical gradient). ROS-free.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from rdja_control.calibration.fit import FitResult
from rdja_control.calibration.regression import COLUMNS, POINTS
from rdja_description.rdja.model import RdjaModel, actuator_inertia, output_inertia
from rdja_description.rdja.plant_file import Friction

__all__ = ["Estimate", "Identification"]

#: Relative step of the numerical gradients.
_STEP = 1e-6


@dataclass(frozen=True)
class Estimate:
    """One identified value: ``ci`` the half-width of its 95 % interval (0 when it is not identified: a
    reference, a value taken as zero, a nominal one), its unit, the nominal value, its group and a note."""

    name: str
    value: float
    ci: float
    unit: str
    nominal: float | None
    group: str
    note: str = ""

    @property
    def identified(self) -> bool:
        return self.ci > 0.0

    def to_dict(self) -> dict[str, object]:
        return {"value": self.value, "ci95": self.ci, "unit": self.unit, "nominal": self.nominal,
                "group": self.group, "identified": self.identified, **({"note": self.note} if self.note else {})}


def _derived(model: RdjaModel, values: Mapping[str, float], v_S: tuple[float | None, ...]) -> dict[str, float]:
    """The physical values (module) of the fit's linear values and Stribeck velocities."""
    p = model.params
    J1, J2 = model.J1, model.J2
    JI2 = float(model.J_I[0]) ** 2
    M_I0 = p.M_I0
    M_J0 = (values["M_A12"] + JI2 * M_I0) / (J1 * J2)
    M_A1 = values["M_A11"] - J1 * J1 * M_J0 - JI2 * M_I0
    M_A2 = values["M_A22"] - J2 * J2 * M_J0 - JI2 * M_I0
    M_A = actuator_inertia(M_A1, M_A2, model.J, model.J_I, M_J0, M_I0)
    springs = p.springs
    K_r = values["K_r"]
    out = {"K_r": K_r, "K": K_r / (springs.count * springs.R_k**2) if springs is not None else math.nan,
           "M_A1": M_A1, "M_A2": M_A2, "M_J0": M_J0, "M": output_inertia(M_A, model.J),
           "M_A11": values["M_A11"], "M_A12": values["M_A12"], "M_A22": values["M_A22"],
           "g1": values["g1"], "g2": values["g2"],
           "spring_zero": -values["c2"] / K_r if K_r > 0.0 else 0.0, "c1": values["c1"]}
    for i, (point, tag) in enumerate(zip(POINTS, ("1", "2", "out"), strict=True)):
        out[f"{point}.coulomb"] = values[f"F_C{tag}"]
        out[f"{point}.static"] = values[f"F_C{tag}"] + values[f"dF{tag}"]
        v = v_S[i]
        out[f"{point}.stribeck_velocity"] = 0.0 if v is None else float(v)
        out[f"{point}.viscous"] = values[f"b{tag if tag != 'out' else '_out'}"]
    return out


def _nominal(model: RdjaModel) -> dict[str, float]:
    p = model.params
    springs = p.springs
    out = {"K_r": model.K_r, "K": springs.K if springs is not None else math.nan, "M_A1": p.M_A1, "M_A2": p.M_A2,
           "M_J0": p.M_J0, "M": model.M, "M_A11": float(model.M_A[0, 0]), "M_A12": float(model.M_A[0, 1]),
           "M_A22": float(model.M_A[1, 1]), "g1": 1.0, "g2": 1.0, "spring_zero": 0.0, "c1": 0.0}
    for point in POINTS:
        for key in ("coulomb", "static", "stribeck_velocity", "viscous"):
            out[f"{point}.{key}"] = 0.0
    return out


_UNITS = {"K_r": "N m/rad", "K": "N/m", "M_A1": "kg m^2", "M_A2": "kg m^2", "M_J0": "kg m^2", "M": "kg m^2",
          "M_A11": "kg m^2", "M_A12": "kg m^2", "M_A22": "kg m^2", "g1": "", "g2": "", "spring_zero": "rad",
          "c1": "N m", "coulomb": "N m", "static": "N m", "stribeck_velocity": "rad/s", "viscous": "N m s/rad"}
_GROUPS = {"K_r": "spring", "K": "spring", "M_A1": "inertia", "M_A2": "inertia", "M_J0": "inertia",
           "M": "inertia", "M_A11": "inertia", "M_A12": "inertia", "M_A22": "inertia", "g1": "gain", "g2": "gain",
           "spring_zero": "offset", "c1": "offset"}


class Identification:
    """The identified joint of one fit (see the module)."""

    def __init__(self, fit: FitResult, model: RdjaModel, source: str) -> None:
        self.fit = fit
        self.model = model
        self.source = source
        values = _derived(model, fit.values, fit.v_S)
        nominal = _nominal(model)
        ci = self._intervals(lambda vals, vs: _derived(model, vals, vs), values)
        self.estimates: dict[str, Estimate] = {}
        for name, value in values.items():
            key = name.split(".")[-1]
            note = self._note(name)
            self.estimates[name] = Estimate(name, float(value), 0.0 if note else float(ci[name]), _UNITS[key],
                                            nominal.get(name), _GROUPS.get(name, "friction"), note)

    def _note(self, name: str) -> str:
        """Why a value is not identified ("" when it is)."""
        f = self.fit
        if f.reference == "spring" and name in ("K_r", "K"):
            return "reference: taken as known (the scale of the fit)"
        if f.reference == "gains" and name in ("g1", "g2"):
            return "reference: taken as known (the scale of the fit)"
        point, _, key = name.partition(".")
        if point in POINTS:
            tag = {"motor1": "1", "motor2": "2", "output": "out"}[point]
            column = {"coulomb": f"F_C{tag}", "static": f"dF{tag}", "viscous": f"b{tag if tag != 'out' else '_out'}",
                      "stribeck_velocity": f"dF{tag}"}[key]
            if f.std.get(column, 0.0) == 0.0:
                if key in ("static", "stribeck_velocity"):
                    return "no breakaway above the Coulomb friction found" if key == "stribeck_velocity" else \
                        "no breakaway above the Coulomb friction found: the Coulomb friction"
                return "came out negative: taken as 0"
        return ""

    def _intervals(self, fn: Callable[[dict[str, float], tuple[float | None, ...]], dict[str, float]],
                   base: dict[str, float]) -> dict[str, float]:
        """1.96 standard deviations of every output of ``fn`` by the delta method over the fit's covariance."""
        f = self.fit
        grads = np.zeros((len(f.order), len(base)))
        names = list(base)
        for k, entry in enumerate(f.order):
            values = dict(f.values)
            v_S = list(f.v_S)
            if entry.startswith("log_v_S"):
                i = int(entry[-1])
                assert v_S[i] is not None
                h = _STEP
                v_S[i] = float(v_S[i]) * math.exp(h)   # type: ignore[arg-type]
            else:
                h = _STEP * max(abs(values[entry]), 1e-12)
                values[entry] += h
            out = fn(values, tuple(v_S))
            grads[k] = [(out[n] - base[n]) / h for n in names]
        var = np.einsum("kn,kl,ln->n", grads, f.covariance, grads)
        return {n: 1.96 * math.sqrt(max(float(v), 0.0)) for n, v in zip(names, var, strict=True)}

    # ------------------------------------------------------------------------------ views

    def value(self, name: str) -> float:
        return self.estimates[name].value

    def friction(self, point: str) -> Friction:
        """The identified friction of ``point`` (motor1, motor2 at their shafts; output) as the plant file has it."""
        e = self.estimates
        coulomb = max(0.0, e[f"{point}.coulomb"].value)
        static = max(coulomb, e[f"{point}.static"].value)
        v_s = e[f"{point}.stribeck_velocity"].value if static > coulomb else 0.0
        return Friction(coulomb, static, v_s, max(0.0, e[f"{point}.viscous"].value))

    def to_dict(self) -> dict[str, object]:
        """The document of ``rdja-calibrate fit --json``."""
        f = self.fit
        return {
            "bag": self.source,
            "parameters": {n: e.to_dict() for n, e in self.estimates.items()},
            "reference": {"kind": f.reference, "value": f.reference_value},
            "fit": {"residual_rms": {"actuator1": f.residual_rms[0], "actuator2": f.residual_rms[1]},
                    "residual_share": {"actuator1": f.residual_share[0], "actuator2": f.residual_share[1]},
                    "rows": {"actuator1": f.rows[0], "actuator2": f.rows[1]},
                    "condition_number": f.condition, "autocorrelation_inflation": list(f.inflation),
                    "encoder_step_rad": list(f.resolution)},
            "linear": {name: {"value": f.values[name], "std": f.std[name], "unit": unit} for name, unit in COLUMNS},
            "notes": list(f.notes),
            "problems": dict(f.problems),
            "warnings": dict(f.warnings),
            "units": {"residual_rms": "N m", "encoder_step_rad": "rad"},
        }

    def table(self) -> str:
        """The parameters as a text table: name, identified ± 95 %, nominal, difference."""
        lines = [f"{'parameter':28s} {'identified':>14s} {'± 95 %':>10s} {'nominal':>12s} {'change':>9s}  unit"]
        for name, e in self.estimates.items():
            if name in ("M_A11", "M_A12", "M_A22"):
                continue
            nominal = e.nominal if e.nominal is not None else math.nan
            change = f"{(e.value / nominal - 1.0) * 100.0:+8.2f}%" if nominal not in (0.0,) and math.isfinite(nominal) \
                else "        "
            ci = f"{e.ci:10.3g}" if e.identified else f"{'-':>10s}"
            lines.append(f"{name:28s} {e.value:14.6g} {ci} {nominal:12.6g} {change}  {e.unit}"
                         + (f"  ({e.note})" if e.note else ""))
        f = self.fit
        lines.append(f"fit residual: {f.residual_rms[0]:.3g} N m (actuator 1, {100 * f.residual_share[0]:.2f} % of its "
                     f"torque), {f.residual_rms[1]:.3g} N m (actuator 2, {100 * f.residual_share[1]:.2f} %); "
                     f"{f.rows[0]} + {f.rows[1]} rows, condition number {f.condition:.3g}")
        lines.extend(f"note: {n}" for n in f.notes)
        lines.extend(f"warning: {k}: {v}" for k, v in f.warnings.items())
        return "\n".join(lines)
