"""The take-over after a hold of the driver's, in the sampled closed loop of eq. 40-42 (ROS-free).

Numbers from eq. 42's closed loop M_d q'' + D_d q' + Kd (q - q_d) = tau_E (nagai2011, Kd = 50 N m/rad,
zeta = 0.7): under a load of 1 N m the output rests tau_E / Kd = 20 mrad from its reference. The drives hold
it there; when they apply the controller's commands again, a controller re-initialised at q_d = q (the held
pose) lets the load push the joint another 20 mrad (with 4.6 % overshoot), and, while it has not yet heard
that the hold ended and re-initialises at every sample, lets it drift at tau_E / D_d (about 1.2 mrad per
SYNC). At the balanced reference q_d = q - tau_E / Kd the joint stays where it was held.
"""

from __future__ import annotations

import numpy as np
import pytest

from rdja_control.rdja.closed_loop import Hold, simulate
from rdja_control.rdja.controller_step import balanced_reference
from rdja_control.rdja.impedance import ImpedanceGains, ImpedanceLaw
from rdja_control.rdja.prediction import StatePredictor
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel

MODEL = RdjaModel.from_params(load_rdja("nagai2011"))
T = 1e-3


@pytest.mark.parametrize("Kd", [50.0, 200.0])
@pytest.mark.parametrize("heard_after", [0, 20, 200], ids=lambda n: f"heard-{n}-SYNCs-late")
def test_a_loaded_joint_stays_where_it_was_held_when_the_controller_takes_over(Kd: float, heard_after: int) -> None:
    """1 N m on the output, a hold from 1 s to 1.5 s, the release heard 0, 20 or 200 SYNCs late: from the
    release on the output stays within 5 % of tau_E / Kd of the held pose (a take-over at q_d = q moves it
    more than tau_E / Kd, and 1.2 mrad more per SYNC unheard at Kd = 50), and no command is limited."""
    tau = 1.0
    gains = ImpedanceGains.from_targets(MODEL, Kd, 0.7, 0.7)
    release = 1.5
    hold = Hold(start=1.0, release=release, heard=release + heard_after * T)
    resp = simulate(MODEL, ImpedanceLaw(MODEL, gains), tau, 3.0, period=T,
                    predictor=StatePredictor(MODEL, T, 1.5), saturate=True, hold=hold)
    assert not resp.clipped
    q_held = float(resp.q[np.searchsorted(resp.t, hold.start)])
    assert q_held == pytest.approx(tau / Kd, rel=0.01)          # the equilibrium before the hold
    after = resp.q[resp.t >= release]
    moved = float(np.max(np.abs(after - q_held)))
    assert moved < 0.05 * tau / Kd, f"moved {1e3 * moved:.3f} mrad from the held pose (tau / Kd = {1e3 * tau / Kd:.1f})"


def test_the_balanced_reference_is_the_equilibrium_of_the_pose_under_the_load() -> None:
    ref = balanced_reference(0.3, 2.0, 50.0, "after a test")
    assert ref.q_d == pytest.approx(0.3 - 2.0 / 50.0) and ref.q_d_dot == 0.0
    assert "balancing 2 N m" in ref.source and "after a test" in ref.source
