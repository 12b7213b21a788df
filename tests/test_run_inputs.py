"""Bad inputs to the estimators and their commands (issue 12): each a clear one-line error
or a sensible, warned result. Every input is built here from a simulated drive."""

from __future__ import annotations

import dataclasses
import json
import math
import shlex
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gnss_ins.baseline.core import compute_baseline, gps_heading_warnings
from gnss_ins.baseline.deadreckon import dead_reckon, gate_fixes
from gnss_ins.calib.drive import calibrate_recording
from gnss_ins.calib.magcal import MagCalibration
from gnss_ins.cli import main
from gnss_ins.config.baseline import BaselineConfig, load_baseline_config
from gnss_ins.config.calib import load_calibrate_config
from gnss_ins.config.sim import load_sim_config, resolve_sim_config
from gnss_ins.config.smoother import (
    SmoothConfig,
    SmootherConfig,
    load_smooth_config,
)
from gnss_ins.errors import ConfigError, InputError, OutputError
from gnss_ins.factors.problem import build_problem
from gnss_ins.fixes import Outage, parse_outage
from gnss_ins.io.load import load_recording
from gnss_ins.io.writer import write_bag
from gnss_ins.recording import Recording
from gnss_ins.sim.simulate import SimResult, simulate, write_simulation
from tests.drives import Drives

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
NS = 1_000_000_000


@pytest.fixture(scope="module")
def city() -> SimResult:
    return simulate(resolve_sim_config("city", duration_s=150.0, seed=5))


@pytest.fixture(scope="module")
def city_files(drives: Drives) -> dict[str, Path]:
    """``city`` as written (the session's drive, shared: read only)."""
    folder = drives.folder("city", 150.0, 5)
    return {"bag": folder / "drive.bag", "truth": folder / "truth.csv"}


@pytest.fixture(scope="module")
def city_rec(city_files: dict[str, Path]) -> Recording:
    return load_recording([city_files["bag"]])


@pytest.fixture(scope="module")
def city_cal(tmp_path_factory: pytest.TempPathFactory) -> MagCalibration:
    r = simulate(resolve_sim_config("circles", duration_s=120.0, seed=5))
    bag = write_simulation(r, tmp_path_factory.mktemp("circles") / "sim")["bag"]
    rec = load_recording([bag], require=("mag",))
    cfg = BaselineConfig()
    return calibrate_recording(rec, cfg.calib, cfg.stationary, [str(bag)])


def _shift_after(rec: Recording, after_s: float, by_s: float) -> Recording:
    """Every message more than ``after_s`` after the start moved ``by_s`` later."""
    t0 = min(int(s.stamp_ns[0]) for s in (rec.imu, rec.mag, rec.gnss) if s is not None)

    def moved(series: Any) -> Any:
        if series is None:
            return None
        st = series.stamp_ns.copy()
        st[st > t0 + int(after_s * NS)] += int(by_s * NS)
        changes: dict[str, Any] = {"stamp_ns": st}
        if hasattr(series, "raw") and series is rec.gnss:
            changes["raw"] = ()  # GGA times of day would no longer match
        return dataclasses.replace(series, **changes)

    return dataclasses.replace(
        rec, imu=moved(rec.imu), mag=moved(rec.mag), gnss=moved(rec.gnss), attitude=None
    )


def _cut_imu(rec: Recording, start_s: float, length_s: float) -> Recording:
    """The IMU (and magnetometer) without samples in [start, start + length) s."""
    assert rec.imu is not None and rec.mag is not None
    t0 = int(rec.imu.stamp_ns[0])

    def cut(series: Any) -> Any:
        t = (series.stamp_ns - t0) / NS
        keep = (t < start_s) | (t >= start_s + length_s)
        out = {f.name: getattr(series, f.name) for f in dataclasses.fields(series)}
        for k, v in out.items():
            if isinstance(v, np.ndarray) and len(v) == len(keep):
                out[k] = v[keep]
            elif isinstance(v, tuple) and len(v) == len(keep):
                out[k] = tuple(x for x, ok in zip(v, keep, strict=True) if ok)
        return type(series)(**out)

    return dataclasses.replace(rec, imu=cut(rec.imu), mag=cut(rec.mag), attitude=None)


def _one_line_exit_2(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if not ln.startswith("  [")]  # progress lines
    assert len(lines) == 1 and lines[0].startswith("gnss-ins: "), err
    return lines[0] + "\n"


# --gps-outage ------------------------------------------------------------------------------


@pytest.mark.parametrize("text", ["nan:10", "10:nan", "inf:inf", "10:inf", "-1:5", "5:0", "5"])
def test_gps_outage_must_be_finite_and_positive(text: str) -> None:
    with pytest.raises(InputError, match=r"--gps-outage"):
        parse_outage(text)


@pytest.mark.parametrize("command", ["smooth", "baseline"])
@pytest.mark.parametrize("text", ["nan:10", "inf:inf"])
def test_both_estimators_refuse_non_finite_windows(
    command: str, text: str, city_files: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    out = city_files["bag"].parent.parent / "never"
    err = _one_line_exit_2(
        [command, str(city_files["bag"]), "-o", str(out), "--gps-outage", text], capsys
    )
    assert f"--gps-outage '{text}'" in err and not out.exists()


def test_a_window_past_the_end_is_refused_by_both(
    city_rec: Recording, city_cal: MagCalibration
) -> None:
    late = [Outage(500.0, 60.0)]
    with pytest.raises(InputError, match=r"500:60: starts after the drive ends .*150\.\d s"):
        compute_baseline(city_rec, city_cal, BaselineConfig(), late)
    with pytest.raises(InputError, match=r"500:60: starts after the drive ends"):
        build_problem(city_rec, SmootherConfig(), outages_s=[(500.0, 60.0)])


def test_a_window_without_fixes_is_a_warning(city_rec: Recording, city_cal: MagCalibration) -> None:
    assert city_rec.gnss is not None
    t0 = int(min(city_rec.gnss.stamp_ns[0], city_rec.imu.stamp_ns[0]))  # type: ignore[union-attr]
    g = city_rec.gnss
    keep = ~(((g.stamp_ns - t0) / NS >= 60) & ((g.stamp_ns - t0) / NS < 80))
    gap = dataclasses.replace(
        city_rec,
        gnss=dataclasses.replace(
            g,
            **{
                f.name: getattr(g, f.name)[keep]
                for f in dataclasses.fields(g)
                if isinstance(getattr(g, f.name), np.ndarray)
            },
            raw=(),
        ),
    )
    res = compute_baseline(gap, city_cal, BaselineConfig(), [Outage(62.0, 10.0)])
    assert any("62:10 withholds no fix" in w for w in res.numbers["warnings"])


# Unchecked numbers ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("state_rate_hz = 0", "state_rate_hz"),
        ("state_rate_hz = 1e9", "state_rate_hz"),
        ("state_rate_hz = nan", "state_rate_hz"),
        ("[gnss]\ncorrelation_time_s = 0.0", "gnss.correlation_time_s"),
        ("[imu]\naccel_noise_density_mps2_rthz = 0.0", "imu.accel_noise_density_mps2_rthz"),
        ("[mag]\nsigma_deg = 0.0", "mag.sigma_deg"),
        ("[zupt]\nsigma_mps = 0.0", "zupt.sigma_mps"),
        ("[solver]\nmax_iterations = 0", "solver.max_iterations"),
        ("[output]\nrate_hz = 1e9", "output.rate_hz"),
        ("[gps]\nmax_gap_s = 0.0", "gps.max_gap_s"),
    ],
)
def test_smooth_config_numbers_have_sane_ranges(text: str, key: str, tmp_path: Path) -> None:
    f = tmp_path / "c.toml"
    f.write_text(text + "\n")
    with pytest.raises(ConfigError, match=rf"c\.toml: {key}"):
        load_smooth_config(f)


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("[yaw]\nmag_lowpass_hz = 50.0", "yaw.mag_lowpass_hz"),
        ("[dynamics]\nlowpass_hz = 0.0", "dynamics.lowpass_hz"),
        ("[dead_reckoning]\nwithin_m = 0.0", "dead_reckoning.within_m"),
        ("[gps]\nmax_rate_hz = 0.0", "gps.max_rate_hz"),
    ],
)
def test_baseline_config_numbers_have_sane_ranges(text: str, key: str, tmp_path: Path) -> None:
    f = tmp_path / "b.toml"
    f.write_text(text + "\n")
    with pytest.raises(ConfigError, match=rf"b\.toml: {key}"):
        load_baseline_config(f)


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("[imu]\nrate_hz = 0.0", "imu.rate_hz"),
        ("[gnss]\nrate_hz = 0.0", "gnss.rate_hz"),
        ("[gnss]\ncorrelation_time_s = 0.0", "gnss.correlation_time_s"),
        ("[ahrs]\nheading_time_s = 0.0", "ahrs.heading_time_s"),
        ("[scenario]\nduration_s = 1e9", "scenario.duration_s"),
        ("[scenario.circles]\nradius_m = 0.0", "scenario.circles.radius_m"),
    ],
)
def test_sim_config_numbers_have_sane_ranges(text: str, key: str, tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text(text + "\n")
    with pytest.raises(ConfigError, match=rf"s\.toml: {key}"):
        load_sim_config(f)


# Time gaps -----------------------------------------------------------------------------------


def test_a_one_day_gap_is_refused_by_both_naming_the_place(
    city_rec: Recording, city_cal: MagCalibration, tmp_path: Path
) -> None:
    rec = _shift_after(city_rec, 60.0, 86_400.0)
    with pytest.raises(InputError, match=r"stops for 86400\.\d s at (59|60)\.\d s after the start"):
        build_problem(rec, SmootherConfig())
    with pytest.raises(InputError, match=r"stops for 86400\.\d s.*dead_reckoning.max_imu_gap_s"):
        compute_baseline(rec, city_cal, BaselineConfig())
    # Through the command too (read back from a bag), before any state is made.
    bag = tmp_path / "day.bag"
    write_bag(rec, bag)
    assert main(["smooth", str(bag), "--no-baseline", "-o", str(tmp_path / "r"), "--quiet"]) == 2
    assert not (tmp_path / "r").exists()


def test_a_ten_minute_imu_gap_is_refused(city_rec: Recording, city_cal: MagCalibration) -> None:
    rec = _cut_imu(_shift_after(city_rec, 70.0, 600.0), 70.0, 600.0)
    with pytest.raises(InputError, match=r"IMU stream stops for 600\.\d s at (69|70)\.\d s"):
        build_problem(rec, SmootherConfig())
    with pytest.raises(InputError, match=r"IMU stream stops for 600\.\d s"):
        compute_baseline(rec, city_cal, BaselineConfig())


# Too few fixes ---------------------------------------------------------------------------------


def test_baseline_with_one_fix(city_rec: Recording, city_cal: MagCalibration) -> None:
    g = city_rec.gnss
    assert g is not None
    one = dataclasses.replace(
        g,
        **{
            f.name: getattr(g, f.name)[20:21]
            for f in dataclasses.fields(g)
            if isinstance(getattr(g, f.name), np.ndarray)
        },
        raw=(),
    )
    with pytest.raises(InputError, match=r"at least 2 usable GPS fixes.*1 of the 1"):
        compute_baseline(dataclasses.replace(city_rec, gnss=one), city_cal, BaselineConfig())


def test_baseline_with_another_drives_gps(city_rec: Recording, city_cal: MagCalibration) -> None:
    other = _shift_after(city_rec, -1.0, 3 * 86_400.0)  # the same drive three days later
    mixed = dataclasses.replace(city_rec, gnss=other.gnss)
    with pytest.raises(InputError, match=r"IMU and GPS files belong to the same drive"):
        compute_baseline(mixed, city_cal, BaselineConfig())


# A 20 Hz receiver ------------------------------------------------------------------------------


def test_a_20_hz_receiver_works_in_both(tmp_path: Path, city_cal: MagCalibration) -> None:
    cfg = resolve_sim_config("city", duration_s=150.0, seed=5)
    cfg = dataclasses.replace(cfg, gnss=dataclasses.replace(cfg.gnss, rate_hz=20.0))
    sim = simulate(cfg)
    bag = write_simulation(sim, tmp_path / "sim")["bag"]
    rec = load_recording([bag])
    assert rec.gnss is not None and len(rec.gnss) > 2900
    res = compute_baseline(rec, city_cal, BaselineConfig())
    # Heading of the car against the truth (0.17° at 1 Hz on this drive; 0.73° here).
    heading = res.heading.aligned - res.mount.yaw_deg
    t = sim.truth
    true = np.degrees(np.unwrap(np.radians(t.heading_deg)))
    err = (heading - np.interp(res.stamp_ns, t.stamp_ns, true) + 180.0) % 360.0 - 180.0
    assert np.sqrt(np.mean(err**2)) < 1.0  # was 78° vs the course: fixes 0.05 s apart
    assert res.numbers["heading_vs_gps_course"]["complementary"]["rms_deg"] < 8.0  # 1 Hz: 5.6
    assert res.numbers["gps"]["left_out_thinned"] > 2000
    from gnss_ins.smoother.solve import solve

    scfg = SmootherConfig()
    pb = build_problem(rec, scfg)
    assert any("thinned to 5 Hz" in n for n in pb.notes)
    sol = solve(pb, scfg)  # was "the marginals cannot be computed: singular"
    assert sol.sigma_p is not None and np.isfinite(sol.sigma_p).all()


# eval against the wrong truth ----------------------------------------------------------------


def test_eval_against_another_drives_truth(
    city_files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    run = tmp_path / "run"
    argv = ["smooth", str(city_files["bag"]), "--no-baseline", "--quiet", "-o", str(run)]
    assert main(argv) == 0
    other = resolve_sim_config("city", duration_s=150.0, seed=6)
    later = dataclasses.replace(
        other, scenario=dataclasses.replace(other.scenario, start_time_utc="2024-05-01T10:00:00")
    )
    files = write_simulation(simulate(later), tmp_path / "later")
    capsys.readouterr()
    err = _one_line_exit_2(["eval", str(run), "--truth", str(files["truth_csv"])], capsys)
    assert "no time in common" in err and not (run / "eval.json").exists()
    same_time = write_simulation(simulate(other), tmp_path / "seed6")  # same start, other roads
    assert main(["eval", str(run), "--truth", str(same_time["truth_csv"])]) == 0
    out = capsys.readouterr().out
    assert "warning: the horizontal RMSE is" in out and "same drive" in out
    ev = json.loads((run / "eval.json").read_text())
    assert ev["warnings"] and ev["horizontal"]["rmse_m"] > 50


# The README's simulated chain, as written ------------------------------------------------------


@pytest.mark.slow
def test_readme_simulated_chain_runs_as_written(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    text = (ROOT / "README.md").read_text()
    block = text[text.index("A simulated drive end to end") :]
    block = block[block.index("```sh\n") : block.index("```\n", block.index("```sh\n") + 5)]
    monkeypatch.chdir(tmp_path)
    lines = [ln for ln in block.splitlines() if ln.startswith(".venv")]
    assert [shlex.split(ln)[1] for ln in lines] == ["simulate", "smooth", "eval"]
    for line in lines:
        argv = shlex.split(line.replace("configs/", f"{CONFIGS}/"))[1:]
        assert main(argv) == 0, line
    assert (
        json.loads((tmp_path / "simrun" / "baseline" / "eval.json").read_text())["warnings"] == []
    )


# simulate's summary, the writer's wording ------------------------------------------------------


def test_simulate_names_the_scenario(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["simulate", "--scenario", "hills", "--duration", "30", "-o", str(tmp_path / "h")]
    assert main(argv) == 0
    assert capsys.readouterr().out.startswith("simulated hills drive")


def test_messages_use_the_command_line_words(city: SimResult, tmp_path: Path) -> None:
    bag = tmp_path / "d.bag"
    write_bag(city.recording, bag)
    with pytest.raises(OutputError, match=r"--overwrite") as info:
        write_bag(city.recording, bag)
    assert "overwrite=True" not in str(info.value)


# One --config per command ----------------------------------------------------------------------


def test_one_config_file_per_command_covers_all_it_uses(tmp_path: Path) -> None:
    for name in ("smoother.toml", "smoother-sim.toml", "baseline.toml", "default.toml"):
        load_smooth_config(CONFIGS / name)  # all valid for smooth --config
    sim = load_smooth_config(CONFIGS / "smoother-sim.toml")
    assert sim.smoother.imu.accel_noise_density_mps2_rthz == 3.0e-3
    f = tmp_path / "mine.toml"
    f.write_text(
        "[read]\ntime_order = 'sort'\n[yaw]\nmag_lowpass_hz = 0.01\n[nhc]\nrate_hz = 2.0\n"
    )
    cfg = load_smooth_config(f)
    assert cfg.read.time_order == "sort" and cfg.baseline.yaw.mag_lowpass_hz == 0.01
    assert cfg.smoother.nhc.rate_hz == 2.0 and cfg.baseline.read.time_order == "sort"
    # The flat smooth config is exactly the smoother's and the baseline's sections.
    both = {**SmootherConfig().__dict__, **BaselineConfig().__dict__}
    assert SmoothConfig().__dict__ == both
    # calibrate: its own sections, not the baseline's.
    assert load_calibrate_config(CONFIGS / "default.toml").calib.method == "ellipse"
    with pytest.raises(ConfigError, match=r"unknown section imu.*known: read, stationary, calib"):
        load_calibrate_config(CONFIGS / "smoother-sim.toml")


def test_smooth_takes_the_sim_config_through_config(
    city_files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    argv = ["smooth", str(city_files["bag"]), "--config", str(CONFIGS / "smoother-sim.toml")]
    assert main([*argv, "--no-baseline", "--quiet", "-o", str(out)]) == 0
    written = load_smooth_config(out / "config.toml")
    assert written == load_smooth_config(CONFIGS / "smoother-sim.toml")
    with pytest.raises(SystemExit):  # the one --config replaced it
        main([*argv[:2], "--smoother-config", "x.toml", "-o", str(out)])
    assert "unrecognized arguments: --smoother-config" in capsys.readouterr().err


# The baseline's gate and warnings --------------------------------------------------------------


def test_gate_reacquires_when_dead_reckoning_drifts() -> None:
    t = np.arange(0.0, 200.0, 0.025)
    speed = np.full(t.size, 10.0)
    true = dead_reckon(t, speed, np.zeros(t.size), np.zeros(2))
    dr = dead_reckon(t, speed, np.full(t.size, 20.0), np.zeros(2))  # heading off by 20°
    tf = np.concatenate([np.arange(1.0, 50.0), np.arange(80.0, 200.0)])  # 30 s without fixes
    fix = np.column_stack([np.interp(tf, t, true[:, 0]), np.interp(tf, t, true[:, 1])])
    fix[100] += [30.0, 0.0]  # an outlier is still left out
    # After the gap dead reckoning is 100 m off and drifts 3.4 m/s: faster than the gate widens.
    never = gate_fixes(t, dr, tf, fix, 0.0, np.zeros(2), 10.0, 1.0, reacquire_fixes=0)
    assert never.accepted[:49].all() and not never.accepted[49:].any()  # lost for good
    gate = gate_fixes(t, dr, tf, fix, 0.0, np.zeros(2), 10.0, 1.0)
    assert gate.reacquired_at_s == (80.0,) and not gate.accepted[100]
    assert gate.accepted.sum() == len(tf) - 1


def _numbers(**over: Any) -> dict[str, Any]:
    n: dict[str, Any] = {
        "gps": {
            "valid": 600,
            "withheld_by_outages": 0,
            "left_out_by_gate": 0,
            "reacquired_at_s": [],
        },
        "x_c": {"x_c_m": 0.3, "se_m": 0.05},
        "heading_vs_gps_course": {
            k: {"rms_deg": v}
            for k, v in {
                "raw_mag": 30.0,
                "calibrated_mag": 8.0,
                "gyro": 6.0,
                "complementary": 4.0,
            }.items()
        },
    }
    for path, value in over.items():
        section, key = path.split("__")
        if section == "h":
            n["heading_vs_gps_course"][key]["rms_deg"] = value
        else:
            n[section][key] = value
    return n


@pytest.mark.parametrize(
    ("changes", "text"),
    [
        ({"gps__left_out_by_gate": 60}, "left out 60 of 600 fixes (10%)"),
        ({"gps__reacquired_at_s": [250.0]}, "re-acquired it 1 time(s) (at 250 s)"),
        ({"h__calibrated_mag": 31.0}, "calibrated magnetometer heading (31.0° RMS"),
        ({"h__complementary": 9.0}, "complementary heading (9.0° RMS) is worse than both"),
    ],
)
def test_suspect_baseline_numbers_are_warned(changes: dict[str, Any], text: str) -> None:
    assert gps_heading_warnings(_numbers(), BaselineConfig().gps) == []
    warnings = gps_heading_warnings(_numbers(**changes), BaselineConfig().gps)
    assert any(text in w for w in warnings), warnings


@pytest.mark.parametrize(
    "headings",
    [
        {"h__calibrated_mag": 5.9, "h__gyro": 5.9, "h__complementary": 5.9},  # a city drive
        {"h__calibrated_mag": 5.90, "h__gyro": 5.87, "h__complementary": 5.94},
        {"h__raw_mag": 5.9, "h__calibrated_mag": 6.1},
        {"h__calibrated_mag": 30.0, "h__gyro": 20.0, "h__complementary": 30.25},
    ],
)
def test_equal_headings_are_not_warned_as_worse(headings: dict[str, float]) -> None:
    """Issue 21: "complementary heading worse than both its inputs" fired on simulated
    drives where all three were 5.9° (its RMS 0.01° above): within the tolerance now."""
    assert gps_heading_warnings(_numbers(**headings), BaselineConfig().gps) == []
    h = {"calibrated_mag": 8.0, "gyro": 6.0} | {k[3:]: v for k, v in headings.items()}
    over = _numbers(**(headings | {"h__complementary": max(h["calibrated_mag"], h["gyro"]) + 0.4}))
    assert any("worse than both" in w for w in gps_heading_warnings(over, BaselineConfig().gps))


def test_a_simulated_drive_with_equal_headings_is_not_warned(
    tmp_path: Path, city_cal: MagCalibration
) -> None:
    """Issue 21: a valid simulated city drive (seed 8, 180 s) where the three headings are
    5.0° RMS: the complementary one is 0.005° above both (5.053 against 5.025 and 5.048°) and
    was warned about as "worse than both its inputs"; within the 0.3° tolerance now."""
    bag = write_simulation(simulate(resolve_sim_config("city", duration_s=180.0, seed=8)), tmp_path)
    n = compute_baseline(load_recording([bag["bag"]]), city_cal, BaselineConfig()).numbers
    h = {k: v["rms_deg"] for k, v in n["heading_vs_gps_course"].items()}
    assert max(h["calibrated_mag"], h["gyro"]) < h["complementary"] < 5.3  # the old rule fired
    assert not any("worse than" in w for w in n["warnings"]), n["warnings"]


def test_dead_reckoning_end_and_max_errors_agree(
    city_rec: Recording, city_cal: MagCalibration
) -> None:
    dr = compute_baseline(city_rec, city_cal, BaselineConfig()).numbers["dead_reckoning"]
    assert math.isfinite(dr["end_error_m"]) and dr["end_error_m"] <= dr["max_error_m"]


def test_smoother_says_when_it_left_out_many_fixes() -> None:
    from types import SimpleNamespace

    from gnss_ins.smoother.drive import _rejected_warnings

    pb = SimpleNamespace(fix_used=np.ones(100, dtype=bool))
    none = SimpleNamespace(fix_rejected=np.zeros(100, dtype=bool))
    assert _rejected_warnings(pb, none) == []  # type: ignore[arg-type]
    some = SimpleNamespace(fix_rejected=np.arange(100) < 10)
    (w,) = _rejected_warnings(pb, some)  # type: ignore[arg-type]
    assert "10 of 100 fixes (10%) were left out" in w


@pytest.mark.parametrize("command", [["study", "outage", "x.bag"], ["tune", "x.bag"]])
def test_study_and_tune_take_the_one_config(
    command: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """study and tune read the smoother, reader and baseline from the one --config."""
    for old in ("--smoother-config", "--baseline-config"):
        with pytest.raises(SystemExit):
            main([*command, old, "x.toml", "-o", str(tmp_path / "out")])
        assert f"unrecognized arguments: {old}" in capsys.readouterr().err
