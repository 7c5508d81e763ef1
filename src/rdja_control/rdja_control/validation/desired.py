"""The desired admittance of eq. 1 over the time of a bag, and where each value came from.

The controller's desired values (``Kd``, ``zeta``, ``M_d``) come from, in this order:

1. the options (``--kd``, ``--zeta``, ``--md``): what the user asks for holds over the whole record;
2. the bag's ``custom_data`` (``rdja-bag record``): the values at the start and their changes;
3. a recorded ``/parameter_events`` (``ros2 bag record`` or any recorder): the values the controller
   declared or changed, from the time it announced them.

``zeta`` defaults to the parameter set's and ``M_d`` (0: the joint's own) to M of eq. 15 once Kd is
known. Where Kd is known nowhere, that part of the record is identification only (no desired values).
:func:`desired_spans` cuts the record where a desired value changes; each span is validated alone.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from rdja_control.validation.identify import SecondOrder
from rdja_description.rdja.model import RdjaModel
from rdja_msgs_py.bags.parameters import ParameterChange, RecordedParameters

__all__ = ["Desired", "DesiredSpan", "DesiredValues", "desired_spans"]

#: (key of :class:`Desired`, the controller's parameter, the option that gives it)
_KEYS = (("Kd", "Kd", "--kd"), ("zeta", "zeta", "--zeta"), ("M", "M_d", "--md"))


@dataclass(frozen=True)
class Desired:
    """The desired admittance of eq. 1 and where each value came from."""

    Kd: float
    zeta: float
    M: float
    sources: dict[str, str]

    @property
    def model(self) -> SecondOrder:
        return SecondOrder.from_targets(self.Kd, self.zeta, self.M)

    @property
    def D(self) -> float:
        return self.model.D

    @property
    def wn(self) -> float:
        return self.model.wn


@dataclass(frozen=True)
class DesiredValues:
    """The desired values asked for on the command line (None: not given)."""

    Kd: float | None = None
    zeta: float | None = None
    M: float | None = None


@dataclass(frozen=True)
class DesiredSpan:
    """A part of the record, [t0, t1) s in the series' time base, with one set of desired values."""

    t0: float
    t1: float
    desired: Desired | None          # None: identification only


def _number(value: Any) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value)


def _is_node(fqn: str, node: str) -> bool:
    return node in (fqn, fqn.rsplit("/", 1)[-1])


def _recorded(parameters: RecordedParameters, events: Sequence[ParameterChange], node: str
              ) -> tuple[str, dict[str, Any], list[ParameterChange], str]:
    """(node, values at the start, changes, label of the source) of the controller."""
    found = next((fqn for fqn in sorted(parameters.nodes) if _is_node(fqn, node)), None)
    if found is not None:
        changes = [c for c in parameters.changes if c.node == found]
        return found, dict(parameters.nodes[found]), changes, "bag"
    changes = [c for c in events if _is_node(c.node, node)]
    fqn = changes[0].node if changes else node
    return fqn, {}, [c for c in changes if c.node == fqn], "/parameter_events"


def _desired_at(options: DesiredValues, values: dict[str, Any], fqn: str, label: str,
                model: RdjaModel) -> Desired | None:
    out: dict[str, float] = {}
    sources: dict[str, str] = {}
    for key, param, flag in _KEYS:
        given = getattr(options, key)
        recorded = _number(values.get(param))
        if given is not None:
            out[key], sources[key] = float(given), flag
        elif recorded is not None and not (key == "M" and recorded <= 0.0):
            out[key], sources[key] = recorded, f"{label}: {fqn} {param}"
        elif key == "Kd":
            return None
        elif key == "zeta":
            out[key], sources[key] = model.params.zeta, f"parameter set {model.params.name}"
        else:
            zero = f"; {label}: {fqn} M_d = 0" if recorded is not None else ""
            out[key], sources[key] = model.M, f"M of {model.params.name} (eq. 15{zero})"
    if not (math.isfinite(out["Kd"]) and out["Kd"] > 0.0 and math.isfinite(out["M"]) and out["M"] > 0.0
            and math.isfinite(out["zeta"]) and out["zeta"] >= 0.0):
        raise ValueError(f"desired Kd = {out['Kd']:g}, zeta = {out['zeta']:g}, M = {out['M']:g} are not a "
                         "physical admittance")
    return Desired(Kd=out["Kd"], zeta=out["zeta"], M=out["M"], sources=sources)


def desired_spans(options: DesiredValues, parameters: RecordedParameters, events: Sequence[ParameterChange],
                  node: str, model: RdjaModel, series_time: Callable[[int], float]) -> list[DesiredSpan]:
    """The record cut where the controller's desired values change (module docstring).

    ``series_time`` maps a receive time (ns) to the series' time base (s). Raises ``ValueError`` for
    desired values that are not a physical admittance."""
    fqn, values, changes, label = _recorded(parameters, events, node)
    wanted = {param for key, param, _ in _KEYS if getattr(options, key) is None}
    changes = sorted((c for c in changes if c.name in wanted), key=lambda c: c.t_ns)
    spans: list[DesiredSpan] = []
    t0 = -math.inf
    current = _desired_at(options, values, fqn, label, model)
    for c in changes:
        values[c.name] = c.value
        new = _desired_at(options, values, fqn, label, model)
        if new == current:
            continue
        t = series_time(c.t_ns)
        if t > t0:
            spans.append(DesiredSpan(t0, t, current))
            t0 = t
        current = new
    spans.append(DesiredSpan(t0, math.inf, current))
    return spans
