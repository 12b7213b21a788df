"""Where a study's runs execute: a local process pool, or dask.distributed.

Both engines take the run specifications as an iterator and call ``done(spec, rows)`` in
the calling thread as each run finishes, in whatever order; at most ``2 × workers`` runs
are submitted at a time (a 1000-run study keeps a handful of runs in memory), the next
one submitted as one completes (the shape of dask's ``Client.submit`` / ``as_completed``).

* :class:`LocalEngine`: :class:`concurrent.futures.ProcessPoolExecutor` over ``workers``
  processes (spawned: no fork of a process holding threads; one BLAS/OpenMP thread each,
  as on Dask workers). A worker process that dies
  (killed, out of memory) breaks the pool: a new one is made and the runs in flight are
  submitted again; a run that kills its worker :data:`MAX_ATTEMPTS` times is recorded as
  failed.
* :class:`DaskEngine`: the same task on a ``dask.distributed`` cluster: the scheduler at
  ``scheduler`` (``tcp://HOST:PORT``, workers started with ``dask worker``; each must see
  the input paths and have gnss-ins installed), or a ``LocalCluster`` of ``workers``
  single-threaded processes on 127.0.0.1. The scheduler re-runs the tasks of a worker that
  dies; a task that kills workers repeatedly ends as ``KilledWorker`` and is recorded as
  failed. A run computed twice is written once (the results file keys on ``run_id``).
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
from collections.abc import Callable, Iterator
from typing import Any, Protocol

from gnss_ins.study.spec import RunSpec
from gnss_ins.study.tasks import run_task

Rows = list[dict[str, Any]]
Done = Callable[[RunSpec, Rows], None]
MAX_ATTEMPTS = 3
# One thread per worker process for the numeric libraries, as dask's nanny sets for its
# workers: N processes on N cores, not N × (cores) threads fighting over them.
SINGLE_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
# distributed ships without type hints: its calls below carry type: ignore[no-untyped-call]


def failed_rows(spec: RunSpec, error: str) -> Rows:
    """The rows of a run that could not be computed at all (its worker kept dying)."""
    base = {"run": spec.index, "run_id": spec.run_id, "input": spec.drive.label}
    base |= dict(spec.params) | {"seed": spec.seed}
    return [{**base, "estimator": e, "status": "failed", "error": error} for e in spec.estimators]


class Engine(Protocol):
    workers: int

    def run(self, specs: Iterator[RunSpec], done: Done) -> None: ...

    def describe(self) -> str: ...


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)


class LocalEngine:
    """A process pool on this machine (module docstring)."""

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers or default_workers()

    def describe(self) -> str:
        return f"local process pool, {self.workers} workers"

    def _pool(self) -> cf.ProcessPoolExecutor:
        return cf.ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"))

    def run(self, specs: Iterator[RunSpec], done: Done) -> None:
        saved = {k: os.environ.get(k) for k in SINGLE_THREAD_ENV}
        os.environ.update(SINGLE_THREAD_ENV)  # inherited by the workers as they spawn
        try:
            self._run(specs, done)
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v

    def _run(self, specs: Iterator[RunSpec], done: Done) -> None:
        window = 2 * self.workers
        attempts: dict[str, int] = {}
        retry: list[RunSpec] = []
        pool = self._pool()
        inflight: dict[cf.Future[Rows], RunSpec] = {}
        try:
            while True:
                while len(inflight) < window:
                    spec = retry.pop() if retry else next(specs, None)
                    if spec is None:
                        break
                    attempts[spec.run_id] = attempts.get(spec.run_id, 0) + 1
                    inflight[pool.submit(run_task, spec)] = spec
                if not inflight:
                    return
                finished, _ = cf.wait(inflight, return_when=cf.FIRST_COMPLETED)
                broken = False
                for fut in finished:
                    spec = inflight.pop(fut)
                    try:
                        rows = fut.result()
                    except cf.process.BrokenProcessPool:
                        broken = True
                        if attempts[spec.run_id] >= MAX_ATTEMPTS:
                            done(spec, failed_rows(spec, "worker process died on every attempt"))
                        else:
                            retry.append(spec)
                        continue
                    done(spec, rows)
                if broken:  # every run still in flight went down with the pool
                    for fut, spec in inflight.items():
                        fut.cancel()
                        retry.append(spec)
                    inflight.clear()
                    pool.shutdown(wait=True, cancel_futures=True)
                    pool = self._pool()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


class DaskEngine:
    """Runs on dask.distributed (module docstring)."""

    def __init__(self, scheduler: str | None = None, workers: int | None = None) -> None:
        self.scheduler = scheduler
        self.workers = workers or default_workers()

    def describe(self) -> str:
        if self.scheduler:
            return f"dask cluster at {self.scheduler}"
        return f"dask LocalCluster on 127.0.0.1, {self.workers} workers"

    def run(self, specs: Iterator[RunSpec], done: Done) -> None:
        from distributed import Client, LocalCluster, as_completed

        from gnss_ins.errors import InputError

        cluster = None
        try:
            if self.scheduler:
                client = Client(self.scheduler, timeout=30)  # type: ignore[no-untyped-call]
            else:
                cluster = LocalCluster(  # type: ignore[no-untyped-call]
                    n_workers=self.workers,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                )
                client = Client(cluster)  # type: ignore[no-untyped-call]
        except OSError as err:
            raise InputError(
                f"cannot reach the Dask scheduler {self.scheduler or '(local)'}: {err}; start "
                "one with `dask scheduler` and workers with `dask worker tcp://HOST:8786`"
            ) from None
        try:
            n = max(1, len(client.scheduler_info()["workers"])) if self.scheduler else self.workers
            window = 2 * n
            pending: dict[str, RunSpec] = {}
            ac = as_completed()  # type: ignore[no-untyped-call]

            def submit() -> bool:
                spec = next(specs, None)
                if spec is None:
                    return False
                key = f"gnss-ins-run-{spec.run_id}"
                pending[key] = spec
                fut = client.submit(run_task, spec, key=key, pure=False, retries=0)
                ac.add(fut)  # type: ignore[no-untyped-call]
                return True

            while len(pending) < window and submit():
                pass
            for fut in ac:
                spec = pending.pop(fut.key)
                try:
                    rows = fut.result()
                except Exception as err:  # KilledWorker or a lost task: recorded
                    rows = failed_rows(spec, f"{type(err).__name__}: {err}"[:500])
                fut.release()
                done(spec, rows)
                while len(pending) < window and submit():
                    pass
        finally:
            client.close()  # type: ignore[no-untyped-call]
            if cluster is not None:
                cluster.close()
