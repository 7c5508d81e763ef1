"""The composed container: driver, estimator and controller of one mechanism in one process.

Importing it (before numpy is loaded, as ``composed_stack`` does) asks OpenBLAS for one thread unless
``OPENBLAS_NUM_THREADS`` is set: its worker threads spin after each call the 1 kHz cycle makes, which cost
about a third of a core of this two-core host for nothing (its matrices are 2 x 2 to 5 x 5).
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
