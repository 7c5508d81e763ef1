"""Discrete closed loop of the RDJ-DA: the plant of eq. 40-41 under the sampled impedance law of eq. 42.

The controller samples the state at each SYNC (period T), computes tau_Am, and the drives apply it
``delay_cycles`` SYNCs later, held for one period (CiA 402 cyclic synchronous torque: one cycle transport,
zero-order hold). The plant is advanced in sub-steps of at most ``substep`` seconds with the exact ZOH
solution of its linear equation (:func:`~rdja_description.rdja.dynamics.discretize`), so the trajectory between
samples, and its peak, is the continuous one. The controller is the same per-sample step the
``impedance_controller`` node runs (:class:`~rdja_control.rdja.controller_step.ImpedanceStep`): optionally it
predicts the state ahead (:class:`~rdja_control.rdja.prediction.StatePredictor`) and limits the command
(``saturate``: stroke, speed, torque and power, :func:`~rdja_control.rdja.command_limits.limit_command`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdja_control.rdja.controller_step import Command, ImpedanceStep, Reference
from rdja_control.rdja.estimator_step import JointEstimate
from rdja_control.rdja.impedance import ImpedanceGains, ImpedanceLaw
from rdja_control.rdja.prediction import StatePredictor
from rdja_description.rdja.dynamics import discretize, state_space
from rdja_description.rdja.model import RdjaModel

__all__ = [
    "Hold",
    "LoopResponse",
    "StepResponse",
    "continuous_closed_loop",
    "ideal_overshoot",
    "simulate",
    "step_response",
]

Vec = npt.NDArray[np.float64]


def ideal_overshoot(zeta: float) -> float:
    """Step overshoot of the second-order admittance of eq. 1, exp(-pi zeta / sqrt(1 - zeta^2)) (0 if zeta >= 1)."""
    if not (math.isfinite(zeta) and zeta > 0.0):
        raise ValueError(f"zeta must be finite and > 0, got {zeta}")
    return math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta)) if zeta < 1.0 else 0.0


def continuous_closed_loop(model: RdjaModel, law: ImpedanceLaw) -> tuple[Vec, Vec, Vec, Vec]:
    """The plant of eq. 40-41 under the law applied continuously (no sampling), q_d = 0, as linear maps.

    Returns (A_cl, B_cl, K_x, k_E) with x = [q_A1, q_A2e, q_A1', q_A2'] (spring zero at q_A2 = 0):
    x' = A_cl x + B_cl tau_E and the command tau_Am = K_x x + k_E tau_E. The law is affine in its inputs, so
    its matrices are read off by evaluating it on unit states.
    """
    A, B = state_space(model)
    J1, J2, K_r = model.J1, model.J2, model.K_r

    def command(x: Vec, tau_E: float) -> Vec:
        return law.torque(J1 * x[0], J1 * x[0] + J2 * x[1], J1 * x[2], J1 * x[2] + J2 * x[3], -K_r * x[1],
                          tau_E, 0.0)

    K_x = np.column_stack([command(e, 0.0) for e in np.eye(4)])
    k_E = command(np.zeros(4), 1.0)
    return A + B[:, :2] @ K_x, B[:, :2] @ k_E + B[:, 2], K_x, k_E


@dataclass(frozen=True)
class LoopResponse:
    """Trajectory of a closed-loop run: plant samples at every sub-step end, commands at every SYNC."""

    t: Vec          # (n,) s, sub-step end times
    q: Vec          # (n,) output angle, rad
    q1: Vec         # (n,) J1 q_A1, rad
    q_A2e: Vec      # (n,) spring deflection, rad
    t_sync: Vec     # (k,) s, SYNC times
    tau_Am: Vec     # (k, 2) commands computed at each SYNC, N m actuator side (after any clipping)
    clipped: bool   # whether a limit cut a command (eq. 44-47)


@dataclass(frozen=True)
class StepResponse:
    """Response of the output to a step of the external torque, at rest on q_d = 0 before the step."""

    response: LoopResponse
    tau_E: float              # N m, step height
    Kd: float                 # N m/rad
    zeta: float
    overshoot: float          # (max q - final q) / final q
    static_deflection: float  # final q, rad

    @property
    def expected_overshoot(self) -> float:
        """The designed overshoot for zeta (eq. 1)."""
        return ideal_overshoot(self.zeta)

    @property
    def expected_deflection(self) -> float:
        """The designed static deflection tau_E / Kd, rad."""
        return self.tau_E / self.Kd


@dataclass(frozen=True)
class Hold:
    """The driver's hold in a closed-loop run, s: from ``start`` the drives hold the joint by themselves
    (ideally: the plant stands still) and the step is told so; at ``release`` they apply the step's commands
    again, beginning with the one in flight; the step hears of the release at ``heard`` (>= release: the
    driver's status reaches the controller later than its first command goes out)."""

    start: float
    release: float
    heard: float

    def __post_init__(self) -> None:
        if not (0.0 <= self.start <= self.release <= self.heard and math.isfinite(self.heard)):
            raise ValueError(f"a hold needs 0 <= start <= release <= heard, finite, got {self}")


def simulate(model: RdjaModel, law: ImpedanceLaw, tau_E: float | Callable[[float], float], duration: float,
             *, period: float = 1e-3, substep: float = 1e-4, delay_cycles: int = 1,
             predictor: StatePredictor | None = None, q_d: float = 0.0,
             saturate: bool = False, hold: Hold | None = None) -> LoopResponse:
    """Run the sampled loop for ``duration`` seconds from rest at q_A = 0 with the springs at their zero.

    ``tau_E`` is the external torque at the output, N m: a constant or a function of time held over each
    sub-step. The controller sees tau_E and the state exactly as sampled at each SYNC; a predictor is given
    the command the drives hold during the coming cycle (the one computed ``delay_cycles`` SYNCs earlier).
    ``saturate`` passes every command through the limits of eq. 44-47, as the node does. ``hold``: a hold
    of the driver's (:class:`Hold`) in the run.
    """
    for name, value in (("duration", duration), ("period", period), ("substep", substep)):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be finite and > 0 s, got {value}")
    if delay_cycles < 0:
        raise ValueError(f"delay_cycles must be >= 0, got {delay_cycles}")
    if predictor is not None and delay_cycles == 0:
        raise ValueError("a predictor compensates a transport delay; with delay_cycles = 0 there is none")
    n_sub = max(1, math.ceil(period / substep - 1e-9))
    h = period / n_sub
    Phi, Gamma = discretize(*state_space(model), h)
    if callable(tau_E):
        torque_of = tau_E
    else:
        constant = float(tau_E)

        def torque_of(_t: float) -> float:
            return constant
    J1, J2, K_r = model.J1, model.J2, model.K_r
    n_cycles = math.ceil(duration / period - 1e-9)
    x = np.zeros(4)
    in_flight: deque[Vec] = deque([np.zeros(2)] * delay_cycles)
    ts, qs, q1s, q2es = [], [], [], []
    t_sync, commands = [], []
    clipped = False
    step = ImpedanceStep.for_law(law, predictor, limits=saturate)
    step.set_reference(Reference(q_d, 0.0, "simulation"))
    for k in range(n_cycles):
        t_k = k * period
        held = hold is not None and hold.start <= t_k < hold.release
        if hold is not None:
            step.driver_holds("holding" if hold.start <= t_k < hold.heard else "")
        if held:
            x[2:] = 0.0                  # the drives hold the joint at rest where the hold began
        tE = float(torque_of(t_k))
        q1, q2 = float(J1 * x[0]), float(J2 * x[1])
        q1_dot, q2_dot = float(J1 * x[2]), float(J2 * x[3])
        sample = JointEstimate(stamp_ns=round(t_k * 1e9), q=q1 + q2, q1=q1, q2=q2, q_A2e=float(x[1]),
                               q_dot=q1_dot + q2_dot, q1_dot=q1_dot, q2_dot=q2_dot, q_A2_dot=float(x[3]), tau_E=tE,
                               tau_1=0.0, tau_2=0.0, tau_A2k=float(-K_r * x[1]))
        out = step.step(sample, inflight=in_flight[0] if in_flight else None)
        if not isinstance(out, Command):
            raise ValueError(f"the controller dropped the sample at t = {t_k:g} s: {out.reason}")
        u = out.tau_Am
        clipped = clipped or bool(out.hit)
        t_sync.append(t_k)
        commands.append(u)
        if delay_cycles:
            in_flight.append(u)
            u_now = in_flight.popleft()
        else:
            u_now = u
        for j in range(n_sub):
            t_j = t_k + j * h
            if not held:
                x = Phi @ x + Gamma @ np.array((u_now[0], u_now[1], torque_of(t_j)))
            ts.append(t_j + h)
            qs.append(J1 * x[0] + J2 * x[1])
            q1s.append(J1 * x[0])
            q2es.append(x[1])
    return LoopResponse(t=np.array(ts), q=np.array(qs), q1=np.array(q1s), q_A2e=np.array(q2es),
                        t_sync=np.array(t_sync), tau_Am=np.array(commands).reshape(-1, 2), clipped=clipped)


def step_response(model: RdjaModel, gains: ImpedanceGains, *, tau_E: float = 1.0, period: float = 1e-3,
                  substep: float = 1e-4, predict: bool = True, lead_cycles: float = 1.5,
                  delay_cycles: int = 1, duration: float | None = None, saturate: bool = False
                  ) -> StepResponse:
    """Step of tau_E (N m) at t = 0 through the sampled loop with eq. 42 (eq. 28 on a joint without springs).

    ``predict`` applies eq. 42 to the state predicted ``lead_cycles`` periods ahead under the in-flight
    command. The default duration covers twelve time constants of the slower of the output and
    actuator-1 modes, so the final value is the static deflection.
    """
    if not (math.isfinite(tau_E) and tau_E != 0.0):
        raise ValueError(f"tau_E must be finite and non-zero, got {tau_E}")
    law = ImpedanceLaw(model, gains, springs=model.K_r > 0.0)
    if duration is None:
        slowest = min(gains.zeta * gains.wn, gains.zeta1 * gains.wn1)
        duration = max(12.0 / slowest, 20.0 * period)
    predictor = StatePredictor(model, period, lead_cycles) if predict else None
    resp = simulate(model, law, tau_E, duration, period=period, substep=substep, delay_cycles=delay_cycles,
                    predictor=predictor, saturate=saturate)
    final = float(resp.q[-1])
    peak = float(np.max(resp.q)) if tau_E > 0.0 else float(np.min(resp.q))
    return StepResponse(response=resp, tau_E=float(tau_E), Kd=gains.Kd, zeta=gains.zeta,
                        overshoot=(peak - final) / final, static_deflection=final)
