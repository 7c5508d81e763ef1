"""The paper's reported design figures (section IV-B) against the ones this library computes.

The parameter set's ``reported`` mapping holds the paper's numbers; each row here recomputes one from the
model. Where the paper's text leaves a choice open the rows show both readings:

* M: the exact eq. 15 and the approximate eq. 16 (M_I0 neglected) differ by 0.15 % and both round to the
  paper's 1.21e-2. Its w_n,min = 64.38 rad/s is eq. 16 to four digits (64.376; eq. 15 gives 64.33), but its
  w_n,max = 203.46 lies between eq. 15 (203.42) and eq. 16 (203.58), and 203.46 / 64.38 = 3.160 is not
  sqrt(10) = 3.162: the two were not computed from one M. Either reading is within 0.1 %.
* w_n1: the paper's 33.55 / 146.22 rad/s are sqrt(K1d / M1d) with M1d = M1 = M_A1 / J1², not with the M~1 of
  eq. 29-30 its text prescribes (about 2 % lower); the controller uses M~1 by default.
* M2/M1: the text's (1 - alpha²) gamma / alpha² is a slip for (1 - alpha)² gamma / alpha² (eq. 16).
* gamma: the paper prints 0.18; its M2/M1 = 4.61e-2 = gamma / 4 (alpha = 2/3) means gamma = 0.184.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rdja_description.params import RdjaParams
from rdja_description.rdja.model import RdjaModel

__all__ = ["PaperRow", "paper_check"]


@dataclass(frozen=True)
class PaperRow:
    """One reported figure: the key in ``reported``, what was computed and how, and the relative error."""

    key: str
    label: str
    reported: float
    computed: float
    note: str = ""

    @property
    def rel_error(self) -> float:
        return self.computed / self.reported - 1.0


def paper_check(params: RdjaParams) -> tuple[PaperRow, ...]:
    """Rows for every figure in ``params.reported`` that the model can recompute (none if it reports none)."""
    m = RdjaModel.from_params(params)
    rep = params.reported
    Kd_min, Kd_max = params.Kd_min, params.Kd_max
    springs = m.K_r > 0.0
    rows: list[PaperRow] = []

    def add(key: str, label: str, computed: float, note: str = "") -> None:
        if key in rep and math.isfinite(computed):
            rows.append(PaperRow(key, label, float(rep[key]), float(computed), note))

    a = m.alpha
    add("gamma", "gamma = M_A2 / M_A1 (eq. 6)", m.gamma,
        "printed to 2 digits; the paper's M2/M1 = gamma/4 gives 0.184")
    add("M1", "M1 = M_A1 / J1^2 (eq. 16)", m.M1)
    add("M2", "M2 = M_A2 / J2^2 (eq. 16)", m.M2)
    add("M2_over_M1", "M2/M1 = (1-alpha)^2 gamma / alpha^2", (1.0 - a) ** 2 * m.gamma / a**2,
        f"the text's (1-alpha^2) gamma/alpha^2 = {(1.0 - a * a) * m.gamma / a**2:.3g} is a slip")
    add("M_I0", "M_I0, pulley I (URDF)", params.M_I0)
    add("M", "M exact (eq. 15)", m.M)
    add("M", "M, M_I0 neglected (eq. 16)", m.M_approx)
    if springs:
        add("K_r", "K_r = 2 R_k^2 K (eq. 39)", m.K_r)
        add("K2", "K2 = K_r / J2^2", m.K2, "eq. 49 sets K2 = 2 Kd_max = 1000")
        add("K1d_max", "K1d at Kd_max (eq. 50)", m.K1d(Kd_max), "eq. 49: K1d_max = K2")
        add("K1d_min", "K1d at Kd_min (eq. 50)", m.K1d(Kd_min))
    add("wn_min", "w_n min = sqrt(Kd_min / M), eq. 15", math.sqrt(Kd_min / m.M))
    add("wn_min", "w_n min with M of eq. 16", math.sqrt(Kd_min / m.M_approx), "the paper's figure to 4 digits")
    add("wn_max", "w_n max = sqrt(Kd_max / M), eq. 15", math.sqrt(Kd_max / m.M))
    add("wn_max", "w_n max with M of eq. 16", math.sqrt(Kd_max / m.M_approx),
        "paper's w_n max / w_n min = 3.160, not sqrt(10)")
    if springs:
        K1_min, K1_max = m.K1d(Kd_min), m.K1d(Kd_max)
        add("wn1_min", "w_n1 min, M1d = M1", math.sqrt(K1_min / m.M1), "matches: the paper used M1")
        add("wn1_min", "w_n1 min, M1d = M~1 (eq. 29-30)", math.sqrt(K1_min / m.M1_tilde),
            "eq. 30 as written; the controller's default")
        add("wn1_max", "w_n1 max, M1d = M1", math.sqrt(K1_max / m.M1), "matches: the paper used M1")
        add("wn1_max", "w_n1 max, M1d = M~1 (eq. 29-30)", math.sqrt(K1_max / m.M1_tilde),
            "eq. 30 as written; the controller's default")
    return tuple(rows)
