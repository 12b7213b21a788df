"""Studies: the same results.csv on every engine, resume, failures, a killed Dask worker.

Dask clusters here listen on 127.0.0.1 only, start and stop inside the test, and every
wait is bounded (the scheduler connection and the cluster start time out).
"""

from __future__ import annotations

import csv
import dataclasses
import os
import signal
from pathlib import Path
from typing import Any

import pytest

from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.config.smoother import load_smoother_config
from gnss_ins.study.engine import DaskEngine, LocalEngine
from gnss_ins.study.run import StudyOptions, StudyPlan, plan_montecarlo, run_study
from gnss_ins.study.spec import DriveSpec, RunSpec

SIM_SMOOTHER = Path(__file__).resolve().parents[2] / "configs" / "smoother-sim.toml"
RUNS = 4


def rows(folder: Path) -> list[dict[str, str]]:
    with (folder / "results.csv").open(newline="") as f:
        out = list(csv.DictReader(f))
    for r in out:
        r.pop("runtime_s")
    return out


@pytest.fixture(scope="module")
def plan() -> StudyPlan:
    """Monte-Carlo over short city drives, calibrated from a simulated circles drive."""
    from gnss_ins.calib.drive import calibrate_recording
    from gnss_ins.config.calib import CalibConfig
    from gnss_ins.config.common import StationaryConfig
    from gnss_ins.sim.simulate import as_read
    from tests.drives import simulated

    circles = as_read(simulated("circles", 150.0))
    cal = calibrate_recording(circles, CalibConfig(), StationaryConfig(), ["circles"])
    opts = StudyOptions(smoother=load_smoother_config(SIM_SMOOTHER), calibration=cal)
    sim = resolve_sim_config("city", duration_s=120.0)
    return plan_montecarlo(sim, RUNS, 11, {}, opts)


@pytest.fixture(scope="module")
def local_result(plan: StudyPlan, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The plan run on two local processes, once for both xdist workers (read only)."""
    from tests.once import built_once

    def build(folder: Path) -> None:
        res = run_study(plan, folder / "study", LocalEngine(2), opts=StudyOptions())
        assert res.computed == RUNS and res.failed_runs == 0

    return built_once(tmp_path_factory, "study-city-120s-seeds-11-14", build) / "study"


def test_local_study_writes_every_output(local_result: Path) -> None:
    got = rows(local_result)
    assert len(got) == 2 * RUNS
    assert [(int(r["run"]), r["estimator"]) for r in got] == sorted(
        (i, e) for i in range(RUNS) for e in ("baseline", "smoother")
    )
    assert {r["seed"] for r in got} == {"11", "12", "13", "14"}

    def metric(name: str, est: str) -> list[float]:
        return [float(r[name]) for r in got if r["estimator"] == est]

    # Against truth, per seed (measured: RMSE 0.70-1.82 m vs 1.14-4.24 m; relative 10 s
    # 0.15-0.49 m vs 1.17-4.41 m: the receiver's correlated error stays in both).
    sm, bl = metric("horizontal_rmse_m", "smoother"), metric("horizontal_rmse_m", "baseline")
    assert max(sm) < 2.2 and all(s < b for s, b in zip(sm, bl, strict=True))
    assert max(metric("relative_10s_rms_m", "smoother")) < 0.6
    assert min(metric("relative_10s_rms_m", "baseline")) > 1.0
    assert max(abs(v) for v in metric("x_c_error_m", "smoother")) < 0.03
    for name in ("summary.csv", "study.toml", "report.html", "figures/error_cdf.png"):
        assert (local_result / name).is_file(), name
    toml = (local_result / "study.toml").read_text()
    assert "run_seeds = [11, 12, 13, 14]" in toml and "[versions]" in toml


@pytest.mark.slow
def test_dask_localcluster_gives_the_same_results(
    plan: StudyPlan, local_result: Path, tmp_path: Path
) -> None:
    out = tmp_path / "dask"
    run_study(plan, out, DaskEngine(None, 2), opts=StudyOptions())
    assert rows(out) == rows(local_result)


@pytest.mark.slow
def test_interrupted_study_resumes_without_recomputing(
    plan: StudyPlan, local_result: Path, tmp_path: Path
) -> None:
    out = tmp_path / "study"
    seen: list[str] = []

    def stop_after_two(spec: RunSpec, _rows: list[dict[str, Any]]) -> None:
        seen.append(spec.run_id)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_study(plan, out, LocalEngine(1), opts=StudyOptions(), on_result=stop_after_two)
    assert len(rows(out)) == 4  # two runs, both estimators: consistent after Ctrl-C
    with (out / "results.csv").open("a") as f:
        f.write("3,torn-line-from-a-kill")  # a kill mid-write leaves a partial line
    again = run_study(plan, out, LocalEngine(1), opts=StudyOptions())
    assert (again.skipped, again.computed) == (2, RUNS - 2)
    assert rows(out) == rows(local_result)
    third = run_study(plan, out, LocalEngine(1), opts=StudyOptions())
    assert (third.skipped, third.computed) == (RUNS, 0)


def test_a_failed_run_is_recorded_and_the_study_goes_on(plan: StudyPlan, tmp_path: Path) -> None:
    bad = dataclasses.replace(
        plan.specs[0], index=RUNS, drive=DriveSpec(paths=(str(tmp_path / "missing.bag"),))
    )
    broken = dataclasses.replace(plan, specs=[*plan.specs[:2], bad])
    res = run_study(broken, tmp_path / "s", LocalEngine(2), opts=StudyOptions())
    assert res.failed_runs == 1 and res.computed == 3
    failed = [r for r in rows(tmp_path / "s") if r["status"] == "failed"]
    assert len(failed) == 2 and all("missing.bag" in r["error"] for r in failed)
    assert all(r["status"] == "ok" for r in rows(tmp_path / "s") if r["run"] != str(RUNS))


def test_another_study_in_the_same_folder_is_refused(plan: StudyPlan, local_result: Path) -> None:
    from gnss_ins.errors import OutputError

    other = dataclasses.replace(plan, specs=plan.specs[:2])
    with pytest.raises(OutputError, match="holds another study"):
        run_study(other, local_result, LocalEngine(1), opts=StudyOptions())


@pytest.mark.slow
def test_killed_dask_worker_loses_and_duplicates_no_row(
    plan: StudyPlan, local_result: Path, tmp_path: Path
) -> None:
    from distributed import Client, LocalCluster

    with (
        LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            timeout=60,
        ) as cluster,
        Client(cluster, timeout=30) as client,
    ):
        pids = list(client.run(os.getpid).values())
        killed: list[int] = []

        def kill_one(_spec: RunSpec, _rows: list[dict[str, Any]]) -> None:
            if not killed:  # the other worker is mid-run: its task is rescheduled
                killed.append(pids[0])
                os.kill(pids[0], signal.SIGKILL)

        out = tmp_path / "dask"
        run_study(
            plan,
            out,
            DaskEngine(cluster.scheduler_address),
            opts=StudyOptions(),
            on_result=kill_one,
        )
    assert killed
    assert rows(out) == rows(local_result)


@pytest.mark.slow
def test_killed_local_worker_loses_and_duplicates_no_row(
    plan: StudyPlan, local_result: Path, tmp_path: Path
) -> None:
    """A pool process killed mid-study breaks the pool: a new one takes the runs in flight."""
    import multiprocessing

    killed: list[int] = []

    def kill_one(_spec: RunSpec, _rows: list[dict[str, Any]]) -> None:
        children = multiprocessing.active_children()
        if not killed and children and children[0].pid is not None:
            killed.append(children[0].pid)
            os.kill(children[0].pid, signal.SIGKILL)

    out = tmp_path / "local"
    res = run_study(plan, out, LocalEngine(2), opts=StudyOptions(), on_result=kill_one)
    assert killed and res.failed_runs == 0
    assert rows(out) == rows(local_result)


def test_a_file_drive_s_reading_goes_back_once_per_worker(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The reader's counts of a drive read from files come back with the first run of a
    worker on it, in one row; later runs on the cached drive carry only read_dropped."""
    from gnss_ins.config.baseline import BaselineConfig
    from gnss_ins.io.sample import make_sample_recording
    from gnss_ins.io.writer import write_bag
    from gnss_ins.study import tasks

    bag = tmp_path / "d.bag"
    write_bag(make_sample_recording(20.0), bag, "ros1")
    monkeypatch.setattr(tasks, "_CACHE", type(tasks._CACHE)())
    monkeypatch.setitem(tasks.ESTIMATORS, "smoother", lambda _s, _d: {"x": 1})
    monkeypatch.setitem(tasks.ESTIMATORS, "baseline", lambda _s, _d: {"x": 2})
    drive = DriveSpec(paths=(str(bag),))
    specs = [
        RunSpec(
            i, "outage", drive, (), None, (), load_smoother_config(None), BaselineConfig(), None
        )
        for i in range(3)
    ]
    runs = [tasks.run_task(s) for s in specs]
    carried = [[("reading" in r) for r in rows] for rows in runs]
    assert carried == [[True, False], [False, False], [False, False]]
    assert runs[0][0]["reading"]["streams"][0]["role"] in {"imu", "gnss", "mag"}
    assert all(r["read_dropped"] == 0 and r["status"] == "ok" for rows in runs for r in rows)


def test_a_failed_rows_error_says_where_an_unexpected_one_was_raised() -> None:
    """The tool's own errors (bad input, a singular system) by their message alone; any
    other by its class, message and the file, line and function that raised it."""
    from gnss_ins.errors import InputError
    from gnss_ins.study.tasks import error_text

    def broken() -> None:
        raise RuntimeError("an event bound to a different loop\nsecond line")

    try:
        broken()
    except RuntimeError as err:
        text = error_text(err)
    assert text.startswith("RuntimeError: an event bound to a different loop second line (at ")
    assert "test_study.py:" in text and text.endswith(" in broken)")
    assert error_text(InputError("no such file: x.bag")) == "InputError: no such file: x.bag"
