"""What the reader dropped reaches every command that used the data, not only ``smooth`` and
``baseline`` (tests/test_reading_carried.py): ``calibrate``, ``allan``, ``tune``, ``study``
and ``eval`` write the counts (:func:`gnss_ins.recording.reading_summary`) in their JSON,
print them as ``smooth`` does and show them in their report. The inputs are short
synthetic recordings with single-sample IMU glitches, which the reader drops and counts."""

from __future__ import annotations

import csv
import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from gnss_ins.allan.model import rest_gaps
from gnss_ins.calib.magcal import load_calibration
from gnss_ins.cli import main
from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.recording import reading_summary
from gnss_ins.sim.simulate import as_read, simulate, write_simulation
from tests.bagfactory import ImuRow, lab_rows, write_lab_bag

GLITCHES = 3  # single samples of 140 m/s² the simulator puts in each drive
SIM_CONFIG = "configs/smoother-sim.toml"


def _simulated(root: Path, kind: str, seed: int) -> Path:
    """60 s of ``kind`` with :data:`GLITCHES` glitches; its folder (drive.bag, truth.csv)."""
    cfg = resolve_sim_config(kind, duration_s=60.0, seed=seed)
    cfg = dataclasses.replace(cfg, imu=dataclasses.replace(cfg.imu, glitch_count=GLITCHES))
    return write_simulation(simulate(cfg), root / kind)["bag"].parent


@pytest.fixture(scope="module")
def sims(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("sim")
    _simulated(root, "circles", 2)
    _simulated(root, "city", 3)
    return root


@pytest.fixture(scope="module")
def calib(sims: Path) -> Path:
    out = sims / "calib.json"
    assert main(["calibrate", str(sims / "circles" / "drive.bag"), "-o", str(out)]) == 0
    return out


def _imu_line(n: int) -> str:
    """The console's line for the simulated IMU of ``n`` messages (as smooth prints it)."""
    return (
        f"read imu /imu/data: {n - GLITCHES} samples of {n} messages; "
        f"imu_glitches_dropped {GLITCHES}"
    )


def test_calibrate_writes_and_prints_the_counts(
    sims: Path, calib: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = json.loads(calib.read_text())
    reading = data["reading"]
    assert reading["dropped"] == {"imu": GLITCHES, "mag": 0, "gps": 0}
    (imu,) = [s for s in reading["streams"] if s["role"] == "imu"]
    assert imu["counts"]["imu_glitches_dropped"] == GLITCHES
    assert any("single-sample IMU glitches dropped" in n for n in reading["notes"])
    assert load_calibration(calib).details["reading"] == reading  # calib.json still reads
    out = sims / "again.json"
    argv = ["calibrate", str(sims / "circles" / "drive.bag"), "-o", str(out), "--quiet"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert _imu_line(imu["messages"]) in text and "read note: " in text


def _rest_bag(path: Path) -> Path:
    """20 s at rest (40 Hz, noisy gyro), two accelerometer glitches at 7.5 and 12.5 s."""
    rng = np.random.default_rng(3)
    bag = lab_rows(n_imu=800, n_gps=20)
    for i, r in enumerate(bag.imu):
        gyro = tuple(round(float(v), 5) for v in rng.normal(0.0, 0.002, 3))
        accel = (140.0, 0.1, -9.81) if i in (300, 500) else r.accel_frd
        bag.imu[i] = ImuRow(r.recv_ns, r.header_ns, accel_frd=accel, gyro_frd=gyro)
    return write_lab_bag(path, bag)


def test_allan_counts_the_read_and_warns_of_gaps_at_rest(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = _rest_bag(tmp_path / "rest.bag")
    out, plots = tmp_path / "noise.toml", tmp_path / "plots"
    assert main(["allan", str(bag), "-o", str(out), "--plots", str(plots), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "read imu /imu: 798 samples of 800 messages; imu_glitches_dropped 2" in text
    gap = f"{bag}: 2 IMU samples missing inside the rest data, in 2 gap(s) at 7.50, 12.50 s"
    assert f"warning: {gap}" in text
    doc = json.loads((plots / "allan.json").read_text())
    assert doc["reading"][str(bag)]["dropped"]["imu"] == 2
    assert any(w.startswith(gap) for w in doc["warnings"])
    assert "# Reading left out messages or rows (rest.bag 2)" in out.read_text()
    page = (plots / "report.html").read_text(encoding="utf-8")
    assert f"Reading: {bag}" in page and "imu_glitches_dropped 2" in page
    assert "2 IMU samples missing inside the rest data" in page
    assert "the reader dropped 2 IMU samples of the recording" in page


def test_rest_gaps_counts_only_the_gaps_inside_the_rest() -> None:
    stamps = np.arange(1000, dtype=np.int64) * 25_000_000  # 40 Hz
    stamps = np.delete(stamps, [100, 101, 102, 700])  # 3 missing at 2.5 s, 1 at 17.5 s
    assert rest_gaps(stamps, None, "d") is not None
    mask = np.ones(len(stamps), dtype=bool)
    mask[600:] = False  # the car moves after 15 s: the gap at 17.5 s is not in the rest
    said = rest_gaps(stamps, mask, "d")
    assert said is not None and said.startswith("d: 3 IMU samples missing inside the rest")
    assert "in 1 gap(s) at 2.50 s (the reader dropped none: missing in the recording)" in said
    assert rest_gaps(np.arange(500, dtype=np.int64) * 25_000_000, None, "d") is None


def test_tune_carries_the_counts(
    sims: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = sims / "city" / "drive.bag"
    out, rep = tmp_path / "tuned.toml", tmp_path / "report"
    argv = [
        "tune", str(bag), "-o", str(out), "--report", str(rep), "--params", "nhc",
        "--windows", "1", "--folds", "1", "--duration", "10", "--refine-runs", "0",
        "--workers", "1", "--quiet", "--config", SIM_CONFIG,
    ]  # fmt: skip
    assert main(argv) == 0
    text = capsys.readouterr().out
    reading = json.loads((rep / "report.json").read_text())["reading"]
    assert reading["dropped"]["imu"] == GLITCHES
    n = next(s["messages"] for s in reading["streams"] if s["role"] == "imu")
    assert _imu_line(n) in text
    assert f"# Reading left out {GLITCHES} messages or rows of the drive (imu {GLITCHES})" in (
        out.read_text()
    )


def test_study_results_carry_the_dropped_total(
    sims: Path, calib: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = sims / "city" / "drive.bag"
    out = tmp_path / "study"
    argv = [
        "study", "outage", str(bag), "--durations", "10", "--windows", "1", "-o", str(out),
        "--calib", str(calib), "--workers", "1", "--quiet", "--config", SIM_CONFIG,
    ]  # fmt: skip
    assert main(argv) == 0
    text = capsys.readouterr().out
    with (out / "results.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert [(r["estimator"], r["status"], r["read_dropped"]) for r in rows] == [
        ("baseline", "ok", str(GLITCHES)),
        ("smoother", "ok", str(GLITCHES)),
    ]
    reading = json.loads((out / "reading.json").read_text())[str(bag)]
    assert reading["dropped"]["imu"] == GLITCHES
    n = next(s["messages"] for s in reading["streams"] if s["role"] == "imu")
    assert _imu_line(n) in text
    assert "the reader left messages or samples out of the drive of 1 run(s)" in text
    page = (out / "report.html").read_text(encoding="utf-8")
    assert f"Reading: {bag}" in page and f"imu_glitches_dropped {GLITCHES}" in page


def test_a_simulated_drive_read_without_a_bag_counts_its_glitches() -> None:
    """A Monte Carlo study's drives (as_read): the glitches dropped are counted, so its
    results.csv's read_dropped is not 0."""
    cfg = resolve_sim_config("city", duration_s=20.0, seed=5)
    cfg = dataclasses.replace(cfg, imu=dataclasses.replace(cfg.imu, glitch_count=2))
    rec = as_read(simulate(cfg))
    reading = reading_summary(rec.report)
    assert reading["dropped"] == {"imu": 2}
    assert reading["streams"][0]["counts"] == {"imu_glitches_dropped": 2}
    assert rec.imu is not None and reading["streams"][0]["samples"] == len(rec.imu)


def test_a_simulated_drive_read_with_keep_keeps_its_glitches() -> None:
    """``read.imu_glitches = "keep"`` holds for a study's simulated drives too (the run's
    read config reaches as_read): every sample kept, the glitches counted as kept."""
    from gnss_ins.config.common import Config, ReadConfig

    cfg = resolve_sim_config("city", duration_s=20.0, seed=5)
    result = simulate(dataclasses.replace(cfg, imu=dataclasses.replace(cfg.imu, glitch_count=2)))
    rec = as_read(result, Config(read=ReadConfig(imu_glitches="keep")))
    reading = reading_summary(rec.report)
    assert reading["dropped"] == {"imu": 0}
    assert reading["streams"][0]["counts"] == {"imu_glitches_kept": 2}
    assert rec.imu is not None and result.recording.imu is not None
    assert len(rec.imu) == len(result.recording.imu)


def test_eval_carries_the_runs_counts(
    sims: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A run folder (summary.json with its reading, the truth as the trajectory)."""
    truth = sims / "city" / "truth.csv"
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(truth, run / "trajectory.csv")
    reading = {
        "streams": [
            {
                "role": "imu",
                "source": "drive.bag",
                "topic": "/imu/data",
                "messages": 2401,
                "samples": 2398,
                "rate_hz": 40.0,
                "decisions": {},
                "counts": {"imu_glitches_dropped": GLITCHES},
            }
        ],
        "dropped": {"imu": GLITCHES},
        "notes": ["3 single-sample IMU glitches dropped"],
        "warnings": ["the field is 17 µT"],
    }
    origin = json.loads((sims / "city" / "truth.json").read_text())["origin"]
    summary = {"estimator": "smoother", "origin": origin, "reading": reading}
    (run / "summary.json").write_text(json.dumps(summary))
    assert main(["eval", str(run), "--truth", str(truth)]) == 0
    text = capsys.readouterr().out
    assert _imu_line(2401) in text and "read note: 3 single-sample" in text
    assert "warning: reading: the field is 17 µT" in text
    assert json.loads((run / "eval.json").read_text())["reading"] == reading


def test_smooth_calibrating_from_circles_carries_their_counts(
    sims: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--calib-from``: the circles are read by ``smooth`` (and its baseline) too."""
    out = tmp_path / "run"
    argv = [
        "smooth", str(sims / "city" / "drive.bag"), "--calib-from",
        str(sims / "circles" / "drive.bag"), "-o", str(out), "--quiet", "--config", SIM_CONFIG,
    ]  # fmt: skip
    assert main(argv) == 0
    text = capsys.readouterr().out
    for folder in (out, out / "baseline"):
        s = json.loads((folder / "summary.json").read_text())
        assert s["reading"]["dropped"]["imu"] == GLITCHES  # the drive's
        assert s["calibration_reading"]["dropped"]["imu"] == GLITCHES  # the circles'
        page = (folder / "report.html").read_text(encoding="utf-8")
        assert "Reading: the circles" in page
    n = next(x["messages"] for x in s["calibration_reading"]["streams"] if x["role"] == "imu")
    circles = _imu_line(n).replace("/imu/data:", "/imu/data (of the circles):")
    assert circles in text and "read note (of the circles): " in text
    assert json.loads((out / "calib.json").read_text())["reading"] == s["calibration_reading"]
