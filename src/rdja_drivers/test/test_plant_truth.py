"""The simulated RDJ-DA's own truth: the output's end stops, and a plant file's mechanism and non-ideal effects
(dry friction that sticks and slips, viscous friction, torque-constant gains, seeded encoder noise)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from rdja_description.params import ParameterError, load_rdja
from rdja_description.rdja.dynamics import actuator_acceleration
from rdja_description.rdja.model import RdjaModel
from rdja_description.rdja.plant_file import Friction, NonIdeal, PlantFile, load_plant
from rdja_drivers.hardware import HardwareError, RdjaSimSpec, hardware_path, load_hardware
from rdja_drivers.sim.plant import MAX_SUBSTEP, RdjaPlant, make_plant

H = MAX_SUBSTEP
HW = load_hardware("nagai2011")
MODEL = RdjaModel.from_params(HW.params)         # type: ignore[arg-type]


def _rdja_sim() -> RdjaSimSpec:
    sim = HW.sim
    assert isinstance(sim, RdjaSimSpec)
    return sim


SIM = _rdja_sim()


def plant(nonideal: NonIdeal | None = None, model: RdjaModel = MODEL) -> RdjaPlant:
    return RdjaPlant(model, [1, 1], SIM, nonideal)


def run(p: RdjaPlant, seconds: float, tau_m: tuple[float, float] = (0.0, 0.0)) -> None:
    for _ in range(round(seconds / H)):
        p.step(H, tau_m)


def torque(p: RdjaPlant, tau_E: float) -> None:
    p.set_external(np.zeros(3), np.array([0.0, 0.0, tau_E]))


# ------------------------------------------------------------------------------------------- end stops


def test_the_end_stops_lie_the_margin_beyond_the_urdf_limits_of_the_output() -> None:
    stop = plant().end_stop
    assert (stop.lower, stop.upper) == (pytest.approx(-3.1416 - 0.05), pytest.approx(3.1416 + 0.05))
    assert (stop.stiffness, stop.damping) == (SIM.end_stop_stiffness, SIM.end_stop_damping) == (2.0e4, 15.0)


@pytest.mark.parametrize("tau_E", [150.0, 500.0, -500.0])
def test_a_load_the_motors_cannot_hold_ends_on_the_end_stop(tau_E: float) -> None:
    """No motor torque, a constant load from rest at q = 0: the output meets its end stop and stays there,
    pressed in by tau_E / K on average (its compliance: the spring mode of q_A2 rings on, undamped, with the
    output nearly still on the stiff stop); the deepest it gets is bounded by the energy the load puts in,
    0.5 K d^2 <= |tau_E| (q_stop + d) (the springs and the contact's damping only take energy out)."""
    p = plant()
    stop = p.end_stop
    torque(p, tau_E)
    K = stop.stiffness
    q_stop = stop.upper if tau_E > 0 else -stop.lower
    depth = (abs(tau_E) + math.sqrt(tau_E**2 + 2.0 * K * abs(tau_E) * q_stop)) / K       # the energy bound
    trace = []
    for _ in range(round(2.0 / H)):
        p.step(H, (0.0, 0.0))
        trace.append((*p.output, p.end_stop_torque()))
    q, v, contact = np.abs(np.array(trace[-10000:])).T         # the last second
    peak = float(np.max(np.abs(np.array(trace)[:, 0])))
    assert q_stop < peak <= q_stop + depth
    assert float(np.mean(q)) == pytest.approx(q_stop + abs(tau_E) / K, abs=1e-3)   # on the stop
    v_hit = math.sqrt(2.0 * abs(tau_E) * q_stop / MODEL.M)     # the speed it would hit the stop at, frictionless
    assert float(np.max(q)) < q_stop + 2.0 * abs(tau_E) / K and float(np.mean(v)) < 0.01 * v_hit     # stopped
    assert float(np.mean(contact)) == pytest.approx(abs(tau_E), rel=0.02)          # the stop holds the load
    assert all(np.sign(t) != np.sign(tau_E) for _, _, t in trace)                  # it only pushes back


def test_the_end_stop_is_a_damped_contact_not_a_clamp() -> None:
    """Thrown at the stop at 20 rad/s with the motors free: the contact goes in at most v sqrt(M / K) (an
    undamped spring K hit by the output's inertia M, eq. 15) and takes some of the energy, not all of it."""
    p = plant()
    m = MODEL
    v0 = 20.0
    p.x = np.array([(p.end_stop.upper - 0.001) / m.J1, 0.0, v0 / m.J1, 0.0])    # through actuator 1

    def energy() -> float:
        q, _ = p.output
        press = max(0.0, q - p.end_stop.upper)
        return float(0.5 * p.v @ m.M_A @ p.v + 0.5 * m.K_r * p.q[1] ** 2 + 0.5 * p.end_stop.stiffness * press**2)

    e0 = energy()
    peak = 0.0
    for _ in range(200):                                        # 20 ms: in, out, and the spring's swing
        p.step(H, (0.0, 0.0))
        peak = max(peak, p.output[0])
    assert p.end_stop.upper < peak <= p.end_stop.upper + v0 * math.sqrt(m.M / p.end_stop.stiffness)
    assert 0.3 * e0 < energy() < e0


def test_near_an_end_stop_the_plant_takes_its_substeps() -> None:
    """``step_held`` (one exact step over a SYNC) is refused where the end stop is within reach, as at the
    spring's stroke: the contact acts only in the substeps."""
    p = plant()
    p.x = np.array([(p.end_stop.upper - 0.005) / MODEL.J1, 0.0, 10.0 / MODEL.J1, 0.0])
    assert not p.step_held(1e-3, (0.0, 0.0))
    p.x = np.array([0.0, 0.0, 10.0 / MODEL.J1, 0.0])
    assert p.step_held(1e-3, (0.0, 0.0))


# ---------------------------------------------------------------------------------------- dry friction


def motor1_friction(coulomb: float, static: float, v_s: float = 0.0) -> NonIdeal:
    return NonIdeal(motor_friction=(Friction(coulomb, static, v_s), Friction()))


def test_a_motor_torque_below_the_breakaway_leaves_it_at_rest_above_it_it_moves() -> None:
    """Stick-slip of a Coulomb model with a Stribeck breakaway at motor 1 (F_S = 7 mN m, F_C = 5 mN m at the
    shaft): 6.9 mN m for 1 s moves nothing at all; 7.1 mN m breaks it away."""
    p = plant(motor1_friction(0.005, 0.007, 10.0))
    run(p, 1.0, (0.0069, 0.0))
    assert p.x.tolist() == [0.0, 0.0, 0.0, 0.0]              # stuck: exactly at rest
    run(p, 0.2, (0.0071, 0.0))
    assert p.v[0] > 1.0 and p.q[0] > 0.05                    # slipping, at F_C once it moves


def test_slipping_against_coulomb_friction_accelerates_by_the_torque_beyond_it() -> None:
    """Slipping, motor 1 feels N1 (tau - F_C) (no Stribeck): eq. 40-41 with that torque, to 1e-6."""
    tau, F_C = 0.02, 0.005
    p = plant(motor1_friction(F_C, F_C))
    p.step(H, (tau, 0.0))
    a = actuator_acceleration(MODEL, 0.0, MODEL.N * np.array([tau - F_C, 0.0]), 0.0)
    assert p.v == pytest.approx(a * H, rel=1e-3)               # the first substep: eq. 40-41
    run(p, 0.01, (tau, 0.0))
    ref = plant()
    run(ref, 0.0101, (tau - F_C, 0.0))                        # no friction, the torque less F_C
    assert np.allclose(p.x, ref.x, rtol=1e-6, atol=1e-12)


def test_friction_brakes_a_coasting_motor_to_rest_and_never_reverses_it() -> None:
    """A free motor at 300 rad/s (at the shaft) with F_C = 5 mN m: it stops after M v / (N F_C) and stays."""
    p = plant(motor1_friction(0.005, 0.005))
    p.x = np.array([0.0, 0.0, 5.0, 0.0])                     # q_A1' = 5 rad/s: 300 rad/s at the motor
    speeds = []
    for _ in range(round(1.0 / H)):
        p.step(H, (0.0, 0.0))
        speeds.append(p.v[0])
    assert min(speeds) > -1e-15 and abs(p.v[0]) < 1e-15       # at rest, never driven backwards
    stopped = next(k for k, v in enumerate(speeds) if abs(v) < 1e-15) * H
    # decelerated by N1 F_C on actuator 1; over 0.1 s the spring (45 Hz) keeps actuator 2 near its zero, so
    # the inertia is between M_A11 and actuator 1's with actuator 2 free
    slow, fast = (M * 5.0 / (MODEL.N[0] * 0.005) for M in (MODEL.M_A[0, 0], 1.0 / np.linalg.inv(MODEL.M_A)[0, 0]))
    assert fast < stopped < slow


def test_output_friction_holds_a_load_below_its_breakaway() -> None:
    n = NonIdeal(output_friction=Friction(0.3, 0.4, 0.05))
    p = plant(n)
    torque(p, 0.39)
    run(p, 0.5)
    assert np.abs(p.x).max() < 1e-15
    torque(p, 0.6)
    run(p, 0.1)
    assert p.output[1] > 0.1


def test_strong_friction_on_every_point_stays_stable_and_finite() -> None:
    """Dry friction far above what a substep's inertia could brake explicitly, on all three points at once,
    under a spring swing and large torques: the state stays finite, the spring still rings down."""
    n = NonIdeal(motor_friction=(Friction(0.3, 0.4, 1.0, 1e-4), Friction(0.3, 0.4, 1.0, 1e-4)),
                 output_friction=Friction(20.0, 30.0, 0.01, 1.0))
    p = plant(n)
    p.x = np.array([0.0, 0.2, 30.0, -50.0])
    rng = np.random.default_rng(1)
    for _ in range(2000):
        p.step(H, tuple(rng.uniform(-0.69, 0.69, 2)))
    assert np.all(np.isfinite(p.x)) and np.all(np.abs(p.v) < 100.0)
    assert not p.step_held(1e-3, (0.0, 0.0))                  # dry friction: the torque depends on the state


def test_viscous_friction_is_exact_in_the_zoh_map_and_keeps_the_one_step_path() -> None:
    """Output viscous friction b alone: the ZOH map (with -D_v q_A') is exact, so one 1 ms step equals ten
    substeps (the one-step path stays open), and the joint's energy falls at the rate b q'^2."""
    b = 0.05
    n = NonIdeal(output_friction=Friction(viscous=b))
    one, ten = plant(n), plant(n)
    one.x = ten.x = np.array([0.0, 0.01, 3.0, -2.0])
    assert one.step_held(1e-3, (0.01, 0.0))
    run(ten, 1e-3, (0.01, 0.0))
    assert np.allclose(one.x, ten.x, rtol=1e-12, atol=1e-15)
    m = MODEL

    def energy(p: RdjaPlant) -> float:
        return float(0.5 * p.v @ m.M_A @ p.v + 0.5 * m.K_r * p.q[1] ** 2)

    p = plant(n)
    p.x = np.array([0.0, 0.01, 3.0, -2.0])
    e0, v_out = energy(p), p.output[1]
    p.step(H / 100, (0.0, 0.0))
    assert (energy(p) - e0) / (H / 100) == pytest.approx(-b * v_out**2, rel=5e-3)


# ------------------------------------------------------------------------------------ the torque constants


def test_a_torque_gain_scales_the_applied_torque_and_the_acceleration() -> None:
    """Applied = gain x commanded: from rest, the plant's acceleration under the same commanded torque is the
    gain's ratio, motor by motor; the ground truth reports the applied torque."""
    for i, gain in ((0, 1.03), (1, 0.96)):
        gains = (gain, 1.0) if i == 0 else (1.0, gain)
        real, nominal = plant(NonIdeal(torque_gain=gains)), plant()
        tau = (0.1, 0.0) if i == 0 else (0.0, 0.1)
        real.step(H, tau)
        nominal.step(H, tau)
        assert real.v[i] / nominal.v[i] == pytest.approx(gain, rel=1e-12)
        assert real.ground_truth()[2][i] == pytest.approx(gain * MODEL.N[i] * 0.1)
    sat = plant(NonIdeal(torque_gain=(1.03, 1.0)))
    sat.step(H, (5.0, 0.0))                                   # the drive's limit caps the command, then the gain
    assert sat.tau_Am[0] == pytest.approx(1.03 * MODEL.N[0] * MODEL.tau_m_max[0])


# ---------------------------------------------------------------------------------------- plant files


def test_a_plant_file_gives_the_plant_its_own_mechanism() -> None:
    real = make_plant(HW, load_plant("realistic"))
    assert isinstance(real, RdjaPlant)
    assert real.model.K_r == pytest.approx(460.088) and real.model.M_A[0, 0] > MODEL.M_A[0, 0] * 1.04
    assert real.nonideal.torque_gain == (1.03, 0.97) and real.dry_friction
    default = make_plant(HW)
    assert isinstance(default, RdjaPlant) and default.model.K_r == MODEL.K_r and not default.dry_friction
    assert np.array_equal(default.model.M_A, MODEL.M_A) and default.nonideal.ideal


def test_a_plant_file_for_other_gear_ratios_or_for_the_arm_is_refused() -> None:
    params = load_rdja("nagai2011").with_design(N1=50.0)
    other = PlantFile(params, NonIdeal(), "/tmp/n50.yaml")
    with pytest.raises(ParameterError, match=r"/tmp/n50\.yaml: design\.N1: 50 differs from 60 of the hardware"):
        make_plant(HW, other)
    with pytest.raises(ParameterError, match="a plant file of its own is for the RDJ-DA"):
        make_plant(load_hardware("salvucci2013"), load_plant("realistic"))


def test_the_end_stops_keys_of_the_hardware_file_are_optional_and_checked(tmp_path: Path) -> None:
    data = yaml.safe_load(hardware_path("nagai2011").read_text())
    for key in ("end_stop_margin", "end_stop_stiffness", "end_stop_damping"):
        del data["sim"][key]
    bare = tmp_path / "bare.yaml"
    bare.write_text(yaml.safe_dump(data, sort_keys=False))
    assert load_hardware(str(bare)).sim == SIM                  # the defaults are the preset's values
    for key, value, needle in (("end_stop_stiffness", 0.0, "must be > 0"), ("end_stop_margin", -0.1, "must be >= 0"),
                               ("end_stop_damping", "stiff", "must be a number")):
        data["sim"][key] = value
        bad = tmp_path / f"{key}.yaml"
        bad.write_text(yaml.safe_dump(data, sort_keys=False))
        with pytest.raises(HardwareError, match=f"{key}.yaml: sim.{key}: {needle}"):
            load_hardware(str(bad))
        del data["sim"][key]


def _sampled_counts(plant: PlantFile | None, syncs: int = 2000) -> np.ndarray:
    """The motor encoder counts the simulated drives sample at SYNC, the plant at rest at zero."""
    from rdja_drivers.sim.simulated_hardware import SimulatedHardware

    sim = SimulatedHardware(HW, "noise", 1e-3, lockstep=True, plant=plant)
    out = []
    for k in range(syncs):
        sim.frames.sync(k * 1e-3)
        out.append([d.device.position_actual() for d in sim.drives])
    return np.array(out, dtype=float)


def test_encoder_noise_is_seeded_and_of_the_plant_files_rms() -> None:
    """realistic: 0.5 counts RMS on each motor encoder beyond the count itself, the same for the same seed and
    another for another; without a plant file the encoders read the shaft exactly (at rest: count 0)."""
    real = load_plant("realistic")
    counts = _sampled_counts(real)
    assert np.array_equal(counts, _sampled_counts(real))                       # reproducible
    other = PlantFile(real.params, NonIdeal(encoder_noise=(0.5, 0.5), seed=7), "seed7")
    assert not np.array_equal(counts, _sampled_counts(other))
    # floor(N(0, 0.5) counts): the quantisation adds 1/12 count^2 to the variance
    assert np.std(counts, axis=0) == pytest.approx(math.sqrt(0.5**2 + 1.0 / 12.0), rel=0.1)
    assert np.mean(counts, axis=0) == pytest.approx(-0.5, abs=0.05)           # (the floor's half count)
    assert not _sampled_counts(None, 50).any()
