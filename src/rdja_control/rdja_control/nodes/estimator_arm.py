"""The arm half of ``spring_deflection_estimator`` (1m2b or 4m): parse -> :class:`ArmEstimatorStep` -> publish.

The pairing and the end-effector force are :mod:`rdja_control.arm.estimator_step`; here the parameters,
the readings and the diagnostics (spring elongations, forces, joint torques and stiffness, eq. 22-28, or
eq. 1-12 for the 4m arm: the part serves the arm of its :class:`~rdja_control.nodes.arm_kind.ArmKind`). The
part gets what it uses from its node (the parameter declaration, its publisher, the drop/count book).
Separate: :meth:`ArmPart.on_actuators` and :meth:`ArmPart.on_joints` parse a reading, step and observe its
result; composed, the loop steps both readings of a sample and hands the results to :meth:`ArmPart.estimated`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from rclpy.parameter import Parameter

from rdja_control.arm.estimator_step import ArmEstimate, ArmEstimatorStep, ArmReading
from rdja_control.nodes.arm_kind import ARM_1M2B, ArmKind
from rdja_control.nodes.input_book import Accepted, InputBook
from rdja_control.step import Drop
from rdja_description.arm.kinematics import jacobian
from rdja_description.arm.springs import quadratic_least_force
from rdja_description.arm.stiffness import cartesian_stiffness, condition_number
from rdja_description.params import load_arm
from rdja_msgs_py.conversions import MessageError, read_joint_state_cdr
from rdja_msgs_py.names import ARM_JOINTS
from rdja_msgs_py.node_support import descriptor, float_reason, stamp_reason
from rdja_msgs_py.publishing import TorqueOut, format_vector

__all__ = ["ArmPart"]


class ArmPart:
    """An arm: spring elongations, forces, joint torques, end-effector force and stiffness."""

    def __init__(self, declare: Callable[..., Parameter], parameter_set: str, book: InputBook, accepted: Accepted,
                 force: TorqueOut, kind: ArmKind = ARM_1M2B) -> None:
        """``declare``: the node's ``declare_parameter``; ``force``: the publisher of <arm>/end_effector_wrench
        (its CDR written only to readers); ``kind``: which arm."""
        self.book, self.accepted = book, accepted
        self.kind = kind
        self.p = load_arm(parameter_set, structure=kind.label)
        tolerance = float(declare("pair_tolerance", 2e-4, descriptor(
            "Largest stamp difference (s) between <arm>/actuator_states and <arm>/joint_states that still "
            "pairs them as one sample.", low=0.0, high=0.1)).value)
        self.step = ArmEstimatorStep(self.p, tolerance, structure=kind.label)
        self.pub = force

    def check(self, p: Parameter) -> str | None:
        if p.name == "pair_tolerance":
            return float_reason(p.name, p.value, low=0.0, unit="s")
        return None

    def apply(self, p: Parameter) -> None:
        if p.name == "pair_tolerance":
            self.step.pair_tolerance = float(p.value)

    def on_actuators(self, data: bytes) -> None:
        self._on(data, self.kind.actuators, self.kind.topics.actuator_states, motors=True)

    def on_joints(self, data: bytes) -> None:
        self._on(data, ARM_JOINTS, self.kind.topics.joint_states, motors=False)

    def _on(self, data: bytes, names: Sequence[str], topic: str, motors: bool) -> None:
        """Separate processes: parse -> step -> :meth:`estimated`."""
        try:
            s = read_joint_state_cdr(data, names, require=("position",))
        except MessageError as exc:
            self.book.drop("malformed", topic, str(exc))
            return
        assert s.position is not None
        why = stamp_reason(s.stamp_ns)
        if why:
            self.book.drop("stale", topic, why)
            return
        out = self.step.step(ArmReading(s.stamp, s.stamp_ns, s.position, motors))
        if out is not None:
            self.estimated(out, motors)

    def estimated(self, out: ArmEstimate | Drop, motors: bool) -> None:
        """The step's result for a reading (either path; ``motors``: of <arm>/actuator_states, else of
        <arm>/joint_states): counted and logged if dropped, else the force published."""
        if isinstance(out, Drop):
            topics = self.kind.topics
            topic = topics.actuator_states if motors else topics.joint_states
            self.book.drop(out.kind, topics.joint_states if out.source == "joints" else topic, out.reason)
            return
        self.pub.publish_force(out.stamp_ns, float(out.F[0]), float(out.F[1]))
        self.accepted.accept()

    def diagnostics(self) -> tuple[str, str, dict[str, object]]:
        st = self.step
        if st.last_t is None:
            return "ok", "", {}
        p, theta, m, s = self.p, st.theta, st.m, self.kind.structure
        dl = s.elongations(p, theta, m)
        f = s.spring_forces(p, theta, m)
        T = s.joint_torque(p, theta, m)
        Kj = s.joint_stiffness(p, theta, m)
        values: dict[str, object] = {
            "theta_rad": format_vector(theta), "motor_angles_rad": format_vector(m),
            "elongations_m": format_vector(dl), "spring_forces_N": format_vector(f),
            "joint_torque_Nm": format_vector(T), "joint_stiffness_Nm_rad": format_vector(Kj),
        }
        level, message = "ok", ""
        try:
            K = cartesian_stiffness(Kj, jacobian(p, theta))
            values["cartesian_stiffness_N_m"] = format_vector(K.ravel())
            values["stiffness_condition_number"] = condition_number(K)
        except ValueError as exc:
            level, message = "warn", f"Cartesian stiffness undefined: {exc}"
        quadratic = ~np.array(s.linear)
        if np.any(f[quadratic] < quadratic_least_force(p) + 1e-9) or np.any(dl[quadratic] < -p.k1 / (2.0 * p.k2)):
            level, message = "warn", "an antagonistic spring is slack (below the rising branch of its law)"
        return level, message, values
