"""rdja-calibrate's ROS-free part: the experiment, the bag's data, the regression of eq. 40-41 and its fit.

Importing it (before numpy is loaded, as ``rdja-calibrate`` does) asks OpenBLAS for one thread unless
``OPENBLAS_NUM_THREADS`` is set: the fit's products of tall, thin matrices (10^5 rows, 17 columns) take 2 ms
on one thread and up to a second in OpenBLAS's thread pool on a busy two-core host.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
