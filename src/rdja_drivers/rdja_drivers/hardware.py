"""Hardware files: the CAN bus level of a mechanism (drives, node ids, encoders, PDO mapping).

A hardware file (``config/<name>.yaml`` of this package, or any YAML path) names the physics parameter
set it drives (``parameter_set: nagai2011``). Gear ratios and motor limits come from that set
(:func:`rdja_description.params.load_rdja` / ``load_arm``), so each value lives in one place; the file
adds what only the bus knows:

* ``mode``: ``cst`` (cyclic synchronous torque, 0x6060 = 10) or ``csp`` (cyclic synchronous position,
  0x6060 = 8), the same for every drive;
* per drive: ``node_id`` (1..127), ``counts_per_rev`` (encoder counts per motor revolution, 0x6064),
  ``rated_torque`` (N m at the motor shaft, object 0x6076; 0x6071/0x6077 are in thousandths of it; at
  most the motor's torque limit), ``direction`` (+1/-1: motor positive = actuator positive or not),
  ``zero_offset`` (counts at the actuator's zero), the PDO mapping (``rpdo1``, ``tpdo1``, optional
  event-driven ``tpdo2`` with ``tpdo2_event_timer`` s), how it holds in a stop (``hold``: ``csp``, the
  default in torque mode, or ``quick_stop``) and how it finds its zero (``homing``: ``absolute``, the
  default, or a CiA 402 homing method; :mod:`rdja_drivers.drive_options`) and, on a drive whose additional
  position input (0x60E4) is wired to a joint encoder, that encoder in ``joint_encoders`` (absolute: their
  zero is the ``zero_offset`` there);
* ``rpdo_timeout``: the drives' RPDO deadline monitoring (0x1400 sub 5), after which a drive stops by
  itself (EMCY 0x8250) when the master falls silent;
* ``sync_period`` (optional, s, default 1 ms): the SYNC period the PDO mapping is sized for, the driver's
  default ``sync_period`` on this hardware (the 4m arm's four drives need 2 ms on 1 Mbit/s);
* ``mechanism``: ``rdja`` (2 drives, CST), ``arm`` (the 1m2b arm: mono, flexor, extensor) or ``arm4m``
  (the 4m arm: flexor1, extensor1, flexor2, extensor2), both arms CSP with two joint encoders;
* ``sim``: what the simulated plant needs beyond the paper (the spring's hard-stop contact, the RDJ-DA
  output's and the arm's mechanical end stops, arm motor inertia and servo gains), marked as assumptions in
  the files, and, in ``sim.drives``, the vendor profile of each emulated drive (:mod:`rdja_drivers.sim.profile`:
  dictionary, fault path, quick stop, modes, encoder).

Errors name the file and the field (:class:`HardwareError`, a ``ParameterError``), like the parameter
sets' loaders.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Literal

from rdja_description.config_reader import ParameterError, YamlReader, config_names, find_config, read_yaml
from rdja_description.params import ArmParams, RdjaParams, load_arm, load_rdja
from rdja_drivers.drive_options import HoldKind, HomingSpec, read_hold, read_homing
from rdja_drivers.eds import EdsError, resolve_eds
from rdja_drivers.object_dictionary import OBJECTS, OdObject
from rdja_drivers.pdo import PDO_MAX_BYTES
from rdja_drivers.sim.profile import DriveProfile, read_profiles
from rdja_msgs_py.names import ARM_JOINTS, MECHANISMS, Mechanism, actuators_of

__all__ = [
    "DEFAULT_SYNC_PERIOD",
    "MODES",
    "ArmSimSpec",
    "DriveSpec",
    "HardwareError",
    "HardwareSpec",
    "JointEncoderSpec",
    "RdjaSimSpec",
    "hardware_names",
    "hardware_path",
    "hardware_sync_period",
    "load_hardware",
]

TWO_PI = 2.0 * math.pi

#: SYNC period of a hardware file that does not give one, s.
DEFAULT_SYNC_PERIOD = 1e-3

#: Modes of operation (0x6060) by name.
MODES: dict[str, int] = {"csp": 8, "cst": 10}

#: Objects a PDO may carry, master to drive and drive to master.
RPDO_OBJECTS = ("target_torque", "target_position", "controlword")
TPDO_OBJECTS = ("statusword", "position_actual", "torque_actual", "additional_position", "velocity_actual",
                "error_code")


class HardwareError(ParameterError):
    """A hardware file or value that cannot describe the drives on the bus."""


@dataclass(frozen=True)
class JointEncoderSpec:
    """A joint encoder wired to a drive's additional position input (0x60E4 sub 1)."""

    name: str               # joint name (joint1, joint2)
    drive: str              # drive whose 0x60E4 reads it
    counts_per_rev: int     # counts per joint revolution
    direction: int          # +1 / -1
    zero_offset: int        # counts at theta = 0

    @cached_property
    def rad_per_count(self) -> float:
        """Joint angle of one count, rad."""
        return TWO_PI / self.counts_per_rev

    def to_angle(self, counts: int) -> float:
        """Joint angle theta, rad, of an encoder reading."""
        return self.direction * (counts - self.zero_offset) * self.rad_per_count

    def to_counts(self, theta: float) -> int:
        """Encoder reading of a joint angle (floor: an encoder counts whole steps)."""
        return self.zero_offset + math.floor(self.direction * theta / self.rad_per_count)


@dataclass(frozen=True)
class DriveSpec:
    """One CiA 402 drive and the actuator it moves.

    Positions of the actuator are on the actuator side of the gearing (q_A = motor angle / N); torques
    there are N times the motor's. ``tau_max``, ``speed_max`` are at the motor shaft (eq. 45-46). The
    figures derived from the fields are computed once (the master converts with them every SYNC).
    """

    name: str
    node_id: int
    gear_ratio: float          # N (1 for the arm: the paper's motor angles are at the pulley r_m)
    counts_per_rev: int        # encoder counts per motor revolution
    rated_torque: float        # N m at the motor shaft (0x6076)
    direction: int             # +1 / -1
    zero_offset: int           # counts at q_A = 0
    tau_max: float             # N m, motor torque limit
    speed_max: float           # rad/s, motor speed limit
    power_max: float           # W, motor power limit
    stroke: float | None       # rad, |q_A| the spring allows (RDJ-DA actuator 2), None: unlimited
    rpdo1: tuple[OdObject, ...]
    tpdo1: tuple[OdObject, ...]
    tpdo2: tuple[OdObject, ...]
    tpdo2_event_timer: float   # s, 0: only on a change of the statusword
    eds: Path | None = None    # the drive's EDS/DCF file (checked at configure), None: not described
    hold: HoldKind = "quick_stop"   # how it holds in a stop (:mod:`rdja_drivers.drive_options`)
    homing: HomingSpec | None = None   # its CiA 402 homing; None: an absolute encoder (zero_offset)

    @cached_property
    def rad_per_count(self) -> float:
        """Actuator-side angle of one motor encoder count, rad."""
        return TWO_PI / (self.counts_per_rev * self.gear_ratio)

    @cached_property
    def torque_unit(self) -> float:
        """Actuator-side torque of one unit of 0x6071/0x6077 (a thousandth of rated torque), N m."""
        return self.rated_torque * 1e-3 * self.gear_ratio

    @cached_property
    def max_torque_permille(self) -> int:
        """0x6072 max torque, thousandths of rated torque: the motor's limit."""
        return math.floor(self.tau_max / self.rated_torque * 1000.0 + 1e-9)

    @cached_property
    def max_motor_speed_rpm(self) -> int:
        """0x6080 max motor speed, rpm: the motor's limit."""
        return math.floor(self.speed_max * 60.0 / TWO_PI + 1e-9)

    @cached_property
    def tau_A_max(self) -> float:
        """Actuator-side torque limit N tau_max, N m (eq. 46)."""
        return self.gear_ratio * self.tau_max

    @cached_property
    def speed_A_max(self) -> float:
        """Actuator-side speed limit speed_max / N, rad/s (eq. 45)."""
        return self.speed_max / self.gear_ratio

    def to_position(self, counts: int) -> float:
        """Actuator-side angle q_A, rad, of a motor encoder reading."""
        return self.direction * (counts - self.zero_offset) * self.rad_per_count

    def to_counts(self, q_A: float) -> int:
        """Motor encoder counts of an actuator-side angle (rounded to the nearest count)."""
        return self.zero_offset + round(self.direction * q_A / self.rad_per_count)

    def to_torque(self, permille: int) -> float:
        """Actuator-side torque, N m, of a 0x6071/0x6077 value."""
        return self.direction * permille * self.torque_unit

    def to_permille(self, tau_A: float) -> int:
        """0x6071 value of an actuator-side torque (rounded, clamped to 0x6072)."""
        v = round(self.direction * tau_A / self.torque_unit)
        m = self.max_torque_permille
        return -m if v < -m else (m if v > m else v)


@dataclass(frozen=True)
class RdjaSimSpec:
    """Simulated RDJ-DA plant: the hard stop at the spring stroke (a stiff, lightly damped contact) and the
    output's mechanical end stops ``end_stop_margin`` beyond the URDF limits of the output joint (a stiff,
    damped contact: defaults 0.05 rad, 2e4 N m/rad, 15 N m s/rad, contact damping ratio 0.5 on M = 1.2e-2)."""

    stop_stiffness: float   # N m/rad about pulley A2 beyond +-stroke
    stop_damping: float     # N m s/rad while in contact
    end_stop_margin: float = 0.05       # rad beyond the output's URDF limits
    end_stop_stiffness: float = 2.0e4   # N m/rad at the output beyond the end stops
    end_stop_damping: float = 15.0      # N m s/rad while in contact


@dataclass(frozen=True)
class ArmSimSpec:
    """Simulated arm: motors (the paper gives no motor dynamics), the joints' friction and end stops."""

    motor_inertia: float    # kg m^2 at the pulley
    motor_damping: float    # N m s/rad
    kp: float               # N m/rad, the drives' position loop
    ki: float               # N m/(rad s)
    kd: float               # N m s/rad
    joint_damping: float    # N m s/rad, viscous friction of each joint
    theta0: tuple[float, float]  # rad, initial joint angles
    f_cc0: float            # N, co-contraction of the initial motor angles
    end_stop_margin: float  # rad: each joint's mechanical end stops this far beyond its URDF limits
    end_stop_stiffness: float  # N m/rad of the stops' contact
    end_stop_damping: float  # N m s/rad while in contact


@dataclass(frozen=True)
class HardwareSpec:
    """The drives of one mechanism on one CAN bus, with the parameter set they drive."""

    name: str
    source: str
    mechanism: Mechanism
    parameter_set: str
    mode: Literal["cst", "csp"]
    rpdo_timeout: float     # s
    drives: tuple[DriveSpec, ...]
    joint_encoders: tuple[JointEncoderSpec, ...]
    params: RdjaParams | ArmParams
    sim: RdjaSimSpec | ArmSimSpec
    #: The emulated drives' vendor profiles, one per drive (``sim.drives``; the default profile if absent).
    profiles: tuple[DriveProfile, ...] = ()
    sync_period: float = 1e-3   # s, the SYNC period the PDO mapping is sized for (the driver's default)

    @property
    def mode_code(self) -> int:
        """0x6060 modes of operation value."""
        return MODES[self.mode]

    @cached_property
    def actuator_names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.drives)

    @cached_property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joint_encoders)

    def drive(self, name: str) -> DriveSpec:
        for d in self.drives:
            if d.name == name:
                return d
        raise KeyError(f"{self.source}: no drive named {name!r}; drives: {', '.join(self.actuator_names)}")

    def profile(self, name: str) -> DriveProfile:
        """The vendor profile of the emulated drive ``name`` (the default one unless the file gives it)."""
        self.drive(name)
        return dict(zip(self.actuator_names, self.profiles, strict=False)).get(name, DriveProfile())


def hardware_names() -> list[str]:
    """Names of the hardware files shipped with rdja_drivers."""
    return config_names("rdja_drivers")


def hardware_path(name: str) -> Path:
    """Path of a hardware file: a preset name (``nagai2011``) or a YAML path."""
    return find_config("rdja_drivers", name, "hardware", HardwareError)


def _objects(r: YamlReader, key: str, allowed: tuple[str, ...], required: bool) -> tuple[OdObject, ...]:
    if not r.has(key) or r.raw(key) is None:
        if required:
            raise r.fail(key, "missing")
        return ()
    raw = r.raw(key)
    if not isinstance(raw, list) or not all(isinstance(x, str) for x in raw):
        raise r.fail(key, f"must be a list of object names, got {raw!r}")
    if len(set(raw)) != len(raw):
        raise r.fail(key, f"maps an object twice: {raw}")
    for x in raw:
        if x not in allowed:
            raise r.fail(key, f"{x!r} cannot be mapped here; choose from {', '.join(allowed)}")
    objs = tuple(OBJECTS[x] for x in raw)
    size = sum(o.size for o in objs)
    if size > PDO_MAX_BYTES:
        raise r.fail(key, f"maps {size} bytes; a CAN frame holds {PDO_MAX_BYTES}")
    if required and not objs:
        raise r.fail(key, "maps nothing")
    return objs


def _int(r: YamlReader, key: str, low: int, high: int) -> int:
    value = r.raw(key)
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise r.fail(key, f"must be an integer in [{low}, {high}], got {value!r}")
    return int(value)


def _direction(r: YamlReader, key: str) -> int:
    if not r.has(key):
        return 1
    value = r.raw(key)
    if value not in (1, -1) or isinstance(value, bool):
        raise r.fail(key, f"must be 1 or -1, got {value!r}")
    return int(value)


def _offset(r: YamlReader, key: str) -> int:
    return _int(r, key, -(2**31), 2**31 - 1) if r.has(key) else 0


def _eds(r: YamlReader, key: str, path: Path) -> Path | None:
    if not r.has(key) or r.raw(key) is None:
        return None
    raw = r.raw(key)
    if not isinstance(raw, str) or not raw.strip():
        raise r.fail(key, f"must name an EDS/DCF file, got {raw!r}")
    try:
        return resolve_eds(raw, path.parent)
    except EdsError as exc:
        raise r.fail(key, str(exc)) from None


def _rdja_sim(r: YamlReader) -> RdjaSimSpec:
    """The RDJ-DA's ``sim`` section; the end stops' keys are optional (the defaults of RdjaSimSpec)."""
    d = RdjaSimSpec(0.0, 0.0)
    return RdjaSimSpec(
        stop_stiffness=r.positive("sim.stop_stiffness"), stop_damping=r.number("sim.stop_damping", low=0.0),
        end_stop_margin=r.number("sim.end_stop_margin", low=0.0, high=1.0) if r.has("sim.end_stop_margin")
        else d.end_stop_margin,
        end_stop_stiffness=r.positive("sim.end_stop_stiffness") if r.has("sim.end_stop_stiffness")
        else d.end_stop_stiffness,
        end_stop_damping=r.number("sim.end_stop_damping", low=0.0) if r.has("sim.end_stop_damping")
        else d.end_stop_damping)


def load_hardware(name: str = "nagai2011") -> HardwareSpec:
    """Load and check a hardware file (preset name or YAML path) with the parameter set it names.

    Raises :class:`HardwareError` naming the file and the field of the first value that does not fit.
    """
    try:
        return _load(hardware_path(name))
    except HardwareError:
        raise
    except ParameterError as exc:
        raise HardwareError(str(exc)) from exc


def _load(path: Path) -> HardwareSpec:
    r = YamlReader(read_yaml(path, HardwareError), str(path), HardwareError)
    mechanism = r.text("mechanism", MECHANISMS)
    parameter_set = r.text("parameter_set")
    try:
        params: RdjaParams | ArmParams = (load_rdja(parameter_set) if mechanism == "rdja" else
                                          load_arm(parameter_set, structure="4m" if mechanism == "arm4m" else "1m2b"))
    except ParameterError as exc:
        raise HardwareError(f"{path}: parameter_set: {exc}") from exc
    mode = r.text("mode", tuple(MODES))
    rpdo_timeout = r.number("rpdo_timeout", low=0.002, high=65.535)
    sync_period = r.number("sync_period", low=0.0005, high=0.1) if r.has("sync_period") else DEFAULT_SYNC_PERIOD
    expected = actuators_of(mechanism)
    arm = mechanism != "rdja"
    if mechanism == "rdja" and mode != "cst":
        raise r.fail("mode", "the RDJ-DA impedance controller commands torques: must be 'cst'")
    if arm and mode != "csp":
        raise r.fail("mode", "the arm controller commands motor angles: must be 'csp'")
    drives_raw = r.raw("drives", whole=False)
    if not isinstance(drives_raw, dict) or list(drives_raw) != list(expected):
        got = list(drives_raw) if isinstance(drives_raw, dict) else drives_raw
        raise r.fail("drives", f"must name exactly {', '.join(expected)} in this order, got {got!r}")

    encoders: list[JointEncoderSpec] = []
    if arm:
        enc_raw = r.raw("joint_encoders", whole=False)
        if not isinstance(enc_raw, dict) or list(enc_raw) != list(ARM_JOINTS):
            raise r.fail("joint_encoders", f"must name exactly {', '.join(ARM_JOINTS)}, got {enc_raw!r}")
        for j in ARM_JOINTS:
            k = f"joint_encoders.{j}"
            drive = r.text(f"{k}.drive", expected)
            if any(e.drive == drive for e in encoders):
                raise r.fail(f"{k}.drive", f"{drive} already reads another joint encoder on 0x60E4")
            encoders.append(JointEncoderSpec(
                name=j, drive=drive, counts_per_rev=_int(r, f"{k}.counts_per_rev", 4, 2**30),
                direction=_direction(r, f"{k}.direction"), zero_offset=_offset(r, f"{k}.zero_offset")))

    drives: list[DriveSpec] = []
    node_ids: set[int] = set()
    for i, dname in enumerate(expected):
        k = f"drives.{dname}"
        node_id = _int(r, f"{k}.node_id", 1, 127)
        if node_id in node_ids:
            raise r.fail(f"{k}.node_id", f"{node_id} is used by another drive")
        node_ids.add(node_id)
        if isinstance(params, RdjaParams):
            motor = params.motor1 if i == 0 else params.motor2
            N = params.N1 if i == 0 else params.N2
            tau_max, speed_max, power_max = motor.tau_max, motor.speed_max, motor.power_max
            stroke = params.springs.stroke if (i == 1 and params.springs is not None) else None
        else:
            N = 1.0
            tau_max = params.tau_motor_max
            speed_max = r.positive("motor.speed_max")
            power_max = r.positive("motor.power_max")
            stroke = None
        rated = r.positive(f"{k}.rated_torque")
        if rated > tau_max * (1.0 + 1e-9):
            raise r.fail(f"{k}.rated_torque", f"{rated:g} N m is above the motor's torque limit {tau_max:g} N m "
                        f"(parameter set {parameter_set})")
        if tau_max / rated * 1000.0 > 32767:
            raise r.fail(f"{k}.rated_torque", f"{rated:g} N m is too small: the limit {tau_max:g} N m would not "
                        "fit 0x6071 (int16 thousandths)")
        rpdo1 = _objects(r, f"{k}.rpdo1", RPDO_OBJECTS, required=True)
        tpdo1 = _objects(r, f"{k}.tpdo1", TPDO_OBJECTS, required=True)
        tpdo2 = _objects(r, f"{k}.tpdo2", TPDO_OBJECTS, required=False)
        target = "target_torque" if mode == "cst" else "target_position"
        if [o.name for o in rpdo1] != [target]:
            raise r.fail(f"{k}.rpdo1", f"mode {mode} needs exactly [{target}] (the controlword goes in the "
                        "event-driven RPDO2)")
        names1 = [o.name for o in tpdo1]
        names2 = [o.name for o in tpdo2]
        if "position_actual" not in names1:
            raise r.fail(f"{k}.tpdo1", "must carry position_actual (sampled on every SYNC)")
        if "statusword" not in names1 + names2:
            raise r.fail(k, "the statusword must be in tpdo1 or tpdo2")
        if set(names1) & set(names2):
            raise r.fail(f"{k}.tpdo2", f"maps {sorted(set(names1) & set(names2))} already in tpdo1")
        has_encoder = any(e.drive == dname for e in encoders)
        if ("additional_position" in names1) != has_encoder:
            raise r.fail(f"{k}.tpdo1", "additional_position is mapped exactly on the drives that read a joint "
                        "encoder")
        timer = r.number(f"{k}.tpdo2_event_timer", low=0.0, high=65.535) if r.has(f"{k}.tpdo2_event_timer") else 0.0
        eds = _eds(r, f"{k}.eds", path)
        drives.append(DriveSpec(
            name=dname, node_id=node_id, gear_ratio=float(N),
            counts_per_rev=_int(r, f"{k}.counts_per_rev", 4, 2**30),
            rated_torque=rated, direction=_direction(r, f"{k}.direction"), zero_offset=_offset(r, f"{k}.zero_offset"),
            tau_max=tau_max, speed_max=speed_max, power_max=power_max, stroke=stroke,
            rpdo1=rpdo1, tpdo1=tpdo1, tpdo2=tpdo2, tpdo2_event_timer=timer, eds=eds,
            hold=read_hold(r, f"{k}.hold", mode), homing=read_homing(r, f"{k}.homing")))

    sim: RdjaSimSpec | ArmSimSpec
    if mechanism == "rdja":
        sim = _rdja_sim(r)
    else:
        theta0 = r.raw("sim.theta0")
        numeric = isinstance(theta0, list) and all(
            isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x) for x in theta0)
        if not numeric or len(theta0) != 2:
            raise r.fail("sim.theta0", f"must be two finite joint angles in rad, got {theta0!r}")
        assert isinstance(params, ArmParams)
        f_cc0 = r.number("sim.f_cc0", low=params.f_cc_min, high=params.f_cc_max)
        sim = ArmSimSpec(
            motor_inertia=r.positive("sim.motor_inertia"), motor_damping=r.number("sim.motor_damping", low=0.0),
            kp=r.positive("sim.kp"), ki=r.number("sim.ki", low=0.0), kd=r.number("sim.kd", low=0.0),
            joint_damping=r.number("sim.joint_damping", low=0.0),
            theta0=(float(theta0[0]), float(theta0[1])), f_cc0=f_cc0,
            end_stop_margin=r.number("sim.end_stop_margin", low=0.0, high=0.5),
            end_stop_stiffness=r.positive("sim.end_stop_stiffness"),
            end_stop_damping=r.number("sim.end_stop_damping", low=0.0))

    profiles = read_profiles(r, expected)
    name = r.text("name")
    r.reject_unknown_keys()
    return HardwareSpec(
        name=name, source=str(path), mechanism=_MECHANISM[mechanism],
        parameter_set=parameter_set, mode="cst" if mode == "cst" else "csp", rpdo_timeout=rpdo_timeout,
        drives=tuple(drives), joint_encoders=tuple(encoders), params=params, sim=sim, profiles=profiles,
        sync_period=sync_period)


_MECHANISM: dict[str, Mechanism] = {m: m for m in MECHANISMS}


def hardware_sync_period(name: str) -> float:
    """The SYNC period (s) a hardware file's PDO mapping is sized for (``sync_period``, default 1 ms), read
    without loading the rest; HardwareError for a file that cannot be read or a value out of range."""
    path = hardware_path(name)
    r = YamlReader(read_yaml(path, HardwareError), str(path), HardwareError)
    return r.number("sync_period", low=0.0005, high=0.1) if r.has("sync_period") else DEFAULT_SYNC_PERIOD
