"""The demo's sweep plans: the eq. 43 frequencies and amplitudes of each subset, dwells of whole periods
that the validation's dwell detector finds again, and a torque signal that is continuous."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rdja_control.tools.demo_sweep import MEASURE_PERIODS, SETTLE_PERIODS, SUBSETS, plan_sweep
from rdja_control.validation.frf import detect_dwells
from rdja_description.params import load_rdja

PARAMS = load_rdja("nagai2011")


def test_default_subset_is_every_third_frequency_from_2_4_to_256_rad_s() -> None:
    plan = plan_sweep(PARAMS, "default")
    assert plan.indices == (19, 22, 25, 28, 31, 34, 37, 40, 43, 46)
    np.testing.assert_allclose(plan.w, [2.0 ** (-(14 - i) / 4) for i in plan.indices])
    assert plan.w[0] == pytest.approx(2.0 ** 1.25) and plan.w[-1] == 256.0
    np.testing.assert_allclose(plan.a, 50.0 / plan.w)          # eq. 43: 50 / w above 1 rad/s
    assert plan.duration == pytest.approx(29.4, abs=0.1)       # what the help and the README say


def test_full_subset_is_all_53_with_50_n_m_up_to_1_rad_s() -> None:
    plan = plan_sweep(PARAMS, "full")
    assert len(plan.dwells) == 53
    assert plan.w[0] == pytest.approx(0.105, abs=1e-3) and plan.w[-1] == pytest.approx(861.0, abs=1.0)
    np.testing.assert_array_equal(plan.a[plan.w <= 1.0], 50.0)
    assert plan.duration == pytest.approx(1519.0, abs=1.0)      # 25 min
    assert plan_sweep(PARAMS, "quick").duration == pytest.approx(6.63, abs=0.01)


def test_dwells_are_whole_periods_of_at_least_one_second() -> None:
    plan = plan_sweep(PARAMS, "default")
    for d, w in zip(plan.dwells, plan.w, strict=True):
        periods = (d.t_end - d.t_start) * w / (2.0 * math.pi)
        assert periods == pytest.approx(round(periods), abs=1e-9)
        assert round(periods) >= SETTLE_PERIODS + MEASURE_PERIODS
        assert d.t_end - d.t_start >= 1.0 - 1e-9
    assert all(a.t_end == b.t_start for a, b in zip(plan.dwells, plan.dwells[1:], strict=False))


def test_torque_is_continuous_zero_outside_and_found_again_as_dwells() -> None:
    plan = plan_sweep(PARAMS, "quick")
    t = np.arange(-0.1, plan.duration + 0.1, 1e-3)
    u = np.array([plan.torque(x) for x in t])
    assert u[0] == 0.0 and u[-1] == 0.0
    assert np.max(np.abs(np.diff(u))) < 0.1       # no jump at a dwell boundary (each starts and ends at 0)
    assert np.max(np.abs(u)) == pytest.approx(plan.a.max(), rel=1e-3)
    found = detect_dwells(t, u)
    assert len(found) == len(plan.dwells)
    np.testing.assert_allclose([d.w for d in found], plan.w, rtol=2e-3)


def test_bad_requests_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown sweep subset 'fast'"):
        plan_sweep(PARAMS, "fast")
    with pytest.raises(ValueError, match="min_dwell"):
        plan_sweep(PARAMS, "default", min_dwell=math.nan)
    assert set(SUBSETS) == {"default", "quick", "full"}


def test_shorter_dwells_keep_their_periods_and_are_found_again() -> None:
    plan = plan_sweep(PARAMS, "quick", min_dwell=0.5)        # what tests/test_demo.py drives
    assert plan.duration == pytest.approx(4.297, abs=1e-3)
    t = np.arange(-0.1, plan.duration + 0.1, 1e-3)
    found = detect_dwells(t, np.array([plan.torque(x) for x in t]))
    np.testing.assert_allclose([d.w for d in found], plan.w, rtol=2e-3)
    for d, w in zip(plan.dwells, plan.w, strict=True):
        assert (d.t_end - d.t_start) * w / (2.0 * math.pi) >= SETTLE_PERIODS + MEASURE_PERIODS - 1e-9
        assert d.t_end - d.t_start >= 0.5 - 1e-9


@pytest.mark.parametrize(("args", "message"), [
    (["--quick", "--min-dwell", "-1"], "min_dwell must be finite and >= 0 s, got -1.0"),
    (["--quick", "--min-dwell", "inf"], "min_dwell must be finite and >= 0 s, got inf"),
    (["--mechanism", "arm", "--min-dwell", "0.5"], "--min-dwell and --rate are options of the RDJ-DA demo"),
    (["--mechanism", "arm", "--rate", "0.5"], "--min-dwell and --rate are options of the RDJ-DA demo"),
    (["--quick", "--rate", "-1"], "--rate must be finite and >= 0, got -1.0"),
    (["--quick", "--rate", "nan"], "--rate must be finite and >= 0, got nan"),
])
def test_the_demo_refuses_a_bad_dwell_or_rate_before_it_starts_a_node(
        args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from rdja_control.tools.demo import main

    assert main(["--out", str(tmp_path / "demo"), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not (tmp_path / "demo" / "logs").exists()           # no graph was started


def test_wall_clock_excitation_is_judged_by_the_ground_truth_inside_each_period() -> None:
    """Torques stamped every 1 ms; ground-truth samples at uneven SYNCs (0.01..0.9 ms into the periods): a torque
    the plant shows inside its period is on time, one it shows only later is not, and a period with no
    ground-truth sample 0.02 ms or more into it is unobserved (the sample 0.01 ms into it judges nothing)."""
    from rdja_control.tools.demo_report import WALL_CLOCK_MARGIN, _wall_clock_on_time

    assert WALL_CLOCK_MARGIN == 2e-5
    t_u = 100.0 + 1e-3 * np.arange(6, dtype=np.float64)
    u = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    t_g = 100.0 + np.array([0.0003, 0.0015, 0.0026, 0.0033, 0.0049, 0.00501])
    shown = np.array([0.0, 1.0, 1.0, 3.0, 4.0, 4.0])   # torque 2 came late; 5 not yet (0.01 ms into its period)
    on_time, unobserved = _wall_clock_on_time(t_u, u, t_g, shown)
    assert (on_time, unobserved) == (4, 1)               # 0, 1, 3, 4 on time; 2 late; 5 unobserved


def test_the_sender_sends_every_period_ahead_of_the_present_in_batches_and_ends_after_the_tail() -> None:
    """Woken at uneven times (a busy process: 3 ms, then a 0.3 s stall), it has sent the torque of every 1 ms
    period up to 0.5 s after the present, each stamped with its period, in batches of at least 25, and none
    twice; the first dwell starts 0.2 s after the first period; it ends once the present is 0.3 s past the
    plan's end, and the torques it sent are the plan's."""
    from rdja_control.tools.demo_sweep import SweepSender

    plan = plan_sweep(PARAMS, "quick", min_dwell=0.5)
    sent: list[tuple[int, float]] = []
    s = SweepSender(plan, lambda ns, u: sent.append((ns, u)), period=1e-3, ahead=0.5, batch=25, lead=0.2, tail=0.3)
    now = 1.8e9                                           # a wall clock, s
    assert not s.advance(now)
    assert s.t0 == pytest.approx(now + 0.5 + 0.2, abs=1e-3) and len(sent) == 1
    times = [now + k * 0.003 for k in range(1, 50)] + [now + 0.45 + k * 0.01 for k in range(1000)]
    sizes = []
    for t in times:
        n = len(sent)
        if s.advance(t):
            break
        sizes.append(len(sent) - n)
        assert sent[-1][0] == pytest.approx((t + 0.5) * 1e9, abs=1e6) or len(sent) == n
    assert s.finished and s.progress() == pytest.approx(plan.duration + 0.3)
    assert all(k == 0 or k >= 25 for k in sizes)
    ns = np.array([k for k, _ in sent], dtype=np.int64)
    assert np.all(np.diff(ns) == 1_000_000)              # every period once, in order
    assert s.t0 is not None
    u = np.array([v for _, v in sent])
    expected = np.array([plan.torque((k - ns[0]) * 1e-9 - 0.2) for k in ns.tolist()])
    np.testing.assert_allclose(u, expected, atol=1e-9)
    assert s.peak == pytest.approx(np.max(np.abs(expected)))
    with pytest.raises(ValueError):
        SweepSender(plan, lambda ns, u: None, ahead=0.01, batch=25)
