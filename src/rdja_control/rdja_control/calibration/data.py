"""What the fit reads: the drives' samples and the known output load, aligned to the SYNC intervals.

From a bag (:func:`read_calibration_bag`) with

* ``<ns>/rdja/actuator_states`` (required): positions q_A (rad), velocities and efforts tau_A = N tau_m (N m,
  the torque each drive reports in 0x6077, which a cyclic-synchronous-torque drive held over the interval
  before the sample: the effort of sample k acted over (t_(k-1), t_k]);
* ``<ns>/rdja/actuator_commands`` (required): the commands the experiment sent (checked against the efforts:
  a bag whose drives did not follow commands, e.g. held after a fault, is refused);
* the known output load, a ``geometry_msgs/WrenchStamped`` topic (default ``<ns>/rdja/sim/external_wrench``:
  the simulation's applied torque; on a bench a calibrated load's or a reference torque sensor's), torque.z
  N m: each acts over the SYNC interval starting at its stamp (the simulated plant's schedule); optional
  (without it the fit needs a reference, :mod:`rdja_control.calibration.fit`).

Ground truth (``sim/ground_truth``) is never read: a bench has none. The samples are taken in stamp order,
duplicates dropped; the period is the median stamp interval. ROS-free (the bag through rosbags).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from rdja_control.validation.bagdata import read_series
from rdja_msgs_py.bags.reading import BagError, open_bag
from rdja_msgs_py.names import RDJA, RDJA_ACTUATORS
from rdja_msgs_py.typestore import jazzy_typestore

__all__ = ["CalibrationData", "DataError", "read_calibration_bag"]

Vec = npt.NDArray[np.float64]


class DataError(ValueError):
    """A bag (or arrays) the fit cannot use; the message says what is missing or wrong."""


@dataclass(frozen=True)
class CalibrationData:
    """Samples at t_k (s): q_A (n, 2) rad, effort (n, 2) N m acting over (t_(k-1), t_k], load (n,) N m acting
    over (t_k, t_(k+1)] (zero without one), the period (s) and where they came from."""

    t: Vec
    q_A: Vec
    effort: Vec
    load: Vec
    period: float
    source: str
    load_source: str = ""          # the load's topic, "" without one
    commands: int = 0              # actuator_commands messages in the bag
    followed: npt.NDArray[np.bool_] | None = None   # (n,) whether sample k's efforts are the commands (None: all)

    def __post_init__(self) -> None:
        n = len(self.t)
        if self.q_A.shape != (n, 2) or self.effort.shape != (n, 2) or self.load.shape != (n,):
            raise DataError(f"{self.source}: t, q_A, effort and load must have matching lengths, got {n}, "
                            f"{self.q_A.shape}, {self.effort.shape}, {self.load.shape}")
        for name in ("t", "q_A", "effort", "load"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise DataError(f"{self.source}: {name} holds a NaN or infinite value")
        if n < 100:
            raise DataError(f"{self.source}: {n} samples; a calibration needs a few seconds of them")
        if not (math.isfinite(self.period) and self.period > 0.0):
            raise DataError(f"{self.source}: no sample period from the stamps (median interval {self.period})")

    @property
    def has_load(self) -> bool:
        return bool(self.load_source) and bool(np.any(self.load != 0.0))

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])


def read_calibration_bag(path: str | Path, namespace: str = "/", load_topic: str | None = None) -> CalibrationData:
    """The calibration data of a bag (see the module); DataError naming the topic that is missing."""
    source = str(path)
    base = "/" + namespace.strip("/") if namespace.strip("/") else ""
    states, commands = f"{base}/{RDJA.actuator_states}", f"{base}/{RDJA.actuator_commands}"
    load = load_topic if load_topic is not None else f"{base}/{RDJA.sim_external_wrench}"
    try:
        with open_bag(path) as reader:
            topics = {c.topic: c.msgtype for c in reader.connections}
        for name, why in ((states, "the drives' positions and efforts, the torques they applied"),
                          (commands, "the commands the experiment sent, which the drives must have followed")):
            if name not in topics:
                raise DataError(f"{source}: no {name} ({why}); the bag has {', '.join(sorted(topics)) or 'no topics'}"
                                "; record one with rdja-calibrate run")
        if load_topic is not None and load not in topics:
            raise DataError(f"{source}: no {load} (the known output load --load-topic names); the bag has "
                            f"{', '.join(sorted(topics))}")
        series = read_series(path, jazzy_typestore(), joints={states: RDJA_ACTUATORS, commands: RDJA_ACTUATORS},
                             wrenches=(load,) if load in topics else ())
    except BagError as exc:
        raise DataError(str(exc)) from None
    js = series.joints.get(states)
    if js is None or js.position is None or js.effort is None:
        raise DataError(f"{source}: {states} has no messages with positions and efforts")
    cmd = series.joints.get(commands)
    t, keep = np.unique(js.t, return_index=True)          # stamp order, one sample per stamp
    q_A, effort = js.position[keep], js.effort[keep]
    if cmd is None or cmd.effort is None or len(cmd.t) == 0:
        raise DataError(f"{source}: {commands} has no messages with efforts: the experiment sent no commands")
    if len(t) < 100:
        raise DataError(f"{source}: {states} has {len(t)} samples; a calibration needs a few seconds of them")
    period = float(np.median(np.diff(t)))
    tau_E = np.zeros(len(t))
    load_source = ""
    ws = series.wrenches.get(load)
    if ws is not None and len(ws.t) > 0:
        load_source = load
        tau_E = _load_over_intervals(t, ws.t, ws.torque[:, 2], period)
    followed = followed_commands(t, effort, cmd.t, cmd.effort, period)
    share = float(followed.mean())
    if share < MIN_FOLLOWED:
        raise DataError(f"{source}: the drives' efforts are the commands in {100.0 * share:.1f} % of the samples (at "
                        f"least {100.0 * MIN_FOLLOWED:.0f} % needed): the drives did not follow {commands} (a stop "
                        "held them, or a composed driver took its own controller's commands)")
    return CalibrationData(t=t - t[0], q_A=q_A, effort=effort, load=tau_E, period=period, source=source,
                           load_source=load_source, commands=len(cmd.t), followed=followed)


#: Least share of the samples whose efforts must be the commands (the drives followed the experiment).
MIN_FOLLOWED = 0.5
#: SYNC periods from a sample to the effort that reports the command answering it: the command answering
#: sample k acts from SYNC k+1 to k+2 and is reported with sample k+2 (held over its interval).
COMMAND_LAG = 2


def followed_commands(t: Vec, effort: Vec, t_cmd: Vec, commands: Vec, period: float) -> npt.NDArray[np.bool_]:
    """(n,) whether each sample's efforts are the commands that answered the sample COMMAND_LAG periods before
    (within one step of the drives' torque unit, the smallest change of the efforts): where they are not, the
    drives did something else (a stop's position hold, whose torque changes within a period)."""
    unit = []
    for i in range(2):
        d = np.abs(np.diff(effort[:, i]))
        d = d[d > 1e-12]
        unit.append(float(d.min()) if len(d) else 0.0)
    idx = np.searchsorted(t_cmd, t - COMMAND_LAG * period - 0.25 * period)
    ok = idx < len(t_cmd)
    idx = np.clip(idx, 0, len(t_cmd) - 1)
    timely = ok & (np.abs(t_cmd[idx] - (t - COMMAND_LAG * period)) <= 0.25 * period)
    same = np.all(np.abs(effort - commands[idx]) <= 0.6 * np.asarray(unit) + 1e-9, axis=1)
    return np.asarray(timely & same)


def _load_over_intervals(t: Vec, stamps: Vec, torques: Vec, period: float) -> Vec:
    """The load over each interval (t_k, t_(k+1)] (s): the newest wrench stamped at or before t_k + half a
    period (a wrench acts from the first SYNC period starting at or after its stamp; the newest one holds)."""
    order = np.argsort(stamps, kind="stable")
    stamps, torques = stamps[order], torques[order]
    idx = np.searchsorted(stamps, t + 0.5 * period, side="right") - 1
    return np.asarray(np.where(idx >= 0, torques[np.clip(idx, 0, None)], 0.0), dtype=float)
