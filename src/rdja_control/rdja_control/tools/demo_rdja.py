"""The RDJ-DA part of ``make demo``: the whole simulated graph, the eq. 43 sweep, a bag and its validation.

1. Design: ``rdja-design``'s analysis of the parameter set at the demo's Kd (inertias, natural frequencies,
   the eq. 43 requirements against eq. 44-47) and its figures under ``<out>/design``; the ideal closed
   loop's peaks over the frequencies the demo drives, to compare with what the simulation records.
2. The graph (:class:`rdja_control.tools.stack.Stack`): ``can_motor_driver`` with simulated CiA 402 drives
   and plant on python-can's virtual bus, ``spring_deflection_estimator``, ``impedance_controller``, as
   one process (composed) on the demo's ROS domain. By default the driver runs in lockstep (``lockstep:=true``:
   the plant advances one 1 ms SYNC per command, so every sample gets its command whatever the host's
   load, and the simulated time stamps every message); ``realtime`` runs it against the wall clock.
3. Kd (if asked) through ``/impedance_controller/set_parameters``, then the recording: the bag is written
   inside the graph's process (``rdja_bag_recorder``, :mod:`rdja_control.composed.recorder`), started by
   ``/rdja_bag_recorder/record`` with the controller's parameters in it; the sweep on
   ``rdja/sim/external_wrench`` (:class:`~rdja_control.tools.demo_graph.TorqueSweep`, stamped ahead and
   applied by the plant from its stamps, in lockstep and in wall clock);
   ``/rdja_bag_recorder/stop`` closes the bag, SIGINT stops the graph.
4. :func:`rdja_control.validation.report.validate_series` on the bag, read once with the plant's ground
   truth beside it (``validate_bag`` would read it again), its plots and a time-series plot.

``plant`` (``--plant FILE``): the simulated joint's own mechanism file (the driver's ``sim_plant``); the
estimator and the controller keep ``parameter_set``, and the report sets the plant against it
(:mod:`rdja_control.tools.demo_plant`) and says what the identified Kd, zeta, M are against the targets.
"""

from __future__ import annotations

import math
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from sensor_msgs.msg import JointState

from rdja_control.rdja.design import evaluate_design
from rdja_control.rdja.sweep import run_sweep
from rdja_control.tools.demo_graph import DemoError, DemoNode, TorqueSweep, stamp_ns, unclean_exits
from rdja_control.tools.demo_plant import plant_document, plant_text
from rdja_control.tools.demo_report import (
    design_text,
    excitation_check,
    rdja_document,
    read_sweep,
    validation_text,
    write_sweep_plot,
)
from rdja_control.tools.demo_sweep import MIN_DWELL, SweepPlan, plan_sweep
from rdja_control.tools.plant_option import PlantOptionError, plant_value
from rdja_control.tools.stack import Recording, Stack, StackError
from rdja_control.validation.report import ValidationError, ValidationOptions, validate_series
from rdja_description.params import load_rdja
from rdja_msgs_py.names import DIAGNOSTICS, RDJA

__all__ = ["BAG_TOPICS", "RdjaDemoOptions", "run_rdja_demo"]

#: What the demo records (relative to the root namespace), besides /diagnostics.
BAG_TOPICS = (RDJA.joint_states, RDJA.external_wrench, RDJA.sim_external_wrench, RDJA.sim_ground_truth,
              RDJA.actuator_states, RDJA.actuator_commands)
CONTROLLER = "impedance_controller"
ESTIMATOR = "spring_deflection_estimator"
#: The services of the graph's bag recorder (std_srvs/Trigger).
RECORD_SERVICE = "/rdja_bag_recorder/record"
STOP_SERVICE = "/rdja_bag_recorder/stop"
#: Controller input timeout in lockstep, s: a host stall is no lost sample there (the plant waits).
LOCKSTEP_INPUT_TIMEOUT = 2.0
#: The driver's lockstep_rate unless ``--rate`` says otherwise: 0, no cap; the run is as fast as the host
#: allows and loses nothing: the recorder takes every sample (on a hot path, with a history of 1000), and the
#: sweep's torques go out ahead of time (SWEEP_AHEAD), stamped with the period they act in.
LOCKSTEP_RATE = 0.0
#: How far ahead of the joint's present the sweep's torques are sent, s of the joint's time (the plant
#: applies each from its stamp, in lockstep and in wall clock; below the simulation's one-second
#: scheduling horizon). The demo's process may stall this long, on a busy host, without a torque coming
#: late (lockstep with 10 ms: 22 % came late at 0.35x and the identified zeta was 24 % off; wall clock with
#: each torque sent on its sample and acting on arrival: 8 % never reached the bag at a load average of 5).
SWEEP_AHEAD = 0.5
#: The sweep's torques go out this many periods at a time (25 ms of the joint's time; the plant's
#: scheduled input keeps 100).
SWEEP_BATCH = 25


@dataclass(frozen=True)
class RdjaDemoOptions:
    """What the RDJ-DA demo runs (see ``python -m rdja_control.tools.demo --help``)."""

    out: Path
    domain_id: int
    subset: str = "default"
    Kd: float | None = None
    parameter_set: str = "nagai2011"
    lockstep: bool = True
    design: bool = True
    echo: bool = False
    min_dwell: float = MIN_DWELL
    rate: float = LOCKSTEP_RATE
    plant: str | None = None          # the simulated plant's own mechanism file (None: the model)


def _say(stream: TextIO, text: str = "") -> None:
    print(text, file=stream, flush=True)


def _fresh(path: Path) -> Path:
    """``path`` emptied: a previous demo run's output there is replaced."""
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()
    return path


def run_rdja_demo(opts: RdjaDemoOptions, stream: TextIO = sys.stdout) -> dict[str, Any]:
    """Run the RDJ-DA demo (module docstring); returns the report written to ``<out>/report.json``."""
    params = load_rdja(opts.parameter_set)
    Kd = params.Kd_min if opts.Kd is None else float(opts.Kd)
    if not (math.isfinite(Kd) and params.Kd_min <= Kd <= params.Kd_max):
        raise DemoError(f"--kd {Kd:g} N m/rad is outside [Kd_min, Kd_max] = [{params.Kd_min:g}, {params.Kd_max:g}] "
                        f"of {params.name}")
    plan = plan_sweep(params, opts.subset, min_dwell=opts.min_dwell)
    sim_plant: dict[str, Any] = {}
    plant = None
    if opts.plant is not None:
        try:
            value, plant = plant_value(opts.plant)
        except PlantOptionError as exc:
            raise DemoError(str(exc)) from None
        sim_plant["sim_plant"] = value
    out = opts.out
    out.mkdir(parents=True, exist_ok=True)

    # 1. design
    design = evaluate_design(params, Kd=Kd)
    predicted = run_sweep(design.model, design.gains, plan.w, plan.a)
    design_plots: list[str] = []
    if opts.design:
        from rdja_control.rdja.design import design_params
        from rdja_control.tools.design_plots import write_figures

        bare = evaluate_design(design_params(params, springs="none"), Kd=Kd)
        design_plots = [str(p) for p in write_figures(_fresh(out / "design"), design, bare)]
    _say(stream, design_text(design, predicted, plan))
    if plant is not None:
        _say(stream, plant_text(plant, params))

    # 2. the graph
    bag = _fresh(out / "bag")
    logs = _fresh(out / "logs")
    plots_dir = _fresh(out / "plots")
    controller: dict[str, Any] = {}
    if opts.lockstep:
        controller["input_timeout"] = LOCKSTEP_INPUT_TIMEOUT
    sweep_args = () if opts.lockstep else ("--sweep", opts.subset, "--sweep-min-dwell", repr(opts.min_dwell))
    stack = Stack("rdja", sim=True, domain_id=opts.domain_id, log_dir=logs, container_args=sweep_args,
                  params={"can_motor_driver": {"lockstep": opts.lockstep, **sim_plant,
                                               **({"lockstep_rate": opts.rate} if opts.lockstep else {})},
                          ESTIMATOR: {"parameter_set": opts.parameter_set},
                          CONTROLLER: {"parameter_set": opts.parameter_set, **controller}},
                  echo=stream if opts.echo else None,
                  record=Recording(bag, topics=(*BAG_TOPICS, DIAGNOSTICS), params_from=(CONTROLLER,),
                                   on_request=True))
    mode = "lockstep (simulated time)" if opts.lockstep else "wall-clock time"
    _say(stream, f"graph    can_motor_driver (simulated drives, {mode}), spring_deflection_estimator, "
                 f"impedance_controller{' composed in one process' if stack.composed else ''} on ROS_DOMAIN_ID "
                 f"{opts.domain_id}; logs in {logs}")
    wall0 = time.monotonic()
    try:
        stack.start()
    except StackError as exc:
        raise DemoError(str(exc)) from None
    demo: DemoNode | None = None
    limited: dict[str, str] | None = None
    try:
        demo = DemoNode(opts.domain_id)
        demo.watch(JointState, RDJA.joint_states)
        demo.watch(JointState, RDJA.actuator_commands)
        demo.wait_for(lambda: demo is not None and demo.latest(RDJA.actuator_commands)[1] >= 200, 90.0,
                      "the closed loop (200 commands on /rdja/actuator_commands)", stack)
        _say(stream, f"running  the joint is under control after {time.monotonic() - wall0:.1f} s")
        if opts.Kd is not None:
            _set_kd(demo, stack, Kd, stream)
        demo.unwatch(RDJA.joint_states)
        demo.unwatch(RDJA.actuator_commands)
        # 3. the recording and the sweep: torques planned SWEEP_AHEAD s ahead, scheduled by their stamps;
        # lockstep: from this process, ahead of the latest sample; wall clock: from the graph's process
        sweep: TorqueSweep | GraphSweep = (TorqueSweep(demo, plan, ahead=SWEEP_AHEAD, period=1e-3, batch=SWEEP_BATCH)
                                           if opts.lockstep else GraphSweep(demo, plan))
        _say(stream, "record   " + _start_recording(demo, stack))
        sweep_wall = _drive(sweep, demo, stack, stream, realtime=not opts.lockstep)
        time.sleep(0.2)
        limited = demo.diagnostics(f"{CONTROLLER}: impedance")
        ok, written = demo.trigger(STOP_SERVICE, timeout=120.0)
        if not ok:
            raise DemoError(f"{STOP_SERVICE} failed: {written}")
        _say(stream, f"record   {written}")
    finally:
        if demo is not None:
            demo.close()
        codes = stack.stop()
    warning = unclean_exits(codes)
    if warning:
        _say(stream, warning)

    # 4. validation (one pass over the bag, the plant's ground truth read beside the validation's topics)
    try:
        options = ValidationOptions()
        record, namespace = read_sweep(bag, options)
        report = validate_series(record.series, namespace, options, source=str(bag))
    except ValidationError as exc:
        hint = ("; in --realtime the joint ran on the wall clock and this host did not keep its 1 kHz loop "
                "(see the SYNCs missed above): run without --realtime") if not opts.lockstep else ""
        raise DemoError(f"{exc}{hint}") from None
    from rdja_control.tools.validate_plots import write_plots

    plots = [str(p) for p in write_plots(report, plots_dir)]
    plots.append(str(write_sweep_plot(record, report, design, plots_dir / "sweep.png")))
    excitation = excitation_check(record, lockstep=opts.lockstep)
    _say(stream, validation_text(report, predicted, plan, limited, excitation))
    if plant is not None:
        e = report.errors
        which = "nominal parameters" if opts.parameter_set == params.name else "parameters"
        _say(stream, f"plant    on {plant.name}, the {which} of {params.name} give Kd "
                     f"{e['Kd'] * 100:+.2f} %, zeta {e['zeta'] * 100:+.2f} %, M {e['M'] * 100:+.2f} % of the targets")
    doc = rdja_document(report, plan, design, predicted, mode="lockstep" if opts.lockstep else "wall-clock",
                         domain_id=opts.domain_id, bag=bag, logs=logs, plots=plots, design_plots=design_plots,
                         sweep_wall=sweep_wall, controller=limited,
                         kd_source="--kd, set through the parameter service" if opts.Kd is not None
                         else f"the controller's default (Kd_min of {params.name})", excitation=excitation,
                         overrides=controller)
    doc["plant"] = plant_document(plant, params) if plant is not None else {"name": params.name, "model": params.name}
    return doc


def _set_kd(demo: DemoNode, stack: Stack, Kd: float, stream: TextIO) -> None:
    """Kd through the parameter service; wait until the ramp is over (0.6 s of the joint's time)."""
    result = demo.set_parameters(CONTROLLER, {"Kd": Kd})[0]
    if not result.successful:
        raise DemoError(f"{CONTROLLER} refused Kd = {Kd:g}: {result.reason}")
    msg, _ = demo.latest(RDJA.joint_states)
    t_set = stamp_ns(msg.header.stamp)

    def ramped() -> bool:
        m, _ = demo.latest(RDJA.joint_states)
        return stamp_ns(m.header.stamp) - t_set > 600_000_000

    demo.wait_for(ramped, 60.0, "0.6 s of samples after the Kd change", stack)
    _say(stream, f"param    /{CONTROLLER} Kd := {Kd:g} N m/rad (set through the parameter service)")


def _start_recording(demo: DemoNode, stack: Stack, timeout: float = 60.0) -> str:
    """Start the graph's recorder and wait until it records every topic of the demo; what it says."""
    deadline = time.monotonic() + timeout
    while True:
        ok, state = demo.trigger(RECORD_SERVICE)
        if not ok:
            raise DemoError(f"{RECORD_SERVICE} failed: {state}")
        if "not yet published" not in state:
            return state
        died = stack.dead()
        if died is not None:
            raise DemoError(f"while starting the recording: {died}")
        if time.monotonic() > deadline:
            raise DemoError(f"the recorder did not find every topic within {timeout:g} s: {state}")
        time.sleep(0.1)


class GraphSweep:
    """The wall-clock sweep, sent by the graph's own process (``rdja_sweep``, :mod:`rdja_control.composed.
    excitation`): started through ``/rdja_sweep/start``, followed on its /diagnostics status."""

    START = "/rdja_sweep/start"
    STATUS = "rdja_sweep: excitation"

    def __init__(self, demo: DemoNode, plan: SweepPlan) -> None:
        self.demo, self.plan = demo, plan

    def _status(self) -> dict[str, str]:
        return self.demo.diagnostics(self.STATUS) or {}

    def ready(self) -> bool:
        return self._status().get("state") == "waiting"

    def start(self) -> None:
        ok, text = self.demo.trigger(self.START)
        if not ok:
            raise DemoError(f"{self.START} failed: {text}")

    def started(self) -> bool:
        return self._status().get("state") in ("running", "finished")

    def finished(self) -> bool:
        return self._status().get("state") == "finished"

    def progress(self) -> float:
        return float(self._status().get("progress_s", "0"))

    @property
    def samples(self) -> int:
        return int(self._status().get("torques_sent", "0"))

    @property
    def peak(self) -> float:
        return float(self._status().get("peak_Nm", "0"))


def _cycles(demo: DemoNode) -> tuple[int, int]:
    """(SYNCs sent, SYNCs missed) of the driver's newest cycle status (0, 0 before one)."""
    st = demo.diagnostics("can_motor_driver: cycle") or {}
    return int(st.get("cycles", "0")), int(st.get("missed_cycles", "0"))


def _drive(sweep: TorqueSweep | GraphSweep, demo: DemoNode, stack: Stack, stream: TextIO,
           realtime: bool = False) -> float:
    """Run the sweep to its end, reporting progress every 5 s; the wall-clock seconds it took."""
    plan = sweep.plan
    if isinstance(sweep, TorqueSweep):     # the plant's subscription is volatile: nothing before it matched
        demo.wait_for(lambda: sweep.out.pub.get_subscription_count() >= 2, 30.0,
                      "the simulated plant and the recorder on sim/external_wrench", stack)
        sweep.start()
        demo.wait_for(sweep.started.is_set, 30.0, "the first joint sample of the sweep", stack)
        finished = sweep.finished.is_set
    else:
        demo.wait_for(sweep.ready, 30.0, "rdja_sweep in the graph's process", stack)
        sweep.start()
        demo.wait_for(sweep.started, 30.0, "rdja_sweep to start", stack)
        finished = sweep.finished
    before = _cycles(demo)
    t_wall = time.monotonic()
    next_report = t_wall + 5.0
    while not finished():
        time.sleep(0.2)
        died = stack.dead()
        if died is not None:
            raise DemoError(f"during the sweep: {died}")
        now = time.monotonic()
        if now >= next_report:
            done = max(0.0, sweep.progress())
            k = next((i for i, d in enumerate(plan.dwells) if d.t_end > done), len(plan.dwells) - 1)
            rate = done / (now - t_wall) if now > t_wall else 0.0
            left = (plan.duration - done) / rate if rate > 0.0 else math.inf
            _say(stream, f"sweep    {done:6.1f} / {plan.duration:.1f} s of excitation, dwell {k + 1}/"
                         f"{len(plan.dwells)} (w = {plan.w[k]:.4g} rad/s, {plan.a[k]:.3g} N m), {rate:.2f}x real "
                         f"time, about {max(0.0, left):.0f} s to go")
            next_report = now + 5.0
    elapsed = time.monotonic() - t_wall
    _say(stream, f"sweep    done: {len(plan.dwells)} dwells, {plan.duration:.1f} s of excitation in {elapsed:.1f} s "
                 f"({sweep.samples} torque samples sent ahead, peak {sweep.peak:.3g} N m)")
    after = _cycles(demo)
    sent, missed = after[0] - before[0], after[1] - before[1]
    if realtime and missed > 0.02 * max(1, sent + missed):
        _say(stream, f"warning  the loop missed {missed} of its {sent + missed} SYNCs during the sweep: this host does "
                     "not keep the real-time loop (the commands come late or not at all); lockstep, the default, does")
    return elapsed
