"""gnss-ins: smoothing low-cost IMU + GNSS car drives with GTSAM, against the classic baseline."""

import os

__version__ = "0.1.0"

# One BLAS thread, set before numpy loads OpenBLAS (this package is imported before any of
# its modules): the solves are banded and blocked, and a second BLAS thread spinning beside a
# busy core doubled the wall time of a 10-min `smooth` under load (19.8-21.5 s against
# 9.7-10.9 s, the same numbers) and cost CPU when idle. A value the user set is kept.
for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")
