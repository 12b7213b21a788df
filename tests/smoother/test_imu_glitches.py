"""In-range IMU glitches on a simulated drive (issue 19, item 2): the reader finds exactly
the injected samples, both estimators' summaries, consoles and reports carry the count,
and the smoother (and the baseline's x_c) with them dropped is as good as on the clean
drive; kept, far worse."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import pytest

from gnss_ins.cli import main
from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.sim.simulate import simulate, write_simulation

# Measured on this drive (city, 150 s, seed 2, 8 glitches of 140 m/s², the config's σ,
# calibrated from simulated circles): clean / dropped / kept: relative 10 s error
# 0.519 / 0.520 / 3.47 m, heading RMSE 0.179 / 0.175 / 0.627°, x_c error +1.3 / +1.1 /
# +140 cm; the baseline's x_c 0.303 / 0.306 / 2.57 m. Dropped against clean, with room
# for other machines' arithmetic:
SAME_REL10_M = 0.005
SAME_HEADING_DEG = 0.01
SAME_X_C_M = 0.005
SAME_BASELINE_X_C_M = 0.01


def _smooth(
    capsys: pytest.CaptureFixture[str], sim: Path, out: Path, *extra: str
) -> tuple[dict[str, Any], dict[str, Any], str]:
    argv = ["smooth", str(sim / "drive.bag"), "-o", str(out), "--truth", str(sim / "truth.csv")]
    circles = sim.parent / "circles" / "drive.bag"  # for the baseline (and the same for all)
    # σ as written (--noise config): the default's estimated σ move with any change of the
    # data (8 samples fewer), which is not what this compares
    argv += ["--noise", "config"]
    assert main([*argv, "--calib-from", str(circles), "--quiet", *extra]) == 0
    text = capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    ev = json.loads((out / "eval.json").read_text())
    return summary, ev, text


@pytest.mark.slow
def test_glitches_are_dropped_counted_and_cost_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = resolve_sim_config("city", duration_s=150.0, seed=2)
    glitched = dataclasses.replace(cfg, imu=dataclasses.replace(cfg.imu, glitch_count=8))
    write_simulation(simulate(cfg), tmp_path / "clean")
    r = simulate(glitched)
    write_simulation(r, tmp_path / "glitched")
    x_c = r.params["x_c_m"]
    write_simulation(  # the calibration drive (_smooth's --calib-from)
        simulate(resolve_sim_config("circles", duration_s=120.0, seed=102)), tmp_path / "circles"
    )

    s, ev, text = _smooth(capsys, tmp_path / "glitched", tmp_path / "run")
    b = json.loads((tmp_path / "run" / "baseline" / "summary.json").read_text())
    for summary in (s, b):
        reading = summary["reading"]
        imu = next(x for x in reading["streams"] if x["role"] == "imu")
        assert imu["counts"]["imu_glitches_dropped"] == 8
        assert reading["dropped"]["imu"] == 8 and reading["dropped"]["mag"] == 0
        assert any(
            "8 single-sample IMU glitches dropped (8 accelerometer" in n for n in reading["notes"]
        )
    assert "imu_glitches_dropped 8" in text and "read note: " in text
    assert "8 single-sample IMU glitches dropped" in text
    for page in ("report.html", "baseline/report.html"):
        html = (tmp_path / "run" / page).read_text(encoding="utf-8")
        assert "imu_glitches_dropped 8" in html and "Left out in reading: imu 8." in html

    s0, ev0, text0 = _smooth(capsys, tmp_path / "clean", tmp_path / "run0")
    b0 = json.loads((tmp_path / "run0" / "baseline" / "summary.json").read_text())
    imu0 = next(x for x in s0["reading"]["streams"] if x["role"] == "imu")
    assert "imu_glitches_dropped" not in imu0["counts"]  # the vibration is never a glitch
    assert "IMU glitches" not in text0 and "imu_glitches" not in text0
    assert ev["relative_10s_rms_m"] == pytest.approx(ev0["relative_10s_rms_m"], abs=SAME_REL10_M)
    assert ev["heading_rmse_deg"] == pytest.approx(ev0["heading_rmse_deg"], abs=SAME_HEADING_DEG)
    assert s["x_c_m"] == pytest.approx(s0["x_c_m"], abs=SAME_X_C_M)
    assert abs(s0["x_c_m"] - x_c) < 0.03
    assert b["x_c_m"] == pytest.approx(b0["x_c_m"], abs=SAME_BASELINE_X_C_M)

    keep = tmp_path / "keep.toml"
    keep.write_text('[read]\nimu_glitches = "keep"\n', encoding="utf-8")
    sk, evk, textk = _smooth(
        capsys, tmp_path / "glitched", tmp_path / "runk", "--config", str(keep)
    )
    bk = json.loads((tmp_path / "runk" / "baseline" / "summary.json").read_text())
    imuk = next(x for x in sk["reading"]["streams"] if x["role"] == "imu")
    assert imuk["counts"]["imu_glitches_kept"] == 8 and sk["reading"]["dropped"]["imu"] == 0
    assert "imu_glitches_kept 8" in textk
    # Kept, the glitches cost metres and decimetres: the detector is what gives them back.
    assert evk["relative_10s_rms_m"] > 3 * ev0["relative_10s_rms_m"]
    # heading: 0.627° kept vs 0.179° before the rear-axle slip and the states' averaged rate
    # in the non-holonomic rows; 0.33° vs 0.18° (1.8×) since
    assert evk["heading_rmse_deg"] > 1.5 * ev0["heading_rmse_deg"]
    assert abs(sk["x_c_m"] - x_c) > 0.3
    assert abs(bk["x_c_m"] - x_c) > 1.0
