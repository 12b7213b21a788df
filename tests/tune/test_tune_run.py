"""``gnss-ins tune`` end to end on a short simulated drive; the pieces on known numbers."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from gnss_ins.cli import main
from gnss_ins.config.smoother import SmootherConfig, load_smoother_config
from gnss_ins.errors import ConfigError
from gnss_ins.runs.simulate import simulate_command
from gnss_ins.tune.run import starting_config
from gnss_ins.tune.search import run_count


@pytest.fixture(scope="module")
def city(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("sim")
    simulate_command(root / "city", scenario="city", duration_s=240.0, seed=3)
    return root / "city" / "drive.bag"


@pytest.mark.slow
def test_tune_on_a_simulated_drive(
    city: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out, rep = tmp_path / "tuned.toml", tmp_path / "report"
    argv = [
        "tune", str(city), "-o", str(out), "--report", str(rep), "--params", "nhc,gnss_white",
        "--windows", "2", "--folds", "2", "--duration", "20", "--refine-runs", "2",
        "--workers", "1", "--truth", str(city.parent / "truth.csv"),
    ]  # fmt: skip
    assert main(argv) == 0
    text = capsys.readouterr()
    assert f"at most {2 * run_count(2, 2)} runs" in text.err  # said before the first run
    data = json.loads((rep / "report.json").read_text())
    assert data["runs"] <= run_count(2, 2) and data["score"] == "withheld_nll"
    choose = {w["start_s"] for w in data["choose_windows"]}
    assert {w["fold"] for w in data["choose_windows"]} == {0, 1}
    report = {w["start_s"] for w in data["report_windows"]}
    assert len(choose) == 4 and len(report) == 2 and not choose & report  # honest folds
    scores = [t["score"] for t in data["trials"]]
    assert data["chosen_score"] == min(scores)
    assert all(math.isfinite(s) and 0.0 < s < 10.0 for s in scores)  # NLL, nats per fix
    assert [p["scale"] for p in data["profiles"]["nhc"]] == pytest.approx([0.25, 0.5, 1, 2, 4])
    for which in ("start", "tuned"):
        h = data["held_out"][which]
        assert 0.0 < h["withheld_median_m"] < 5.0 and h["withheld_n"] >= 30
        assert 0.0 < h["prediction_median_m"] < 5.0 and 0.0 < h["withheld_nll"] < 10.0
        assert 0.2 < h["error_over_sigma_rms"] < 5.0
        assert h["relative_10s_rms_m"] > 0.0  # the drive's truth scores it too
    assert (rep / "profiles.png").stat().st_size > 10_000
    cfg = load_smoother_config(out)  # a valid smoother config
    lines = out.read_text().splitlines()
    nhc = next(ln for ln in lines if ln.startswith("sigma_lateral_mps"))
    ratio = data["chosen"]["nhc"] * data["level"]
    assert cfg.nhc.sigma_lateral_mps == pytest.approx(0.15 * ratio, rel=1e-3)
    assert ("tuned (×" in nhc) if abs(ratio - 1) > 1e-9 else ("kept by the search" in nhc)
    assert 0.1 < data["level"] < 10.0 and len(data["level_rounds"]) == 2
    assert "default" in nhc
    d = SmootherConfig()
    # imu not searched here: only the level moves it; τ is not levelled
    assert cfg.imu.gyro_noise_density_radps_rthz == pytest.approx(
        d.imu.gyro_noise_density_radps_rthz * data["level"], rel=1e-3
    )
    assert cfg.imu.integration_sigma == d.imu.integration_sigma
    assert cfg.gnss.correlation_time_s == d.gnss.correlation_time_s
    assert main(argv) == 2  # the output exists
    assert "exists; give --overwrite" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--params", "nhcc"], "unknown parameter 'nhcc'"),
        (["--windows", "0"], "--windows 0"),
        (["--windows", "20", "--duration", "30"], "overlap on this drive"),
        (["--folds", "0"], "--folds 0"),
        (["--duration", "-1"], "--duration -1"),
        (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler needs --engine dask"),
    ],
)
def test_bad_tune_options(
    city: Path, tmp_path: Path, extra: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["tune", str(city), "-o", str(tmp_path / "t.toml"), "--quiet", *extra]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (tmp_path / "t.toml").exists()


def test_tune_refuses_a_config_that_scales_the_sigma_itself(
    city: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "auto.toml"
    cfg.write_text('[noise]\nmode = "auto"\n', encoding="utf-8")
    argv = ["tune", str(city), "-o", str(tmp_path / "t.toml"), "--config", str(cfg), "--quiet"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert 'mode = "auto"' in err and "Traceback" not in err and len(err.splitlines()) == 1


def test_tune_runs_its_sigma_as_written_unless_the_file_asks_for_auto(tmp_path: Path) -> None:
    from gnss_ins.commands.tune import tuned_noise_mode
    from gnss_ins.config.smoother import read_smooth_config

    assert SmootherConfig().noise.mode == "auto"  # the shipped default
    plain = tmp_path / "plain.toml"
    plain.write_text("[nhc]\nsigma_lateral_mps = 0.2\n", encoding="utf-8")
    asked = tmp_path / "asked.toml"
    asked.write_text('[noise]\nmode = "auto"\n', encoding="utf-8")
    assert tuned_noise_mode(SmootherConfig(), read_smooth_config(None)[1]).noise.mode == "config"
    for path, mode in ((plain, "config"), (asked, "auto")):  # "auto" refused: above
        full, written = read_smooth_config(path)
        assert full.noise.mode == "auto"  # the same loaded value: the TOML says who wrote it
        assert tuned_noise_mode(full.smoother, written).noise.mode == mode


def test_starting_config_takes_the_allan_imu_values(tmp_path: Path) -> None:
    f = tmp_path / "imu_noise.toml"
    f.write_text("[imu]\ngyro_noise_density_radps_rthz = 1e-4  # from allan\n")
    cfg, origins = starting_config(SmootherConfig(), "default", f)
    assert cfg.imu.gyro_noise_density_radps_rthz == 1e-4
    assert (
        cfg.imu.accel_noise_density_mps2_rthz == SmootherConfig().imu.accel_noise_density_mps2_rthz
    )
    assert origins["imu.gyro_noise_density_radps_rthz"] == "from allan (imu_noise.toml)"
    assert origins["imu.accel_noise_density_mps2_rthz"] == "default"
    f.write_text("[imu]\nno_such = 1.0\n")
    with pytest.raises(ConfigError, match="unknown \\[imu\\] keys no_such"):
        starting_config(SmootherConfig(), "default", f)
    f.write_text("[nhc]\nx = 1\n")
    with pytest.raises(ConfigError, match="no \\[imu\\] values"):
        starting_config(SmootherConfig(), "default", f)
