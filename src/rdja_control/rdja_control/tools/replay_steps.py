"""In-process replay of a regression session through the controller's step object, without DDS.

The same session as :mod:`rdja_control.tools.regression` (the estimator's recorded CDR samples, the
events placed at the samples they acted from, the recorded controller parameters), parsed as the
``impedance_controller`` node parses it (:func:`rdja_control.nodes.impedance_controller.joint_estimate`)
and stepped through a fresh :class:`rdja_control.rdja.controller_step.ImpedanceStep` built from the
recorded parameters. Each event is applied before the sample it is placed at: a reference is a new
:class:`~rdja_control.rdja.controller_step.Reference`, a gain change a retarget. The commands are
those the node would publish, bit for bit: the node is parse -> this step -> publish.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from rdja_control.nodes.impedance_controller import joint_estimate
from rdja_control.rdja.compensation import compensation_of
from rdja_control.rdja.controller_step import Command, ImpedanceStep, Reference
from rdja_control.rdja.prediction import StatePredictor
from rdja_control.rdja.ramp import GainTargets
from rdja_control.tools.regression import Event, Session
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel
from rdja_msgs_py.conversions import read_joint_values, read_wrench_cdr
from rdja_msgs_py.names import OUTPUT_FRAME, RDJA, RDJA_JOINTS

__all__ = ["replay_steps", "step_from_parameters"]

_GAINS = ("Kd", "zeta", "zeta1")


def step_from_parameters(params: Mapping[str, Any]) -> ImpedanceStep:
    """The step a fresh ``impedance_controller`` with these parameters runs (the node's defaults otherwise)."""
    p = load_rdja(str(params.get("parameter_set", "nagai2011")))
    model = RdjaModel.from_params(p)
    M_d, M1d = float(params.get("M_d", 0.0)), float(params.get("M1d", 0.0))
    step = ImpedanceStep(
        model,
        GainTargets(Kd=float(params.get("Kd", p.Kd_min)), zeta=float(params.get("zeta", p.zeta)),
                    zeta1=float(params.get("zeta1", p.zeta1))),
        predictor=StatePredictor(model, float(params.get("period", 1e-3)), float(params.get("lead_cycles", 1.5))),
        M_d=M_d if M_d > 0.0 else None, M1d=M1d if M1d > 0.0 else None,
        ramp_time=float(params.get("ramp_time", 0.25)), compensation=compensation_of(model))
    step.delay_compensation = bool(params.get("delay_compensation", True))
    return step


def _apply(step: ImpedanceStep, ev: Event) -> None:
    if ev.kind == "reference":
        step.set_reference(Reference(ev.value, ev.velocity, RDJA.reference))
    elif ev.name in _GAINS:
        t = step.targets
        values = {"Kd": t.Kd, "zeta": t.zeta, "zeta1": t.zeta1, ev.name: ev.value}
        step.retarget(GainTargets(**values))
    elif ev.name == "ramp_time":
        step.ramp_time = ev.value
    elif ev.name == "delay_compensation":
        step.delay_compensation = bool(ev.value)
    else:
        raise ValueError(f"the in-process replay does not apply {ev.describe()}")


def replay_steps(session: Session, step: ImpedanceStep | None = None) -> dict[int, tuple[float, float]]:
    """The commands (stamp ns -> (tau_Am1, tau_Am2), N m) a fresh step gives for the session's samples."""
    st = step_from_parameters(session.parameters) if step is None else step
    events: dict[int, list[Event]] = {}
    for ev in session.events:
        events.setdefault(ev.stamp_ns, []).append(ev)
    out: dict[int, tuple[float, float]] = {}
    for s in session.samples:
        for ev in events.get(s.stamp_ns, ()):
            _apply(st, ev)
        _, _, torque = read_wrench_cdr(s.wrench, OUTPUT_FRAME)
        js = read_joint_values(s.joints, RDJA_JOINTS, require=("position", "velocity", "effort"))
        cmd = st.step(joint_estimate(js, float(torque[2]), js.stamp_ns))
        if isinstance(cmd, Command):
            out[cmd.stamp_ns] = (float(cmd.tau_Am[0]), float(cmd.tau_Am[1]))
    return out
