"""The 1m2b half of ``spring_deflection_estimator``: parse -> :class:`ArmEstimatorStep` -> publish.

The pairing and the end-effector force are :mod:`rdja_control.arm.estimator_step`; here the parameters,
the subscriptions and the diagnostics (spring elongations, forces, joint torques and stiffness, eq. 22-28).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from rdja_control.arm.estimator_step import ArmEstimatorStep, ArmReading
from rdja_control.step import Drop
from rdja_description.arm.kinematics import jacobian
from rdja_description.arm.springs import quadratic_least_force
from rdja_description.arm.stiffness import cartesian_stiffness, condition_number
from rdja_description.arm.torque import (
    elongations_1m2b,
    joint_stiffness_1m2b,
    joint_torque_1m2b,
    spring_forces_1m2b,
)
from rdja_description.params import load_arm
from rdja_msgs_py import qos
from rdja_msgs_py.conversions import MessageError, read_joint_state_cdr
from rdja_msgs_py.names import ARM, ARM_ACTUATORS, ARM_JOINTS, BASE_FRAME
from rdja_msgs_py.node_support import descriptor, float_reason, stamp_reason
from rdja_msgs_py.publishing import TorqueOut, format_vector

if TYPE_CHECKING:
    from rdja_control.nodes.estimator import SpringDeflectionEstimator

__all__ = ["ArmPart"]


class ArmPart:
    """The 1m2b arm: spring elongations, forces, joint torques, end-effector force and stiffness."""

    def __init__(self, node: SpringDeflectionEstimator) -> None:
        self.node = node
        self.p = load_arm(node.parameter_set)
        tolerance = float(node.declare_parameter("pair_tolerance", 2e-4, descriptor(
            "Largest stamp difference (s) between arm/actuator_states and arm/joint_states that still "
            "pairs them as one sample.", low=0.0, high=0.1)).value)
        self.step = ArmEstimatorStep(self.p, tolerance)
        self.pub = TorqueOut(node, ARM.end_effector_wrench, BASE_FRAME)   # CDR written here, only to readers
        node.hot_path.subscribe(JointState, ARM.actuator_states, self.on_actuators, qos.CONTROL, raw=True)
        node.hot_path.subscribe(JointState, ARM.joint_states, self.on_joints, qos.CONTROL, raw=True)

    def check(self, p: Parameter) -> str | None:
        if p.name == "pair_tolerance":
            return float_reason(p.name, p.value, low=0.0, unit="s")
        return None

    def apply(self, p: Parameter) -> None:
        if p.name == "pair_tolerance":
            self.step.pair_tolerance = float(p.value)

    def on_actuators(self, data: bytes) -> None:
        self._on(data, ARM_ACTUATORS, ARM.actuator_states, motors=True)

    def on_joints(self, data: bytes) -> None:
        self._on(data, ARM_JOINTS, ARM.joint_states, motors=False)

    def _on(self, data: bytes, names: Sequence[str], topic: str, motors: bool) -> None:
        try:
            s = read_joint_state_cdr(data, names, require=("position",))
        except MessageError as exc:
            self.node.drop("malformed", topic, str(exc))
            return
        assert s.position is not None
        why = stamp_reason(s.stamp_ns)
        if why:
            self.node.drop("stale", topic, why)
            return
        out = self.step.step(ArmReading(s.stamp, s.stamp_ns, s.position, motors))
        if out is None:
            return
        if isinstance(out, Drop):
            self.node.drop(out.kind, ARM.joint_states if out.source == "joints" else topic, out.reason)
            return
        self.pub.publish_force(out.stamp_ns, float(out.F[0]), float(out.F[1]))
        self.node.counters.accepted += 1
        self.node.counters.last_arrival = time.monotonic()

    def diagnostics(self) -> tuple[str, str, dict[str, object]]:
        st = self.step
        if st.last_t is None:
            return "ok", "", {}
        p, theta, m = self.p, st.theta, st.m
        dl = elongations_1m2b(p, theta, m)
        f = spring_forces_1m2b(p, theta, m)
        T = joint_torque_1m2b(p, theta, m)
        Kj = joint_stiffness_1m2b(p, theta, m)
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
        if np.any(f[1:] < quadratic_least_force(p) + 1e-9) or np.any(dl[1:] < -p.k1 / (2.0 * p.k2)):
            level, message = "warn", "a bi-articular spring is slack (below the rising branch of its law)"
        return level, message, values
