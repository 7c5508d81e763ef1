"""Test support: the calibration experiment on the simulated plant objects, ROS-free, written as a real bag.

:class:`DrivesOnPlant` is what the simulated drives do at each SYNC around the plant (a plant file's
:class:`~rdja_drivers.sim.rdja_plant.RdjaPlant`), with the driver's own conversions (the hardware file's
:class:`~rdja_drivers.hardware.DriveSpec`: the command to thousandths of the rated torque, counts to angles) and
the plant's encoder noise: at SYNC k the drives latch the command that answered sample k-1, sample the shafts
(floor of the noisy angle in counts), report the torque held over the last period (0x6077), and the plant
runs the period in 0.1 ms substeps under the torques the drives give (0x6072 and the power limit, eq. 46-47)
and the load scheduled for it. The master's velocity is the position difference over the period.

:func:`write_calibration_bag` runs an :class:`~rdja_control.calibration.experiment.ExcitationPlan` on it, one
command per sample as ``rdja_calibration`` answers in lockstep, and writes ``actuator_states``,
``actuator_commands`` and ``sim/external_wrench`` (each load stamped with the start of its period) into a
rosbag2 bag (MCAP) with the project's writer: what ``rdja-calibrate run`` records, in seconds instead of a
graph's minute.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
from builtin_interfaces.msg import Time
from rclpy.serialization import serialize_message

from rdja_control.calibration.experiment import ExcitationPlan
from rdja_description.rdja.limits import torque_power_clip
from rdja_description.rdja.plant_file import load_plant
from rdja_drivers.hardware import load_hardware
from rdja_drivers.sim.encoder_noise import EncoderNoise
from rdja_drivers.sim.plant import make_plant
from rdja_msgs_py.bags.writing import BagWriter
from rdja_msgs_py.conversions import joint_state, wrench_stamped
from rdja_msgs_py.names import OUTPUT_FRAME, RDJA, RDJA_ACTUATORS
from rdja_msgs_py.qos import COMMAND_INPUT, CONTROL
from rdja_msgs_py.typestore import MSG_TYPES

__all__ = ["DrivesOnPlant", "write_calibration_bag"]

T0_S = 1_800_000_000          # the bag's first stamp, s (any positive time)
_TWO_PI = 2.0 * math.pi


class DrivesOnPlant:
    """Two torque-mode drives on a plant file's RDJ-DA (see the module)."""

    SUBSTEPS = 10

    def __init__(self, plant: str, period: float = 1e-3) -> None:
        self.hw = load_hardware("nagai2011")
        self.plant_file = load_plant(plant)
        self.plant = make_plant(self.hw, self.plant_file)
        self.period = period
        self.drives = self.hw.drives
        ni = self.plant_file.nonideal
        self.noise = EncoderNoise(ni.encoder_noise, [d.counts_per_rev for d in self.drives], ni.seed)
        self.pending = [0, 0]            # 0x6071 received, latched at the next SYNC
        self.target = [0, 0]
        self.torque = [0.0, 0.0]         # the motor torques of the last substep (before the torque gains)
        self.last: list[float] | None = None
        self.load = 0.0                  # N m at the output over the coming period

    def command(self, tau_A: tuple[float, float]) -> None:
        """An RPDO1 with the actuator-side torques (N m), for the next SYNC."""
        self.pending = [d.to_permille(t) for d, t in zip(self.drives, tau_A, strict=True)]

    def sync(self) -> tuple[list[float], list[float], list[float]]:
        """SYNC: latch, sample, then run the period; the sample's (positions rad, velocities rad/s, efforts N m)."""
        self.target = list(self.pending)
        theta, _ = self.plant.shaft_state()
        counts = [math.floor(th / _TWO_PI * d.counts_per_rev) + d.zero_offset
                  for d, th in zip(self.drives, self.noise.read(theta), strict=True)]
        pos = [d.to_position(c) for d, c in zip(self.drives, counts, strict=True)]
        vel = [0.0, 0.0] if self.last is None else [(p - q) / self.period for p, q in zip(pos, self.last, strict=True)]
        self.last = pos
        eff = [d.direction * round(t / d.rated_torque * 1000.0) * d.torque_unit
               for d, t in zip(self.drives, self.torque, strict=True)]
        self.plant.set_external(np.zeros(3), np.array([0.0, 0.0, self.load]))
        h = self.period / self.SUBSTEPS
        for _ in range(self.SUBSTEPS):
            _, omega = self.plant.shaft_state()
            self.torque = [torque_power_clip(target * 1e-3 * d.rated_torque, w, d.max_torque_permille * 1e-3 *
                                             d.rated_torque, d.power_max)
                           for d, target, w in zip(self.drives, self.target, omega, strict=True)]
            self.plant.step(h, self.torque)
        return pos, vel, eff


def _stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def write_calibration_bag(path: Path, plan: ExcitationPlan, plant: str, *, commands: bool = True,
                          load: bool = True, period: float = 1e-3,
                          applied: Callable[[float, tuple[float, float]], tuple[float, float]] | None = None
                          ) -> DrivesOnPlant:
    """Run ``plan`` on ``plant`` and write the bag (module); ``commands``, ``load``: write those topics;
    ``applied``: what the drives get instead of the command recorded, (t, tau_Am) -> tau (drives that do not
    follow the commands). The drives (their plant's state)."""
    drives = DrivesOnPlant(plant, period)
    n = int(plan.duration / period) + 2
    step_ns = round(period * 1e9)
    with BagWriter(path) as bag:
        states = bag.add_topic(f"/{RDJA.actuator_states}", MSG_TYPES["JointState"], [CONTROL])
        cmds = bag.add_topic(f"/{RDJA.actuator_commands}", MSG_TYPES["JointState"], [CONTROL]) if commands else None
        wrench = bag.add_topic(f"/{RDJA.sim_external_wrench}", MSG_TYPES["WrenchStamped"],
                               [COMMAND_INPUT]) if load else None
        for k in range(n):
            t = k * period
            ns = T0_S * 1_000_000_000 + k * step_ns
            drives.load = plan.load(t) if load else 0.0      # acts over (t_k, t_k+1], stamped with t_k
            pos, vel, eff = drives.sync()
            stamp = _stamp(ns)
            bag.write(states, ns, serialize_message(joint_state(stamp, RDJA_ACTUATORS, pos, vel, eff)))
            if wrench is not None:
                bag.write(wrench, ns, serialize_message(wrench_stamped(stamp, OUTPUT_FRAME,
                                                                       torque=(0.0, 0.0, drives.load))))
            tau = plan.command(t, pos, vel)
            drives.command(tau if applied is None else applied(t, tau))
            if cmds is not None:
                bag.write(cmds, ns, serialize_message(joint_state(stamp, RDJA_ACTUATORS, effort=list(tau))))
    return drives
