"""The stamp rules of a user's set-point (rdja_control.setpoint_gate) and the RDJ-DA reference's range from
rdja_bench.urdf (rdja_control.rdja.reference_limits)."""

from __future__ import annotations

import math

import pytest

from rdja_control.rdja.reference_limits import REFERENCE_MARGIN, ReferenceLimits
from rdja_control.setpoint_gate import MAX_AHEAD, SetpointGate
from rdja_description.params import load_rdja

S = 1_000_000_000                  # ns per s
NOW = 1_800_000_000 * S            # a wall-clock time, 2027
IN_2036 = 2_085_000_000 * S        # a stamp about nine years ahead


def taken(gate: SetpointGate, stamp_ns: int, now_ns: int) -> bool:
    """Judge a set-point and take it if it passes (what a node does); whether it was taken."""
    a = gate.judge(stamp_ns, now_ns)
    if a.reason:
        gate.refuse()
        return False
    gate.take(a, now_ns)
    return True


def test_a_stamp_far_ahead_is_refused_and_does_not_lock_out_the_next() -> None:
    gate = SetpointGate("reference")
    assert taken(gate, NOW - 10_000_000, NOW)
    a = gate.judge(IN_2036, NOW)
    assert "ahead of this node's clock" in a.reason and "at most 0.5 s" in a.reason
    assert not taken(gate, IN_2036, NOW)
    assert gate.last_ns == NOW - 10_000_000 and gate.refused == 1      # nothing remembered of it
    for k in range(1, 4):                                               # the ones after it pass
        assert taken(gate, NOW + k * 1_000_000, NOW + k * 1_000_000)
    assert not taken(gate, (2**31) * S, NOW)                            # a saturated 32-bit clock: ahead too


def test_unset_stamp_is_now_and_order_is_kept() -> None:
    gate = SetpointGate()
    a = gate.judge(0, NOW)
    assert a.reason == "" and a.stamp_ns == NOW
    gate.take(a, NOW)
    assert gate.last_ns == NOW
    assert "older than the last set-point's" in gate.judge(NOW - 1, NOW + 5).reason   # a late copy
    assert taken(gate, 0, NOW + 5)                                      # unset again: now, after it
    assert "before 1970" in gate.judge(-1, NOW).reason
    with pytest.raises(ValueError):
        gate.take(gate.judge(-1, NOW), NOW)


def test_a_stamp_a_little_ahead_counts_at_most_at_now() -> None:
    """0.4 s ahead (inside MAX_AHEAD): taken, remembered at the clock's now, so a set-point stamped after it
    by a clock 0.1 s behind is not refused as older."""
    gate = SetpointGate()
    assert MAX_AHEAD == 0.5
    assert taken(gate, NOW + 400_000_000, NOW)
    assert gate.last_ns == NOW
    assert taken(gate, NOW + 100_000_000, NOW + 200_000_000)
    gate.forget()                                                       # ~/resume: a clock that went back
    assert taken(gate, NOW - 100 * S, NOW)


def test_reference_range_is_the_urdf_output_and_actuator_1_ranges_inside_a_margin() -> None:
    """rdja_bench.urdf: output +-3.1416 rad, 40 rad/s; actuator1 +-6.2832 rad, 67.5 rad/s, J1 = 1/3: q1 within
    +-2.0944 rad and 22.5 rad/s binds; 10 % of the range inside at both ends: +-1.6755 rad, 20.25 rad/s."""
    r = ReferenceLimits.from_params(load_rdja("nagai2011"))
    assert REFERENCE_MARGIN == 0.1
    span = 2 * 6.2832 / 3.0
    assert r.q_max == pytest.approx(6.2832 / 3.0 - 0.1 * span) and r.q_min == pytest.approx(-r.q_max)
    assert r.q_max == pytest.approx(1.6755, abs=1e-4)
    assert r.q_dot_max == pytest.approx(0.9 * 67.5 / 3.0)
    for q_d in (0.0, 0.6, 1.5, -1.5, r.q_max):
        assert r.reason(q_d) is None
    for q_d, q_d_dot, text in ((10.0, 0.0, "q_d = 10 rad is outside [-1.676, 1.676] rad"),
                               (1e300, 0.0, "q_d = 1e+300 rad"), (0.0, 1e6, "|q_d'| = 1e+06 rad/s is beyond 20.25"),
                               (math.nan, 0.0, "must be finite"), (0.0, -math.inf, "must be finite")):
        why = r.reason(q_d, q_d_dot)
        assert why is not None and text in why, why
    with pytest.raises(ValueError):
        ReferenceLimits.from_params(load_rdja("nagai2011"), margin=0.5)


def test_offer_takes_a_set_point_only_when_its_stamp_and_values_pass() -> None:
    gate = SetpointGate("reference")
    assert gate.offer(0, NOW) == "" and gate.last_ns == NOW
    assert gate.offer(NOW + S, NOW + 2 * S, "q_d = 10 rad is outside") == "q_d = 10 rad is outside"
    assert gate.last_ns == NOW and gate.refused == 1                    # a refused value changes nothing
    assert "ahead" in gate.offer(IN_2036, NOW + 2 * S, "q_d = 10 rad is outside")   # the stamp's reason first
    assert gate.offer(NOW + S, NOW + 2 * S) == "" and gate.last_ns == NOW + S
