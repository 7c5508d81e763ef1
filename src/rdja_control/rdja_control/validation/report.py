"""Offline validation of one RDJ-DA joint from a bag: identified admittance, desired model, limits.

:func:`validate_bag` reads the joint's topics (node namespace ``ns``, default found in the bag):

* ``ns/rdja/joint_states``: the output position q (joint ``output``) and the spring torque tau_A2k;
* ``ns/rdja/sim/external_wrench`` (the torque applied to a simulated joint) or, without it,
  ``ns/rdja/external_wrench`` (the estimated tau_E): torque.z is the input tau_E;
* ``ns/rdja/actuator_states`` and ``ns/rdja/actuator_commands`` for the limits of eq. 44-47.

It estimates q / tau_E (:mod:`.frf`), removes the sampling of the data (:class:`.identify.Sampling`:
with the applied torque, a zero-order hold of its sample period and half that as delay; with the
estimated torque, neither), fits M, D, Kd (:func:`.identify.fit_second_order`) and compares them with
the desired admittance of eq. 1. The desired values are, in this order of precedence: the options
(``--kd`` ...), the parameters of the controller node recorded in the bag, the joint's parameter set
(zeta from it, M_d = M of eq. 15). Kd has no default: a bag without recorded parameters needs it given.

The validation passes when Kd, zeta and M are each within ``tolerance`` (relative) of the desired
values and every limit that the data allow to check holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rdja_control.validation.bagdata import BagSeries, JointSeries, Progress, WrenchSeries, read_series
from rdja_control.validation.frf import METHODS, Frf, FrfError, estimate_frf
from rdja_control.validation.identify import (
    IdentificationError,
    Sampling,
    SecondOrder,
    SecondOrderFit,
    fit_second_order,
)
from rdja_control.validation.limits import LimitCheck, check_limits
from rdja_description.params import ParameterError, load_rdja
from rdja_description.rdja.model import RdjaModel
from rdja_msgs_py.bags.reading import open_bag
from rdja_msgs_py.names import OUTPUT_FRAME, RDJA, RDJA_ACTUATORS, RDJA_JOINTS
from rdja_msgs_py.typestore import jazzy_typestore

__all__ = [
    "INPUTS",
    "Desired",
    "ValidationError",
    "ValidationOptions",
    "ValidationReport",
    "joint_topics",
    "validate_bag",
]

Vec = npt.NDArray[np.float64]
CVec = npt.NDArray[np.complex128]

INPUTS = ("auto", "applied", "estimated")
DEFAULT_PARAMETER_SET = "nagai2011"
CONTROLLER = "impedance_controller"


class ValidationError(ValueError):
    """Data or options that do not allow the validation; the message is one sentence for the user."""


@dataclass(frozen=True)
class ValidationOptions:
    """What to validate against and how; None means the default described in the module docstring."""

    namespace: str | None = None       # node namespace of the joint ("/" for /rdja/...); None: from the bag
    parameter_set: str | None = None   # preset name or YAML path; None: recorded, else nagai2011
    node: str = CONTROLLER             # the controller whose recorded parameters are the desired values
    Kd: float | None = None            # N m/rad
    zeta: float | None = None
    M: float | None = None             # kg m^2
    method: str = "auto"               # auto, sine, h1
    input: str = "auto"                # auto, applied, estimated
    hold: float | None = None          # s
    delay: float | None = None         # s
    settle: float | None = None        # s
    tolerance: float = 0.1             # relative

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValidationError(f"unknown method {self.method!r}: expected one of {', '.join(METHODS)}")
        if self.input not in INPUTS:
            raise ValidationError(f"unknown input {self.input!r}: expected one of {', '.join(INPUTS)}")
        for name in ("Kd", "M"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value > 0.0):
                raise ValidationError(f"{name} must be finite and > 0, got {value}")
        for name in ("zeta", "hold", "delay", "settle"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value >= 0.0):
                raise ValidationError(f"{name} must be finite and >= 0, got {value}")
        if not (math.isfinite(self.tolerance) and self.tolerance > 0.0):
            raise ValidationError(f"tolerance must be finite and > 0, got {self.tolerance}")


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


def joint_topics(namespace: str) -> dict[str, str]:
    """The absolute topic names of one RDJ-DA joint whose nodes live in ``namespace``."""
    ns = "/" + namespace.strip("/")
    base = "" if ns == "/" else ns
    return {key: f"{base}/{getattr(RDJA, key)}" for key in
            ("joint_states", "external_wrench", "sim_external_wrench", "sim_ground_truth", "actuator_states",
             "actuator_commands", "reference")}


def _find_namespace(topics: dict[str, str], source: str) -> str:
    suffix = "/" + RDJA.joint_states
    found = sorted(t[: -len(suffix)] or "/" for t in topics if t.endswith(suffix))
    if not found:
        listing = ", ".join(sorted(topics)) or "none"
        raise ValidationError(f"{source}: no {RDJA.joint_states} topic of an RDJ-DA joint (topics: {listing})")
    if len(found) > 1:
        raise ValidationError(f"{source}: several joints ({', '.join(found)}); choose one with --namespace")
    return found[0]


@dataclass(frozen=True)
class ValidationReport:
    """The result of :func:`validate_bag`."""

    bag: str
    namespace: str
    message_count: int
    read_count: int
    duration: float
    time_base: str
    input_topic: str
    input_kind: str                 # "applied" or "estimated"
    output_topic: str
    parameter_set: str
    frf: Frf                        # as measured
    Y: CVec                         # sampling removed, rad/(N m)
    sampling: Sampling
    settle: float
    fit: SecondOrderFit
    desired: Desired
    limits: tuple[LimitCheck, ...]
    limit_notes: tuple[str, ...]
    tolerance: float
    warnings: tuple[str, ...] = field(default=())

    @property
    def errors(self) -> dict[str, float]:
        """Relative deviations (identified - desired) / desired of Kd, zeta, M."""
        d = self.desired
        return {"Kd": (self.fit.Kd - d.Kd) / d.Kd,
                "zeta": (self.fit.zeta - d.zeta) / d.zeta if d.zeta > 0.0 else math.inf,
                "M": (self.fit.M - d.M) / d.M}

    @property
    def identification_ok(self) -> bool:
        return all(abs(e) <= self.tolerance for e in self.errors.values())

    @property
    def limits_ok(self) -> bool:
        return all(c.ok for c in self.limits)

    @property
    def passed(self) -> bool:
        return self.identification_ok and self.limits_ok

    def frf_points(self) -> list[dict[str, float]]:
        """The measured points (sampling removed) with the desired and fitted models; phases in degrees."""
        w = self.frf.w
        model = self.desired.model.response(w)
        fitted = self.fit.model.response(w)
        phase_model = np.degrees(np.angle(model))
        # the measured phase on the branch of the model's (continuous in w, 0 .. -180 deg)
        phase = phase_model + np.degrees(np.angle(self.Y / model))
        phase_fit = phase_model + np.degrees(np.angle(fitted / model))
        return [{"w": float(w[i]), "mag": float(abs(self.Y[i])), "phase": float(phase[i]),
                 "mag_model": float(abs(model[i])), "phase_model": float(phase_model[i]),
                 "mag_fit": float(abs(fitted[i])), "phase_fit": float(phase_fit[i]),
                 "coherence": float(self.frf.coherence[i])} for i in range(len(w))]

    def to_dict(self) -> dict[str, Any]:
        """The ``rdja-validate --json`` document."""
        d = self.desired
        return {
            "bag": self.bag,
            "Kd": self.fit.Kd, "zeta": self.fit.zeta, "M": self.fit.M, "wn": self.fit.wn, "D": self.fit.D,
            "frf": self.frf_points(),
            "desired": {"Kd": d.Kd, "zeta": d.zeta, "M": d.M, "wn": d.wn, "D": d.D, "sources": d.sources},
            "errors": self.errors,
            "uncertainty": {"Kd": self.fit.rel_std["K"], "M": self.fit.rel_std["M"], "D": self.fit.rel_std["D"]},
            "fit_residual": self.fit.residual,
            "tolerance": self.tolerance,
            "method": self.frf.method,
            "input": {"topic": self.input_topic, "kind": self.input_kind},
            "output": {"topic": self.output_topic, "joint": RDJA_JOINTS[0], "field": "position"},
            "sampling": {"hold": self.sampling.hold, "delay": self.sampling.delay, "settle": self.settle,
                         "time_base": self.time_base},
            "parameter_set": self.parameter_set,
            "limits": [{"name": c.key, "peak": c.peak, "limit": c.limit, "unit": c.unit, "ok": c.ok,
                        "t_peak": c.t_peak, "source": c.source} for c in self.limits],
            "limit_notes": list(self.limit_notes),
            "checks": {"identification": self.identification_ok, "limits": self.limits_ok},
            "passed": self.passed,
            "warnings": list(self.warnings),
            "messages": self.message_count, "messages_read": self.read_count, "duration": self.duration,
            "units": {"w": "rad/s", "mag": "rad/(N m)", "phase": "deg", "Kd": "N m/rad", "M": "kg m^2",
                      "D": "N m s/rad", "wn": "rad/s", "errors": "relative", "t_peak": "s"},
        }

    def table(self) -> str:
        """The human-readable report."""
        d = self.desired
        f = self.fit
        e = self.errors
        w = self.frf.w
        method = "stepped sine" if self.frf.method == "stepped_sine" else "H1 (Welch)"
        lines = [
            f"bag      {self.bag}: {self.message_count} messages, {self.duration:.3f} s (times: {self.time_base})",
            f"input    {self.input_topic} torque.z ({self.input_kind} tau_E)",
            f"output   {self.output_topic} '{RDJA_JOINTS[0]}' position",
            f"method   {method}: {len(w)} frequencies, {w.min():.4g} .. {w.max():.4g} rad/s; hold "
            f"{self.sampling.hold * 1e3:.3g} ms, delay {self.sampling.delay * 1e3:.3g} ms, settle {self.settle:.3g} s",
            "",
            f"{'':15s}{'identified':>13s}{'desired':>13s}{'error':>10s}   desired from",
            f"{'Kd    N m/rad':15s}{f.Kd:13.5g}{d.Kd:13.5g}{e['Kd'] * 100:+9.2f}%   {d.sources['Kd']}",
            f"{'zeta':15s}{f.zeta:13.5g}{d.zeta:13.5g}{e['zeta'] * 100:+9.2f}%   {d.sources['zeta']}",
            f"{'M     kg m^2':15s}{f.M:13.5g}{d.M:13.5g}{e['M'] * 100:+9.2f}%   {d.sources['M']}",
            f"{'D     N m s/rad':15s}{f.D:13.5g}{d.D:13.5g}",
            f"{'wn    rad/s':15s}{f.wn:13.5g}{d.wn:13.5g}",
            "",
            f"{'w rad/s':>10s}{'|Y| rad/(N m)':>15s}{'phase deg':>11s}{'|Y_d|':>12s}{'phase_d':>9s}{'quality':>9s}",
        ]
        for p in self.frf_points():
            lines.append(f"{p['w']:10.4g}{p['mag']:15.5g}{p['phase']:11.2f}{p['mag_model']:12.5g}"
                         f"{p['phase_model']:9.2f}{p['coherence']:9.3f}")
        lines.append("")
        if self.limits:
            lines.append(f"{'limit (eq. 44-47)':20s}{'peak':>11s}{'limit':>11s}{'use':>8s}")
            for c in self.limits:
                lim = "-" if c.limit is None else f"{c.limit:.4g}"
                use = "-" if c.utilization is None else f"{c.utilization * 100:.0f}%"
                lines.append(f"{c.key + ' ' + c.unit:20s}{c.peak:11.4g}{lim:>11s}{use:>8s}  "
                             f"{'ok' if c.ok else 'EXCEEDED'}")
        lines.extend(f"note     {n}" for n in self.limit_notes)
        lines.extend(f"warning  {w_}" for w_ in self.warnings)
        verdict = "PASSED" if self.passed else "FAILED"
        why = []
        if not self.identification_ok:
            why.append(f"identified values beyond {self.tolerance * 100:.3g} % of the desired")
        if not self.limits_ok:
            why.append("limits exceeded: " + ", ".join(c.key for c in self.limits if not c.ok))
        lines.append("")
        lines.append(f"{verdict}" + (f": {'; '.join(why)}" if why else
                                     f" (Kd, zeta, M within {self.tolerance * 100:.3g} %; limits held)"))
        return "\n".join(lines)


def _desired(options: ValidationOptions, series: BagSeries, model: RdjaModel, warnings: list[str]) -> Desired:
    rec = series.parameters
    sources: dict[str, str] = {}
    values: dict[str, float] = {}
    for key, param, option in (("Kd", "Kd", options.Kd), ("zeta", "zeta", options.zeta), ("M", "M_d", options.M)):
        if option is not None:
            values[key], sources[key] = float(option), f"--{key.lower()}"
            continue
        found = rec.find(param, options.node)
        if found is not None and isinstance(found[1], int | float) and not isinstance(found[1], bool):
            value = float(found[1])
            if key == "M" and value <= 0.0:
                values[key], sources[key] = model.M, f"M of {model.params.name} (eq. 15; {found[0]} M_d = 0)"
            else:
                values[key], sources[key] = value, f"bag: {found[0]} {param}"
            changes = rec.changed(found[0], param)
            if changes:
                seen = ", ".join(f"{c.value!r}" for c in changes)
                warnings.append(f"{found[0]} changed {param} while recording (to {seen}); compared against "
                                f"the value at the start, {value:g}")
            continue
        if key == "Kd":
            raise ValidationError(f"{series.path}: the bag records no {options.node} parameters; give the "
                                  "desired stiffness with --kd")
        if key == "zeta":
            values[key], sources[key] = model.params.zeta, f"parameter set {model.params.name}"
        else:
            values[key], sources[key] = model.M, f"M of {model.params.name} (eq. 15)"
    if not (math.isfinite(values["Kd"]) and values["Kd"] > 0.0 and math.isfinite(values["M"]) and values["M"] > 0.0
            and math.isfinite(values["zeta"]) and values["zeta"] >= 0.0):
        raise ValidationError(f"desired Kd = {values['Kd']:g}, zeta = {values['zeta']:g}, M = {values['M']:g} are "
                              "not a physical admittance")
    return Desired(Kd=values["Kd"], zeta=values["zeta"], M=values["M"], sources=sources)


def _input_series(options: ValidationOptions, series: BagSeries, topics: dict[str, str]
                  ) -> tuple[WrenchSeries, str]:
    applied = series.wrenches.get(topics["sim_external_wrench"])
    estimated = series.wrenches.get(topics["external_wrench"])
    if options.input in ("auto", "applied") and applied is not None and len(applied.t) >= 8:
        return applied, "applied"
    if options.input == "applied":
        raise ValidationError(f"{series.path}: no applied torque: the bag has no {topics['sim_external_wrench']}")
    if estimated is not None and len(estimated.t) >= 8:
        return estimated, "estimated"
    if options.input == "estimated":
        raise ValidationError(f"{series.path}: no estimated torque: the bag has no {topics['external_wrench']} "
                              "(or fewer than 8 messages)")
    raise ValidationError(f"{series.path}: no external torque: the bag has neither {topics['sim_external_wrench']} "
                          f"nor {topics['external_wrench']} (or fewer than 8 messages)")


def validate_bag(path: str | Path, options: ValidationOptions | None = None,
                 progress: Progress | None = None) -> ValidationReport:
    """Validate the joint recorded in a bag (module docstring). Raises :class:`BagError` for bags that
    cannot be read (:mod:`.bagdata`), :class:`ValidationError` for data or options that do not allow the
    validation."""
    opts = options or ValidationOptions()
    source = str(path)
    with open_bag(path) as reader:
        bag_topics = {c.topic: c.msgtype for c in reader.connections}
    namespace = opts.namespace if opts.namespace is not None else _find_namespace(bag_topics, source)
    topics = joint_topics(namespace)
    if topics["joint_states"] not in bag_topics:
        raise ValidationError(f"{source}: no topic {topics['joint_states']} in the bag")
    series = read_series(path, jazzy_typestore(),
                         joints={topics["joint_states"]: RDJA_JOINTS, topics["actuator_states"]: RDJA_ACTUATORS,
                                 topics["actuator_commands"]: RDJA_ACTUATORS},
                         wrenches=(topics["external_wrench"], topics["sim_external_wrench"]), progress=progress)
    warnings: list[str] = []
    if series.time_base != "header.stamp":
        warnings.append("some messages have no header stamp: times are the recorder's receive times")

    found_set = series.parameters.find("parameter_set", opts.node)
    set_name = opts.parameter_set or (str(found_set[1]) if found_set is not None else DEFAULT_PARAMETER_SET)
    try:
        model = RdjaModel.from_params(load_rdja(set_name))
    except ParameterError as exc:
        raise ValidationError(str(exc)) from None
    found_alpha = series.parameters.find("alpha", opts.node)
    if found_alpha is not None and isinstance(found_alpha[1], float) and \
            not math.isclose(found_alpha[1], model.alpha, rel_tol=1e-4):
        warnings.append(f"{found_alpha[0]} ran with alpha = {found_alpha[1]:.6g}; parameter set {set_name} has "
                        f"alpha = {model.alpha:.6g}")
    desired = _desired(opts, series, model, warnings)

    js: JointSeries = series.joints[topics["joint_states"]]
    q = js.column("position", RDJA_JOINTS[0])
    if q is None:
        raise ValidationError(f"{source}: {js.topic} carries no positions")
    u_series, kind = _input_series(opts, series, topics)
    if any(f not in ("", OUTPUT_FRAME) for f in u_series.frame_ids):
        warnings.append(f"{u_series.topic} is in frame(s) {', '.join(u_series.frame_ids)}, expected "
                        f"{OUTPUT_FRAME!r}; torque.z used as tau_E")
    t_u, u = u_series.t, u_series.torque[:, 2]
    if opts.hold is not None:
        hold = opts.hold
    else:
        hold = float(np.median(np.diff(t_u))) if kind == "applied" and len(t_u) > 1 else 0.0
    sampling = Sampling(hold=hold, delay=opts.delay if opts.delay is not None else 0.5 * hold)
    if opts.settle is not None:
        settle = opts.settle
    else:
        decay = desired.zeta * desired.wn
        settle = min(5.0 / decay, 2.0) if decay > 0.0 else 2.0
    try:
        frf = estimate_frf(t_u, u, js.t, q, method=opts.method, settle_time=settle)
        Y = sampling.correct(frf.w, frf.H)
        fit = fit_second_order(frf.w, Y, frf.coherence)
    except (FrfError, IdentificationError) as exc:
        raise ValidationError(f"{source}: {exc}") from None
    warnings.extend(frf.notes)

    states = series.joints.get(topics["actuator_states"])
    commands = series.joints.get(topics["actuator_commands"])
    spring = js.column("effort", RDJA_JOINTS[3])
    checks, notes = check_limits(
        model,
        t_state=states.t if states is not None else None,
        q_A=states.position if states is not None else None,
        qd_A=states.velocity if states is not None else None,
        tau_A=states.effort if states is not None else None,
        t_cmd=commands.t if commands is not None else None,
        tau_Am=commands.effort if commands is not None else None,
        t_spring=js.t if spring is not None else None, tau_A2k=spring)
    return ValidationReport(
        bag=source, namespace=namespace, message_count=series.message_count, read_count=series.read_count,
        duration=series.duration, time_base=series.time_base, input_topic=u_series.topic, input_kind=kind,
        output_topic=js.topic, parameter_set=model.params.name, frf=frf, Y=Y, sampling=sampling, settle=settle,
        fit=fit, desired=desired, limits=tuple(checks), limit_notes=tuple(notes), tolerance=opts.tolerance,
        warnings=tuple(warnings))

