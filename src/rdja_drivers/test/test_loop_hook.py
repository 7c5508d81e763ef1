"""The composed loop's hook of the master (``install_loop``), in lockstep over the synchronous simulation bus:
at each SYNC the loop's update gets the sample (with the driver's hold state), its command is taken at once
(it answers that very sample: on time), then ``on_sample``, then the loop's observers; a loop that fails is
reported and the cycle goes on."""

from __future__ import annotations

import itertools
import threading

from rdja_drivers.hardware import load_hardware
from rdja_drivers.master import BusConfig, Cia402Master, MasterCounters, Sample
from rdja_drivers.sim.simulated_hardware import SimulatedHardware
from rdja_drivers.sim.sync_bus import SyncSimulation
from rdja_msgs_py.loop import Command, DriveHold

HW = load_hardware("nagai2011")


class Loop:
    """A PD loop on actuator 1 that records what it is called with, in order."""

    def __init__(self, calls: list[tuple[str, object]]) -> None:
        self.calls = calls
        self.fail_at = -1
        self.updates = 0

    def update(self, sample: Sample) -> Command | None:
        self.updates += 1
        self.calls.append(("update", sample))
        if self.updates == self.fail_at:
            raise RuntimeError("a step that failed")
        return Command((0.2 - 5.0 * sample.position[0], -0.5 * sample.velocity[1]), sample.stamp_ns)

    def observe(self) -> None:
        self.calls.append(("observe", None))


def test_each_sync_runs_update_then_takes_its_command_then_on_sample_then_observe() -> None:
    sync = SyncSimulation(SimulatedHardware(HW, "test-loop-hook", 0.001, lockstep=True))
    sync.start()
    calls: list[tuple[str, object]] = []
    done = threading.Event()

    def on_sample(s: Sample) -> None:
        calls.append(("on_sample", s))
        # From the first command the drives applied (how many SYNCs the bring-up takes depends on the host's
        # speed: enable() waits in wall-clock time while the lockstep cycle runs free), 1000 SYNCs, with one
        # failing update among them.
        if not seen and m.counters.commands_on_time > 0:
            seen.append((m.counters, loop.updates))
            loop.fail_at = loop.updates + 300
        elif len(seen) == 1 and loop.updates == seen[0][1] + 1000:
            seen.append((m.counters, loop.updates))
            done.set()

    seen: list[tuple[MasterCounters, int]] = []
    loop = Loop(calls)
    m: Cia402Master
    m = Cia402Master(HW, BusConfig("virtual", "test-loop-hook"), lockstep=True, on_sample=on_sample,
                     bus_factory=sync.open_bus)
    m.install_loop(loop)
    try:
        m.configure()
        m.enable()
        assert done.wait(30.0)
    finally:
        m.shutdown()
        sync.stop()
    (c0, u0), (c1, u1) = seen
    kinds = [k for k, _ in calls[:3 * u1]]
    assert kinds[:3] == ["update", "on_sample", "observe"] and kinds == kinds[:3] * u1      # the order, each SYNC
    samples = [s for k, s in calls if k == "update"]
    assert all(s is o for (k, s), (_, o) in itertools.pairwise(calls) if k == "update")     # the same sample
    holds = [s.hold for s in samples if isinstance(s, Sample)]
    assert all(isinstance(h, DriveHold) and h.hardware_id == "nagai2011" and h.stop_reaction == "hold" for h in holds)
    assert all(h.reason == "holding position until the first command" for h in holds if h.holding)   # (start-up)
    assert not holds[-1].holding and holds[-1].reason == ""                              # following the loop
    assert c1.commands - c0.commands == u1 - u0 - 1        # every update's command taken (the failed one none)
    # on time: each answers the sample just published (but the SYNC after the failed update: the one before)
    assert c1.commands_on_time - c0.commands_on_time == u1 - u0 - 1 and c1.commands_late == 1 and not m.fault
    assert m.reporter.last_error == "the control loop failed: RuntimeError: a step that failed"
    position = [s.position[0] for s in samples if isinstance(s, Sample)]
    assert max(abs(q) for q in position) > 1e-3             # the loop's torque moved actuator 1
