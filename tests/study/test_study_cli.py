"""``gnss-ins study`` from the command line: a sweep on a simulated drive, bad input, drive1."""

from __future__ import annotations

import csv
import tomllib
from pathlib import Path

import pytest

from gnss_ins.cli import main
from gnss_ins.runs.simulate import simulate_command
from tests.drives import CITY_RUN_OUTAGE, Drives


def results(folder: Path) -> list[dict[str, str]]:
    with (folder / "results.csv").open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def sim_drives(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("sim")
    simulate_command(root / "circles", scenario="circles", duration_s=150.0, seed=2)
    simulate_command(root / "city", scenario="city", duration_s=120.0, seed=3)
    return root


def test_sweep_on_a_simulated_drive_scores_against_its_truth(
    sim_drives: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    grid = tmp_path / "grid.toml"
    grid.write_text("[nhc]\nsigma_lateral_mps = [0.03, 0.3]\n")
    out = tmp_path / "study"
    argv = [
        "study", "sweep", str(grid), str(sim_drives / "city" / "drive.bag"), "-o", str(out),
        "--calib-from", str(sim_drives / "circles" / "drive.bag"), "--workers", "1", "--quiet",
        "--config", "configs/smoother-sim.toml", "--truth", str(sim_drives / "city" / "truth.csv"),
    ]  # fmt: skip
    assert main(argv) == 0
    got = results(out)
    assert [(r["nhc.sigma_lateral_mps"], r["estimator"]) for r in got] == [
        ("0.03", "baseline"), ("0.03", "smoother"), ("0.3", "baseline"), ("0.3", "smoother")
    ]  # fmt: skip
    assert all(r["status"] == "ok" and float(r["horizontal_rmse_m"]) > 0 for r in got)
    sm = {r["nhc.sigma_lateral_mps"]: r for r in got if r["estimator"] == "smoother"}
    assert sm["0.03"]["horizontal_rmse_m"] != sm["0.3"]["horizontal_rmse_m"]  # the grid acts
    assert (out / "figures" / "horizontal_rmse_m_vs_nhc_sigma_lateral_mps.png").is_file()
    assert (out / "calib.json").is_file()
    assert "4 runs" not in capsys.readouterr().err  # --quiet: no bar
    assert main(argv) == 0  # repeated: nothing recomputed
    assert "0 computed now, 2 already done" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["montecarlo", "--vary", "gnss.rate_hz"], "expected KEY=V1,V2"),
        (["montecarlo", "--vary", "gnss.no_such_key=1,2"], "unknown key gnss.no_such_key"),
        (["montecarlo", "--runs", "0"], "--runs 0"),
        (["outage", "missing.bag", "--durations", "10,x"], "--durations"),
        (["outage", "x.bag", "--scheduler", "tcp://127.0.0.1:1"], "--scheduler needs"),
    ],
)
def test_bad_input_is_one_line_exit_2(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["study", *args, "-o", str(tmp_path / "s"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


@pytest.mark.slow
@pytest.mark.real
def test_drive1_outage_study_aligns_each_estimator(real_dir: Path, tmp_path: Path) -> None:
    """drive1's puck delivers fixes ~0.6 s late: the baseline (IMU time, no latency model)
    is aligned by ~0.6 s, the smoother (which estimates the latency) by ~0."""
    team = real_dir / "freecode23-2024-03-24"
    out = tmp_path / "study"
    argv = [
        "study", "outage", str(team / "drive1" / "drive1.bag"), "--durations", "30",
        "--windows", "1", "-o", str(out), "--workers", "1", "--quiet", "--calib-from",
        str(team / "circles" / "circle_imu.bag"), str(team / "circles" / "circle_gps.bag"),
    ]  # fmt: skip
    assert main(argv) == 0
    b, s = results(out)
    assert (b["estimator"], s["estimator"]) == ("baseline", "smoother")
    assert 0.55 < float(b["time_offset_s"]) < 0.7  # measured 0.60-0.66
    assert abs(float(s["time_offset_s"])) < 0.05  # measured -0.02..-0.01
    assert float(s["withheld_median_m"]) < float(b["withheld_median_m"]) / 3
    assert int(s["withheld_n"]) == int(b["withheld_n"]) == 30
    # the smoother's own prediction of the withheld fixes is scored too (tune's score);
    # the baseline states no σ and no correlated error: no prediction
    # (measured with the default, --noise auto; with the shipped σ as written 2.306 / 0.939
    # m / 0.611)
    assert float(s["withheld_nll"]) == pytest.approx(1.64, abs=0.1)  # measured 1.639
    assert float(s["prediction_median_m"]) == pytest.approx(0.59, abs=0.06)  # measured 0.594
    assert float(s["error_over_sigma_rms"]) == pytest.approx(0.50, abs=0.05)  # measured 0.497
    assert b["withheld_nll"] == "" and b["error_over_sigma_rms"] == ""
    study = tomllib.loads((out / "study.toml").read_text())
    (window,) = study["plan"]["placement"][0]["windows"]
    assert window == {"window": 0, "start_s": float(s["start_s"]), "duration_s": 30.0}
    assert main(argv) == 0  # repeated: study.toml read back, nothing recomputed


def test_a_drive_is_read_once_per_worker(sim_drives: Path) -> None:
    from gnss_ins.study.spec import DriveSpec
    from gnss_ins.study.tasks import load_drive

    city = sim_drives / "city"
    spec = DriveSpec(paths=(str(city / "drive.bag"),), truth=str(city / "truth.csv"))
    first = load_drive(spec)
    again = DriveSpec(paths=spec.paths, truth=spec.truth)
    assert load_drive(again) is first  # an equal spec: the cached drive, not read again
    assert first.truth is not None and first.truth_params is not None
    assert load_drive(DriveSpec(paths=spec.paths)) is not first  # other options: read


@pytest.mark.slow
def test_smooth_takes_a_read_recording(drives: Drives, city_run: Path, tmp_path: Path) -> None:
    """The smoother and its baseline comparison run on one read recording, as from files
    (the session's ``city_run``, read only)."""
    import json

    from gnss_ins.io.load import load_recording
    from gnss_ins.runs.smooth import run_smooth

    bag = drives.bag("city", 150.0)
    kw = {
        "calib_from": [drives.bag("circles", 150.0)],
        "outages": [CITY_RUN_OUTAGE],
        "truth": drives.folder("city", 150.0) / "truth.csv",
    }  # as city_run was made from the files
    a = json.loads((city_run / "summary.json").read_text())
    b = run_smooth(load_recording([bag]), tmp_path / "b", **kw)  # type: ignore[arg-type]
    ca = json.loads((city_run / "comparison.json").read_text())
    cb = json.loads((tmp_path / "b" / "comparison.json").read_text())
    assert ca == cb and ca["withheld_fix_error_m"]["n"] == 20
    assert a["x_c_m"] == b.summary["x_c_m"]
    assert b.summary["inputs"]["drive"] == a["inputs"]["drive"] == [str(bag)]
