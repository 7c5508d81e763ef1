"""The RDJ-DA estimator step: one actuator sample -> the joint estimate (or a :class:`~rdja_control.step.Drop`).

From the drives' sample (stamp, q_A rad, q_A' rad/s, tau_Am N m on the actuator side):

* q1 = J1 q_A1, q2 = J2 q_A2, q = q1 + q2 (eq. 17-18), their rates at the sample time from the model-based
  velocity filter (:class:`~rdja_control.rdja.observer.VelocityFilter`; a ``delay_fraction`` of the sample
  interval, 0.5 for a position difference over the SYNC interval, is moved to the sample time with the
  model's acceleration);
* the spring deflection q_A2e = q_A2 - spring_zero and torque tau_A2k = -K_r q_A2e (eq. 39);
* the external torque tau_E from the generalised-momentum observer
  (:class:`~rdja_control.rdja.observer.MomentumObserver`), or from a torque sensor's reading
  (:meth:`RdjaEstimatorStep.sensor_reading`) when ``use_sensor``;
* for a calibrated joint (``compensation``, :class:`~rdja_control.rdja.compensation.CompensationLaw`) the
  efforts taken net of the torque gains and the friction at the sample's speeds (the position difference:
  the speeds over the interval the efforts acted in), so that the observer's residual is the external torque;
* the plausibility of the estimate (:mod:`~rdja_control.rdja.plausibility`): |tau_E| on every sample, the
  observer mismatch once it persists (:class:`~rdja_control.rdja.plausibility.SustainedMismatch`).

A gap longer than ``max_gap`` restarts the observer and the filter. Dropped: a wrong size or a non-finite
value (malformed, nothing changes), a stamp not later than the last one (stale, nothing changes), and with
a sensor a reading older than ``sensor_timeout`` (stale, source ``"sensor"``: the observer has stepped).

At 1 kHz the step works on plain floats: the sample's arrays are read once, the observer and the filter
advance their scalar tracks in place, and the estimate is built without the frozen dataclass's per-field
``object.__setattr__`` (:func:`frozen_instance`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdja_control.rdja.compensation import CompensationLaw
from rdja_control.rdja.observer import (
    MomentumObserver,
    ObserverState,
    ObserverTrack,
    VelocityFilter,
    VelocityState,
    VelocityTrack,
)
from rdja_control.rdja.plausibility import EstimateBounds, SustainedMismatch
from rdja_control.step import Drop
from rdja_description.fast import all_finite, frozen_instance
from rdja_description.rdja.model import RdjaModel

__all__ = ["ActuatorSample", "JointEstimate", "RdjaEstimatorStep"]

Vec = npt.NDArray[np.float64]


@dataclass(frozen=True)
class ActuatorSample:
    """One sample of the two drives: stamp (s and exactly in ns), q_A (2,) rad, q_A' (2,) rad/s, tau_Am (2,) N m
    (each a (2,) array or two floats)."""

    t: float
    stamp_ns: int
    q_A: Vec | Sequence[float]
    q_A_dot: Vec | Sequence[float]
    tau_Am: Vec | Sequence[float]


@dataclass(frozen=True)
class JointEstimate:
    """The joint state of one sample (eq. 17-19, 39): angles rad, rates rad/s, torques N m.

    ``tau_1``, ``tau_2``: each actuator's torque seen at the output joint (tau_Am1 / J1, (tau_Am2 + tau_A2k) / J2).
    """

    stamp_ns: int
    q: float
    q1: float
    q2: float
    q_A2e: float
    q_dot: float
    q1_dot: float
    q2_dot: float
    q_A2_dot: float
    tau_E: float
    tau_1: float
    tau_2: float
    tau_A2k: float


def _bad_pair(name: str, value: Vec | Sequence[float]) -> str | None:
    v = np.asarray(value, dtype=float)
    if v.shape != (2,):
        return f"{name} must hold 2 values, got shape {v.shape}"
    if not (math.isfinite(float(v[0])) and math.isfinite(float(v[1]))):
        return f"{name} must be finite, got {v.tolist()}"
    return None


def _two(v: Vec | Sequence[float]) -> Sequence[float] | None:
    """The two values of a (2,) array or of a pair of floats (None for another shape)."""
    if isinstance(v, np.ndarray):
        return v.tolist() if v.shape == (2,) else None
    return v if len(v) == 2 else None


def _sample_values(s: ActuatorSample) -> tuple[float, float, float, float, float, float] | str:
    """(q_A1, q_A2, q_A1', q_A2', tau_Am1, tau_Am2) of a well-formed sample, or why it is malformed."""
    q_A, q_A_dot, tau_Am = _two(s.q_A), _two(s.q_A_dot), _two(s.tau_Am)
    if q_A is not None and q_A_dot is not None and tau_Am is not None:
        (a1, a2), (v1, v2), (u1, u2) = q_A, q_A_dot, tau_Am
        if all_finite((s.t, a1, a2, v1, v2, u1, u2)):
            return float(a1), float(a2), float(v1), float(v2), float(u1), float(u2)
    for name, v in (("q_A", s.q_A), ("q_A_dot", s.q_A_dot), ("tau_Am", s.tau_Am)):
        why = _bad_pair(name, v)
        if why:
            return why
    if not math.isfinite(s.t):
        return f"stamp must be finite, got {s.t}"
    raise AssertionError("a value is not finite, yet every check above passed")


class RdjaEstimatorStep:
    """The per-sample estimation of one RDJ-DA joint (see the module)."""

    def __init__(self, model: RdjaModel, *, bandwidth: float = 2000.0, cutoff: float = 250.0,
                 delay_fraction: float = 0.5, max_gap: float = 0.05, spring_zero: float = 0.0,
                 calibration_window: float = 0.5, use_sensor: bool = False, sensor_timeout: float = 0.01,
                 bounds: EstimateBounds | None = None, compensation: CompensationLaw | None = None) -> None:
        self.model = model
        #: Torque gains and friction of a calibrated joint: the efforts are taken net of them (None: as reported).
        self.compensation = compensation
        self.last_v = (0.0, 0.0)       # the last sample's speeds (the change between intervals, compensation)
        #: Impossible states (:mod:`rdja_control.rdja.plausibility`) are dropped as "implausible".
        self.bounds = bounds if bounds is not None else EstimateBounds.from_model(model)
        self.implausible = ""          # the last impossible state, until taken by the diagnostics
        self.spring_zero = float(spring_zero)
        self.delay_fraction = float(delay_fraction)
        self.max_gap = float(max_gap)
        self.calibration_window = float(calibration_window)
        self.use_sensor = bool(use_sensor)
        self.sensor_timeout = float(sensor_timeout)
        self.observer = MomentumObserver(model, bandwidth)
        self.filter = VelocityFilter(model, cutoff)
        #: The observer's and the filter's states (None: the next sample starts them afresh).
        self.obs_track: ObserverTrack | None = None
        self.vel_track: VelocityTrack | None = None
        self.last_q_A2e_sample = 0.0   # spring deflection of the previous sample (trapezoid in the model)
        self.last_t: float | None = None
        #: (t, q_A2, q_A1', q_A2', tau_Am1, tau_Am2) of the last ``calibration_window`` s of accepted samples
        self.window: deque[tuple[float, float, float, float, float, float]] = deque()
        self.sensor: tuple[float, float] | None = None   # (stamp s, tau_E N m)
        self.last_q_A2e = 0.0
        self.last_tau_E = 0.0
        self.peak_q_A2e = 0.0
        self.mismatch = 0.0
        #: The observer mismatch that persists (signed, N m), what the bound judges.
        self.sustained = SustainedMismatch(model)
        self.restarts = 0
        self._J1, self._J2, self._K_r = model.J1, model.J2, float(model.K_r)

    @property
    def obs_state(self) -> ObserverState | None:
        """The observer's state after the last sample, frozen (None before the next start)."""
        return None if self.obs_track is None else self.obs_track.state()

    @property
    def vel_state(self) -> VelocityState | None:
        """The filtered velocities after the last sample, frozen (None before the next start)."""
        return None if self.vel_track is None else self.vel_track.state()

    # ------------------------------------------------------------------------------ settings

    def set_spring_zero(self, zero: float) -> None:
        self.spring_zero = float(zero)
        self.restart()

    def set_bandwidth(self, bandwidth: float) -> None:
        self.observer = MomentumObserver(self.model, float(bandwidth))

    def set_cutoff(self, cutoff: float) -> None:
        self.filter = VelocityFilter(self.model, float(cutoff))
        self.vel_track = None

    def restart(self) -> None:
        """Forget the observer and filter states: the next sample starts them afresh."""
        self.obs_track = None
        self.vel_track = None
        self.sustained.reset()

    def sensor_reading(self, t: float, tau_E: float) -> None:
        """The torque sensor's latest reading: stamp s, tau_E N m at the output."""
        self.sensor = (float(t), float(tau_E))

    # ------------------------------------------------------------------------------ the step

    def step(self, s: ActuatorSample) -> JointEstimate | Drop:
        """The joint estimate of one actuator sample, or why it is dropped."""
        values = _sample_values(s)
        if isinstance(values, str):
            return Drop("malformed", values)
        a1, a2, v1, v2, u1, u2 = values            # q_A rad, q_A' rad/s, tau_Am N m
        if self.compensation is not None:          # the net torque over the interval the efforts acted in
            l1, l2 = self.last_v
            u1, u2 = self.compensation.applied(u1, u2, v1, v2, v1 - l1, v2 - l2)
            self.last_v = (v1, v2)
        t, last_t = s.t, self.last_t
        if last_t is not None and t <= last_t:
            return Drop("stale", f"stamp {t:.6f} s is not later than the last sample's {last_t:.6f} s")
        q_A2e = a2 - self.spring_zero
        tau_A2k = -self._K_r * q_A2e
        gap = last_t is not None and t - last_t > self.max_gap
        if gap:
            self.restarts += 1
            self.restart()
        obs, vel = self.obs_track, self.vel_track
        tau_E0 = 0.0 if gap else self.last_tau_E
        # The acceleration over the last interval (eq. 40-41): held motor torques, the spring at the interval's
        # middle, the external torque as last estimated. It moves the measured velocity to the sample time.
        if obs is None or vel is None or last_t is None:   # fresh
            h, q_A2e_mid = 0.0, q_A2e
        else:
            h, q_A2e_mid = t - last_t, 0.5 * (q_A2e + self.last_q_A2e_sample)
        acc1, acc2 = self.filter.accelerations(q_A2e_mid, u1, u2, tau_E0)
        delay = self.delay_fraction * h
        w1, w2 = v1 + delay * acc1, v2 + delay * acc2
        if obs is None:
            self.obs_track = obs = self.observer.begin(t, q_A2e, w1, w2, u1, u2, tau_E0)
        else:
            self.observer.advance(obs, t, q_A2e, w1, w2, u1, u2)
        if vel is None:
            self.vel_track = vel = self.filter.begin(t, v1, v2, acc1, acc2, delay)
        else:
            self.filter.advance(vel, t, v1, v2, acc1, acc2, delay)
        self.last_q_A2e_sample = q_A2e
        tau_E = obs.tau_E
        if self.use_sensor:
            if self.sensor is None or abs(t - self.sensor[0]) > self.sensor_timeout:
                age = "no reading yet" if self.sensor is None else f"reading {t - self.sensor[0]:.4f} s old"
                self.last_t = t
                return Drop("stale", f"torque sensor: {age} (sensor_timeout {self.sensor_timeout:g} s); "
                            f"no external torque for stamp {t:.6f} s", source="sensor")
            tau_E = self.sensor[1]
        self.last_t = t
        self.last_tau_E = tau_E
        self.last_q_A2e = q_A2e
        self.peak_q_A2e = max(self.peak_q_A2e, abs(q_A2e))
        self.mismatch = obs.mismatch
        window = self.window
        window.append((t, a2, v1, v2, u1, u2))
        oldest = t - self.calibration_window
        while window and window[0][0] < oldest:
            window.popleft()
        why = self.bounds.reason(tau_E, 0.0 if self.use_sensor else self.sustained.update(t, obs.r1, obs.r2))
        if why:
            self.implausible = why
            return Drop("implausible", f"stamp {t:.6f} s: {why}")
        J1, J2 = self._J1, self._J2
        q1, q2 = J1 * a1, J2 * a2
        r1, r2 = J1 * vel.v1, J2 * vel.v2
        return frozen_instance(JointEstimate, {
            "stamp_ns": s.stamp_ns, "q": q1 + q2, "q1": q1, "q2": q2, "q_A2e": q_A2e, "q_dot": r1 + r2,
            "q1_dot": r1, "q2_dot": r2, "q_A2_dot": vel.v2, "tau_E": tau_E, "tau_1": u1 / J1,
            "tau_2": (u2 + tau_A2k) / J2, "tau_A2k": tau_A2k})

    def take_peak(self) -> float:
        """The largest |q_A2e| since the last call, rad (restarted from the last sample's)."""
        peak = self.peak_q_A2e
        self.peak_q_A2e = abs(self.last_q_A2e)
        return peak
