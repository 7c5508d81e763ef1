"""The calibrated parameter set: a mechanism file the nodes accept (the format of ``nagai2011.yaml``) with the
identified values, and the bench URDF it names, each value's provenance in a comment.

What goes where (a parameter set carries inertias as a bench URDF's bodies and a motor + gearhead model):

* ``springs.K`` = K_r / (count R_k²) of the identified K_r (eq. 39), the geometry nominal;
* the output link's inertia M_J0 in the URDF written beside the file (``<stem>_bench.urdf``, the nominal bench
  with that one body changed); M_I0 and the pulleys' inertias M_A01, M_A02 stay nominal;
* ``motor.J_rotor``, ``motor.J_stage`` solved from the identified M_A1, M_A2 (eq. 13 with
  M_Ai = M_A0i + N_i² (J_rotor + stages(N_i) J_stage)): only the sums M_A1, M_A2 are observable, and the two
  motors share one model. Where that gives no physical pair (J_rotor <= 0 or J_stage < 0; or both gears have
  as many stages), the motor model stays nominal and the URDF's pulley inertias take the difference;
* ``nonideal``: the identified friction per point and the torque gains (the plant file's section: the file is
  also a plant file, the simulated joint of the identified bench); encoder noise is not identified;
* ``compensation``: ``torque_gain`` and ``friction`` on (:mod:`rdja_description.rdja.compensation`): the
  estimator and the controller started with the file take the identified gains and friction into account.

The rest (design, motor limits, impedance targets, sweep) is the nominal set's. The file is loaded back
(:func:`~rdja_description.params.load_rdja`, :func:`~rdja_description.rdja.plant_file.load_plant`) and its
M_A1, M_A2, M_J0, K_r checked against the identification before it is kept. ROS-free.
"""

from __future__ import annotations

import datetime
import math
import xml.etree.ElementTree as ET
from pathlib import Path

from rdja_control.calibration.identified import Identification
from rdja_description.bench import read_rdja_bench
from rdja_description.params import ParameterError, RdjaParams, load_rdja
from rdja_description.rdja.model import RdjaModel
from rdja_description.rdja.plant_file import FRICTION_POINTS, load_plant

__all__ = ["MechanismFileError", "write_mechanism_file"]


class MechanismFileError(ValueError):
    """The identified values cannot be written as a parameter set; the message says which and why."""


def _motor_split(params: RdjaParams, M_A1: float, M_A2: float) -> tuple[float, float, float, float]:
    """(J_rotor, J_stage, M_A01, M_A02) giving M_A1, M_A2 (module)."""
    m = params.motor1
    s1, s2 = (int(m.stages(n)) for n in (params.N1, params.N2))
    N1, N2 = params.N1, params.N2
    if s1 != s2:
        R1 = (M_A1 - params.M_A01) / (N1 * N1)
        R2 = (M_A2 - params.M_A02) / (N2 * N2)
        J_stage = (R1 - R2) / (s1 - s2)
        J_rotor = R1 - s1 * J_stage
        if J_rotor > 0.0 and J_stage >= 0.0:
            return J_rotor, J_stage, params.M_A01, params.M_A02
    M_A01 = M_A1 - float(m.reflected_inertia(N1))
    M_A02 = M_A2 - float(m.reflected_inertia(N2))
    if M_A01 < 0.0 or M_A02 < 0.0:
        raise MechanismFileError(
            f"the identified M_A1 = {M_A1:.6g}, M_A2 = {M_A2:.6g} kg m^2 fit neither a motor model (J_rotor, "
            f"J_stage) with the nominal pulleys nor the nominal motor with pulleys of positive inertia")
    return m.J_rotor, m.J_stage, M_A01, M_A02


def _set_inertia(root: ET.Element, link: str, axis_inertia: float, current: float) -> None:
    """Give ``link``'s body the inertia ``axis_inertia`` about its joint axis (its axis inertia now ``current``;
    the difference goes to ixx, iyy, izz alike, as the bench's bodies have them)."""
    for el in root.iter("link"):
        if el.get("name") == link:
            inertia = el.find("inertial/inertia")
            if inertia is None:
                raise MechanismFileError(f"the bench URDF's link {link!r} has no <inertial><inertia>")
            for key in ("ixx", "iyy", "izz"):
                inertia.set(key, repr(float(inertia.get(key, "0")) + axis_inertia - current))
            return
    raise MechanismFileError(f"the bench URDF has no link {link!r}")


def _child_link(root: ET.Element, joint: str) -> str:
    for el in root.iter("joint"):
        if el.get("name") == joint:
            child = el.find("child")
            if child is not None and child.get("link"):
                return str(child.get("link"))
    raise MechanismFileError(f"the bench URDF has no joint {joint!r} with a child link")


def _write_urdf(params: RdjaParams, path: Path, M_J0: float, M_A01: float, M_A02: float, provenance: str) -> None:
    tree = ET.parse(params.urdf)
    root = tree.getroot()
    root.set("name", path.stem)
    bench = read_rdja_bench(params.urdf)
    for joint, target, current in (("output", M_J0, bench.M_J0), ("actuator1", M_A01, bench.M_A01),
                                   ("actuator2", M_A02, bench.M_A02)):
        if target != current:
            _set_inertia(root, _child_link(root, joint), target, current)
    root.insert(0, ET.Comment(provenance))
    ET.indent(tree)
    tree.write(path, encoding="unicode", xml_declaration=False)


def _ci(ident: Identification, name: str) -> str:
    e = ident.estimates[name]
    if not e.identified:
        return e.note or "not identified"
    rel = f" ({100.0 * e.ci / abs(e.value):.2g} %)" if e.value else ""
    nominal = f", nominal {e.nominal:.6g}" if e.nominal is not None else ""
    return f"{e.value:.6g} ± {e.ci:.3g}{rel} {e.unit}{nominal}".rstrip()


def write_mechanism_file(ident: Identification, path: str | Path, name: str | None = None) -> tuple[Path, Path]:
    """Write the calibrated parameter set ``path`` and its bench URDF beside it; (yaml, urdf). Checked by loading
    both back (module); MechanismFileError or ParameterError if they do not describe the identified joint."""
    out = Path(path)
    if out.suffix not in (".yaml", ".yml"):
        raise MechanismFileError(f"{out}: a parameter set is a .yaml file")
    params = ident.model.params
    stem = name or out.stem
    urdf = out.with_name(f"{out.stem}_bench.urdf")
    e = ident.estimates
    M_A1, M_A2, M_J0, K_r = e["M_A1"].value, e["M_A2"].value, e["M_J0"].value, e["K_r"].value
    springs = params.springs
    if springs is None:
        raise MechanismFileError(f"the nominal parameter set {params.name} has no springs to calibrate")
    if not all(math.isfinite(x) and x > 0.0 for x in (M_A1, M_A2, M_J0, K_r)):
        raise MechanismFileError(f"identified values that no joint has: M_A1 {M_A1:.4g}, M_A2 {M_A2:.4g}, M_J0 "
                                 f"{M_J0:.4g} kg m^2, K_r {K_r:.4g} N m/rad")
    J_rotor, J_stage, M_A01, M_A02 = _motor_split(params, M_A1, M_A2)
    f = ident.fit
    when = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    scale = ("the known output load in the bag" if f.reference == "load" else
             f"K_r = {f.reference_value} N m/rad taken as known" if f.reference == "spring" else
             f"g1 = g2 = {f.reference_value} taken as known")
    out.parent.mkdir(parents=True, exist_ok=True)
    _write_urdf(params, urdf, M_J0, M_A01, M_A02,
                f"\n  The bench of parameter set {stem}: {Path(params.urdf).name} with the inertias rdja-calibrate fit "
                f"identified\n  from {ident.source} ({when}): output M_J0 = {_ci(ident, 'M_J0')}"
                + (f"; pulley A1 M_A01 = {M_A01:.6g}, pulley A2 M_A02 = {M_A02:.6g} kg m^2 (the remainder of M_A1, "
                   "M_A2 beyond the nominal motor)" if (M_A01, M_A02) != (params.M_A01, params.M_A02) else "")
                + ".\n  M_I0 and everything else nominal.\n")
    fr = {p: ident.friction(p) for p in FRICTION_POINTS}
    m = params.motor1
    lines = [
        f"# Parameter set {stem!r}: the RDJ-DA identified by rdja-calibrate fit from {ident.source} ({when}),",
        f"# nominal set {params.name} ({Path(params.source).name}) for what the fit does not identify.",
        f"# The scale: {scale}.",
        "# Each identified value: ± its 95 % interval, the nominal value. The file is also a plant file (nonideal).",
        f"# Fit residual {f.residual_rms[0]:.3g} / {f.residual_rms[1]:.3g} N m (actuator 1 / 2), {f.rows[0]} + "
        f"{f.rows[1]} rows.",
        f"name: {stem}",
        "mechanism: rdja",
        f"urdf: {urdf.name}                 # beside this file: output M_J0 = {_ci(ident, 'M_J0')}",
        "",
        "design:                      # nominal (the gear ratios are tooth counts, the pulley ratios machined radii)",
        f"  alpha: {params.alpha!r}",
        f"  beta: {params.beta!r}",
        f"  N1: {params.N1!r}",
        f"  N2: {params.N2!r}",
        "",
        "motor:",
        f"  tau_max: {m.tau_max!r}             # N m, nominal (the drives' limit)",
        f"  speed_max: {m.speed_max!r}         # rad/s, nominal",
        f"  power_max: {m.power_max!r}           # W, nominal",
        f"  J_rotor: {J_rotor!r}   # kg m^2: J_rotor and J_stage give M_A1 = {_ci(ident, 'M_A1')}",
        f"  J_stage: {J_stage!r}   # and M_A2 = {_ci(ident, 'M_A2')} (only the sums are observable)",
        f"  stage_ratio_max: {m.stage_ratio_max!r}",
        "",
        "springs:",
        f"  K: {e['K'].value!r}   # N/m each: K_r = {_ci(ident, 'K_r')} (eq. 39)",
        f"  count: {springs.count}                     # nominal",
        f"  R_k: {springs.R_k!r}                  # m, nominal",
        f"  L_s: {springs.L_s!r}                 # m, nominal (the stroke, eq. 44)",
        "",
        "impedance:                   # nominal (what the controller is asked for)",
        f"  Kd_min: {params.Kd_min!r}",
        f"  Kd_max: {params.Kd_max!r}",
        f"  zeta: {params.zeta!r}",
        f"  zeta1: {params.zeta1!r}",
        "",
        "sweep:                       # nominal (eq. 43)",
        f"  i_first: {params.sweep.i_first}",
        f"  i_last: {params.sweep.i_last}",
        f"  amplitude: {params.sweep.amplitude!r}",
        f"  omega_corner: {params.sweep.omega_corner!r}",
        f"  exponent: {params.sweep.exponent!r}",
        "",
        "nonideal:                    # identified (motors at their shafts, the output at the output)",
        "  friction:",
    ]
    for point, fp in fr.items():
        items = [f"coulomb: {fp.coulomb!r}", f"static: {fp.static!r}"]
        if fp.static > fp.coulomb:
            items.append(f"stribeck_velocity: {fp.stribeck_velocity!r}")
        items.append(f"viscous: {fp.viscous!r}")
        lines.append(f"    {point}: {{{', '.join(items)}}}")
        lines.append(f"    # {point}: F_C {_ci(ident, point + '.coulomb')}; F_S {_ci(ident, point + '.static')}; "
                     f"v_S {_ci(ident, point + '.stribeck_velocity')}; b {_ci(ident, point + '.viscous')}")
    lines += [
        f"  torque_gain: [{e['g1'].value!r}, {e['g2'].value!r}]   # applied / reported torque: g1 {_ci(ident, 'g1')}; "
        f"g2 {_ci(ident, 'g2')}",
        "",
        "compensation:                # the estimator and the controller use the identified effects above",
        "  torque_gain: true",
        "  friction: true",
        "",
    ]
    out.write_text("\n".join(lines))
    _check(out, ident)
    return out, urdf


def _check(path: Path, ident: Identification) -> None:
    """Load the written file back; its model must be the identified joint's."""
    try:
        params = load_rdja(str(path))
        load_plant(str(path))
    except ParameterError as exc:
        raise MechanismFileError(f"the written parameter set does not load: {exc}") from None
    model = RdjaModel.from_params(params)
    e = ident.estimates
    for name, mine in (("M_A1", params.M_A1), ("M_A2", params.M_A2), ("M_J0", params.M_J0), ("K_r", model.K_r)):
        if not math.isclose(mine, e[name].value, rel_tol=1e-9):
            raise MechanismFileError(f"{path}: {name} loads as {mine:.9g}, identified {e[name].value:.9g}")
