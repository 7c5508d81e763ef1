"""The simulated arm through its node graph as the measurement's rig (:class:`~rdja_control.arm.measure.rig.Rig`).

The graph runs in lockstep (the simulated time the measurement reads is the samples' stamps) and uncapped:
the plant advances as fast as the graph answers. The rig is a node of the measuring process
(:class:`~rdja_control.tools.demo_graph.DemoNode`, its own domain participant):

* **positions**: the end effector from the plant's true joint angles on ``<arm>/sim/ground_truth`` (forward
  kinematics): the measuring instrument. The joint encoders' 2^-19 rev (12 µrad, 12-24 µm at the tip) would
  blur the stiff direction's deflection near the singular poses, tens of micrometres;
* **forces**: a profile is given to the arm as wrenches stamped ``STEP`` s apart, up to ``LEAD`` s ahead of its
  time, on ``<arm>/sim/external_wrench`` (the simulated plant acts on each from its stamp) and, with a load, the
  same on ``<arm>/equilibrium_load`` (the controller holds the equilibrium against it from the same stamp). If this
  process falls behind, the arm holds the last force given on both; a new profile takes over from the first
  stamp not yet sent (:meth:`GraphRig.free_from`);
* **equilibrium**: ``<arm>/equilibrium`` stamped 0 (now on the controller's clock); the co-contraction and the
  set-points' rate limit (``max_motor_speed``) through the controller's parameter service; a stop of the drives
  is cleared through ``/can_motor_driver/recover``.
"""

from __future__ import annotations

import bisect
import math
import threading
import time
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from geometry_msgs.msg import PointStamped, WrenchStamped
from sensor_msgs.msg import JointState

from rdja_control.arm.measure.profiles import Constant, Profile
from rdja_control.arm.measure.rig import ArmError
from rdja_control.tools.demo_graph import DemoError, DemoNode
from rdja_control.tools.stack import Stack
from rdja_description.arm.kinematics import forward_kinematics
from rdja_description.params import ArmParams
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import MessageError, point_stamped, read_joint_values, stamp_from_ns, wrench_stamped
from rdja_msgs_py.names import ARM_JOINTS, BASE_FRAME, Topics

__all__ = ["GraphRig"]

Vec = npt.NDArray[np.float64]

DRIVER = "can_motor_driver"


class GraphRig:
    """The arm of ``topics`` in the graph of ``stack``, seen from ``demo`` (see the module)."""

    #: Seconds of the arm's time the forces are given ahead of it.
    LEAD = 0.1
    #: Seconds between the stamped forces.
    STEP = 0.01
    #: Seconds of positions kept.
    WINDOW = 120.0

    def __init__(self, demo: DemoNode, stack: Stack, p: ArmParams, topics: Topics, controller: str,
                 actuators: Sequence[str]) -> None:
        self.demo, self.stack, self.p, self.topics, self.controller = demo, stack, p, topics, controller
        self._names = (*ARM_JOINTS, *actuators)             # the ground truth's: the joints, then the motors
        self._lock = threading.Lock()
        self._t: list[float] = []
        self._xy: list[tuple[float, float]] = []
        node = demo.node
        self._force = node.create_publisher(WrenchStamped, topics.sim_external_wrench, qos.SCHEDULED_INPUT)
        self._load = node.create_publisher(WrenchStamped, topics.equilibrium_load, qos.SCHEDULED_INPUT)
        self._target = node.create_publisher(PointStamped, topics.equilibrium, qos.COMMAND_INPUT)
        demo.hot_path.subscribe(JointState, topics.sim_ground_truth, self._on_truth, qos.CONTROL, raw=True)
        demo.hot_path.start()
        self.profile: Profile = Constant((0.0, 0.0))
        self.load = False
        self._loaded = False                  # a non-zero load was given last
        self._sent = -math.inf                # the last stamp given, s
        self.recoveries: list[str] = []

    # ------------------------------------------------------------------------------------------ the arm

    def _on_truth(self, data: bytes) -> None:
        try:
            s = read_joint_values(data, self._names, require=("position",))
        except MessageError:
            return
        assert s.position is not None
        x, y = forward_kinematics(self.p, s.position[:2]).tolist()
        with self._lock:
            if self._t and s.stamp <= self._t[-1]:
                return
            self._t.append(s.stamp)
            self._xy.append((x, y))
            if self._t[0] < s.stamp - 2.0 * self.WINDOW:          # (trimmed now and then, not per sample)
                k = bisect.bisect_left(self._t, s.stamp - self.WINDOW)
                del self._t[:k], self._xy[:k]

    def wait_ready(self, timeout: float = 120.0) -> None:
        """Until the arm's samples come and the controller and the plant listen for forces and equilibria."""
        self.demo.wait_for(lambda: self.count() >= 200, timeout, f"the arm ({self.topics.sim_ground_truth})",
                           self.stack)
        self.demo.wait_for(lambda: all(pub.get_subscription_count() > 0
                                       for pub in (self._force, self._load, self._target)),
                           30.0, "the controller and the plant listening for forces and equilibria", self.stack)

    def count(self) -> int:
        with self._lock:
            return len(self._t)

    def now(self) -> float:
        with self._lock:
            return self._t[-1] if self._t else math.nan

    def positions(self, since: float, until: float = math.inf) -> tuple[Vec, Vec]:
        with self._lock:
            i = bisect.bisect_right(self._t, since)
            j = bisect.bisect_right(self._t, until)
            t, xy = self._t[i:j], self._xy[i:j]
        return np.array(t), np.array(xy).reshape(-1, 2)

    # ------------------------------------------------------------------------------------------ forces

    def free_from(self) -> float:
        now = self.now()
        return max(self._sent, now) + self.STEP

    def profile_force(self) -> Vec:
        return np.asarray(self.profile.force(self.free_from()))

    def apply(self, profile: Profile, load: bool = False) -> None:
        if not load and self._loaded:            # the controller still holds a load: none from the same stamp
            stamp = self.free_from()
            self._load.publish(self._wrench(stamp, (0.0, 0.0)))
            self._loaded = False
        self.profile, self.load = profile, load

    def _wrench(self, stamp: float, force: tuple[float, float]) -> WrenchStamped:
        return wrench_stamped(stamp_from_ns(round(stamp * 1e9)), BASE_FRAME, force=(force[0], force[1], 0.0))

    def _give(self) -> None:
        """The profile's forces stamped up to LEAD s ahead of the arm's time."""
        now = self.now()
        if math.isnan(now):
            return
        sent = max(self._sent, now)
        while sent + self.STEP <= now + self.LEAD:
            sent += self.STEP
            f = self.profile.force(sent)
            force = (float(f[0]), float(f[1]))
            msg = self._wrench(sent, force)
            self._force.publish(msg)
            if self.load:
                self._load.publish(msg)
                self._loaded = force != (0.0, 0.0)
        self._sent = sent

    def advance(self, until: float) -> None:
        start, t0 = self.now(), time.monotonic()
        bound = 60.0 + 50.0 * max(0.0, until - start)
        while not self.now() >= until:
            self._give()
            died = self.stack.dead()
            if died is not None:
                raise ArmError(str(died))
            if time.monotonic() - t0 > bound:
                raise ArmError(f"the arm's time did not advance from {start:.3f} s to {until:.3f} s in {bound:g} s")
            time.sleep(0.002)
        self._give()

    # ------------------------------------------------------------------------------------------ settings

    def move_to(self, xy: tuple[float, float]) -> None:
        self._target.publish(point_stamped(stamp_from_ns(0), BASE_FRAME, (float(xy[0]), float(xy[1]), 0.0)))

    def set_co_contraction(self, f_cc: float) -> None:
        result = self.demo.set_parameters(self.controller, {"co_contraction": float(f_cc)})[0]
        if not result.successful:
            raise ValueError(f"{self.controller} refused co_contraction {f_cc:g} N: {result.reason}")

    def set_move_speed(self, speed: float) -> None:
        result = self.demo.set_parameters(self.controller, {"max_motor_speed": float(speed)})[0]
        if not result.successful:
            raise ValueError(f"{self.controller} refused max_motor_speed {speed:g} rad/s: {result.reason}")

    def recover(self) -> str:
        safety = self.demo.diagnostics(f"{DRIVER}: safety")
        fault = "none" if safety is None else safety.get("fault", "none")
        if fault == "none":
            return ""
        try:
            ok, message = self.demo.trigger(f"/{DRIVER}/recover")
        except DemoError as exc:
            raise ArmError(f"the drives report a stop ({fault}) and recovering failed: {exc}") from exc
        if not ok:
            raise ArmError(f"the drives report a stop ({fault}) and recovering failed: {message}")
        self.demo.forget_diagnostics(f"{DRIVER}: safety")
        self.recoveries.append(fault)
        return fault
