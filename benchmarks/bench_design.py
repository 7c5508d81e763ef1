"""Speed of the RDJ-DA design search: the eq. 43 sweep over >= 1e6 (alpha, N1, N2) designs, vectorised.

Target (issue): a grid of at least 10^6 candidates x 53 frequencies in at most 30 s on this machine. Prints
the elapsed time of the vectorised evaluation, the throughput, and the design found against the paper's
(alpha = 2/3, N1 = 60, N2 = 24): the objective is w_n at Kd_max = sqrt(Kd_max / M), the least output inertia
M that keeps every limit of eq. 44-47 at Kd_min. The same search without the springs shows what they buy.
"""

from __future__ import annotations

import sys
import time

from rdja_control.rdja.design import DesignGrid, evaluate_design, search_designs
from rdja_control.rdja.sweep import sweep_excitation
from rdja_description.params import load_rdja

TARGET_S = 30.0
GRID = (100, 100, 100)


def main() -> int:
    params = load_rdja()
    grid = DesignGrid.regular(*GRID)
    n_w = sweep_excitation(params.sweep)[0].size
    t0 = time.perf_counter()
    evaluate_design(params)
    single = time.perf_counter() - t0
    print(f"single design (eq. 15, 29, 50 + {n_w}-frequency sweep): {1e3 * single:.2f} ms")
    print(f"grid: {grid.shape[0]} alpha x {grid.shape[1]} N1 x {grid.shape[2]} N2 = {grid.size:,} designs "
          f"x {n_w} frequencies")
    ok = grid.size >= 1_000_000
    for springs in (True, False):
        t0 = time.perf_counter()
        s = search_designs(params, grid, springs=springs)
        total = time.perf_counter() - t0
        label = "with springs (K2 = 2 Kd_max)" if springs else "without springs"
        verdict = "ok" if s.elapsed <= TARGET_S else "SLOWER THAN TARGET"
        ok = ok and s.elapsed <= TARGET_S
        print(f"\nsearch {label}: {s.elapsed:.2f} s vectorised ({total:.2f} s with the re-evaluations), "
              f"target {TARGET_S:.0f} s: {verdict}; {s.n_candidates / s.elapsed / 1e3:.0f} k designs/s, "
              f"{s.n_feasible:,} feasible")
        ref = s.reference
        print(f"  paper's design  alpha {ref.params.alpha:.4f}  N1 {ref.params.N1:6.3g}  N2 {ref.params.N2:6.3g}  "
              f"M {ref.model.M:.4e}  w_n(Kd_max) {ref.wn_max:7.2f} rad/s  "
              f"{'feasible' if ref.feasible else 'infeasible'}")
        if s.best is not None:
            b = s.best
            print(f"  best found      alpha {b.params.alpha:.4f}  N1 {b.params.N1:6.3g}  N2 {b.params.N2:6.3g}  "
                  f"M {b.model.M:.4e}  w_n(Kd_max) {b.wn_max:7.2f} rad/s  ({100 * s.improvement:+.1f} % vs paper)")
        else:
            print("  no feasible design in the grid")
    print(f"\n{'all targets met' if ok else 'a target was missed'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
