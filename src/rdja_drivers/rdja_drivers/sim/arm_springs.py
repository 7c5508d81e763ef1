"""The springs of a simulated arm: one per motor, as the plant integrates them (a part of the ArmPlant).

Each spring's elongation is affine in the state z = (theta1, theta2, m_1 .. m_n): dl_i = r_m m_i + D_i theta,
with D the structure's spring Jacobian (:class:`~rdja_description.arm.structure.ArmStructure`: [1m2b]
eq. 1-4 for the 4m arm, eq. 13-15 for the 1m2b). The SEA's springs are linear, f = k3_net dl (eq. 16); the
antagonistic ones quadratic, f = k2 dl² + k1 dl + k0 (eq. 5-8, 17-18) on their rising branch and the
least force k0 − k1² / (4 k2) below it (a slack spring cannot pull harder the slacker it gets: see
:mod:`rdja_drivers.sim.plant`). The springs act on the joints with T = −Dᵀ f (eq. 9, 19) and load each
motor with r_m f. Written on Python floats: the plant calls it five or ten times a SYNC.
"""

from __future__ import annotations

from rdja_description.arm.structure import ArmStructure
from rdja_description.params import ArmParams

__all__ = ["PlantSprings"]


class PlantSprings:
    """The springs of one arm structure with the plant's slack rule (see the module)."""

    def __init__(self, p: ArmParams, structure: ArmStructure) -> None:
        structure.check(p)
        self.structure = structure
        self.n = structure.n_motors
        self.rows: list[tuple[float, float]] = [(float(a), float(b)) for a, b in structure.spring_jacobian(p).tolist()]
        self.linear = structure.linear
        self.r_m = float(p.r_m)
        self.k3 = float(p.k3_net)
        self.k = (float(p.k2), float(p.k1), float(p.k0))
        self.dl_min = -p.k1 / (2.0 * p.k2)                  # the vertex of the parabola, m
        self.f_min = p.k0 - p.k1 * p.k1 / (4.0 * p.k2)      # the least force, N

    def elongations(self, z: list[float]) -> list[float]:
        """dl (m) of every spring at z = [theta1, theta2, m_1 .. m_n]."""
        t1, t2, r = z[0], z[1], self.r_m
        return [r * z[2 + i] + a * t1 + b * t2 for i, (a, b) in enumerate(self.rows)]

    def forces(self, z: list[float]) -> list[float]:
        """f (N) of every spring at z (see the module)."""
        k2, k1, k0 = self.k
        dl_min, f_min, k3 = self.dl_min, self.f_min, self.k3
        return [k3 * dl if lin else (f_min if dl < dl_min else (k2 * dl + k1) * dl + k0)
                for dl, lin in zip(self.elongations(z), self.linear, strict=True)]

    def joint_torque(self, f: list[float]) -> tuple[float, float]:
        """(T1, T2) = −Dᵀ f, N m, of the forces f."""
        T1 = T2 = 0.0
        for (a, b), fi in zip(self.rows, f, strict=True):
            T1 -= a * fi
            T2 -= b * fi
        return T1, T2
