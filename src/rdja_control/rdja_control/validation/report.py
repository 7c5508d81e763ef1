"""Offline validation of one RDJ-DA joint from a bag: identified admittance, desired model, limits.

:func:`validate_bag` reads the joint's topics (node namespace ``ns``, default found in the bag):

* ``ns/rdja/joint_states``: the output position q (joint ``output``) and the spring torque tau_A2k;
* ``ns/rdja/sim/external_wrench`` (the torque applied to a simulated joint) or, without it,
  ``ns/rdja/external_wrench`` (the estimated tau_E): torque.z is the input tau_E;
* ``ns/rdja/actuator_states`` and ``ns/rdja/actuator_commands`` for the limits of eq. 44-47.

It estimates q / tau_E (:mod:`.frf`), removes the sampling of the data (:class:`.identify.Sampling`:
with the applied torque, a zero-order hold of its sample period and half that as delay; with the
estimated torque, neither), fits M, D, Kd (:func:`.identify.fit_second_order`) and compares them with
the desired admittance of eq. 1. Where the desired values come from, and how the record is cut where
they change, is :mod:`.desired`. A bag of any writer is read (a rosbag2 directory or a bare ``.mcap``).

The validation passes when Kd, zeta and M are each within ``tolerance`` (relative) of the desired
values in every part of the record that has them, and every limit that the data allow to check holds.
With no desired values anywhere it is identification only: the report says so and ``passed`` is None.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from rdja_control.validation.bagdata import BagSeries, JointSeries, Progress, WrenchSeries, read_series
from rdja_control.validation.desired import Desired, DesiredSpan, DesiredValues, desired_spans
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
    "read_joint_series",
    "validate_bag",
    "validate_series",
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
    """The result of :func:`validate_bag`: one part of the record, and every part in ``segments``."""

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
    desired: Desired | None         # None: identification only
    limits: tuple[LimitCheck, ...]
    limit_notes: tuple[str, ...]
    tolerance: float
    warnings: tuple[str, ...] = field(default=())
    span: tuple[float, float] = (-math.inf, math.inf)    # s of the series' time base
    segments: tuple[ValidationReport, ...] = ()          # the parts cut where the desired values change

    @property
    def errors(self) -> dict[str, float]:
        """Relative deviations (identified - desired) / desired of Kd, zeta, M (empty: none desired)."""
        d = self.desired
        if d is None:
            return {}
        return {"Kd": (self.fit.Kd - d.Kd) / d.Kd,
                "zeta": (self.fit.zeta - d.zeta) / d.zeta if d.zeta > 0.0 else math.inf,
                "M": (self.fit.M - d.M) / d.M}

    @property
    def identification_ok(self) -> bool | None:
        """Kd, zeta, M within the tolerance in every part with desired values; None: none has any."""
        parts = self.segments or (self,)
        checked = [all(abs(e) <= p.tolerance for e in p.errors.values()) for p in parts if p.desired is not None]
        return all(checked) if checked else None

    @property
    def limits_ok(self) -> bool:
        return all(c.ok for c in self.limits)

    @property
    def passed(self) -> bool | None:
        """True/False against the desired values and the limits; None when the bag gives no desired values."""
        ok = self.identification_ok
        return None if ok is None else ok and self.limits_ok

    @property
    def reference(self) -> SecondOrder:
        """The model the measured points are shown against: the desired one, else the identified one."""
        return self.desired.model if self.desired is not None else self.fit.model

    def frf_points(self) -> list[dict[str, float]]:
        """The measured points (sampling removed) with the desired and fitted models; phases in degrees."""
        w = self.frf.w
        model = self.reference.response(w)
        fitted = self.fit.model.response(w)
        phase_model = np.degrees(np.angle(model))
        # the measured phase on the branch of the model's (continuous in w, 0 .. -180 deg)
        phase = phase_model + np.degrees(np.angle(self.Y / model))
        phase_fit = phase_model + np.degrees(np.angle(fitted / model))
        return [{"w": float(w[i]), "mag": float(abs(self.Y[i])), "phase": float(phase[i]),
                 "mag_model": float(abs(model[i])), "phase_model": float(phase_model[i]),
                 "mag_fit": float(abs(fitted[i])), "phase_fit": float(phase_fit[i]),
                 "coherence": float(self.frf.coherence[i])} for i in range(len(w))]

    def _desired_dict(self) -> dict[str, Any] | None:
        d = self.desired
        return None if d is None else {"Kd": d.Kd, "zeta": d.zeta, "M": d.M, "wn": d.wn, "D": d.D,
                                       "sources": d.sources}

    def segment_dict(self) -> dict[str, Any]:
        """One part of the record in ``--json``'s ``segments``."""
        ok = self.identification_ok
        return {"t_start": self.span[0], "t_end": self.span[1], "Kd": self.fit.Kd, "zeta": self.fit.zeta,
                "M": self.fit.M, "wn": self.fit.wn, "D": self.fit.D, "desired": self._desired_dict(),
                "errors": self.errors, "passed": ok, "frequencies": len(self.frf.w)}

    def to_dict(self) -> dict[str, Any]:
        """The ``rdja-validate --json`` document."""
        return {
            "bag": self.bag,
            "Kd": self.fit.Kd, "zeta": self.fit.zeta, "M": self.fit.M, "wn": self.fit.wn, "D": self.fit.D,
            "frf": self.frf_points(),
            "model": "desired" if self.desired is not None else "identified",
            "desired": self._desired_dict(),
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
            "identification_only": self.passed is None,
            "segments": [p.segment_dict() for p in self.segments],
            "warnings": list(self.warnings),
            "messages": self.message_count, "messages_read": self.read_count, "duration": self.duration,
            "units": {"w": "rad/s", "mag": "rad/(N m)", "phase": "deg", "Kd": "N m/rad", "M": "kg m^2",
                      "D": "N m s/rad", "wn": "rad/s", "errors": "relative", "t_peak": "s"},
        }

    def table(self) -> str:
        """The human-readable report (:mod:`.report_text`)."""
        from rdja_control.validation.report_text import report_table

        return report_table(self)


def _series_time(js: JointSeries, t0_ns: int, time_base: str) -> Callable[[int], float]:
    """Receive time (ns) -> the series' time (s): the time of the first joint state received then or after."""
    if time_base != "header.stamp" or js.recv_ns is None or len(js.t) == 0:
        return lambda t_ns: (t_ns - t0_ns) * 1e-9
    order = np.argsort(js.recv_ns, kind="stable")
    recv, t = js.recv_ns[order], js.t[order]

    def at(t_ns: int) -> float:
        i = int(np.searchsorted(recv, t_ns))
        return float(t[i]) if i < len(t) else math.inf
    return at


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


def _identify(opts: ValidationOptions, t_u: Vec, u: Vec, t_q: Vec, q: Vec, kind: str, desired: Desired | None,
              model: RdjaModel, source: str) -> tuple[Frf, CVec, Sampling, float, SecondOrderFit]:
    """The measured response, the sampling removed, the settling time used and the fit of one record."""
    if opts.hold is not None:
        hold = opts.hold
    else:
        hold = float(np.median(np.diff(t_u))) if kind == "applied" and len(t_u) > 1 else 0.0
    sampling = Sampling(hold=hold, delay=opts.delay if opts.delay is not None else 0.5 * hold)
    # Settle 5 / (zeta wn) of the desired model; with none, of the joint at its lowest stiffness, then again
    # with the identified one.
    guess = desired.model if desired is not None else SecondOrder.from_targets(
        model.params.Kd_min, model.params.zeta, model.M)
    for _ in range(1 if desired is not None or opts.settle is not None else 2):
        decay = guess.zeta * guess.wn
        settle = opts.settle if opts.settle is not None else (min(5.0 / decay, 2.0) if decay > 0.0 else 2.0)
        try:
            frf = estimate_frf(t_u, u, t_q, q, method=opts.method, settle_time=settle)
            Y = sampling.correct(frf.w, frf.H)
            fit = fit_second_order(frf.w, Y, frf.coherence)
        except (FrfError, IdentificationError) as exc:
            raise ValidationError(f"{source}: {exc}") from None
        guess = fit.model
    return frf, Y, sampling, settle, fit


def _cut(t: Vec, t0: float, t1: float) -> npt.NDArray[np.bool_]:
    return (t >= t0) & (t < t1)


def validate_bag(path: str | Path, options: ValidationOptions | None = None,
                 progress: Progress | None = None) -> ValidationReport:
    """Validate the joint recorded in a bag (module docstring). Raises :class:`BagError` for bags that
    cannot be read (:mod:`.bagdata`), :class:`ValidationError` for data or options that do not allow the
    validation."""
    opts = options or ValidationOptions()
    series, namespace = read_joint_series(path, opts, progress)
    return validate_series(series, namespace, opts, source=str(path))


def read_joint_series(path: str | Path, options: ValidationOptions | None = None, progress: Progress | None = None,
                      aside: Mapping[str, Sequence[str]] | None = None) -> tuple[BagSeries, str]:
    """The series :func:`validate_bag` validates, and the joint's namespace. ``aside``: more JointState
    topics of the joint (keys of :func:`joint_topics`, e.g. ``sim_ground_truth``, -> joint names) read in the
    same pass, on the same time axis (:func:`.bagdata.read_series`)."""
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
                         wrenches=(topics["external_wrench"], topics["sim_external_wrench"]), progress=progress,
                         aside={topics[k]: names for k, names in (aside or {}).items()})
    return series, namespace


def validate_series(series: BagSeries, namespace: str, options: ValidationOptions | None = None,
                    source: str | None = None) -> ValidationReport:
    """:func:`validate_bag` of series already read (:func:`read_joint_series`); ``source`` names the bag in
    the report and the errors (default: the series' path)."""
    opts = options or ValidationOptions()
    source = str(series.path) if source is None else source
    topics = joint_topics(namespace)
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

    js: JointSeries = series.joints[topics["joint_states"]]
    q = js.column("position", RDJA_JOINTS[0])
    if q is None:
        raise ValidationError(f"{source}: {js.topic} carries no positions")
    try:
        spans = desired_spans(DesiredValues(Kd=opts.Kd, zeta=opts.zeta, M=opts.M), series.parameters,
                              series.events, opts.node, model, _series_time(js, series.t0_ns, series.time_base))
    except ValueError as exc:
        raise ValidationError(str(exc)) from None
    u_series, kind = _input_series(opts, series, topics)
    if any(f not in ("", OUTPUT_FRAME) for f in u_series.frame_ids):
        warnings.append(f"{u_series.topic} is in frame(s) {', '.join(u_series.frame_ids)}, expected "
                        f"{OUTPUT_FRAME!r}; torque.z used as tau_E")
    t_u, u = u_series.t, u_series.torque[:, 2]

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

    def report(span: DesiredSpan, frf: Frf, Y: CVec, sampling: Sampling, settle: float, fit: SecondOrderFit,
               notes_: Sequence[str]) -> ValidationReport:
        return ValidationReport(
            bag=source, namespace=namespace, message_count=series.message_count, read_count=series.read_count,
            duration=series.duration, time_base=series.time_base, input_topic=u_series.topic, input_kind=kind,
            output_topic=js.topic, parameter_set=model.params.name, frf=frf, Y=Y, sampling=sampling,
            settle=settle, fit=fit, desired=span.desired, limits=tuple(checks), limit_notes=tuple(notes),
            tolerance=opts.tolerance, warnings=tuple(notes_), span=(span.t0, span.t1))

    if len(spans) == 1:
        frf, Y, sampling, settle, fit = _identify(opts, t_u, u, js.t, q, kind, spans[0].desired, model, source)
        return report(spans[0], frf, Y, sampling, settle, fit, [*warnings, *frf.notes])
    parts: list[ValidationReport] = []
    for k, span in enumerate(spans):
        # from the second part on, skip the settling after the change (the gains ramp, the joint follows)
        skip = 0.0 if k == 0 else (opts.settle if opts.settle is not None else 0.5)
        in_u, in_q = _cut(t_u, span.t0 + skip, span.t1), _cut(js.t, span.t0 + skip, span.t1)
        where = f"{source} [{span.t0:.2f}, {span.t1:.2f}) s"
        try:
            if in_u.sum() < 8 or in_q.sum() < 8:
                raise ValidationError(f"{where}: fewer than 8 samples")
            frf, Y, sampling, settle, fit = _identify(opts, t_u[in_u], u[in_u], js.t[in_q], q[in_q], kind,
                                                      span.desired, model, where)
        except ValidationError as exc:
            warnings.append(f"part not identified: {exc}")
            continue
        parts.append(report(span, frf, Y, sampling, settle, fit, frf.notes))
    if not parts:
        raise ValidationError(f"{source}: no part of the record between the changes of the desired values "
                              "could be identified")
    main = max(parts, key=lambda p: (p.desired is not None, len(p.frf.w), p.span[1] - p.span[0]))
    return dataclasses.replace(main, warnings=(*warnings, *main.warnings), segments=tuple(parts))
