"""A node's clean-up that hangs shows where: every thread's stack on stderr after SHUTDOWN_WATCH seconds."""

from __future__ import annotations

import subprocess
import sys

SCRIPT = """
import sys, threading, time
import rdja_msgs_py.node_support as ns
ns.SHUTDOWN_WATCH = 0.3
threading.Thread(target=lambda: time.sleep(5), name="stuck", daemon=True).start()
with ns.shutdown_watch():
    time.sleep({hold})
print("cleaned up")
"""


def _run(hold: float) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", SCRIPT.format(hold=hold)], capture_output=True, text=True,
                          timeout=30, check=False)


def test_a_clean_up_longer_than_the_watch_prints_every_threads_stack_and_goes_on() -> None:
    slow = _run(1.0)
    assert slow.returncode == 0 and "cleaned up" in slow.stdout
    assert "Timeout" in slow.stderr and slow.stderr.count("most recent call first") >= 2   # both threads
    assert "time.sleep" in slow.stderr or "<lambda>" in slow.stderr


def test_a_prompt_clean_up_prints_nothing() -> None:
    quick = _run(0.0)
    assert quick.returncode == 0 and "cleaned up" in quick.stdout and quick.stderr == ""
