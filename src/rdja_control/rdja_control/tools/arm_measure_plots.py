"""The paper's Fig. 2-5 from the measurements of ``rdja-arm measure`` (its JSON), the analysis beneath.

Each figure draws the analysis as ``rdja-arm --plots`` does (lines) and the measured values over it
(markers; Fig. 4 the measured ellipses as solid lines over the dashed analytic ones). Fig. 2 and 4 are at
the measured poses nearest the paper's theta2 = 30 and 150 deg. Both structures where the JSON has them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from matplotlib.figure import Figure

from rdja_control.arm.analysis import equilibrium_stiffness, sweep_theta2
from rdja_control.tools.arm_plots import COLORS, save_figure
from rdja_description.arm.structure import arm_structure
from rdja_description.params import ArmParams, load_arm

__all__ = ["write_measured_figures"]

Vec = npt.NDArray[np.float64]
Report = Mapping[str, Any]

PAPER_THETA2 = (30.0, 150.0)


def _nearest(report: Report, deg: float) -> Report:
    return min(report["poses"], key=lambda e: abs(float(e["theta2_deg"]) - deg))


def _ellipse(K: npt.ArrayLike) -> Vec:
    phi = np.linspace(0.0, 2.0 * math.pi, 200)
    return np.stack([np.cos(phi), np.sin(phi)], axis=1) @ np.asarray(K, dtype=float).T


def fig2(reports: Mapping[str, Report], path: Path) -> Path:
    """Fig. 2: the force polygons, measured points over the analytic polygon, and both |FSmin|."""
    fig = Figure(figsize=(10.0, 5.0), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, deg in zip(axes, PAPER_THETA2, strict=True):
        shown = deg
        for s, rep in reports.items():
            e = _nearest(rep, deg)
            shown = float(e["theta2_deg"])
            force = e.get("force")
            if force is None:
                continue
            poly = np.array(force["analysis_polygon"])
            closed = np.vstack([poly, poly[:1]])
            ax.fill(closed[:, 0], closed[:, 1], color=COLORS[s], alpha=0.12)
            ax.plot(closed[:, 0], closed[:, 1], color=COLORS[s], lw=1.5, label=f"{s} analysis")
            pts = np.array(force["measured_polygon"]["points"])
            ax.plot(pts[:, 0], pts[:, 1], "o", color=COLORS[s], ms=5, label=f"{s} measured")
            if force["measured_polygon"].get("mirrored"):
                ax.plot(-pts[:, 0], -pts[:, 1], "o", color=COLORS[s], ms=5, mfc="none",
                        label=f"{s} mirrored (the set is symmetric)")
            f = force["fsmin"]
            if "measured" in f:
                a = math.radians(f["direction_deg"])
                v = f["measured"] * np.array([math.cos(a), math.sin(a)])
                ax.annotate("", xy=(v[0], v[1]), xytext=(0.0, 0.0),
                            arrowprops={"arrowstyle": "->", "color": COLORS[s], "lw": 2})
                ax.plot([], [], color=COLORS[s], lw=2,
                        label=f"{s} |FSmin| {f['measured']:.2f} N (analysis {f['analysis']:.2f})")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("F_x (N)")
        ax.set_ylabel("F_y (N)")
        ax.set_title(f"theta = [0, {shown:g}] deg, minimum stiffness", fontsize=10)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle("Maximum end-effector force, measured through the node graph (Fig. 2)")
    return save_figure(fig, path)


def fig3(reports: Mapping[str, Report], p: ArmParams, path: Path) -> Path:
    """Fig. 3: |FSmin| over theta2, measured markers on the analytic curves."""
    sweep = sweep_theta2(p)
    fig = Figure(figsize=(6.5, 4.0), layout="constrained")
    ax = fig.subplots()
    ax.plot(sweep.theta2_deg, sweep.fsmin_1m2b, color=COLORS["1m2b"], lw=1.5, label="1m2b analysis")
    ax.plot(sweep.theta2_deg, sweep.fsmin_4m, color=COLORS["4m"], lw=1.5, label="4m analysis")
    top = float(max(sweep.fsmin_1m2b.max(), sweep.fsmin_4m.max()))
    for s, rep in reports.items():
        done = [e for e in rep["poses"] if "measured" in e.get("force", {}).get("fsmin", {})]
        xs = [e["theta2_deg"] for e in done]
        ys = [e["force"]["fsmin"]["measured"] for e in done]
        ax.plot(xs, ys, "o", color=COLORS[s], ms=6, mfc="none", mew=1.5, label=f"{s} measured")
        top = max([top, *ys])
    ax.set_xlabel("theta2 (deg)")
    ax.set_ylabel("|FSmin| (N)")
    ax.set_xlim(0.0, 180.0)
    ax.set_ylim(0.0, 1.15 * top)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("|FSmin| vs theta2, theta1 = 0 (Fig. 3)")
    return save_figure(fig, path)


def fig4(reports: Mapping[str, Report], path: Path) -> Path:
    """Fig. 4: stiffness ellipses at the minimum and the high level, measured (solid) over the analysis (dashed)."""
    fig = Figure(figsize=(11.0, 8.0), layout="constrained")
    axes = fig.subplots(2, 2)
    for row, level in enumerate(("min", "max")):
        for col, deg in enumerate(PAPER_THETA2):
            ax = axes[row][col]
            shown, f_cc = deg, math.nan
            for s, rep in reports.items():
                e = _nearest(rep, deg)
                shown = float(e["theta2_deg"])
                entry = e["stiffness"].get(level)
                if entry is None:
                    continue
                f_cc = entry["f_cc"]
                a = _ellipse(entry["analysis"]["K"])
                m = _ellipse(entry["measured"]["K"])
                ax.plot(a[:, 0], a[:, 1], "--", color=COLORS[s], lw=1.2, label=f"{s} analysis")
                ax.plot(m[:, 0], m[:, 1], "-", color=COLORS[s], lw=2, label=f"{s} measured")
            ax.set_aspect("equal", adjustable="datalim")
            ax.grid(True, alpha=0.3)
            ax.set_xlabel("K_x (N/m)")
            ax.set_ylabel("K_y (N/m)")
            ax.set_title(f"{'minimum' if level == 'min' else 'high'} stiffness (f_cc = {f_cc:g} N), theta = [0, "
                         f"{shown:g}] deg", fontsize=9)
            ax.legend(fontsize=7)
    fig.suptitle("End-effector stiffness ellipses, K d for |d| = 1 m, measured through the node graph (Fig. 4)")
    return save_figure(fig, path)


def fig5(reports: Mapping[str, Report], path: Path) -> Path:
    """Fig. 5: condition numbers over theta2 at both levels, measured markers on the analytic curves."""
    fig = Figure(figsize=(11.0, 4.5), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, level in zip(axes, ("min", "max"), strict=True):
        f_cc = math.nan
        for s, rep in reports.items():
            entries = [e for e in rep["poses"] if level in e["stiffness"]]
            if not entries:
                continue
            f_cc = float(entries[0]["stiffness"][level]["f_cc"])
            p = load_arm(rep["parameter_set"])
            grid = np.arange(1.0, 180.0)
            cn = []
            for deg in grid:
                lam = np.linalg.eigvalsh(equilibrium_stiffness(p, [0.0, math.radians(deg)], arm_structure(s).name,
                                                               f_cc))
                cn.append(lam[1] / lam[0])
            ax.semilogy(grid, cn, color=COLORS[s], lw=1.5, label=f"{s} analysis")
            ax.semilogy([e["theta2_deg"] for e in entries],
                        [e["stiffness"][level]["measured"]["condition_number"] for e in entries], "o",
                        color=COLORS[s], mfc="none", mew=1.5, ms=6, label=f"{s} measured")
        ax.set_xlabel("theta2 (deg)")
        ax.set_ylabel("condition number cn")
        ax.set_xlim(0.0, 180.0)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title(f"({'a' if level == 'min' else 'b'}) {'minimum' if level == 'min' else 'high'} stiffness, "
                     f"f_cc = {f_cc:g} N", fontsize=10)
    fig.suptitle("Condition numbers of the Cartesian stiffness, measured through the node graph (Fig. 5)")
    return save_figure(fig, path)


def write_measured_figures(reports: Mapping[str, Report], p: ArmParams, out_dir: Path) -> list[Path]:
    """Fig. 2-5 from the measurement reports (by structure) into out_dir; ``p`` the 1m2b set (its analysis
    covers both structures, Table I)."""
    out = Path(out_dir)
    return [fig2(reports, out / "fig2_max_force_measured.png"), fig3(reports, p, out / "fig3_fsmin_measured.png"),
            fig4(reports, out / "fig4_stiffness_measured.png"),
            fig5(reports, out / "fig5_condition_numbers_measured.png")]
