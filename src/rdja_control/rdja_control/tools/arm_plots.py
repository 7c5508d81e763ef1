"""PNG figures of the arm analysis like [1m2b] Fig. 2-5 (matplotlib Agg, no display needed)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from rdja_control.arm.analysis import ArmSweep, compare_isotropy, equilibrium_stiffness
from rdja_control.arm.force import fsmin, max_force_polygon
from rdja_description.arm.inputs import STRUCTURES
from rdja_description.arm.kinematics import forward_kinematics
from rdja_description.params import ArmParams

__all__ = [
    "PAPER_POSES_DEG",
    "plot_condition_numbers",
    "plot_fsmin",
    "plot_max_force",
    "plot_stiffness",
    "save_figure",
    "write_all",
]

Vec = npt.NDArray[np.float64]

#: The stretched and bent poses of Fig. 2 and 4, theta in deg.
PAPER_POSES_DEG: tuple[tuple[float, float], ...] = ((0.0, 30.0), (0.0, 150.0))

COLORS = {"1m2b": "tab:blue", "4m": "tab:orange"}


def save_figure(fig: Figure, path: Path) -> Path:
    """``fig`` as a PNG at ``path`` (its folder made), 120 dpi; the path."""
    FigureCanvasAgg(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return path


def _theta(pose_deg: Sequence[float]) -> Vec:
    return np.radians(np.asarray(pose_deg, dtype=float))


def _pose_title(pose_deg: Sequence[float]) -> str:
    return f"theta = [{pose_deg[0]:g}, {pose_deg[1]:g}] deg"


def _sketch_arm(ax: Axes, p: ArmParams, theta: Vec, scale: float) -> None:
    """The arm in grey, scaled so that its end effector sits at the origin of the force axes."""
    elbow = np.array([p.L1 * math.cos(theta[0]), p.L1 * math.sin(theta[0])])
    tip = forward_kinematics(p, theta)
    pts = scale * (np.array([np.zeros(2), elbow, tip]) - tip)
    ax.plot(pts[:, 0], pts[:, 1], "-o", color="0.6", lw=3, ms=5, zorder=0, label="arm (scaled)")


def plot_max_force(p: ArmParams, path: Path, poses_deg: Sequence[Sequence[float]] = PAPER_POSES_DEG) -> Path:
    """Fig. 2: maximum end-effector force sets of both structures and their FSmin arrows, N."""
    fig = Figure(figsize=(5.0 * len(poses_deg), 5.0), layout="constrained")
    axes = fig.subplots(1, len(poses_deg), squeeze=False)[0]
    for ax, pose in zip(axes, poses_deg, strict=True):
        theta = _theta(pose)
        reach = 0.0
        for s in STRUCTURES:
            v = max_force_polygon(p, theta, s)
            reach = max(reach, float(np.abs(v).max()))
            closed = np.vstack([v, v[:1]])
            ax.fill(closed[:, 0], closed[:, 1], color=COLORS[s], alpha=0.15)
            ax.plot(closed[:, 0], closed[:, 1], color=COLORS[s], lw=1.5, label=f"{s} max force")
            mag, vec = fsmin(p, theta, s)
            for sign in (1.0, -1.0):
                ax.annotate("", xy=(sign * vec[0], sign * vec[1]), xytext=(0.0, 0.0),
                            arrowprops={"arrowstyle": "->", "color": COLORS[s], "lw": 2})
            ax.plot([], [], color=COLORS[s], lw=2, label=f"{s} |FSmin| = {mag:.2f} N")
        _sketch_arm(ax, p, theta, 0.6 * reach / (p.L1 + p.L2))
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, alpha=0.3)
        ax.set_xlabel("F_x (N)")
        ax.set_ylabel("F_y (N)")
        ax.set_title(f"{_pose_title(pose)}, f_cc = {p.f_cc_min:g} N")
        ax.legend(fontsize=8, loc="best")
    fig.suptitle("Maximum end-effector force (Fig. 2)")
    return save_figure(fig, path)


def plot_fsmin(sweep: ArmSweep, path: Path) -> Path:
    """Fig. 3: |FSmin| of both structures over theta2, N."""
    fig = Figure(figsize=(6.5, 4.0), layout="constrained")
    ax = fig.subplots()
    ax.plot(sweep.theta2_deg, sweep.fsmin_1m2b, color=COLORS["1m2b"], lw=2, label="1m2b")
    ax.plot(sweep.theta2_deg, sweep.fsmin_4m, color=COLORS["4m"], lw=2, label="4m")
    ax.set_xlabel("theta2 (deg)")
    ax.set_ylabel("|FSmin| (N)")
    ax.set_ylim(0.0, 1.15 * float(max(sweep.fsmin_1m2b.max(), sweep.fsmin_4m.max())))
    ax.set_xlim(0.0, 180.0)
    ax.grid(True, alpha=0.3)
    ax.legend()
    ax.set_title(f"|FSmin| vs theta2, theta1 = {math.degrees(sweep.theta1):g} deg (Fig. 3)")
    return save_figure(fig, path)


def _ellipse(K: Vec, n: int = 200) -> Vec:
    """Points K d (N/m) for unit displacements d: the stiffness ellipse."""
    phi = np.linspace(0.0, 2.0 * math.pi, n)
    return np.stack([np.cos(phi), np.sin(phi)], axis=1) @ K.T


def plot_stiffness(p: ArmParams, path: Path, poses_deg: Sequence[Sequence[float]] = PAPER_POSES_DEG) -> Path:
    """Fig. 4: minimum and maximum Cartesian stiffness ellipses of both structures (|F| = 0), N/m."""
    fig = Figure(figsize=(5.5 * len(poses_deg), 8.0), layout="constrained")
    axes = fig.subplots(2, len(poses_deg), squeeze=False)
    for row, (level, f_cc) in enumerate((("minimum", p.f_cc_min), ("maximum", p.f_cc_max))):
        for col, pose in enumerate(poses_deg):
            ax = axes[row][col]
            theta = _theta(pose)
            for s in STRUCTURES:
                e = _ellipse(equilibrium_stiffness(p, theta, s, f_cc))
                ax.plot(e[:, 0], e[:, 1], color=COLORS[s], lw=2, label=s)
            ax.set_aspect("equal", adjustable="datalim")
            ax.grid(True, alpha=0.3)
            ax.set_xlabel("K_x (N/m)")
            ax.set_ylabel("K_y (N/m)")
            ax.set_title(f"{level} stiffness (f_cc = {f_cc:g} N), {_pose_title(pose)}", fontsize=10)
            ax.legend(fontsize=8)
    fig.suptitle("End-effector stiffness ellipses, K d for |d| = 1 m (Fig. 4)")
    return save_figure(fig, path)


def plot_condition_numbers(p: ArmParams, sweep: ArmSweep, path: Path) -> Path:
    """Fig. 5: condition numbers of the minimum and maximum Cartesian stiffness over theta2."""
    fig = Figure(figsize=(11.0, 4.5), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, level, c1, c4 in ((axes[0], "min", sweep.cn_min_1m2b, sweep.cn_min_4m),
                              (axes[1], "max", sweep.cn_max_1m2b, sweep.cn_max_4m)):
        ax.semilogy(sweep.theta2_deg, c1, color=COLORS["1m2b"], lw=2, label="1m2b")
        ax.semilogy(sweep.theta2_deg, c4, color=COLORS["4m"], lw=2, label="4m")
        cmp = compare_isotropy(p, "min" if level == "min" else "max", theta1=sweep.theta1)
        for x in cmp.crossings_deg:
            ax.axvline(x, color="0.4", ls=":", label=f"equal at {x:.1f} deg")
        ax.set_xlabel("theta2 (deg)")
        ax.set_ylabel("condition number cn")
        ax.set_xlim(0.0, 180.0)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend()
        ax.set_title(f"({'a' if level == 'min' else 'b'}) {level}imum stiffness, f_cc = {cmp.f_cc:g} N")
    fig.suptitle("Condition numbers of the Cartesian stiffness (Fig. 5)")
    return save_figure(fig, path)


def write_all(p: ArmParams, sweep: ArmSweep, out_dir: Path) -> list[Path]:
    """Write Fig. 2-5 as PNGs into out_dir; returns the paths."""
    out = Path(out_dir)
    return [plot_max_force(p, out / "fig2_max_force.png"),
            plot_fsmin(sweep, out / "fig3_fsmin.png"),
            plot_stiffness(p, out / "fig4_stiffness.png"),
            plot_condition_numbers(p, sweep, out / "fig5_condition_numbers.png")]
