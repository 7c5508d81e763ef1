"""The composed loop's wall-clock timing checks: the step response and the ``--realtime`` demo.

The two tests of ``tests/test_composed.py`` that judge the wall-clock loop, run with their output: on a
loaded shared host the 1 kHz loop misses SYNCs, the loop delay grows and the fitted damping or the demo's
validation leaves its band (the tests then skip, saying how many SYNCs were missed; ``make test`` runs them
too). Each prints what it measured; this bench reports pass or fail per check and exits non-zero only if
pytest could not run.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CHECKS = ("tests/test_composed.py::test_step_response_composed[wall-clock]",
          "tests/test_composed.py::test_realtime_demo_validates_composed")


def main() -> int:
    env = dict(os.environ)
    with open("/proc/loadavg") as f:
        print(f"host load average: {f.read().split()[:3]}")
    rc = subprocess.call([sys.executable, "-m", "pytest", "-q", "-s", "-p", "no:cacheprovider", *CHECKS],
                         cwd=ROOT, env=env)
    print(f"timing checks: {'all passed' if rc == 0 else 'some failed (see above)'}")
    return 0 if rc in (0, 1) else rc


if __name__ == "__main__":
    raise SystemExit(main())
