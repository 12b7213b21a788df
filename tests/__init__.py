"""The tests; importing this package first makes the numeric libraries single-threaded."""

import os

# One BLAS thread per test process, set before numpy loads OpenBLAS: `make test` runs two
# workers on two cores, and OpenBLAS's spinning threads on an oversubscribed machine made a
# 3597 × 2194 QR take 37 s of wall time instead of 2 s (the study's workers do the same:
# study/engine.py SINGLE_THREAD_ENV). Here, in the package every test module and
# conftest is imported through, so it comes first; the workers of pytest-xdist inherit it.
for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")
