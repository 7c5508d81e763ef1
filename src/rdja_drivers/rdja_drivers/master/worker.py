"""The master's worker: one thread that runs its SDO jobs off the cycle thread, in order.

An SDO transfer waits for the drive's answer, which the cycle thread itself receives: so the SDO the
master needs while its cycle runs (the CSP hold's mode switches, :mod:`.hold`; the error code 0x603F of a
fault that came without an EMCY, :mod:`.fault_query`) runs here, never in the cycle. A job that raises is
reported (:class:`~rdja_drivers.master.report.Reporter`), not lost; :attr:`SdoWorker.busy` says whether
one is queued or running (in lockstep the cycle waits for it: the simulated time does not run on while
the master talks to a drive).
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable

from rdja_drivers.master.report import Reporter

__all__ = ["SdoWorker"]


class SdoWorker:
    """Runs jobs (callables) one after the other in a thread of its own, started at the first."""

    def __init__(self, reporter: Reporter, name: str = "cia402-sdo") -> None:
        self._reporter = reporter
        self._name = name
        self._jobs: queue.SimpleQueue[Callable[[], None] | None] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._pending = 0
        self._idle = threading.Event()
        self._idle.set()
        self._thread: threading.Thread | None = None

    @property
    def busy(self) -> bool:
        """Whether a job is queued or running."""
        return self._pending > 0

    def submit(self, job: Callable[[], None]) -> None:
        """Run ``job`` after the jobs before it."""
        with self._lock:
            self._pending += 1
            self._idle.clear()
            if self._thread is None or not self._thread.is_alive():
                self._thread = threading.Thread(target=self._run, name=self._name, daemon=True)
                self._thread.start()
        self._jobs.put(job)

    def wait_idle(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s until no job is left; whether none is."""
        return self._idle.wait(timeout)

    def stop(self, timeout: float = 2.0) -> None:
        """End the thread after the jobs queued."""
        t = self._thread
        if t is None:
            return
        self._jobs.put(None)
        if t is not threading.current_thread():
            t.join(timeout)
        self._thread = None

    def _run(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            try:
                job()
            except Exception as exc:          # a job reports its own failures; this is one it did not expect
                self._reporter.emit("error", f"an SDO job of the master failed: {type(exc).__name__}: {exc}")
            finally:
                with self._lock:
                    self._pending -= 1
                    if not self._pending:
                        self._idle.set()
