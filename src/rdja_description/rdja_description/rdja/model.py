"""Constants of one RDJ-DA joint derived from its parameter set.

Kinematics (eq. 3-4, 17, 20, 31-32), inertia (eq. 13, 15-16, 29), springs (eq. 39, 44) and the motor
limits (eq. 45-47) of Nagai et al., computed once from :class:`~rdja_description.params.RdjaParams`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from rdja_description.params import RdjaParams

__all__ = ["RdjaModel", "actuator_inertia", "normalized_inertia", "output_inertia"]

Vec = npt.NDArray[np.float64]


def actuator_inertia(M_A1: float, M_A2: float, J: Vec, J_I: Vec, M_J0: float, M_I0: float) -> Vec:
    """M_A = diag(M_A1, M_A2) + Jᵀ M_J0 J + J_Iᵀ M_I0 J_I, kg m^2 (eq. 13)."""
    return np.diag([M_A1, M_A2]) + M_J0 * np.outer(J, J) + M_I0 * np.outer(J_I, J_I)


def output_inertia(M_A: Vec, J: Vec) -> float:
    """M = (J M_A⁻¹ Jᵀ)⁻¹, kg m^2 (eq. 15)."""
    return float(1.0 / (J @ np.linalg.solve(M_A, J)))


def normalized_inertia(alpha: npt.ArrayLike, beta: npt.ArrayLike, gamma: npt.ArrayLike,
                       rho: npt.ArrayLike) -> Vec:
    """M̄ = M / M_J0 = 1 + rho gamma / (beta² ((1 - alpha)² gamma + alpha²)) with M_I0 neglected (eq. 7).

    gamma = M_A2 / M_A1 (eq. 6), rho = M_A1 / M_J0; elementwise over arrays (Fig. 3 uses beta = rho = 1).
    """
    a, b, g, r = (np.asarray(x, dtype=float) for x in (alpha, beta, gamma, rho))
    return np.asarray(1.0 + r * g / (b * b * ((1.0 - a) ** 2 * g + a * a)))


@dataclass(frozen=True)
class RdjaModel:
    """One RDJ-DA joint: everything the controller, estimator, plant and design tools share.

    Arrays are indexed by actuator (1, 2). Angles in rad on the actuator side of the gearing (q_A),
    torques in N m, inertias in kg m^2.
    """

    params: RdjaParams
    alpha: float
    beta: float
    J: Vec            # (2,) output Jacobian, q_dot = J q_dot_A (eq. 3)
    J_I: Vec          # (2,) pulley-I Jacobian (eq. 32)
    J_tilde: Vec      # (2, 2) [[J1, 0], [J1, J2]]: [q1_dot, q_dot] = J~ q_dot_A (eq. 20)
    N: Vec            # (2,) reduction ratios N1, N2
    M_A: Vec          # (2, 2) actuator-space inertia (eq. 13)
    M: float          # output inertia, exact (eq. 15)
    M_approx: float   # output inertia with M_I0 neglected (eq. 16)
    M1: float         # M_A1 / J1^2 (eq. 16)
    M2: float         # M_A2 / J2^2 (eq. 16)
    M1_tilde: float   # (J~1 M_A⁻¹ J~1ᵀ)⁻¹ (eq. 29)
    gamma: float      # M_A2 / M_A1 (eq. 6)
    rho: float        # M_A1 / M_J0
    K_r: float        # spring stiffness about pulley A2, N m/rad (eq. 39); 0 without springs
    K2: float         # spring stiffness seen at the output, K_r / J2^2, N m/rad; inf without springs
    stroke: float     # largest |q_A2| the springs allow, rad (eq. 44); inf without springs
    tau_m_max: Vec    # (2,) motor torque limits, N m (motor side, eq. 46)
    speed_m_max: Vec  # (2,) motor speed limits, rad/s (motor side, eq. 45)
    power_max: Vec    # (2,) motor power limits, W (eq. 47)

    @classmethod
    def from_params(cls, params: RdjaParams) -> RdjaModel:
        """Derive the model of a parameter set (which has been validated on load)."""
        params.validate()
        a, b = params.alpha, params.beta
        J = b * np.array([1.0 - a, a])
        J1, J2 = float(J[0]), float(J[1])
        r1, r2 = params.r1, params.r2
        JI = r1 * r2 / (r1 + r2)
        J_I = np.array([JI, -JI])
        M_A1, M_A2 = params.M_A1, params.M_A2
        M_A = actuator_inertia(M_A1, M_A2, J, J_I, params.M_J0, params.M_I0)
        M1 = M_A1 / J1**2
        M2 = M_A2 / J2**2
        Jt1 = np.array([J1, 0.0])
        springs = params.springs
        K_r = springs.K_r if springs is not None else 0.0
        K2 = K_r / J2**2 if springs is not None else float("inf")
        m1, m2 = params.motor1, params.motor2
        return cls(
            params=params, alpha=a, beta=b, J=J, J_I=J_I,
            J_tilde=np.array([[J1, 0.0], [J1, J2]]),
            N=np.array([params.N1, params.N2]),
            M_A=M_A, M=output_inertia(M_A, J),
            M_approx=params.M_J0 + 1.0 / (1.0 / M1 + 1.0 / M2),
            M1=M1, M2=M2, M1_tilde=float(1.0 / (Jt1 @ np.linalg.solve(M_A, Jt1))),
            gamma=M_A2 / M_A1, rho=M_A1 / params.M_J0,
            K_r=K_r, K2=K2,
            stroke=springs.stroke if springs is not None else float("inf"),
            tau_m_max=np.array([m1.tau_max, m2.tau_max]),
            speed_m_max=np.array([m1.speed_max, m2.speed_max]),
            power_max=np.array([m1.power_max, m2.power_max]),
        )

    @property
    def J1(self) -> float:
        return float(self.J[0])

    @property
    def J2(self) -> float:
        return float(self.J[1])

    @property
    def tau_A_max(self) -> Vec:
        """Actuator-side torque limits N_i tau_mimax, N m (eq. 46)."""
        return self.N * self.tau_m_max

    @property
    def speed_A_max(self) -> Vec:
        """Actuator-side speed limits qdot_mimax / N_i, rad/s (eq. 45)."""
        return self.speed_m_max / self.N

    def K1d(self, Kd: float) -> float:
        """Actuator-1 stiffness that gives the output stiffness Kd in series with K2 (eq. 50), N m/rad."""
        if not (np.isfinite(Kd) and Kd > 0.0):
            raise ValueError(f"Kd must be finite and > 0, got {Kd}")
        if Kd >= self.K2:
            raise ValueError(f"Kd = {Kd:g} N m/rad must stay below the spring stiffness K2 = {self.K2:g}")
        return 1.0 / (1.0 / Kd - 1.0 / self.K2)

    def output_position(self, q_A: Vec) -> float:
        """q = J q_A (eq. 2), rad."""
        return float(self.J @ q_A)

    def spring_torque(self, q_A2e: float | Vec) -> float | Vec:
        """tau_A2k = -K_r q_A2e about pulley A2 (eq. 39), N m; q_A2e is the deflection from the spring zero."""
        return -self.K_r * q_A2e
