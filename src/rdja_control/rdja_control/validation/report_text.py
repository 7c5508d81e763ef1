"""The human-readable ``rdja-validate`` report of a :class:`~.report.ValidationReport`."""

from __future__ import annotations

from typing import TYPE_CHECKING

from rdja_msgs_py.names import RDJA_JOINTS

if TYPE_CHECKING:
    from rdja_control.validation.report import ValidationReport

__all__ = ["IDENTIFICATION_ONLY", "report_table"]

IDENTIFICATION_ONLY = "identification only"


def _values(r: ValidationReport) -> list[str]:
    f, d, e = r.fit, r.desired, r.errors
    u = r.fit.rel_std
    if d is None:
        return [
            f"{'':15s}{'identified':>13s}{'+/-':>10s}",
            f"{'Kd    N m/rad':15s}{f.Kd:13.5g}{u['K'] * 100:9.2f}%",
            f"{'zeta':15s}{f.zeta:13.5g}",
            f"{'M     kg m^2':15s}{f.M:13.5g}{u['M'] * 100:9.2f}%",
            f"{'D     N m s/rad':15s}{f.D:13.5g}{u['D'] * 100:9.2f}%",
            f"{'wn    rad/s':15s}{f.wn:13.5g}",
            f"fit residual {f.residual:.3g} (relative), coherence {min(r.frf.coherence):.3f} .. "
            f"{max(r.frf.coherence):.3f}",
        ]
    return [
        f"{'':15s}{'identified':>13s}{'desired':>13s}{'error':>10s}   desired from",
        f"{'Kd    N m/rad':15s}{f.Kd:13.5g}{d.Kd:13.5g}{e['Kd'] * 100:+9.2f}%   {d.sources['Kd']}",
        f"{'zeta':15s}{f.zeta:13.5g}{d.zeta:13.5g}{e['zeta'] * 100:+9.2f}%   {d.sources['zeta']}",
        f"{'M     kg m^2':15s}{f.M:13.5g}{d.M:13.5g}{e['M'] * 100:+9.2f}%   {d.sources['M']}",
        f"{'D     N m s/rad':15s}{f.D:13.5g}{d.D:13.5g}",
        f"{'wn    rad/s':15s}{f.wn:13.5g}{d.wn:13.5g}",
    ]


def _segments(r: ValidationReport) -> list[str]:
    if len(r.segments) < 2:
        return []
    lines = ["", f"{len(r.segments)} parts (cut where the desired values change):",
             f"{'t s':>17s}{'Kd':>10s}{'zeta':>8s}{'M':>10s}{'Kd_d':>10s}{'zeta_d':>8s}{'M_d':>10s}  result"]
    for p in r.segments:
        f, d = p.fit, p.desired
        want = (f"{d.Kd:10.4g}{d.zeta:8.3g}{d.M:10.4g}" if d is not None else f"{'-':>10s}{'-':>8s}{'-':>10s}")
        ok = p.identification_ok
        verdict = IDENTIFICATION_ONLY if ok is None else ("ok" if ok else "beyond tolerance")
        lines.append(f"{p.span[0]:8.2f}..{p.span[1]:7.2f}{f.Kd:10.4g}{f.zeta:8.3g}{f.M:10.4g}{want}  {verdict}")
    return lines


def report_table(r: ValidationReport) -> str:
    """The report as text: sources, identified and desired values, the points, limits, the verdict."""
    w = r.frf.w
    method = "stepped sine" if r.frf.method == "stepped_sine" else "H1 (Welch)"
    model = "|Y_d|" if r.desired is not None else "|Y_fit|"
    lines = [
        f"bag      {r.bag}: {r.message_count} messages, {r.duration:.3f} s (times: {r.time_base})",
        f"input    {r.input_topic} torque.z ({r.input_kind} tau_E)",
        f"output   {r.output_topic} '{RDJA_JOINTS[0]}' position",
        f"method   {method}: {len(w)} frequencies, {w.min():.4g} .. {w.max():.4g} rad/s; hold "
        f"{r.sampling.hold * 1e3:.3g} ms, delay {r.sampling.delay * 1e3:.3g} ms, settle {r.settle:.3g} s",
        "",
        *_values(r),
        *_segments(r),
        "",
        f"{'w rad/s':>10s}{'|Y| rad/(N m)':>15s}{'phase deg':>11s}{model:>12s}{'phase':>9s}{'quality':>9s}",
    ]
    for p in r.frf_points():
        lines.append(f"{p['w']:10.4g}{p['mag']:15.5g}{p['phase']:11.2f}{p['mag_model']:12.5g}"
                     f"{p['phase_model']:9.2f}{p['coherence']:9.3f}")
    lines.append("")
    if r.limits:
        lines.append(f"{'limit (eq. 44-47)':20s}{'peak':>11s}{'limit':>11s}{'use':>8s}")
        for c in r.limits:
            lim = "-" if c.limit is None else f"{c.limit:.4g}"
            use = "-" if c.utilization is None else f"{c.utilization * 100:.0f}%"
            lines.append(f"{c.key + ' ' + c.unit:20s}{c.peak:11.4g}{lim:>11s}{use:>8s}  "
                         f"{'ok' if c.ok else 'EXCEEDED'}")
    lines.extend(f"note     {n}" for n in r.limit_notes)
    lines.extend(f"warning  {w_}" for w_ in r.warnings)
    lines.append("")
    if r.passed is None:
        lines.append(f"{IDENTIFICATION_ONLY}: the bag records no desired stiffness of the controller (custom_data, "
                     "/parameter_events) and none was given (--kd); limits "
                     + ("held" if r.limits_ok else "exceeded: " + ", ".join(c.key for c in r.limits if not c.ok)))
        return "\n".join(lines)
    why = []
    if not r.identification_ok:
        why.append(f"identified values beyond {r.tolerance * 100:.3g} % of the desired")
    if not r.limits_ok:
        why.append("limits exceeded: " + ", ".join(c.key for c in r.limits if not c.ok))
    verdict = "PASSED" if r.passed else "FAILED"
    lines.append(verdict + (f": {'; '.join(why)}" if why else
                            f" (Kd, zeta, M within {r.tolerance * 100:.3g} %; limits held)"))
    return "\n".join(lines)
