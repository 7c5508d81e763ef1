"""The impedance controller's safety rules, stepped in-process (logic, no DDS timing): bumpless resume after a
stamp gap, after the input timeout and after ``~/resume``; the saturation bound; absurd stamps refused.

The node is built in the test process on its own context and stepped by calling its sample handler with the
pair it would have read from rdja/joint_states and rdja/external_wrench; its commands are taken from its
publisher. Numbers from eq. 42 with nagai2011 at Kd = 50 N m/rad: a joint found 1 rad from an old
reference would be commanded Kd 1 rad = 50 N m at the output (saturating motor 2, 16.6 N m on the actuator
side); re-initialised there at rest, the command is the load's feed-forward, about |tau_E|.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter
from std_srvs.srv import Trigger

from rdja_control.nodes.impedance_controller import ImpedanceController
from rdja_description.params import load_rdja
from rdja_description.rdja.model import RdjaModel
from rdja_msgs_py.conversions import JointArrays, joint_state, stamp_from_ns

MODEL = RdjaModel.from_params(load_rdja("nagai2011"))
TAU_A_MAX = MODEL.tau_A_max                     # 41.52, 16.61 N m (eq. 46)
MS = 1_000_000                                  # ns


class Stepped:
    """An ImpedanceController in the test process and what it published."""

    def __init__(self, node: ImpedanceController) -> None:
        self.node = node
        self.sent: list[tuple[int, np.ndarray]] = []
        publish = node.pub.publish

        def record(stamp: Any, **fields: Any) -> None:
            self.sent.append((stamp if isinstance(stamp, int) else -1, np.array(fields["effort"], dtype=float)))
            publish(stamp, **fields)
        node.pub.publish = record  # type: ignore[method-assign]

    def sample(self, ns: int, q: float, v: float = 0.0, tau_E: float = 0.0) -> np.ndarray | None:
        """Step on a sample at rest-or-moving q (rad), q' (rad/s), spring relaxed: the command sent, or None."""
        q1 = q   # all of q on actuator 1, the spring relaxed (q2 = 0)
        s = JointArrays(stamp=ns * 1e-9, position=np.array([q, q1, 0.0, 0.0]), velocity=np.array([v, v, 0.0, 0.0]),
                        effort=np.array([tau_E, 0.0, 0.0, 0.0]), stamp_ns=ns)
        n = len(self.sent)
        slot = self.node._slot(ns, "rdja/joint_states")
        if slot is None:
            return None
        slot[0], slot[1] = s, tau_E
        self.node._step(slot)
        return self.sent[-1][1] if len(self.sent) > n else None

    def run(self, ns0: int, n: int, q: float, tau_E: float = 0.0) -> list[np.ndarray | None]:
        return [self.sample(ns0 + k * MS, q, tau_E=tau_E) for k in range(n)]


@pytest.fixture
def controller(ros_domain: int) -> Iterator[Any]:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    nodes: list[ImpedanceController] = []

    def make(**params: Any) -> Stepped:
        node = ImpedanceController(context=ctx, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
        node.hot_path.stop()          # stepped by the test, not by DDS
        nodes.append(node)
        return Stepped(node)
    yield make
    for node in nodes:
        node.destroy_node()
    rclpy.try_shutdown(context=ctx)


def reference(node: ImpedanceController, ns: int, q_d: float) -> None:
    node._on_reference(joint_state(stamp_from_ns(ns), ("output",), position=(q_d,)))


def test_a_stamp_gap_resumes_from_the_current_pose_without_a_lurch(controller: Any) -> None:
    c = controller(input_timeout=0.1)
    T0 = 1_000_000 * MS
    cmds = c.run(T0, 50, 0.0, tau_E=1.0)
    assert all(x is not None for x in cmds)
    # The stream stops for 1 s; the joint is found 1 rad away, at rest, under the same 1 N m.
    first = c.sample(T0 + 1050 * MS, 1.0, tau_E=1.0)
    assert first is not None
    assert c.node.q_d == 1.0 and "resumed" in c.node.reference and c.node.resumes == 1
    tail = [x for x in c.run(T0 + 1051 * MS, 30, 1.0, tau_E=1.0) if x is not None]
    peak = max(float(np.max(np.abs(x / TAU_A_MAX))) for x in [first, *tail])
    # The law at rest at q_d = q: the load's feed-forward, ~|J| tau_E = 1 N m, a few % of the limits.
    assert peak < 0.1, f"peak |tau_Am| / tau_A,max = {peak:.3f} after the gap: {first}"
    # Without the gap the same jump is answered from the old reference: Kd 1 rad = 50 N m, saturated.
    d = controller(input_timeout=0.1)
    d.run(T0, 50, 0.0, tau_E=1.0)
    lurch = d.sample(T0 + 50 * MS, 1.0, tau_E=1.0)
    assert lurch is not None and float(np.max(np.abs(lurch / TAU_A_MAX))) > 0.99, lurch
    assert d.node.resumes == 0


def test_the_input_timeout_resumes_at_the_next_sample_and_a_new_reference_is_kept(controller: Any) -> None:
    c = controller(input_timeout=0.05)
    T0 = 5_000 * MS
    c.run(T0, 20, 0.0)
    c.node.last_arrival = c.node._now() - 1.0         # as if no sample came for 1 s of the node clock
    c.node._check_timeout()
    assert c.node.timed_out and np.all(c.sent[-1][1] == 0.0)   # one zero command
    first = c.sample(T0 + 20 * MS, 0.3)                       # contiguous stamps: the timeout alone triggers
    assert first is not None and c.node.q_d == 0.3 and float(np.max(np.abs(first))) < 1e-6
    # A reference published during a stop is the user's set-point: the resume keeps it.
    c.node.last_arrival = c.node._now() - 1.0
    c.node._check_timeout()
    reference(c.node, T0 + 30 * MS, 0.35)
    c.sample(T0 + 31 * MS, 0.3)
    assert c.node.q_d == 0.35 and c.node.resumes == 2


def test_saturation_beyond_its_bound_zeroes_stops_and_resume_restarts_bumplessly(controller: Any) -> None:
    c = controller(saturation_timeout=0.05)
    T0 = 7_000 * MS
    c.run(T0, 5, 0.0)
    reference(c.node, T0 + 5 * MS, 2.0)                 # Kd 2 rad = 100 N m at the output: saturated
    out = c.run(T0 + 5 * MS, 100, 0.0)                   # the joint held fast (blocked)
    sent = [x for x in out if x is not None]
    limited = [x for x in sent if float(np.max(np.abs(x / TAU_A_MAX))) > 0.99]
    assert len(limited) >= 50, f"{len(limited)} limited commands"
    assert np.all(sent[-1] == 0.0), "the last command is zero"
    assert len(sent) <= 53, f"{len(sent)} commands: it kept commanding after the bound (0.05 s = 50 samples)"
    assert "saturation_timeout 0.05 s" in c.node.stopped and "~/resume" in c.node.stopped
    assert c.run(T0 + 105 * MS, 10, 0.0) == [None] * 10   # silent: the driver's command timeout holds
    response = c.node._on_resume(Trigger.Request(), Trigger.Response())
    assert response.success
    again = c.sample(T0 + 115 * MS, 0.0)
    assert again is not None and float(np.max(np.abs(again))) < 1e-6 and c.node.q_d == 0.0 and not c.node.stopped


def test_absurd_stamps_are_refused(controller: Any) -> None:
    c = controller()
    assert c.sample(0, 0.0) is None                       # an unset header (1970)
    assert c.sample((2**31 - 1) * 1_000_000_000, 0.0) is None
    assert c.node.dropped["stale"] == 2
    assert c.sample(3_000 * MS, 0.1) is not None
    reference(c.node, 0, 1.0)
    assert c.node.q_d == 0.1                              # refused: still the start-up hold
    reference(c.node, 3_000 * MS, 0.2)
    reference(c.node, 2_000 * MS, 0.4)                    # older than the last reference: refused
    assert c.node.q_d == 0.2 and "older than the last reference" in c.node.last_drop

