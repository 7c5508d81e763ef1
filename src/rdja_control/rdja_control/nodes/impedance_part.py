"""The per-sample side of ``impedance_controller``: what it does with each result of its step.

:class:`ImpedancePart` observes :class:`~rdja_control.rdja.controller_step.ImpedanceStep`: it publishes
each command on ``rdja/actuator_commands``, counts what the limits cut, logs a resume, a saturation stop
(zero torque once, an ERROR, the diagnostics at once) and the driver's holds, watches the input timeout
(one zero command, unless the driver holds on a controller loss) and gives the figures of the node's
diagnostics. It gets what it uses: the step, the command publisher, the drop/count book, the node's clock,
its logger and its diagnostics' publishing.

The step's results reach it on either path: in separate processes :class:`StampPairing` pairs
``rdja/joint_states`` and ``rdja/external_wrench`` by stamp into the step's input, the node steps and hands
the result to :meth:`ImpedancePart.controlled`; composed, the loop (:mod:`rdja_control.composed.loop`)
steps on the estimator's estimate and hands it the result after the command went to the driver. Composed,
a zero command of the input timeout also waits for the loop (:meth:`ImpedancePart.pending`), which hands it
to the driver at its next SYNC.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from rdja_control.nodes.input_book import InputBook
from rdja_control.rdja.controller_step import Command, ImpedanceStep
from rdja_control.rdja.estimator_step import JointEstimate
from rdja_control.step import Drop
from rdja_description.fast import frozen_instance
from rdja_msgs_py import loop
from rdja_msgs_py.backlog import BacklogGuard
from rdja_msgs_py.conversions import JointValues, MessageError, read_joint_values, read_wrench_cdr
from rdja_msgs_py.names import OUTPUT_FRAME, RDJA, RDJA_JOINTS
from rdja_msgs_py.node_support import stamp_reason
from rdja_msgs_py.publishing import JointStateOut

__all__ = ["ImpedancePart", "StampPairing", "joint_estimate"]


def joint_estimate(s: JointValues, tau_E: float, stamp_ns: int) -> JointEstimate:
    """The controller's input from the estimator's ``rdja/joint_states`` (names output, q1, q2, spring) and
    the ``rdja/external_wrench`` torque tau_E (N m) of the same stamp."""
    assert s.position is not None and s.velocity is not None and s.effort is not None
    (q, q1, q2, q_A2e), (q_dot, q1_dot, q2_dot, q_A2_dot), (_, tau_1, tau_2, tau_A2k) = s.position, s.velocity, s.effort
    return frozen_instance(JointEstimate, {
        "stamp_ns": stamp_ns, "q": float(q), "q1": float(q1), "q2": float(q2), "q_A2e": float(q_A2e),
        "q_dot": float(q_dot), "q1_dot": float(q1_dot), "q2_dot": float(q2_dot), "q_A2_dot": float(q_A2_dot),
        "tau_E": float(tau_E), "tau_1": float(tau_1), "tau_2": float(tau_2), "tau_A2k": float(tau_A2k)})


class ImpedancePart:
    """The results of the impedance step: published, counted, logged (see the module).

    ``now_ns``: the node's clock (wall time, or /clock with use_sim_time); ``publish_diagnostics``: the node's
    diagnostics, published at once on a stop or a timeout; ``composed``: a zero command of the input timeout
    also goes to the loop."""

    def __init__(self, step: ImpedanceStep, pub: JointStateOut, book: InputBook, now_ns: Callable[[], int],
                 logger: Any, publish_diagnostics: Callable[[], None], input_timeout: float,
                 composed: bool = False) -> None:
        self.step, self.pub, self.book, self.logger = step, pub, book, logger
        self.now_ns = now_ns
        self.publish_diagnostics = publish_diagnostics
        self.input_timeout = float(input_timeout)
        self.composed = composed
        self.last_arrival: float | None = None     # node-clock time of the last complete sample, s
        self.timed_out = False
        self.timeouts = 0
        self.driver_holds_on_loss = False   # the driver's hold says it holds on a controller loss
        self.steps = 0
        self.limited: dict[str, int] = {"stroke": 0, "speed": 0, "torque/power": 0}
        self.recent_limited = 0
        self._resumes = step.resumes        # the step's resumes logged so far
        self._start_hold = step.hold        # the start-up hold logged last
        self._hold_logged = ""              # the driver's hold logged last
        self._pending: loop.Command | None = None

    def now(self) -> float:
        """The node clock, s."""
        return self.now_ns() * 1e-9

    # ------------------------------------------------------------------------------ the driver's hold

    def hold(self, hold: loop.DriveHold) -> None:
        """The driver's hold changed (the step was told): what a controller loss gets from it."""
        self.driver_holds_on_loss = hold.stop_reaction == "hold"

    def log_hold(self) -> None:
        """Log a change of the driver's hold the step follows."""
        why = self.step.driver_hold
        if why != self._hold_logged:
            self._hold_logged = why
            self.logger.info(f"the driver holds the drives ({why}): re-initialising at the balanced held pose"
                             if why else "the driver follows commands again")

    # ------------------------------------------------------------------------------ the step's results

    def controlled(self, out: Command | Drop, seconds: float) -> None:
        """One result of the step: published and counted (see the module); ``seconds`` it took."""
        step = self.step
        self.book.step_times.add(seconds)
        self.last_arrival = self.now()
        self.log_hold()
        if step.resumes != self._resumes:
            self._resumes = step.resumes
            self.timed_out = False
            self.logger.info(f"controlling again {step.last_resume}")
        if isinstance(out, Drop):
            if not step.stopped:     # a stopped step answers nothing: no drop to count
                self.book.drop(out.kind, RDJA.joint_states, out.reason)
            return
        if out.stopped:              # (set on the one zero command of a saturation stop)
            self.pub.publish(out.stamp_ns, effort=(0.0, 0.0))
            self.logger.error(out.stopped)
            self.publish_diagnostics()
            return
        if step.hold is not self._start_hold and step.hold is not None:
            self.logger.info(f"no reference yet: holding the output at q_d = {step.hold.q_d:.6g} rad")
        self._start_hold = step.hold
        for what in out.hit:
            self.limited[what] += 1
        if out.hit:
            self.recent_limited += 1
        self.pub.publish(out.stamp_ns, effort=(float(out.tau_Am[0]), float(out.tau_Am[1])))
        self.steps += 1

    def pending(self) -> loop.Command | None:
        """Composed: the input timeout's zero command for the loop to hand the driver, once."""
        cmd, self._pending = self._pending, None
        return cmd

    # ------------------------------------------------------------------------------ the input timeout

    def check_timeout(self) -> None:
        """No complete sample for ``input_timeout`` s: zero torque once (none while the driver holds on a
        controller loss: zero torque would free a loaded joint its watchdog holds)."""
        if self.last_arrival is None or self.timed_out:
            return
        age = self.now() - self.last_arrival
        if age <= self.input_timeout:
            return
        self.timed_out = True
        self.step.zero_command()
        self.timeouts += 1
        if self.driver_holds_on_loss:
            self.logger.error(f"no complete estimator sample for {age:.3f} s (input_timeout "
                              f"{self.input_timeout:g} s): no command; the driver holds the drives on a "
                              f"controller loss (timeout {self.timeouts})", throttle_duration_sec=2.0)
            return
        stamp = self.now_ns()
        self.pub.publish(stamp, effort=(0.0, 0.0))
        if self.composed:
            self._pending = loop.Command((0.0, 0.0), stamp)
        self.logger.error(f"no complete estimator sample for {age:.3f} s (input_timeout "
                          f"{self.input_timeout:g} s): commanded zero torque (timeout {self.timeouts})",
                          throttle_duration_sec=2.0)
        self.publish_diagnostics()

    # ------------------------------------------------------------------------------ diagnostics

    def status(self) -> tuple[str, str, dict[str, object]]:
        """(level, message, values) of the per-sample side for the node's diagnostics (since the last call)."""
        st, book = self.step, self.book
        values: dict[str, object] = {
            "steps": self.steps,
            "tau_Am1_Nm": float(st.inflight[0]), "tau_Am2_Nm": float(st.inflight[1]),
            "limited_stroke": self.limited["stroke"], "limited_speed": self.limited["speed"],
            "limited_torque_power": self.limited["torque/power"],
            "dropped_malformed": book.dropped["malformed"], "dropped_stale": book.dropped["stale"],
            "delay_compensation": st.delay_compensation, "input_timeouts": self.timeouts,
            **book.step_times.summary(),
        }
        age = None if self.last_arrival is None else self.now() - self.last_arrival
        values["input_age_s"] = "never" if age is None else age
        values["stopped"] = st.stopped or "no"
        values["resumes"] = st.resumes
        recent = book.take_recent()
        if st.stopped:
            level, message = "error", st.stopped
        elif self.timed_out:
            level, message = "error", f"no estimator samples for {age:.2f} s: " + (
                "no command (the driver holds)" if self.driver_holds_on_loss else "zero torque commanded")
        elif age is None:
            level, message = "stale", "waiting for rdja/joint_states and rdja/external_wrench"
        elif self.recent_limited:
            level, message = "warn", f"{self.recent_limited} commands limited (stroke, speed, torque or power)"
        elif recent:
            last = book.last
            assert last is not None
            level, message = "warn", f"{recent} samples dropped: {last[1]}: {last[2]}"
        else:
            level, message = "ok", "controlling" + (" (gains ramping)" if st.ramping else "")
        self.recent_limited = 0
        return level, message, values


class StampPairing:
    """Separate processes: ``rdja/joint_states`` and ``rdja/external_wrench`` paired by stamp (DDS may deliver
    the two in either order) into the step's input, handed to ``on_pair``; malformed and stale messages (an
    absurd stamp, one not later than the step's last, one that waited in a transport backlog) dropped into
    ``book``. ``last_ns``: the stamp the step stepped on last; ``now_ns``: the node's clock."""

    #: Half-pairs kept waiting for their partner (the oldest half are forgotten beyond it).
    KEEP = 8

    def __init__(self, book: InputBook, last_ns: Callable[[], int | None], now_ns: Callable[[], int],
                 on_pair: Callable[[JointEstimate], None]) -> None:
        self.book, self.last_ns, self.now_ns, self.on_pair = book, last_ns, now_ns, on_pair
        self.pending: dict[int, list[Any]] = {}   # stamp ns -> [JointValues | None, tau_E | None]
        #: Estimates over DDS that waited in a transport backlog are dropped (rdja_msgs_py.backlog).
        self.backlog = BacklogGuard()

    def _slot(self, ns: int, topic: str) -> list[Any] | None:
        why = stamp_reason(ns)
        if why:
            self.book.drop("stale", topic, why)
            return None
        last = self.last_ns()
        if last is not None and ns <= last:
            self.book.drop("stale", topic, f"stamp {ns * 1e-9:.6f} s is not later than the last step's "
                           f"{last * 1e-9:.6f} s")
            return None
        slot = self.pending.get(ns)
        if slot is None:
            if len(self.pending) >= self.KEEP:  # a partner that never came: forget the oldest halves
                for old in sorted(self.pending)[:self.KEEP // 2]:
                    del self.pending[old]
            slot = self.pending[ns] = [None, None]
        return slot

    def on_joint_states(self, data: bytes) -> None:
        try:
            s = read_joint_values(data, RDJA_JOINTS, require=("position", "velocity", "effort"))
        except MessageError as exc:
            self.book.drop("malformed", RDJA.joint_states, str(exc))
            return
        why = self.backlog.reason_for(data, s.stamp_ns, self.now_ns)
        if why:
            self.book.drop("stale", RDJA.joint_states, why)
            return
        slot = self._slot(s.stamp_ns, RDJA.joint_states)
        if slot is None:
            return
        slot[0] = s
        if slot[1] is not None:
            self._pair(s.stamp_ns, slot)

    def on_wrench(self, data: bytes) -> None:
        try:
            ns, _, torque = read_wrench_cdr(data, OUTPUT_FRAME)
        except MessageError as exc:
            self.book.drop("malformed", RDJA.external_wrench, str(exc))
            return
        slot = self._slot(ns, RDJA.external_wrench)
        if slot is None:
            return
        slot[1] = float(torque[2])
        if slot[0] is not None:
            self._pair(ns, slot)

    def _pair(self, ns: int, slot: list[Any]) -> None:
        for old in [k for k in self.pending if k <= ns]:
            del self.pending[old]
        self.on_pair(joint_estimate(slot[0], float(slot[1]), ns))

