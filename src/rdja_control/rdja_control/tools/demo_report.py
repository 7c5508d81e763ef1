"""What the RDJ-DA demo prints and writes: the design section, the validation tables, report.json, a plot.

The per-frequency table sets the measured output admittance q / tau_E (sampling removed, see
:mod:`rdja_control.validation.identify`) against the desired one of eq. 1, Y_d = 1 / (M s² + D s + Kd) with
M_d = M (eq. 15), D = 2 zeta sqrt(Kd M). The limit table sets the recorded peaks of eq. 44-47 against the
limits and against the peaks of the ideally controlled joint over the same frequencies
(:func:`rdja_control.rdja.sweep.run_sweep`, eq. 40-47).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from rdja_control.rdja.design import DesignEvaluation
from rdja_control.rdja.sweep import PEAK_KEYS, SweepResult
from rdja_control.tools.demo_sweep import SweepPlan
from rdja_control.validation.bagdata import BagSeries, JointSeries
from rdja_control.validation.report import ValidationOptions, ValidationReport, joint_topics, read_joint_series
from rdja_msgs_py.names import RDJA_ACTUATORS, RDJA_JOINTS

__all__ = ["GROUND_TRUTH", "LIMIT_LABELS", "Excitation", "SweepRecord", "design_text", "excitation_check",
           "rdja_document", "read_sweep", "unidentified", "validation_text", "write_sweep_plot"]

Vec = npt.NDArray[np.float64]

LIMIT_LABELS = {"tau_m1": "motor 1 torque", "tau_m2": "motor 2 torque", "speed_m1": "motor 1 speed",
                "speed_m2": "motor 2 speed", "power_1": "motor 1 power", "power_2": "motor 2 power",
                "q_a2": "spring stroke |q_A2|"}
#: Joint names of the simulated plant's ``sim/ground_truth`` (its effort of ``output`` is the applied tau_E).
GROUND_TRUTH = (*RDJA_ACTUATORS, RDJA_JOINTS[0], RDJA_JOINTS[3])
_EQ = {"tau_m1": "46", "tau_m2": "46", "speed_m1": "45", "speed_m2": "45", "power_1": "47", "power_2": "47",
       "q_a2": "44"}


def _predicted(sweep: SweepResult) -> dict[str, float]:
    return sweep.peaks.as_dict()


def design_text(design: DesignEvaluation, predicted: SweepResult, plan: SweepPlan) -> str:
    """The design section: the joint, its admittance at the demo's Kd, the sweep it will get."""
    p, m, g = design.params, design.model, design.gains
    full = design.sweep
    lines = [
        f"design   {p.name}: alpha = {m.alpha:.4g}, N1 = {p.N1:g}, N2 = {p.N2:g}, M = {m.M:.4g} kg m^2 (eq. 15), "
        f"K2 = {m.K2:.4g} N m/rad (eq. 39)",
        f"         Kd = {g.Kd:g} N m/rad, zeta = {g.zeta:g}, M_d = M: wn = {g.wn:.4g} rad/s "
        f"(wn over Kd_min..Kd_max: {design.wn_min:.4g} .. {design.wn_max:.4g} rad/s); K1d = {g.K1d:.4g} N m/rad "
        "(eq. 50)",
        f"         the full eq. 43 sweep at this Kd is {'feasible' if full.feasible else 'NOT feasible'} "
        "for the ideal closed loop: " + ", ".join(
            f"{k} {full.peaks.as_dict()[k]:.3g}/{full.limits.of(k):.3g}" for k in PEAK_KEYS),
    ]
    lines += [f"         {v}" for v in full.violations]
    idx = plan.indices
    lines.append(f"sweep    {plan.subset}: {len(plan.dwells)} of the 53 eq. 43 frequencies (i = "
                 f"{', '.join(str(i) for i in idx)}), {plan.w.min():.4g} .. {plan.w.max():.4g} rad/s, "
                 f"tau_E = 50 N m (w <= 1) or 50/w; {plan.duration:.1f} s of excitation")
    lines.append("         ideal closed loop over these: " + ", ".join(
        f"{k} {v:.3g}" for k, v in _predicted(predicted).items()))
    return "\n".join(lines)


def validation_text(report: ValidationReport, predicted: SweepResult, plan: SweepPlan,
                    controller: dict[str, str] | None, excitation: Excitation | None) -> str:
    """The tables of the validation: |Y| per frequency, the identified values, the limits."""
    d, f, e = report.desired, report.fit, report.errors
    if d is None:      # the demo's bag records the controller's parameters
        raise ValueError(f"{report.bag}: no desired values recorded")
    lines = ["", f"admittance q/tau_E of {report.output_topic} from {report.input_topic} ({report.input_kind} "
                 f"torque), against eq. 1 with Kd = {d.Kd:g}, zeta = {d.zeta:g}, M_d = M = {d.M:.4g}:",
             f"{'w rad/s':>10s}{'|Y| rad/(N m)':>15s}{'|Y_d|':>12s}{'error':>9s}{'phase deg':>11s}"
             f"{'phase_d':>9s}{'diff':>8s}{'quality':>9s}"]
    for pt in report.frf_points():
        err = (pt["mag"] - pt["mag_model"]) / pt["mag_model"] * 100.0
        lines.append(f"{pt['w']:10.4g}{pt['mag']:15.5g}{pt['mag_model']:12.5g}{err:+8.2f}%{pt['phase']:11.2f}"
                     f"{pt['phase_model']:9.2f}{pt['phase'] - pt['phase_model']:+8.2f}{pt['coherence']:9.3f}")
    skipped = [n for n in report.warnings if "skipped" in n]
    lines.extend(f"  note: {n}" for n in skipped)
    missing = unidentified(plan, report)
    lines.append(f"  {len(plan.w) - len(missing)} of the {len(plan.w)} frequencies driven identified"
                 + (":" if missing else ""))
    lines.extend(f"    not identified: {n}" for n in missing)
    if excitation is not None:
        lines.append(f"  {excitation.text()}")
    lines += ["", f"{'identified':15s}{'measured':>12s}{'desired':>12s}{'error':>10s}",
              f"{'Kd  N m/rad':15s}{f.Kd:12.5g}{d.Kd:12.5g}{e['Kd'] * 100:+9.2f}%",
              f"{'zeta':15s}{f.zeta:12.5g}{d.zeta:12.5g}{e['zeta'] * 100:+9.2f}%",
              f"{'M   kg m^2':15s}{f.M:12.5g}{d.M:12.5g}{e['M'] * 100:+9.2f}%",
              f"{'wn  rad/s':15s}{f.wn:12.5g}{d.wn:12.5g}{(f.wn - d.wn) / d.wn * 100:+9.2f}%", ""]
    ideal = _predicted(predicted)
    lines.append(f"{'limit':30s}{'recorded':>11s}{'ideal loop':>12s}{'limit':>10s}{'use':>7s}")
    for c in report.limits:
        lim = "-" if c.limit is None else f"{c.limit:.4g}"
        use = "-" if c.utilization is None else f"{c.utilization * 100:.0f}%"
        label = f"{LIMIT_LABELS[c.key]} {c.unit} (eq. {_EQ[c.key]})"
        verdict = "ok" if c.ok else "EXCEEDED"
        lines.append(f"{label:30s}{c.peak:11.4g}{ideal[c.key]:12.4g}{lim:>10s}{use:>7s}  {verdict}")
        gap = excitation.gap_before(c.t_peak) if excitation is not None else None
        if gap is not None and c.peak > 1.05 * ideal[c.key]:
            lines.append(f"  at t = {c.t_peak:.3f} s, {(c.t_peak - gap[0] - gap[1]) * 1e3:.0f} ms after a "
                         f"{gap[1] * 1e3:.0f} ms stall of the excitation (the torque then stepped): not the "
                         "sweep's own demand")
    lines.extend(f"  note: {n}" for n in report.limit_notes)
    if controller is not None:
        lines.append("controller: commands cut to a limit during the run: "
                     f"stroke {controller.get('limited_stroke', '?')}, speed {controller.get('limited_speed', '?')}, "
                     f"torque/power {controller.get('limited_torque_power', '?')} (its /diagnostics)")
    for w in report.warnings:
        if w not in skipped:
            lines.append(f"  warning: {w}")
    verdict = "PASSED" if report.passed else "FAILED"
    why = []
    if not report.identification_ok:
        why.append(f"identified values beyond {report.tolerance * 100:.3g} % of the desired ones")
    if not report.limits_ok:
        why.append("limits exceeded: " + ", ".join(c.key for c in report.limits if not c.ok))
    lines += ["", f"result   {verdict}" + (f": {'; '.join(why)}" if why else
                                          f": Kd, zeta, M within {report.tolerance * 100:.3g} % of eq. 1, every "
                                          "limit held")]
    return "\n".join(lines)


def unidentified(plan: SweepPlan, report: ValidationReport, tol: float = 0.03) -> list[str]:
    """The frequencies of the plan with no measured point (within ``tol`` of w), each with the reason: the
    validation's note where it skipped the dwell, else that no dwell of the input was found there."""
    measured = np.array([pt["w"] for pt in report.frf_points()])
    out = []
    for i, w in zip(plan.indices, plan.w.tolist(), strict=True):
        if measured.size and np.min(np.abs(measured - w)) <= tol * w:
            continue
        note = next((n for n in report.warnings if "skipped" in n and _note_w(n, w, tol)), None)
        out.append(f"i = {i}, w = {w:.4g} rad/s: " + (note or "no dwell of the recorded input there (fewer than 3 "
                                                    "periods of one frequency: torques lost or late, or below the "
                                                    "encoders' resolution)"))
    return out


def _note_w(note: str, w: float, tol: float) -> bool:
    """Whether a validation note "dwell at X rad/s skipped: ..." is about the frequency w."""
    try:
        x = float(note.split("dwell at ", 1)[1].split(" rad/s", 1)[0])
    except (IndexError, ValueError):
        return False
    return abs(x - w) <= tol * w


@dataclass(frozen=True)
class SweepRecord:
    """The demo's bag read back: the validation's topics on its time axis (s from the earliest stamp of
    them, as :func:`~rdja_control.validation.report.validate_bag` counts), and the plant's ground truth."""

    series: BagSeries
    topics: dict[str, str]
    truth: JointSeries | None    # sim/ground_truth, on the same time axis


def read_sweep(bag: Path, options: ValidationOptions | None = None) -> tuple[SweepRecord, str]:
    """Read the bag once, as the validation does, with ``sim/ground_truth`` on the same time axis; the
    record and the joint's namespace (:func:`~rdja_control.validation.report.validate_series` validates
    ``record.series``)."""
    series, namespace = read_joint_series(bag, options, aside={"sim_ground_truth": GROUND_TRUTH})
    topics = joint_topics(namespace)
    return SweepRecord(series=series, topics=topics, truth=series.joints.get(topics["sim_ground_truth"])), namespace


@dataclass(frozen=True)
class Excitation:
    """How the torque the demo published reached the simulated plant, period by period.

    The plant's ground truth reports the external torque it applied; the torque stamped t_k should act
    from t_k to t_k + h. In lockstep the ground truth at the end of each period shows the torque of that
    period; in wall clock it comes at the SYNCs, which do not keep to the torques' grid: the torque of a
    period is judged by the ground-truth samples inside it (at least ``WALL_CLOCK_MARGIN`` after its
    start), and a period without one is ``unobserved``. Where the demo's own process did not send some
    periods (a stall longer than it sends ahead), the plant held the last torque and then met a step: ``gaps``."""

    steps: int       # periods h from the first to the last torque sample
    on_time: int     # samples whose torque acted over the period they were stamped with
    late: int        # samples that did not (they reached the plant after the next SYNC, or its record is missing)
    missing: int     # periods without a sample of their own: the previous torque held
    recorded: int    # joint_states samples the bag holds over the same periods
    gaps: tuple[tuple[float, float], ...] = ()   # (t, length) s of the stretches of 5 or more missing samples
    unobserved: int = 0   # wall clock: samples whose period holds no ground-truth sample to judge them by

    def to_dict(self) -> dict[str, Any]:
        return {"steps": self.steps, "on_time": self.on_time, "late": self.late, "missing": self.missing,
                "unobserved": self.unobserved, "recorded_joint_states": self.recorded,
                "on_time_fraction": self.on_time / self.steps if self.steps else 0.0,
                "gaps": [{"t": t, "length": d} for t, d in self.gaps]}

    def gap_before(self, t: float, within: float = 0.1, longer: float = 0.02) -> tuple[float, float] | None:
        """The last gap longer than ``longer`` s that ended at most ``within`` s before t (s, bag time)."""
        hits = [g for g in self.gaps if g[1] >= longer and g[0] <= t <= g[0] + g[1] + within]
        return hits[-1] if hits else None

    def text(self) -> str:
        if not self.steps:
            return "excitation: no torque samples in the bag"
        f = 100.0 / self.steps
        text = (f"excitation: {self.on_time * f:.1f} % of the {self.steps} periods of 1 ms got their planned torque "
                f"on time, {self.late * f:.1f} % later, {self.missing * f:.1f} % none (the previous one "
                f"held)" + (f", {self.unobserved * f:.1f} % with no ground-truth sample to judge by"
                            if self.unobserved else "")
                + f"; the bag holds {self.recorded * f:.1f} % of the joint's samples")
        if self.gaps:
            longest = max(d for _, d in self.gaps)
            text += f"; {len(self.gaps)} stalls of 5 ms or more (the longest {longest * 1e3:.0f} ms)"
        if self.on_time < 0.95 * (self.steps - self.unobserved) or self.gaps:
            text += ("\n  warning: the host was too busy for the demo's own process to answer every sample in "
                     "time; the points of the disturbed dwells are less accurate")
        return text


#: Wall clock: a ground-truth sample this soon after a torque's stamp does not judge it, s (the plant sets a
#: scheduled torque at its stamp to 10 us, SCHEDULE_RESOLUTION of the simulation; the SYNCs, and with them
#: the ground truth, often come 0.1-0.2 ms after the torques' grid).
WALL_CLOCK_MARGIN = 2e-5


def _wall_clock_on_time(t_u: Vec, u: Vec, t_g: Vec, applied: Vec) -> tuple[int, int]:
    """(torques whose period's ground truth shows them, torques whose period has no ground-truth sample):
    the period of torque i is [t_u[i], t_u[i + 1]), judged by the samples at least WALL_CLOCK_MARGIN inside
    it at both ends (a sample taken as the plant switched is either's; its stamp is a float of the epoch)."""
    i = np.searchsorted(t_u, t_g, side="right") - 1                  # the period each sample lies in
    end = np.append(t_u[1:], np.inf)
    inside = (i >= 0) & (t_g >= t_u[np.maximum(i, 0)] + WALL_CLOCK_MARGIN)
    inside &= t_g <= end[np.maximum(i, 0)] - WALL_CLOCK_MARGIN
    i, shown = i[inside], applied[inside]
    seen = np.zeros(len(t_u), dtype=bool)
    seen[i] = True
    right = np.zeros(len(t_u), dtype=bool)
    right[i[shown == u[i]]] = True
    return int(np.count_nonzero(right)), int(np.count_nonzero(~seen))


def excitation_check(rec: SweepRecord, h: float = 1e-3, lockstep: bool = True) -> Excitation:
    """Compare the published torque (``sim/external_wrench``) with the applied one (``sim/ground_truth``),
    over the periods the ground truth covers (torques sent ahead beyond the recording's end are not judged)."""
    w = rec.series.wrenches.get(rec.topics["sim_external_wrench"])
    g = rec.truth
    js = rec.series.joints.get(rec.topics["joint_states"])
    if w is None or g is None or g.effort is None or len(w.t) < 2 or not len(g.t):
        return Excitation(0, 0, 0, 0, 0)
    kg = np.round(g.t / h).astype(np.int64)
    k_all = np.round(w.t / h).astype(np.int64)
    covered = k_all + 1 <= kg.max() if lockstep else w.t <= g.t.max() - WALL_CLOCK_MARGIN
    if np.count_nonzero(covered) < 2:
        return Excitation(0, 0, 0, 0, 0)
    k, t_u, u = k_all[covered], w.t[covered], w.torque[covered, 2]
    shown = g.effort[:, GROUND_TRUTH.index("output")]
    unobserved = 0
    if lockstep:
        applied = dict(zip(kg.tolist(), shown.tolist(), strict=True))
        on_time = sum(1 for ki, ui in zip(k.tolist(), u.tolist(), strict=True) if applied.get(ki + 1) == ui)
    else:
        order = np.argsort(t_u, kind="stable")
        on_time, unobserved = _wall_clock_on_time(t_u[order], u[order], g.t, shown)
    published = len(np.unique(k))
    steps = int(k[-1] - k[0] + 1)
    recorded = 0
    if js is not None:
        kj = np.round(js.t / h).astype(np.int64)
        recorded = int(np.count_nonzero((kj >= k[0]) & (kj <= k[-1])))
    jumps = np.flatnonzero(np.diff(k) >= 6)   # 5 or more periods without a sample
    gaps = tuple((float(k[i] * h), float((k[i + 1] - k[i] - 1) * h)) for i in jumps)
    return Excitation(steps=steps, on_time=on_time, late=published - on_time - unobserved,
                      missing=steps - published, recorded=recorded, gaps=gaps, unobserved=unobserved)


def _json_safe(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.floating | np.integer):
        return _json_safe(value.item())
    return value


def rdja_document(report: ValidationReport, plan: SweepPlan, design: DesignEvaluation, predicted: SweepResult,
                  *, mode: str, domain_id: int, bag: Path, logs: Path, plots: list[str],
                  design_plots: list[str], sweep_wall: float, controller: dict[str, str] | None,
                  kd_source: str, excitation: Excitation | None,
                  overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """``report.json`` of the RDJ-DA demo (JSON-safe: no NaN or infinity)."""
    validation = report.to_dict()
    doc: dict[str, Any] = {
        "mechanism": "rdja",
        "passed": report.passed,
        "validation": validation,
        "sweep": {**plan.to_dict(), "simulation": mode, "wall_time_s": sweep_wall,
                  "not_identified": unidentified(plan, report),
                  "real_time_factor": plan.duration / sweep_wall if sweep_wall > 0.0 else None,
                  "excitation": excitation.to_dict() if excitation is not None else None},
        "controller": {"Kd": design.gains.Kd, "Kd_source": kd_source, "zeta": design.gains.zeta,
                       "zeta1": design.gains.zeta1, "start_parameters": dict(overrides or {}),
                       "diagnostics": controller},
        "design": {"parameter_set": design.params.name, "alpha": design.model.alpha, "N1": design.params.N1,
                   "N2": design.params.N2, "M": design.model.M, "K2": design.model.K2, "K1d": design.gains.K1d,
                   "wn": design.gains.wn, "wn_min": design.wn_min, "wn_max": design.wn_max,
                   "feasible_full_sweep": design.sweep.feasible,
                   "peaks_full_sweep": design.sweep.peaks.as_dict(),
                   "peaks_demo_sweep": predicted.peaks.as_dict(),
                   "limits": design.sweep.limits.as_dict(), "plots": design_plots},
        "domain_id": domain_id,
        "bag": str(bag),
        "logs": str(logs),
        "plots": plots,
    }
    return _json_safe(doc)


def write_sweep_plot(rec: SweepRecord, report: ValidationReport, design: DesignEvaluation, path: Path) -> Path:
    """``sweep.png``: applied and estimated tau_E, output q, motor torques and spring deflection over time,
    the limits of eq. 44 and 46 drawn in."""
    topics, series = rec.topics, rec.series
    m = design.model
    fig = Figure(figsize=(9.0, 9.0), layout="constrained")
    ax_u, ax_q, ax_m, ax_s = fig.subplots(4, 1, sharex=True)
    applied = series.wrenches.get(topics["sim_external_wrench"])
    estimated = series.wrenches.get(topics["external_wrench"])
    if estimated is not None:
        ax_u.plot(estimated.t, estimated.torque[:, 2], lw=0.6, color="tab:orange", label="estimated (observer)")
    if applied is not None:
        ax_u.plot(applied.t, applied.torque[:, 2], lw=0.6, color="k", label="applied (sim/external_wrench)")
    ax_u.set_ylabel("tau_E, N m")
    ax_u.legend(fontsize=8, loc="upper right")
    js = series.joints.get(topics["joint_states"])
    if js is not None and js.position is not None:
        ax_q.plot(js.t, js.position[:, 0], lw=0.6, color="tab:blue", label="q (output)")
        ax_q.plot(js.t, js.position[:, 1], lw=0.6, color="tab:green", label="q1 = J1 q_A1")
        ax_s.plot(js.t, js.position[:, 3], lw=0.6, color="tab:purple", label="q_A2e (spring)")
        ax_q.legend(fontsize=8, loc="upper right")
    ax_q.set_ylabel("rad")
    for sign in (1.0, -1.0):
        ax_s.axhline(sign * m.stroke, color="tab:red", lw=0.8, ls="--")
    ax_s.set_ylabel("spring q_A2e, rad")
    ax_s.set_title(f"spring stroke limit +-{m.stroke:.3g} rad (eq. 44)", fontsize=9)
    cmd = series.joints.get(topics["actuator_commands"])
    if cmd is not None and cmd.effort is not None:
        for i, color in enumerate(("tab:blue", "tab:green")):
            ax_m.plot(cmd.t, cmd.effort[:, i] / m.N[i], lw=0.6, color=color,
                      label=f"tau_m{i + 1} = tau_Am{i + 1} / N{i + 1}")
        ax_m.legend(fontsize=8, loc="upper right")
    for sign in (1.0, -1.0):
        ax_m.axhline(sign * float(m.tau_m_max.max()), color="tab:red", lw=0.8, ls="--")
    ax_m.set_ylabel("motor torque, N m")
    ax_m.set_title(f"commanded motor torques, limit +-{float(m.tau_m_max.max()):.3g} N m (eq. 46)", fontsize=9)
    ax_s.set_xlabel("t, s")
    for ax in (ax_u, ax_q, ax_m, ax_s):
        ax.grid(True, alpha=0.3)
    ax_u.set_title(f"eq. 43 sweep on the simulated joint ({len(report.frf.w)} dwells)", fontsize=10)
    FigureCanvasAgg(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path
