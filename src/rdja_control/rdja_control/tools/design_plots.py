"""Figures of the RDJ-DA design in the manner of the paper's Fig. 3 and Fig. 6-8 (matplotlib, Agg backend).

* Fig. 3: normalized inertia M̄ = M / M_J0 against alpha for several gamma, beta = rho = 1 (eq. 7).
* Fig. 6: (a) |Y|, |Y1|, |Y2| (eq. 51); (b) |Z_A2|, |Z_A2k|, |Z_A2m2| in the q_A2 space (eq. 52).
* Fig. 7: with the springs, the requirements over the eq. 43 sweep against their limits: (a) spring
  deflection |q_A2| and stroke, (b) motor speeds, (c) motor torques, (d) motor powers (eq. 44-47).
* Fig. 8: the same design without the springs.
* With a design search: the best w_n at Kd_max reachable at each alpha.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from rdja_control.rdja.admittance import admittances
from rdja_control.rdja.design import DesignEvaluation, DesignSearch
from rdja_control.rdja.sweep import SweepResult
from rdja_description.rdja.model import normalized_inertia

__all__ = ["write_figures"]

#: Inertia ratios drawn in Fig. 3 besides the design's own.
FIG3_GAMMAS = (0.05, 0.1, 0.2, 0.5, 1.0, 2.0)


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _db(x: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore"):
        return np.asarray(20.0 * np.log10(np.abs(x)))


def fig3(path: Path, evaluation: DesignEvaluation) -> Path:
    """Normalized inertia against alpha (eq. 7, beta = rho = 1), the design's gamma and alpha marked."""
    plt = _pyplot()
    alpha = np.linspace(-1.0, 2.0, 601)
    gamma = evaluation.model.gamma
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for g in FIG3_GAMMAS:
        ax.plot(alpha, normalized_inertia(alpha, 1.0, g, 1.0), lw=1.0, label=f"gamma = {g:g}")
    ax.plot(alpha, normalized_inertia(alpha, 1.0, gamma, 1.0), "k", lw=2.0, label=f"design gamma = {gamma:.3f}")
    a = evaluation.model.alpha
    ax.plot([a], normalized_inertia(a, 1.0, gamma, 1.0), "ko", ms=6,
            label=f"design alpha = {a:.3f} (on the rho = 1 curve)")
    ax.axhline(2.0, color="0.5", ls="--", lw=0.8)
    ax.text(-0.95, 2.03, "M = M_J0 + M_A1", color="0.4", fontsize=8)
    ax.set_xlim(alpha[0], alpha[-1])
    ax.set_ylim(1.0, 3.5)
    ax.set_xlabel("alpha")
    ax.set_ylabel("normalized inertia M / M_J0")
    ax.set_title("Fig. 3: joint inertia normalized by the link inertia (eq. 7, beta = rho = 1)", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def fig6(path: Path, evaluation: DesignEvaluation) -> Path:
    """(a) |Y|, |Y1|, |Y2| and (b) |Z_A2|, |Z_A2k|, |Z_A2m2| over the sweep's frequency range."""
    plt = _pyplot()
    w_sweep = evaluation.sweep.w
    w = np.geomspace(w_sweep[0], w_sweep[-1], 600)
    ad = admittances(evaluation.model, evaluation.gains, w)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6.4, 7.2), sharex=True)
    ax1.semilogx(w, _db(ad.Y), "k", label="|Y| output")
    ax1.semilogx(w, _db(ad.Y1), "b", label="|Y1| actuator 1")
    ax1.semilogx(w, _db(ad.Y2), "r", label="|Y2| = |Y - Y1| actuator 2")
    if evaluation.model.K_r > 0.0:
        ax1.axhline(_db(np.array(1.0 / evaluation.model.K2)), color="r", ls=":", lw=0.8, label="1 / K2")
    ax1.set_ylabel("admittance, dB rad/(N m)")
    ax1.set_title(f"Fig. 6 (a): admittances at Kd = {evaluation.Kd:g} N m/rad (eq. 51)")
    ax1.legend(fontsize=8)
    ax1.grid(True, which="both", alpha=0.3)
    ax2.semilogx(w, _db(ad.Z_A2), "k", label="|Z_A2| actuator 2")
    if evaluation.model.K_r > 0.0:
        ax2.semilogx(w, _db(ad.Z_A2k), "g", label="|Z_A2k| springs")
    ax2.semilogx(w, _db(ad.Z_A2m2), "r", label="|Z_A2m2| motor 2")
    ax2.set_xlabel("frequency, rad/s")
    ax2.set_ylabel("impedance in q_A2 space, dB N m/rad")
    ax2.set_title("Fig. 6 (b): impedances of actuator 2 (eq. 52)")
    ax2.legend(fontsize=8)
    ax2.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _requirements(path: Path, sweep: SweepResult, title: str) -> Path:
    """The four panels of Fig. 7 / 8: stroke, speeds, torques, powers against their limits."""
    plt = _pyplot()
    lim = sweep.limits
    w = sweep.w
    fig, axes = plt.subplots(2, 2, figsize=(9.6, 7.2), sharex=True)
    (a, b), (c, d) = axes
    a.loglog(w, sweep.q_A2, "r.-", label="|q_A2|")
    if np.isfinite(lim.stroke):
        a.axhline(lim.stroke, color="r", ls="--", lw=0.8, label=f"stroke {lim.stroke:.3f} rad")
    if np.isfinite(lim.stroke):
        a.set_ylabel("spring deflection, rad")
        a.set_title("(a) required spring deflection (eq. 44)")
    else:
        a.set_ylabel("actuator-2 angle, rad")
        a.set_title("(a) actuator-2 excursion |q_A2| (no springs)")
    for ax, data, limit, what, unit in ((b, sweep.speed_m, lim.speed_m_max, "motor speed", "rad/s"),
                                        (c, sweep.tau_m, lim.tau_m_max, "motor torque", "N m"),
                                        (d, sweep.power, lim.power_max, "motor power", "W")):
        for i, color in ((0, "b"), (1, "r")):
            ax.loglog(w, data[i], f"{color}.-", label=f"motor {i + 1}")
        if np.isclose(limit[0], limit[1]):
            ax.axhline(limit[0], color="k", ls="--", lw=0.8, label=f"limit {limit[0]:.4g} {unit}")
        else:
            for i, color in ((0, "b"), (1, "r")):
                ax.axhline(limit[i], color=color, ls="--", lw=0.8, label=f"limit {i + 1}: {limit[i]:.4g} {unit}")
        ax.set_ylabel(f"{what}, {unit}")
    b.set_title("(b) motor speeds (eq. 45)")
    c.set_title("(c) motor torques (eq. 46)")
    d.set_title("(d) motor powers, peak of tau q' (eq. 47)")
    for ax in axes.flat:
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    for ax in (c, d):
        ax.set_xlabel("frequency of tau_E, rad/s")
    verdict = "feasible" if sweep.feasible else "NOT feasible"
    fig.suptitle(f"{title}: {verdict}")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def fig_search(path: Path, search: DesignSearch) -> Path:
    """Best w_n at Kd_max over (N1, N2) at each alpha; the best design and the reference marked."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    ax.plot(search.grid.alpha, search.wn_max_per_alpha, "k.-", label="best feasible at each alpha")
    ref = search.reference
    ax.plot([ref.model.alpha], [ref.wn_max], "bs",
            label=f"parameter set's design ({'feasible' if ref.feasible else 'infeasible'})")
    if search.best is not None:
        b = search.best
        ax.plot([b.model.alpha], [b.wn_max], "r*", ms=12,
                label=f"best: alpha {b.model.alpha:.3f}, N1 {b.model.N[0]:.3g}, N2 {b.model.N[1]:.3g}")
    ax.set_xlabel("alpha")
    ax.set_ylabel("w_n at Kd_max = sqrt(Kd_max / M), rad/s")
    springs = "springs sized for K2 = 2 Kd_max" if search.springs else "no springs"
    ax.set_title(f"Design search at Kd = {search.Kd:g} N m/rad ({springs})")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write_figures(out: Path, evaluation: DesignEvaluation, without_springs: DesignEvaluation | None,
                  search: DesignSearch | None = None) -> list[Path]:
    """Write the PNGs into ``out`` (created if needed); returns their paths.

    ``evaluation`` is the design as analysed (Fig. 3, 6 and, if it has springs, 7); ``without_springs`` the same
    design without them (Fig. 8).
    """
    out.mkdir(parents=True, exist_ok=True)
    paths = [fig3(out / "fig3_normalized_inertia.png", evaluation),
             fig6(out / "fig6_admittances.png", evaluation)]
    if evaluation.model.K_r > 0.0:
        paths.append(_requirements(out / "fig7_requirements_springs.png", evaluation.sweep,
                                   f"Fig. 7: requirements with the springs, Kd = {evaluation.Kd:g} N m/rad"))
    if without_springs is not None:
        paths.append(_requirements(out / "fig8_requirements_no_springs.png", without_springs.sweep,
                                   f"Fig. 8: requirements without the springs, Kd = {without_springs.Kd:g} N m/rad"))
    if search is not None:
        paths.append(fig_search(out / "fig_search.png", search))
    return paths
