"""Parameter sets of both papers, loaded from YAML into typed, validated dataclasses.

Every value is SI. A missing, non-finite or non-physical value raises :class:`ParameterError`
naming the file and the field, before anything uses it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Literal

import numpy as np
import numpy.typing as npt

from rdja_description.config_reader import ParameterError, YamlReader, config_names, find_config, read_yaml

__all__ = [
    "ARM_MECHANISMS",
    "ArmParams",
    "MotorModel",
    "ParameterError",
    "RdjaParams",
    "SpringPack",
    "Structure",
    "SweepSpec",
    "config_path",
    "load_arm",
    "load_rdja",
    "preset_names",
    "urdf_path",
]


def config_path(name: str) -> Path:
    """Path of a parameter-set YAML: a preset name (``nagai2011``) or a file path."""
    return find_config("rdja_description", name, "parameter set")


def urdf_path(name: str, beside: Path | None = None) -> Path:
    """Path of a URDF shipped with rdja_description, or a file path (relative: to the working directory, else to
    ``beside``, the directory of the parameter set that names it, e.g. a calibrated set and its bench)."""
    p = Path(name)
    if p.is_absolute() or p.exists():
        return p
    if beside is not None and (beside / p).is_file():
        return beside / p
    return Path(str(resources.files("rdja_description") / "urdf" / name))


def preset_names() -> list[str]:
    """Names of the parameter sets shipped with rdja_description."""
    return config_names("rdja_description")


def _check_physical(obj: object, source: str) -> None:
    """Refuse non-finite floats in a dataclass (a last check after construction)."""
    for name, value in vars(obj).items():
        if isinstance(value, float) and not math.isfinite(value):
            raise ParameterError(f"{source}: {name}: must be finite, got {value}")


# --------------------------------------------------------------------------------------------- RDJ-DA


@dataclass(frozen=True)
class MotorModel:
    """A brushless motor with a multi-stage gearhead (limits at the motor shaft, eq. 45-47)."""

    tau_max: float          # N m, continuous-duty torque limit tau_mimax
    speed_max: float        # rad/s, motor speed limit qdot_mimax
    power_max: float        # W, P_mimax
    J_rotor: float          # kg m^2, rotor inertia
    J_stage: float          # kg m^2 added at the motor shaft by each gear stage
    stage_ratio_max: float  # largest reduction one stage gives

    def stages(self, N: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """Gear stages needed for reductions N (elementwise; N = 1 is a direct drive, no stage)."""
        n = np.asarray(N, dtype=float)
        if not np.all(np.isfinite(n) & (n >= 1.0)):
            raise ValueError(f"gear ratio N must be finite and >= 1, got {N!r}")
        raw = np.ceil(np.log(n) / math.log(self.stage_ratio_max) - 1e-9)
        return np.where(n > 1.0, np.maximum(raw, 1.0), 0.0).astype(np.int64)

    def reflected_inertia(self, N: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Motor + gearhead inertia at the gearhead output, kg m^2: N^2 (J_rotor + stages(N) J_stage)."""
        n = np.asarray(N, dtype=float)
        return n * n * (self.J_rotor + self.stages(n) * self.J_stage)


@dataclass(frozen=True)
class SpringPack:
    """The springs in parallel with actuator 2 (Fig. 5, eq. 36-39, 44)."""

    K: float      # N/m, stiffness of each spring
    count: int    # number of springs acting on the pulley
    R_k: float    # m, spring pulley radius
    L_s: float    # m, spring stroke

    @property
    def K_r(self) -> float:
        """Rotational stiffness about pulley A2, N m/rad (eq. 39: K_r = 2 R_k^2 K for two springs)."""
        return self.count * self.R_k**2 * self.K

    @property
    def stroke(self) -> float:
        """Largest |q_A2| the springs allow, rad (eq. 44: L_s / (2 R_k))."""
        return self.L_s / (2.0 * self.R_k)


@dataclass(frozen=True)
class SweepSpec:
    """The external-torque sweep of eq. 43."""

    i_first: int
    i_last: int
    amplitude: float     # N m below the corner frequency
    omega_corner: float  # rad/s
    exponent: float      # epsilon: amplitude omega^epsilon above the corner


@dataclass(frozen=True)
class RdjaParams:
    """One RDJ-DA joint: bench bodies (URDF), design (alpha, N1, N2), motors, springs and targets."""

    name: str
    source: str             # the parameter-set YAML
    urdf: Path              # the bench URDF it was loaded with
    alpha: float            # eq. 3-4
    beta: float             # eq. 3-4
    N1: float               # reduction ratio of motor 1
    N2: float               # reduction ratio of motor 2
    pulley_ratio_sum: float  # r1 + r2 (eq. 33); with alpha it gives r1, r2 and J_I (eq. 32)
    M_J0: float             # kg m^2, output link (URDF)
    M_I0: float             # kg m^2, pulley I (URDF)
    M_A01: float            # kg m^2, inherent inertia in q_A1 space: pulley A1 (URDF)
    M_A02: float            # kg m^2, inherent inertia in q_A2 space: pulley A2 and spring pulley (URDF)
    motor1: MotorModel
    motor2: MotorModel
    springs: SpringPack | None
    Kd_min: float           # N m/rad
    Kd_max: float           # N m/rad
    zeta: float
    zeta1: float
    sweep: SweepSpec
    reported: dict[str, float] = field(default_factory=dict, compare=False)

    @property
    def r1(self) -> float:
        """Pulley ratio R1/R_I1 (eq. 33)."""
        return (1.0 - self.alpha) * self.pulley_ratio_sum

    @property
    def r2(self) -> float:
        """Pulley ratio R2/R_I2 (eq. 33)."""
        return self.alpha * self.pulley_ratio_sum

    @property
    def M_A1(self) -> float:
        """Actuator-1 inertia in q_A1 space, kg m^2 (eq. 13: M_A01 + M_01)."""
        return self.M_A01 + float(self.motor1.reflected_inertia(self.N1))

    @property
    def M_A2(self) -> float:
        """Actuator-2 inertia in q_A2 space, kg m^2 (eq. 13: M_A02 + M_02)."""
        return self.M_A02 + float(self.motor2.reflected_inertia(self.N2))

    def with_design(self, *, alpha: float | None = None, N1: float | None = None,
                    N2: float | None = None, springs: SpringPack | Literal["keep"] | None = "keep"
                    ) -> RdjaParams:
        """A copy with another design (alpha, N1, N2) or spring pack; the bench bodies stay."""
        new = replace(
            self,
            alpha=self.alpha if alpha is None else float(alpha),
            N1=self.N1 if N1 is None else float(N1),
            N2=self.N2 if N2 is None else float(N2),
            springs=self.springs if springs == "keep" else springs,
        )
        new.validate()
        return new

    def validate(self) -> None:
        """Raise ParameterError on a value that cannot describe a working RDJ-DA."""
        _check_physical(self, self.source)
        for name in ("beta", "pulley_ratio_sum", "M_J0", "Kd_min", "Kd_max", "zeta", "zeta1"):
            if getattr(self, name) <= 0.0:
                raise ParameterError(f"{self.source}: {name}: must be > 0, got {getattr(self, name)}")
        for name in ("M_I0", "M_A01", "M_A02"):
            if getattr(self, name) < 0.0:
                raise ParameterError(f"{self.source}: {name}: inertia must be >= 0, got {getattr(self, name)}")
        for name in ("N1", "N2"):
            if getattr(self, name) < 1.0:
                raise ParameterError(f"{self.source}: {name}: gear ratio must be >= 1, got {getattr(self, name)}")
        if self.alpha in (0.0, 1.0):
            raise ParameterError(
                f"{self.source}: alpha: {self.alpha} makes J~ = [[J1, 0], [J1, J2]] singular (J1 or J2 = 0)")
        if self.Kd_min > self.Kd_max:
            raise ParameterError(f"{self.source}: Kd_min {self.Kd_min} > Kd_max {self.Kd_max}")


def _motor(r: YamlReader, key: str) -> MotorModel:
    return MotorModel(
        tau_max=r.positive(f"{key}.tau_max"),
        speed_max=r.positive(f"{key}.speed_max"),
        power_max=r.positive(f"{key}.power_max"),
        J_rotor=r.positive(f"{key}.J_rotor"),
        J_stage=r.number(f"{key}.J_stage", low=0.0),
        stage_ratio_max=r.number(f"{key}.stage_ratio_max", low=1.0, strict=True),
    )


def load_rdja(name: str = "nagai2011") -> RdjaParams:
    """Load an RDJ-DA parameter set (a preset name or a YAML path) with its bench URDF."""
    from rdja_description.bench import read_rdja_bench

    path = config_path(name)
    r = YamlReader(read_yaml(path), str(path))
    if r.text("mechanism") != "rdja":
        raise r.fail("mechanism", f"expected 'rdja', got {r.raw('mechanism')!r}")
    urdf = urdf_path(r.text("urdf"), beside=path.parent)
    try:
        bench = read_rdja_bench(urdf)
    except (OSError, ValueError, RuntimeError) as exc:
        raise ParameterError(f"{path}: urdf: {urdf}: {exc}") from exc
    motor = _motor(r, "motor")
    springs = None
    if r.has("springs") and r.raw("springs") is not None:
        springs = SpringPack(
            K=r.positive("springs.K"), count=r.integer("springs.count", low=1),
            R_k=r.positive("springs.R_k"), L_s=r.positive("springs.L_s"))
    sweep = SweepSpec(
        i_first=r.integer("sweep.i_first", low=1), i_last=r.integer("sweep.i_last", low=1),
        amplitude=r.positive("sweep.amplitude"), omega_corner=r.positive("sweep.omega_corner"),
        exponent=r.number("sweep.exponent"))
    if sweep.i_last < sweep.i_first:
        raise r.fail("sweep.i_last", f"must be >= i_first ({sweep.i_first}), got {sweep.i_last}")
    params = RdjaParams(
        name=r.text("name"), source=str(path), urdf=urdf,
        alpha=r.number("design.alpha"), beta=r.positive("design.beta"),
        N1=r.number("design.N1", low=1.0), N2=r.number("design.N2", low=1.0),
        pulley_ratio_sum=bench.r1 + bench.r2,
        M_J0=bench.M_J0, M_I0=bench.M_I0, M_A01=bench.M_A01, M_A02=bench.M_A02,
        motor1=motor, motor2=motor, springs=springs,
        Kd_min=r.positive("impedance.Kd_min"), Kd_max=r.positive("impedance.Kd_max"),
        zeta=r.positive("impedance.zeta"), zeta1=r.positive("impedance.zeta1"),
        sweep=sweep, reported=r.numbers("reported") if r.has("reported") else {},
    )
    params.validate()
    # The URDF records the bench as built; the YAML its design. They must agree.
    for what, yaml_value, urdf_value in (("design.alpha", params.alpha, bench.alpha),
                                         ("design.N1", params.N1, bench.N1),
                                         ("design.N2", params.N2, bench.N2)):
        if not math.isclose(yaml_value, urdf_value, rel_tol=1e-6):
            raise r.fail(what, f"{yaml_value:g} disagrees with the URDF {urdf.name} ({urdf_value:g})")
    return params


# ---------------------------------------------------------------------------------- 1m2b and 4m arms

#: The actuation structures of [1m2b] Fig. 1: "1m2b" (a mono-articular SEA on joint 1 and a bi-articular
#: antagonistic pair) and "4m" (an antagonistic pair on each joint).
Structure = Literal["1m2b", "4m"]
#: The ``mechanism`` of a parameter-set file for each structure.
ARM_MECHANISMS: dict[str, Structure] = {"arm_1m2b": "1m2b", "arm_4m": "4m"}


@dataclass(frozen=True)
class ArmParams:
    """The two-link arm of [1m2b]: geometry, springs, motors and co-contraction bounds (Table I).

    ``structure`` is the arm the set describes. A 1m2b set holds everything both structures of the paper
    need (Table I is one table for both, so the analysis compares them on it); a 4m set (``arm_4m``) has
    no SEA and no free pulley: its ``r12`` and ``k3`` are 0 (absent).
    """

    name: str
    source: str          # the parameter-set YAML
    urdf: Path           # the arm URDF it was loaded with
    L1: float            # m
    L2: float            # m
    r_m: float           # m, motor pulleys
    r1: float            # m, joint-1 pulley
    r2: float            # m, joint-2 pulley
    r12: float           # m, free pulley about joint 1
    k0: float            # N, quadratic spring offset
    k1: float            # N/m, quadratic spring linear coefficient
    k2: float            # N/m^2, quadratic spring quadratic coefficient
    k3: float            # N/m, SEA linear spring
    sea_arrangement: Literal["pair", "resultant"]
    tau_motor_max: float  # N m, every motor
    f_cc_min: float      # N, minimum co-contraction force
    f_cc_max: float      # N, maximum co-contraction force
    m1: float = 0.0      # kg, link masses and inertias about the centres (URDF)
    m2: float = 0.0
    I1: float = 0.0
    I2: float = 0.0
    reported: dict[str, float] = field(default_factory=dict, compare=False)
    structure: Structure = "1m2b"

    @property
    def k3_net(self) -> float:
        """Net SEA spring rate, N/m: 2 k3 for a pair of k3 springs, k3 for one resultant spring."""
        return 2.0 * self.k3 if self.sea_arrangement == "pair" else self.k3

    def validate(self) -> None:
        """Raise ParameterError on a value that cannot describe a working arm."""
        _check_physical(self, self.source)
        if self.structure not in ("1m2b", "4m"):
            raise ParameterError(f"{self.source}: structure: must be '1m2b' or '4m', got {self.structure!r}")
        sea = ("r12", "k3") if self.structure == "1m2b" else ()
        for name in ("L1", "L2", "r_m", "r1", "r2", *sea, "k2", "tau_motor_max", "f_cc_min", "f_cc_max"):
            if getattr(self, name) <= 0.0:
                raise ParameterError(f"{self.source}: {name}: must be > 0, got {getattr(self, name)}")
        if self.structure == "4m" and (self.r12 != 0.0 or self.k3 != 0.0):
            raise ParameterError(f"{self.source}: a 4m arm has no free pulley r12 and no SEA spring k3 "
                                 f"(got r12 = {self.r12}, k3 = {self.k3})")
        for name in ("m1", "m2", "I1", "I2"):
            if getattr(self, name) < 0.0:
                raise ParameterError(f"{self.source}: {name}: must be >= 0, got {getattr(self, name)}")
        if self.f_cc_min > self.f_cc_max:
            raise ParameterError(f"{self.source}: co_contraction: min {self.f_cc_min} > max {self.f_cc_max}")
        # The quadratic spring must reach the minimum co-contraction force on its rising branch.
        f_vertex = self.k0 - self.k1**2 / (4.0 * self.k2)
        if self.f_cc_min <= f_vertex:
            raise ParameterError(
                f"{self.source}: co_contraction.min: {self.f_cc_min} N is not above the spring's least force "
                f"{f_vertex:.3g} N")


def load_arm(name: str = "salvucci2013", structure: Structure | None = None) -> ArmParams:
    """Load a two-link arm parameter set (a preset name or a YAML path) with its URDF.

    The file's ``mechanism`` says the structure: ``arm_1m2b`` or ``arm_4m`` (a 4m set has no ``pulleys.r12``
    and no SEA ``springs.k3``/``sea_arrangement``). ``structure``, if given, is the one the caller needs: a
    set of the other structure is refused (a 1m2b set also describes the paper's 4m arm: Table I).
    """
    from rdja_description.arm.urdf import read_arm

    path = config_path(name)
    r = YamlReader(read_yaml(path), str(path))
    mechanism = r.text("mechanism")
    if mechanism not in ARM_MECHANISMS:
        raise r.fail("mechanism", f"expected one of {', '.join(ARM_MECHANISMS)}, got {r.raw('mechanism')!r}")
    kind = ARM_MECHANISMS[mechanism]
    if structure is not None and kind != structure and not (kind == "1m2b" and structure == "4m"):
        raise r.fail("mechanism", f"{mechanism} describes a {kind} arm; a {structure} arm's parameter set is needed")
    urdf = urdf_path(r.text("urdf"))
    try:
        links = read_arm(urdf)
    except (OSError, ValueError, RuntimeError) as exc:
        raise ParameterError(f"{path}: urdf: {urdf}: {exc}") from exc
    sea = kind == "1m2b"
    arrangement = r.text("springs.sea_arrangement", ("pair", "resultant")) if sea else "pair"
    params = ArmParams(
        name=r.text("name"), source=str(path), urdf=urdf,
        L1=r.positive("links.L1"), L2=r.positive("links.L2"),
        r_m=r.positive("pulleys.r_m"), r1=r.positive("pulleys.r1"), r2=r.positive("pulleys.r2"),
        r12=r.positive("pulleys.r12") if sea else 0.0,
        k0=r.number("springs.k0"), k1=r.number("springs.k1"), k2=r.positive("springs.k2"),
        k3=r.positive("springs.k3") if sea else 0.0,
        sea_arrangement="pair" if arrangement == "pair" else "resultant",
        tau_motor_max=r.positive("motors.tau_max"),
        f_cc_min=r.positive("co_contraction.min"), f_cc_max=r.positive("co_contraction.max"),
        m1=links.m1, m2=links.m2, I1=links.I1, I2=links.I2,
        reported=r.numbers("reported") if r.has("reported") else {},
        structure=kind,
    )
    params.validate()
    for what, yaml_value, urdf_value in (("links.L1", params.L1, links.L1), ("links.L2", params.L2, links.L2)):
        if not math.isclose(yaml_value, urdf_value, rel_tol=1e-6):
            raise r.fail(what, f"{yaml_value:g} m disagrees with the URDF {urdf.name} ({urdf_value:g} m)")
    return params
