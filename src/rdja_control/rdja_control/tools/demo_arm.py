"""The 1m2b arm part of the demo: an equilibrium move and a live stiffness change on the simulated arm.

1. Analysis: ``rdja-arm``'s comparison of the 1m2b and 4m arms (|FSmin|, condition numbers, the paper
   check) and its figures under ``<out>/analysis``.
2. The graph: ``can_motor_driver`` with three simulated CiA 402 drives in cyclic synchronous position and
   the arm's plant, ``spring_deflection_estimator`` (``mechanism:=arm``), ``arm_1m2b_controller`` at the
   first co-contraction force. By default in lockstep: the plant advances one SYNC per set-point, so
   the drives' RPDO deadlines run on the simulated clock and a loaded host only slows the demo down;
   every wait and force ramp here goes by the samples' stamps.
3. The equilibrium: ``arm/equilibrium`` gets the target; the end effector (forward kinematics of the
   joint encoders on ``arm/joint_states``) is followed until it rests, and its error is reported in mm.
4. The stiffness at each co-contraction: smooth ±F pushes along x and y on ``arm/sim/external_wrench``;
   the columns of the compliance are the deflections (x(+F) - x(-F)) / 2F, the measured Cartesian stiffness
   its inverse, set against the model's K = J⁻ᵀ Kj J⁻¹ ([1m2b] eq. 22-28) at the target with the
   controller's motor angles. Between the two levels ``co_contraction`` changes through
   ``/arm_1m2b_controller/set_parameters``, and the rest position before and after shows that the
   equilibrium stays where it was ([1m2b] section V).

A drive fault stop (the drives' RPDO deadline on a loaded host) is cleared through
``/can_motor_driver/recover`` and reported.
"""

from __future__ import annotations

import bisect
import math
import shutil
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import numpy.typing as npt
from geometry_msgs.msg import PointStamped, WrenchStamped
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from rdja_control.arm.analysis import equilibrium_stiffness, paper_checks, sweep_theta2
from rdja_control.tools.demo_graph import DemoError, DemoNode
from rdja_control.tools.stack import Stack, StackError
from rdja_description.arm.kinematics import forward_kinematics, inverse_kinematics
from rdja_description.arm.stiffness import condition_number
from rdja_description.params import ArmParams, load_arm
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import MessageError, point_stamped, read_joint_state, wrench_stamped
from rdja_msgs_py.drive_status import FAULT, NO_FAULT, safety_status_name
from rdja_msgs_py.names import ARM, ARM_JOINTS, BASE_FRAME

__all__ = ["ArmDemoOptions", "StiffnessMeasurement", "run_arm_demo"]

Vec = npt.NDArray[np.float64]

CONTROLLER = "arm_1m2b_controller"
DRIVER = "can_motor_driver"


@dataclass(frozen=True)
class ArmDemoOptions:
    """What the arm demo does (defaults: the lead's example, 10 N -> 60 N at (1.2, 0.6) m)."""

    out: Path
    domain_id: int
    parameter_set: str = "salvucci2013"
    target: tuple[float, float] = (1.2, 0.6)     # m, end-effector equilibrium
    co_contraction: tuple[float, float] = (10.0, 60.0)   # N, before and after the live change
    push: float = 0.5          # N, the test force of the stiffness measurement
    ramp: float = 1.5          # s, smoothstep of each force change (the arm is lightly damped)
    hold: float = 1.5          # s, each force held; the last `average` s of it are averaged
    average: float = 1.0       # s
    settle_motion: float = 5e-5    # m: at rest when the end effector moves less than this over 1 s
    lockstep: bool = True
    analysis: bool = True
    echo: bool = False
    tolerance: float = 0.1     # relative error of the stiffness that passes
    position_tolerance: float = 1e-3   # m, arrival and equilibrium shift that pass


@dataclass(frozen=True)
class StiffnessMeasurement:
    """Cartesian stiffness at one co-contraction: measured from ±F pushes, and the model's (N/m)."""

    co_contraction: float
    force: float
    deflections: Vec      # (2, 2): column j = (x(+F e_j) - x(-F e_j)) / 2, m
    measured: Vec         # (2, 2) N/m
    model: Vec            # (2, 2) N/m

    @property
    def error(self) -> float:
        """||K_measured - K_model|| / ||K_model|| (Frobenius)."""
        return float(np.linalg.norm(self.measured - self.model) / np.linalg.norm(self.model))

    def to_dict(self) -> dict[str, Any]:
        return {"co_contraction": self.co_contraction, "force": self.force,
                "deflections": self.deflections.tolist(), "measured": self.measured.tolist(),
                "model": self.model.tolist(), "relative_error": self.error,
                "condition_number_measured": condition_number(0.5 * (self.measured + self.measured.T)),
                "condition_number_model": condition_number(self.model),
                "units": {"deflections": "m", "measured": "N/m", "model": "N/m", "force": "N", "co_contraction": "N"}}


class _EndEffector:
    """End-effector positions from ``arm/joint_states`` (forward kinematics of the joint encoders), by the
    samples' stamps: the joint's own time (simulated in lockstep)."""

    def __init__(self, demo: DemoNode, p: ArmParams) -> None:
        self.p = p
        self.lock = threading.Lock()
        self.t: list[float] = []
        self.xy: list[Vec] = []
        self.sub = demo.node.create_subscription(JointState, ARM.joint_states, self._on, qos.CONTROL)

    def _on(self, msg: JointState) -> None:
        try:
            s = read_joint_state(msg, ARM_JOINTS, require=("position",))
        except MessageError:
            return
        assert s.position is not None
        xy = forward_kinematics(self.p, s.position)
        with self.lock:
            if self.t and s.stamp <= self.t[-1]:
                return
            self.t.append(s.stamp)
            self.xy.append(xy)

    def count(self) -> int:
        with self.lock:
            return len(self.t)

    def now(self) -> float:
        """The newest sample's stamp, s (NaN before the first)."""
        with self.lock:
            return self.t[-1] if self.t else math.nan

    def window(self, seconds: float) -> Vec:
        """Positions of the last ``seconds`` of samples, shape (n, 2)."""
        with self.lock:
            if not self.t:
                return np.empty((0, 2))
            i = bisect.bisect_left(self.t, self.t[-1] - seconds)
            return np.array(self.xy[i:])

    def history(self) -> tuple[Vec, Vec]:
        with self.lock:
            return np.array(self.t), np.array(self.xy)


def _say(stream: TextIO, text: str = "") -> None:
    print(text, file=stream, flush=True)


def _smoothstep(u: float) -> float:
    u = min(1.0, max(0.0, u))
    return u * u * (3.0 - 2.0 * u)


class _Arm:
    """The running arm graph as the demo drives it."""

    def __init__(self, demo: DemoNode, stack: Stack, p: ArmParams, opts: ArmDemoOptions, stream: TextIO) -> None:
        self.demo, self.stack, self.p, self.opts, self.stream = demo, stack, p, opts, stream
        self.ee = _EndEffector(demo, p)
        self.force = np.zeros(2)
        self.events: list[tuple[float, str]] = []
        self.recoveries: list[str] = []
        node = demo.node
        self.eq_pub = node.create_publisher(PointStamped, ARM.equilibrium, qos.COMMAND_INPUT)
        self.f_pub = node.create_publisher(WrenchStamped, ARM.sim_external_wrench, qos.COMMAND_INPUT)
        self.recover_client = node.create_client(Trigger, f"/{DRIVER}/recover")

    def mark(self, what: str) -> None:
        self.events.append((self.ee.now(), what))

    def check(self) -> None:
        """DemoError if a node died; a latched drive fault stop is recovered (and reported)."""
        died = self.stack.dead()
        if died is not None:
            raise DemoError(str(died))
        safety = self.demo.diagnostics(safety_status_name(DRIVER))
        if safety is not None and safety.get(FAULT, NO_FAULT) != NO_FAULT:
            self.recover(safety[FAULT])

    def recover(self, fault: str) -> None:
        if not self.recover_client.wait_for_service(timeout_sec=10.0):
            raise DemoError(f"the drives report a fault stop ({fault}) and /{DRIVER}/recover is not there")
        future = self.recover_client.call_async(Trigger.Request())
        deadline = time.monotonic() + 20.0
        while not future.done():
            if time.monotonic() > deadline:
                raise DemoError(f"/{DRIVER}/recover did not answer within 20 s (fault stop: {fault})")
            time.sleep(0.01)
        result = future.result()
        if not result.success:
            raise DemoError(f"the drives report a fault stop ({fault}) and recovering failed: {result.message}")
        self.recoveries.append(fault)
        self.demo.forget_diagnostics(safety_status_name(DRIVER))
        _say(self.stream, f"drives   fault stop ({fault}): recovered through /{DRIVER}/recover")
        self.mark("drives recovered")

    def sleep(self, seconds: float) -> None:
        """Wait ``seconds`` of the joint's time (its samples' stamps)."""
        start = self.ee.now()
        wall = time.monotonic() + 60.0 + 50.0 * seconds
        while not self.ee.now() >= start + seconds:
            self.check()
            if time.monotonic() > wall:
                raise DemoError(f"the arm's samples did not advance {seconds:g} s in {60.0 + 50.0 * seconds:g} s")
            time.sleep(0.02)

    def settle(self, window: float, timeout: float, motion: float = 5e-5) -> Vec:
        """Wait until the end effector moved less than ``motion`` m over ``window`` s (or ``timeout`` s
        passed, both of the joint's time); the mean position of that window."""
        deadline = self.ee.now() + timeout
        while True:
            self.sleep(0.25)
            w = self.ee.window(window)
            if (len(w) > 10 and float(np.ptp(w, axis=0).max()) < motion) or self.ee.now() > deadline:
                return w.mean(axis=0) if len(w) else np.full(2, math.nan)

    def apply_force(self, target: Vec) -> None:
        """Move the external force smoothly to ``target`` (N) over the ramp time (of the joint's time)."""
        start = self.force.copy()
        t0 = self.ee.now()
        wall = time.monotonic() + 60.0 + 50.0 * self.opts.ramp
        while True:
            s = _smoothstep((self.ee.now() - t0) / self.opts.ramp)
            f = start + s * (target - start)
            self.f_pub.publish(wrench_stamped(self.demo.node.get_clock().now().to_msg(), BASE_FRAME,
                                              force=(float(f[0]), float(f[1]), 0.0)))
            if s >= 1.0:
                break
            self.check()
            if time.monotonic() > wall:
                raise DemoError("the arm's samples stopped advancing during a force ramp")
            time.sleep(0.005)
        self.force = target.copy()

    def held_position(self) -> Vec:
        """The mean end-effector position over the last ``average`` s of a ``hold`` s wait."""
        self.sleep(self.opts.hold)
        return self.ee.window(self.opts.average).mean(axis=0)

    def measure_stiffness(self, theta: Vec, f_cc: float) -> StiffnessMeasurement:
        F = self.opts.push
        columns = []
        for axis in (0, 1):
            e = np.zeros(2)
            e[axis] = F
            self.mark(f"+{F:g} N along {'xy'[axis]}")
            self.apply_force(e)
            plus = self.held_position()
            self.mark(f"-{F:g} N along {'xy'[axis]}")
            self.apply_force(-e)
            minus = self.held_position()
            columns.append((plus - minus) / 2.0)
        self.apply_force(np.zeros(2))
        D = np.column_stack(columns)     # deflection per F along x, y
        measured = F * np.linalg.inv(D)
        model = equilibrium_stiffness(self.p, theta, "1m2b", f_cc)
        return StiffnessMeasurement(co_contraction=f_cc, force=F, deflections=D, measured=measured, model=model)


def _stiffness_text(m: StiffnessMeasurement) -> str:
    K, Km = m.measured, m.model
    return (f"stiffness at co_contraction {m.co_contraction:g} N (pushes of +-{m.force:g} N): measured "
            f"[[{K[0, 0]:.4g}, {K[0, 1]:.4g}], [{K[1, 0]:.4g}, {K[1, 1]:.4g}]] N/m, model (eq. 28) "
            f"[[{Km[0, 0]:.4g}, {Km[0, 1]:.4g}], [{Km[1, 0]:.4g}, {Km[1, 1]:.4g}]] N/m: error {m.error * 100:.1f} %")


def run_arm_demo(opts: ArmDemoOptions, stream: TextIO = sys.stdout) -> dict[str, Any]:
    """Run the arm demo (module docstring); returns the report written to ``<out>/report.json``."""
    p = load_arm(opts.parameter_set)
    f0, f1 = opts.co_contraction
    for f in (f0, f1):
        if not p.f_cc_min <= f <= p.f_cc_max:
            raise DemoError(f"co-contraction {f:g} N is outside [{p.f_cc_min:g}, {p.f_cc_max:g}] N of {p.name}")
    target = np.array(opts.target, dtype=float)
    theta = inverse_kinematics(p, target)
    out = opts.out
    out.mkdir(parents=True, exist_ok=True)
    analysis_plots: list[str] = []
    checks = paper_checks(p)
    if opts.analysis:
        from rdja_control.tools.arm_plots import write_all

        folder = out / "analysis"
        if folder.exists():
            shutil.rmtree(folder)
        analysis_plots = [str(x) for x in write_all(p, sweep_theta2(p), folder)]
    passed_checks = sum(c.passed for c in checks)
    _say(stream, f"analysis {p.name}: {passed_checks} of {len(checks)} paper checks pass (rdja-arm)"
                 + (f"; figures in {out / 'analysis'}" if analysis_plots else ""))
    K0, K1 = (equilibrium_stiffness(p, theta, "1m2b", f) for f in (f0, f1))
    _say(stream, f"target   end effector at ({target[0]:g}, {target[1]:g}) m: theta = ({math.degrees(theta[0]):.2f}, "
                 f"{math.degrees(theta[1]):.2f}) deg; model stiffness (eq. 28) {np.trace(K0):.4g} N/m (trace) at "
                 f"{f0:g} N, {np.trace(K1):.4g} N/m at {f1:g} N")

    # In lockstep each set-point advances the plant by one SYNC: set-points at the SYNC rate keep the
    # controller's rate limit (max_motor_speed per set-point interval) in the joint's time.
    controller_rate = {"rate": 1000.0} if opts.lockstep else {}
    logs = out / "logs"
    if logs.exists():
        shutil.rmtree(logs)
    stack = Stack("arm", sim=True, domain_id=opts.domain_id, log_dir=logs,
                  params={DRIVER: {"lockstep": opts.lockstep},
                          CONTROLLER: {"parameter_set": p.name, "co_contraction": float(f0), **controller_rate}},
                  echo=stream if opts.echo else None)
    mode = "lockstep (simulated time)" if opts.lockstep else "wall-clock time"
    _say(stream, f"graph    can_motor_driver (3 simulated drives, CSP, {mode}), spring_deflection_estimator "
                 f"(arm), arm_1m2b_controller (co_contraction {f0:g} N){' composed' if stack.composed else ''} on "
                 f"ROS_DOMAIN_ID {opts.domain_id}; logs in "
                 f"{logs}")
    try:
        stack.start()
    except StackError as exc:
        raise DemoError(str(exc)) from None
    demo: DemoNode | None = None
    wall0 = time.monotonic()
    try:
        demo = DemoNode(opts.domain_id)
        arm = _Arm(demo, stack, p, opts, stream)
        demo.wait_for(lambda: arm.ee.count() >= 200, 90.0, "the arm (200 samples on /arm/joint_states)", stack)
        demo.wait_for(lambda: arm.eq_pub.get_subscription_count() > 0 and arm.f_pub.get_subscription_count() > 0,
                      30.0, "the controller and the plant listening for set-points", stack)
        arm.sleep(1.0)
        start = arm.ee.window(0.5).mean(axis=0)
        _say(stream, f"start    end effector at ({start[0]:.4f}, {start[1]:.4f}) m")

        # equilibrium move
        arm.mark("equilibrium published")
        t_move = arm.ee.now()
        arm.eq_pub.publish(point_stamped(demo.node.get_clock().now().to_msg(), BASE_FRAME,
                                         (float(target[0]), float(target[1]), 0.0)))
        arrival = _arrival(arm, target, opts.position_tolerance, 60.0)
        rest0 = arm.settle(1.0, 15.0, opts.settle_motion)
        err0 = float(np.linalg.norm(rest0 - target))
        _say(stream, f"move     within {opts.position_tolerance * 1e3:g} mm of the target after "
                     + (f"{arrival - t_move:.1f} s" if arrival is not None else "-- (not reached)")
                     + f"; at rest ({rest0[0]:.5f}, {rest0[1]:.5f}) m, error {err0 * 1e3:.3f} mm")

        s0 = arm.measure_stiffness(theta, f0)
        _say(stream, f"measure  {_stiffness_text(s0)}")
        before = arm.settle(1.0, 15.0, opts.settle_motion)

        # live stiffness change
        arm.mark(f"co_contraction := {f1:g} N")
        result = demo.set_parameters(CONTROLLER, {"co_contraction": float(f1)})[0]
        if not result.successful:
            raise DemoError(f"{CONTROLLER} refused co_contraction = {f1:g}: {result.reason}")
        _say(stream, f"param    /{CONTROLLER} co_contraction := {f1:g} N (set through the parameter service)")
        arm.sleep(1.0)
        after = arm.settle(1.0, 15.0, opts.settle_motion)
        shift = float(np.linalg.norm(after - before))
        _say(stream, f"rest     before ({before[0]:.5f}, {before[1]:.5f}) m, after ({after[0]:.5f}, {after[1]:.5f}) m: "
                     f"the equilibrium moved {shift * 1e3:.3f} mm")
        s1 = arm.measure_stiffness(theta, f1)
        _say(stream, f"measure  {_stiffness_text(s1)}")
        ratio_measured = float(np.trace(s1.measured) / np.trace(s0.measured))
        ratio_model = float(np.trace(s1.model) / np.trace(s0.model))
        _say(stream, f"         stiffening {f0:g} -> {f1:g} N: trace x{ratio_measured:.3f} measured, "
                     f"x{ratio_model:.3f} model")
        t_hist, xy_hist = arm.ee.history()
        t_origin = float(t_hist[0]) if len(t_hist) else 0.0
        joint_time = float(t_hist[-1]) - t_origin if len(t_hist) else 0.0
        wall = time.monotonic() - wall0
        _say(stream, f"time     {joint_time:.1f} s of the arm's time in {wall:.1f} s "
                     f"({joint_time / wall:.2f}x real time)")
        events = [(t - t_origin, what) for t, what in arm.events]
        recoveries = list(arm.recoveries)
    finally:
        if demo is not None:
            demo.close()
        stack.stop()

    plot = _plot(out / "arm_demo.png", t_hist - t_origin, xy_hist, target, events, (s0, s1))
    ok_arrival = arrival is not None and err0 <= opts.position_tolerance
    ok_shift = shift <= opts.position_tolerance
    ok_stiffness = s0.error <= opts.tolerance and s1.error <= opts.tolerance
    passed = ok_arrival and ok_shift and ok_stiffness
    why = [w for w, ok in (("the end effector did not reach the target", ok_arrival),
                           ("the equilibrium moved with the co-contraction", ok_shift),
                           (f"stiffness beyond {opts.tolerance * 100:g} % of the model", ok_stiffness)) if not ok]
    _say(stream, f"result   {'PASSED' if passed else 'FAILED'}: " + ("; ".join(why) if why else
             f"target reached within {opts.position_tolerance * 1e3:g} mm, equilibrium kept, stiffness within "
             f"{opts.tolerance * 100:g} % of eq. 28 at both co-contractions"))
    return {
        "mechanism": "arm",
        "passed": passed,
        "checks": {"arrival": ok_arrival, "equilibrium_kept": ok_shift, "stiffness": ok_stiffness},
        "target": target.tolist(),
        "theta_target_deg": np.degrees(theta).tolist(),
        "start": start.tolist(),
        "arrival_s": None if arrival is None else arrival - t_move,
        "rest": rest0.tolist(),
        "position_error_m": err0,
        "equilibrium_shift_m": shift,
        "rest_before_change": before.tolist(),
        "rest_after_change": after.tolist(),
        "stiffness": [s0.to_dict(), s1.to_dict()],
        "stiffening_trace_ratio": {"measured": ratio_measured, "model": ratio_model},
        "drive_recoveries": recoveries,
        "joint_time_s": joint_time,
        "real_time_factor": joint_time / wall if wall > 0.0 else None,
        "simulation": "lockstep" if opts.lockstep else "wall-clock",
        "paper_checks": {"passed": passed_checks, "total": len(checks)},
        "tolerances": {"position_m": opts.position_tolerance, "stiffness_relative": opts.tolerance},
        "domain_id": opts.domain_id,
        "logs": str(logs),
        "plots": [str(plot)],
        "analysis_plots": analysis_plots,
    }


def _arrival(arm: _Arm, target: Vec, tolerance: float, timeout: float) -> float | None:
    """The time (the joint's) from which the end effector stayed within ``tolerance`` of ``target`` for 1 s;
    None if it did not within ``timeout`` s."""
    deadline = arm.ee.now() + timeout
    inside_since: float | None = None
    while arm.ee.now() < deadline:
        arm.sleep(0.05)
        w = arm.ee.window(0.05)
        if not len(w):
            continue
        inside = float(np.linalg.norm(w[-1] - target)) <= tolerance
        now = arm.ee.now()
        if inside and inside_since is None:
            inside_since = now
        elif not inside:
            inside_since = None
        if inside_since is not None and now - inside_since >= 1.0:
            return inside_since
    return None


def _plot(path: Path, t: Vec, xy: Vec, target: Vec, events: list[tuple[float, str]],
          stiffness: tuple[StiffnessMeasurement, StiffnessMeasurement]) -> Path:
    """The end effector over time, with the events, and the measured and model stiffness ellipses."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11.0, 5.5), layout="constrained")
    ax_t, ax_k = fig.subplots(1, 2, width_ratios=(1.6, 1.0))
    if len(t):
        ax_t.plot(t, (xy[:, 0] - target[0]) * 1e3, lw=0.8, label="x - x_target")
        ax_t.plot(t, (xy[:, 1] - target[1]) * 1e3, lw=0.8, label="y - y_target")
    for te, what in events:
        ax_t.axvline(te, color="0.6", lw=0.6, ls=":")
        ax_t.annotate(what, (te, 1.0), xycoords=("data", "axes fraction"), rotation=90, fontsize=6,
                      va="top", ha="right")
    ax_t.set_xlabel("t, s")
    ax_t.set_ylabel("end effector - target, mm")
    ax_t.set_ylim(-60.0, 60.0)
    ax_t.grid(True, alpha=0.3)
    ax_t.legend(fontsize=8, loc="lower right")
    ang = np.linspace(0.0, 2.0 * math.pi, 200)
    circle = np.vstack([np.cos(ang), np.sin(ang)])
    for s, color in zip(stiffness, ("tab:blue", "tab:red"), strict=True):
        for K, style, label in ((s.model, "--", "model"), (0.5 * (s.measured + s.measured.T), "-", "measured")):
            e = K @ circle   # force for a unit displacement in each direction, N/m
            ax_k.plot(e[0], e[1], style, color=color, label=f"{label}, {s.co_contraction:g} N")
    ax_k.set_aspect("equal")
    ax_k.set_xlabel("K d (x), N/m")
    ax_k.set_ylabel("K d (y), N/m")
    ax_k.set_title("Cartesian stiffness for unit displacements d (eq. 28)", fontsize=9)
    ax_k.grid(True, alpha=0.3)
    ax_k.legend(fontsize=8)
    FigureCanvasAgg(fig)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path
