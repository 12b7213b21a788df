"""Results built once per test session and shared by the pytest-xdist workers.

Each xdist worker has its own session, so a session or module fixture is built once per
worker. :func:`built_once` builds a folder once for the whole ``pytest`` run instead: under
a file lock in a folder of the run (beside the workers' base temporary folders, named by
xdist's id of the run), the first worker to ask builds it and the others wait and read it.
The folder is shared: read it, and write outputs elsewhere (``tmp_path``).
:func:`computed_once` does the same for a value (pickled): each worker reads its own copy.
The lock is ``fcntl.flock`` (POSIX, as the rest of the suite's signals and processes).
"""

from __future__ import annotations

import fcntl
import os
import pickle
import shutil
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TypeVar

import pytest

T = TypeVar("T")


def _run_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """This ``pytest`` run's folder of shared results: beside the workers' base folders,
    named by the run's id (new for every run, even with a ``--basetemp`` kept from one run
    to the next); without xdist, in the session's base folder."""
    base = tmp_path_factory.getbasetemp()
    run_id = os.environ.get("PYTEST_XDIST_TESTRUNUID")
    return base.parent / f"built-once-{run_id}" if run_id else base / "built-once"


@contextmanager
def _locked(path: Path) -> Iterator[None]:
    with path.open("a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def built_once(
    tmp_path_factory: pytest.TempPathFactory, name: str, build: Callable[[Path], None]
) -> Path:
    """The folder ``name``, made by ``build(folder)`` once per run of the tests (read only).

    ``name`` is the key: one name, one way of building it. A build that raised is not
    kept: the next test that asks builds it again (and sees the same error).
    """
    root = _run_root(tmp_path_factory)
    root.mkdir(exist_ok=True)
    folder, done = root / name, root / f"{name}.done"
    with _locked(root / f"{name}.lock"):
        if not done.exists():
            if folder.exists():
                shutil.rmtree(folder)
            folder.mkdir()
            build(folder)
            done.touch()
    return folder


def computed_once(
    tmp_path_factory: pytest.TempPathFactory, name: str, compute: Callable[[], T]
) -> T:
    """``compute()`` once per run of the tests, for all the xdist workers: the value is
    pickled into :func:`built_once`'s folder ``name`` and read back (a copy per worker)."""

    def build(folder: Path) -> None:
        (folder / "value.pickle").write_bytes(pickle.dumps(compute()))

    data = (built_once(tmp_path_factory, name, build) / "value.pickle").read_bytes()
    value: T = pickle.loads(data)  # written by this run of the tests
    return value
