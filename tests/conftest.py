"""Fixtures of the system tests: each test's ROS graph on a domain of its own, DDS on loopback.

``make test`` runs them on two pytest-xdist workers with ``--dist loadgroup``: the tests marked
``background`` (lockstep graphs, which have no deadline, and offline fits of bags) on one, every other test
on the other, one at a time, so that a wall-clock test never shares the host with another one. The
background worker runs at nice ``BACKGROUND_NICE`` (its node processes inherit it): whatever it computes
gives way to the wall-clock graph beside it.
"""

from __future__ import annotations

import os
from collections.abc import Generator, Iterator
from pathlib import Path

import pytest

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")

from rdja_testing import Graph, Probe, domain_lease

#: Linux nice of the worker that runs the background tests (and of every process it starts).
BACKGROUND_NICE = 10


@pytest.fixture(autouse=True)
def background_priority(request: pytest.FixtureRequest) -> None:
    """A background test on a worker of its own (xdist, two or more workers) lowers that worker's priority
    to BACKGROUND_NICE, once: the worker runs only that group."""
    if (request.node.get_closest_marker("background") and int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1")) > 1
            and os.getpriority(os.PRIO_PROCESS, 0) < BACKGROUND_NICE):
        os.setpriority(os.PRIO_PROCESS, 0, BACKGROUND_NICE)


@pytest.fixture
def ros_domain() -> Iterator[int]:
    """A ROS_DOMAIN_ID no other test graph on this machine holds."""
    with domain_lease() as domain:
        yield domain


@pytest.fixture
def graph(ros_domain: int, tmp_path: Path, request: pytest.FixtureRequest) -> Iterator[Graph]:
    """Node processes started by the test; stopped with SIGINT at the end, logs printed on failure."""
    g = Graph(ros_domain, tmp_path)
    yield g
    g.stop()
    rep = getattr(request.node, "rep_call", None)
    if rep is not None and rep.failed:
        print(g.dump_logs())


@pytest.fixture
def probe(ros_domain: int) -> Iterator[Probe]:
    """A test-side rclpy node on the graph's domain."""
    p = Probe(ros_domain)
    yield p
    p.close()


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Two xdist groups: ``background`` tests beside the ``foreground`` ones, each group in turn."""
    for item in items:
        group = "background" if item.get_closest_marker("background") else "foreground"
        item.add_marker(pytest.mark.xdist_group(group))


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item: pytest.Item,
                             call: pytest.CallInfo[None]) -> Generator[None, pytest.TestReport, pytest.TestReport]:
    rep = yield
    setattr(item, f"rep_{rep.when}", rep)
    return rep
