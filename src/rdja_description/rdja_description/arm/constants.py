"""The constants of the 1m2b arm that its per-sample (scalar) model reads, gathered once.

:class:`ArmConstants` holds the lengths, pulley radii and spring coefficients of an
:class:`~rdja_description.params.ArmParams` in slots, with the SEA's net rate k3_net evaluated once (a
property of the parameters). Reading a slot costs a third of reading a field of the parameters and a
tenth of the k3_net property, which matters for the ~20 reads of a 1 kHz estimator sample. The scalar
functions of :mod:`~rdja_description.arm.torque` and :mod:`~rdja_description.arm.kinematics` take either.
"""

from __future__ import annotations

from dataclasses import dataclass

from rdja_description.params import ArmParams

__all__ = ["ArmConstants", "ArmLike"]


@dataclass(frozen=True, slots=True)
class ArmConstants:
    """L1, L2 (m), r_m, r1, r2, r12 (m), k0 (N), k1 (N/m), k2 (N/m²), k3_net (N/m) of an arm ([1m2b] Table I)."""

    L1: float
    L2: float
    r_m: float
    r1: float
    r2: float
    r12: float
    k0: float
    k1: float
    k2: float
    k3_net: float

    @classmethod
    def of(cls, p: ArmParams) -> ArmConstants:
        """The constants of the parameter set ``p``."""
        return cls(L1=p.L1, L2=p.L2, r_m=p.r_m, r1=p.r1, r2=p.r2, r12=p.r12, k0=p.k0, k1=p.k1, k2=p.k2,
                   k3_net=p.k3_net)


#: What the scalar model reads its constants from: the parameters themselves or their constants.
ArmLike = ArmParams | ArmConstants
