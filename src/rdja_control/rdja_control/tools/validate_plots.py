"""PNG figures of an offline validation (matplotlib Agg, no display needed).

* ``bode.png``: the measured output admittance |q / tau_E| and its phase (points, sampling removed)
  over the fitted model and the desired model of eq. 1.
* ``limits.png``: each recorded peak of eq. 44-47 as a fraction of its limit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from rdja_control.validation.report import ValidationReport

__all__ = ["plot_bode", "plot_limits", "write_plots"]


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return path


def plot_bode(report: ValidationReport, path: Path) -> Path:
    """Bode plot: measured points, fitted and desired second-order admittances."""
    points = report.frf_points()
    w = np.array([p["w"] for p in points])
    lo, hi = w.min() / 2.0, w.max() * 2.0
    grid = np.geomspace(lo, hi, 400)
    desired = report.reference.response(grid)
    fitted = report.fit.model.response(grid)
    fig = Figure(figsize=(7.5, 6.5), layout="constrained")
    ax_m, ax_p = fig.subplots(2, 1, sharex=True)
    d, f = report.desired, report.fit
    ax_m.loglog(grid, np.abs(desired), "--", color="tab:gray",
                label=f"desired: Kd = {d.Kd:.4g}, zeta = {d.zeta:.3g}, M = {d.M:.3g}" if d is not None
                else "identification only (no desired values)")
    ax_m.loglog(grid, np.abs(fitted), "-", color="tab:blue",
                label=f"fitted: Kd = {f.Kd:.4g}, zeta = {f.zeta:.3g}, M = {f.M:.3g}")
    ax_m.loglog(w, [p["mag"] for p in points], "o", color="tab:red", ms=5, label="measured")
    ax_m.axvline(f.wn, color="tab:blue", lw=0.8, ls=":")
    ax_m.set_ylabel("|q / tau_E|, rad/(N m)")
    ax_m.grid(True, which="both", alpha=0.3)
    ax_m.legend(fontsize=8)
    ax_m.set_title(f"output admittance ({'stepped sine' if report.frf.method == 'stepped_sine' else 'H1'}, "
                   f"input {report.input_kind})", fontsize=10)
    ax_p.semilogx(grid, np.degrees(np.unwrap(np.angle(desired))), "--", color="tab:gray")
    ax_p.semilogx(grid, np.degrees(np.unwrap(np.angle(fitted))), "-", color="tab:blue")
    ax_p.semilogx(w, [p["phase"] for p in points], "o", color="tab:red", ms=5)
    ax_p.set_ylabel("phase, deg")
    ax_p.set_xlabel("w, rad/s")
    ax_p.set_yticks([0, -45, -90, -135, -180])
    ax_p.grid(True, which="both", alpha=0.3)
    return _save(fig, path)


def plot_limits(report: ValidationReport, path: Path) -> Path:
    """Each recorded peak over its limit (eq. 44-47); a bar beyond 100 % exceeds the limit."""
    fig = Figure(figsize=(7.0, 4.0), layout="constrained")
    ax = fig.subplots()
    checks = [c for c in report.limits if c.limit is not None]
    if checks:
        names = [f"{c.key}\n{c.peak:.3g} / {c.limit:.3g} {c.unit}" for c in checks]
        use = [100.0 * (c.utilization or 0.0) for c in checks]
        colors = ["tab:green" if c.ok else "tab:red" for c in checks]
        y = np.arange(len(checks))
        ax.barh(y, use, color=colors)
        ax.set_yticks(y, names, fontsize=8)
        ax.invert_yaxis()
        ax.axvline(100.0, color="k", lw=1.0)
        ax.set_xlim(0.0, max(110.0, max(use) * 1.1))
    else:
        ax.text(0.5, 0.5, "no actuator data in the bag: limits not checked", ha="center", va="center",
                transform=ax.transAxes)
        ax.set_yticks([])
    ax.set_xlabel("recorded peak, % of the limit (eq. 44-47)")
    ax.set_title("motor torque, speed, power and spring stroke", fontsize=10)
    ax.grid(True, axis="x", alpha=0.3)
    return _save(fig, path)


def write_plots(report: ValidationReport, directory: Path) -> list[Path]:
    """``bode.png`` and ``limits.png`` in ``directory`` (created if needed)."""
    return [plot_bode(report, directory / "bode.png"), plot_limits(report, directory / "limits.png")]
