"""One BLAS thread by default, set when the package is imported; a value the user set stays."""

from __future__ import annotations

import os
import subprocess
import sys

PROBE = (
    "import gnss_ins, os, numpy; "
    "print(os.environ['OPENBLAS_NUM_THREADS'], os.environ['OMP_NUM_THREADS'])"
)


def _run(env: dict[str, str]) -> str:
    done = subprocess.run(
        [sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, timeout=60
    )
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_importing_the_package_makes_blas_single_threaded() -> None:
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    assert _run(env) == "1 1"


def test_a_thread_count_the_user_set_is_kept() -> None:
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    assert _run({**env, "OPENBLAS_NUM_THREADS": "3"}) == "3 1"
