"""Test support: the demo's lockstep loop on the simulated plant objects, ROS-free, and its identification.

:func:`sweep_loop` steps, one SYNC at a time, what the composed demo runs: :class:`~rdja_calibration_bench.
DrivesOnPlant` (the drives' conversions, encoder noise and power limit around a plant file's plant), the
estimator step and the impedance-controller step with the nodes' defaults (observer 2000 rad/s, velocity
filter 250 Hz on the position difference, lead 1.5 periods) and the compensation their parameter set turns
on, under the demo's eq. 43 sweep (each torque over the period it is stamped at, as ``sim/external_wrench``).
:func:`identify` gives the stepped-sine response of the output's measured angle and the fit of eq. 1, as
``rdja-validate`` does for the demo's bag. On the default plant it gives ``make demo``'s Kd, ζ, M to within
0.1 %, in about a minute less than the graph: the search of docs/measurements' calibration pages ran on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from rdja_calibration_bench import DrivesOnPlant

from rdja_control.rdja.compensation import compensation_of
from rdja_control.rdja.controller_step import Command, ImpedanceStep
from rdja_control.rdja.estimator_step import ActuatorSample, JointEstimate, RdjaEstimatorStep
from rdja_control.rdja.prediction import StatePredictor
from rdja_control.rdja.ramp import GainTargets
from rdja_control.tools.demo_sweep import SweepPlan, plan_sweep
from rdja_control.validation.frf import Frf, stepped_sine_frf
from rdja_control.validation.identify import Sampling, SecondOrder, SecondOrderFit, fit_second_order
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel

__all__ = ["LoopRecord", "identify", "sweep_loop"]

Vec = npt.NDArray[np.float64]
PERIOD = 1e-3


@dataclass(frozen=True)
class LoopRecord:
    """Per sample: t (s from the first dwell), the applied torque over the period from t (N m), the output's
    measured angle (rad); the sweep and the controller's model."""

    t: Vec
    torque: Vec
    q: Vec
    plan: SweepPlan
    model: RdjaModel


def sweep_loop(plant: str, params: str = "nagai2011", subset: str = "default", lead_in: float = 1.0) -> LoopRecord:
    """The demo's sweep (``subset``) on ``plant`` with the estimator and controller of parameter set ``params``,
    ``lead_in`` s of holding before the first dwell."""
    p = load_rdja(params)
    model = RdjaModel.from_params(p)
    comp = compensation_of(model)
    estimator = RdjaEstimatorStep(model, bandwidth=2000.0, cutoff=250.0, delay_fraction=0.5, compensation=comp)
    controller = ImpedanceStep(model, GainTargets(Kd=p.Kd_min, zeta=p.zeta, zeta1=p.zeta1),
                               predictor=StatePredictor(model, PERIOD, 1.5), compensation=comp)
    drives = DrivesOnPlant(plant, PERIOD)
    plan = plan_sweep(p, subset)
    n = int((lead_in + plan.duration + 0.3) / PERIOD)
    t, torque, q = np.zeros(n), np.zeros(n), np.zeros(n)
    for k in range(n):
        t[k] = k * PERIOD - lead_in
        drives.load = torque[k] = plan.torque(t[k])
        pos, vel, eff = drives.sync()
        e = estimator.step(ActuatorSample(k * PERIOD, k * 1_000_000, pos, vel, eff))
        if not isinstance(e, JointEstimate):
            raise RuntimeError(f"sample {k}: the estimator dropped it: {e}")
        c = controller.step(e)
        if not isinstance(c, Command):
            raise RuntimeError(f"sample {k}: the controller dropped it: {c}")
        drives.command((float(c.tau_Am[0]), float(c.tau_Am[1])))
        q[k] = e.q
    return LoopRecord(t=t, torque=torque, q=q, plan=plan, model=model)


def identify(rec: LoopRecord, Kd: float = 50.0, zeta: float = 0.7
             ) -> tuple[SecondOrderFit, Frf, npt.NDArray[np.complex128]]:
    """The fit of eq. 1 to the record's stepped-sine response (the input's zero-order hold removed), the
    response and Y per dwell (rad/(N m)), settling as ``rdja-validate`` does against the desired model."""
    desired = SecondOrder.from_targets(Kd, zeta, rec.model.M)
    settle = min(5.0 / (desired.zeta * desired.wn), 2.0)
    frf = stepped_sine_frf(rec.t, rec.torque, rec.t, rec.q, list(rec.plan.dwells), settle)
    Y = Sampling.zoh(PERIOD).correct(frf.w, frf.H)
    return fit_second_order(frf.w, Y, frf.coherence), frf, Y
