"""One thread for the numeric libraries of a command's process, unless the user chose.

OpenBLAS (numpy's and SciPy's) reads its thread count once, when it loads, so this module
acts on import and :mod:`gnss_ins.cli` imports it before anything loads numpy. The solve's
linear algebra is small blocks, a narrow band and tall thin products, where OpenBLAS's
threads cost more than they give, and much more on a shared machine: on the 60-minute
simulated drive (``benchmarks/smoother_speed.py``, 2 cores) ``--noise auto`` took 23.2 s
wall / 28.2 s CPU with OpenBLAS's default threads, 22.1 / 18.0 s with one, idle; at load 3
one product of the redundancy's (64 800 × 14 by 64 800 × 80) took 0.1-0.3 s with them and
0.02 s with one. A thread count the user set (``OPENBLAS_NUM_THREADS``, ``GOTO_NUM_THREADS``
or ``OMP_NUM_THREADS``) is left as it is; the study's workers set theirs themselves.
"""

from __future__ import annotations

import os

SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
CHOSEN = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def one_thread_unless_chosen() -> None:
    """Set :data:`SINGLE_THREAD_ENV` unless one of :data:`CHOSEN` is set (before numpy)."""
    if not any(k in os.environ for k in CHOSEN):
        os.environ.update(SINGLE_THREAD_ENV)


one_thread_unless_chosen()
