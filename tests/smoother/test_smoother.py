"""The smoother against simulated truth: noiseless recovery, noisy accuracy, degenerate input."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest

from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.config.smoother import NoiseConfig, SmootherConfig, load_smoother_config
from gnss_ins.errors import InputError, OutputError
from gnss_ins.eval.metrics import trajectory_errors
from gnss_ins.factors.problem import MagModel
from gnss_ins.factors.residuals import ARM, HARD, LATENCY, XC
from gnss_ins.io.load import load_recording
from gnss_ins.io.trajectory import TRAJECTORY_COLUMNS, read_trajectory_csv
from gnss_ins.recording import ReadReport, Recording
from gnss_ins.runs.smooth import run_smooth
from gnss_ins.series import GnssSeries
from gnss_ins.sim.simulate import SimResult, simulate, write_simulation
from gnss_ins.smoother.drive import smooth_recording
from tests.drives import Drives


def _sim(
    tmp_path: Path, kind: str, duration: float, seed: int, noiseless: bool
) -> tuple[SimResult, Recording]:
    r = simulate(resolve_sim_config(kind, duration_s=duration, seed=seed), noiseless=noiseless)
    write_simulation(r, tmp_path / "sim")
    return r, load_recording([tmp_path / "sim" / "drive.bag"])


def _true_mag(r: SimResult) -> MagModel:
    return MagModel(
        np.array(r.params["mag"]["soft_iron"]), np.array(r.params["mag"]["hard_iron_t"]), "truth"
    )


def test_noiseless_drive_comes_back(tmp_path: Path) -> None:
    r, rec = _sim(tmp_path, "city", 300.0, 2, noiseless=True)
    # σ as written: a noiseless drive has no noise for the default (auto) to estimate (its
    # residuals are the model's own approximations; the scales run to their clip)
    cfg = dataclasses.replace(SmootherConfig(), noise=NoiseConfig(mode="config"))
    _, sol, traj, _ = smooth_recording(
        rec, cfg, mag_model=_true_mag(r), declination_deg=r.params["declination_deg"]
    )
    assert sol.converged
    ev = trajectory_errors(traj, r.truth)
    # Limited by the 1 Hz preintegration of a 40 Hz IMU and the first-order latency model.
    assert ev["horizontal"]["rmse_m"] < 0.05
    assert ev["heading_rmse_deg"] < 0.05
    assert sol.calib[XC] == pytest.approx(r.params["x_c_m"], abs=0.01)  # x_c
    assert sol.calib[LATENCY] == pytest.approx(0.25, abs=0.015)  # latency
    assert sol.calib[ARM][0:2] == pytest.approx(r.params["body_p_antenna_m"][0:2], abs=0.06)


SIM_CFG = load_smoother_config(
    Path(__file__).resolve().parents[2] / "configs" / "smoother-sim.toml"
)


@pytest.mark.parametrize("seed", [3, 5])
def test_noisy_city_drive_meets_the_accuracy_targets(tmp_path: Path, seed: int) -> None:
    """The issue's targets, with margin (benchmarks/smoother_accuracy.py measures them all)."""
    r, rec = _sim(tmp_path, "city", 600.0, seed, noiseless=False)
    _, sol, traj, _ = smooth_recording(rec, SIM_CFG)  # calibration fitted in the graph
    ev = trajectory_errors(traj, r.truth)
    err = r.clean.gnss_error_enu_m[r.cfg.gnss.first_fix_count :]
    raw = float(np.sqrt(np.mean(np.sum(err[:, :2] ** 2, axis=1))))
    raw_rel = np.linalg.norm(err[10:, :2] - err[:-10, :2], axis=1)
    assert float(np.sqrt(np.mean(raw_rel**2))) > 1.0  # the raw fixes' shape is poor
    assert ev["relative_10s_rms_m"] < 0.28  # target 0.35
    assert ev["horizontal"]["rmse_m"] < 0.6 * raw  # target 0.8
    assert ev["heading_rmse_deg"] < 0.3  # target 0.5
    # Target 3 cm; 1.2 cm failed with the non-holonomic factor at the 1 Hz states only. With
    # the rear-axle slip an unknown, these turns (all at 4.5 m/s) see only x_c − 4.5 s·k:
    # x_c's σ is 8 cm, measured −0.6 / +1.22 cm (seeds 3 / 5; +1.4 / +1.9 with k held at 0,
    # the states' rate averaged as the sub-samples').
    assert sol.calib[XC] == pytest.approx(r.params["x_c_m"], abs=0.015)
    field = float(np.linalg.norm(r.params["mag"]["earth_field_enu_t"]))
    hard = np.array(r.params["mag"]["hard_iron_t"])[:2]
    assert np.linalg.norm(sol.calib[HARD] - hard) < 0.02 * field  # target 3 %


def test_sixty_second_outage_is_bridged(tmp_path: Path) -> None:
    r, rec = _sim(tmp_path, "city", 600.0, 2, noiseless=False)
    outage = [(300.0, 60.0)]
    _, _, traj, _ = smooth_recording(rec, SIM_CFG, outages_s=outage, mag_model=_true_mag(r))
    ev = trajectory_errors(traj, r.truth, outage)
    assert ev["outages"][0]["n"] >= 59
    assert ev["outages"][0]["max_m"] < 2.5  # target 3 m (the car drives 370 m in it)


@pytest.mark.slow
def test_shipped_defaults_beat_raw_gps_on_a_simulated_drive(tmp_path: Path) -> None:
    """configs/smoother.toml (tuned on real drive1) is pessimistic here but still sound."""
    r, rec = _sim(tmp_path, "city", 400.0, 4, noiseless=False)
    _, _, traj, _ = smooth_recording(rec, SmootherConfig(), mag_model=_true_mag(r))
    ev = trajectory_errors(traj, r.truth)
    err = r.clean.gnss_error_enu_m[r.cfg.gnss.first_fix_count :]
    raw = float(np.sqrt(np.mean(np.sum(err[:, :2] ** 2, axis=1))))
    assert ev["horizontal"]["rmse_m"] < 0.8 * raw
    assert ev["heading_rmse_deg"] < 0.6


@pytest.mark.slow
def test_run_folder_contract(drives: Drives, city_run: Path) -> None:
    """The session's smoothed city run (``city_run``: its 60 s + 20 s outage, its truth),
    shared and read only: a second run into it is refused."""
    sim = drives.folder("city", 150.0)
    out = city_run
    header = (out / "trajectory.csv").read_text().split("\n", 1)[0].split(",")
    assert tuple(header[:13]) == TRAJECTORY_COLUMNS
    assert header[13:] == ["sigma_east_m", "sigma_north_m", "sigma_up_m", "sigma_heading_deg"]
    traj, extra = read_trajectory_csv(out / "trajectory.csv")
    assert np.all(np.diff(traj.stamp_ns) > 0) and np.max(np.diff(traj.stamp_ns)) <= 1_050_000_000
    assert np.all(extra["sigma_east_m"] > 0)
    s = json.loads((out / "summary.json").read_text())
    for key in (
        "estimator",
        "origin",
        "x_c_m",
        "x_c_sigma_m",
        "mag_calibration",
        "gnss_antenna_lever_arm_m",
        "imu_mounting_rpy_deg",
        "gnss_latency_s",
        "imu_bias",
        "declination_deg",
        "converged",
        "iterations",
        "initial_cost",
        "final_cost",
        "gps_fixes_downweighted",
        "gps_outages",
        "timings_s",
        "inputs",
        "config",
    ):
        assert key in s, key
    assert s["estimator"] == "smoother" and s["gps_outages"] == [
        {"start_s": 60.0, "duration_s": 20.0}
    ]
    assert s["withheld_fix_error_m"]["n"] == 20
    assert json.loads((out / "eval.json").read_text())["outages"][0]["n"] >= 19
    assert s["converged"]  # the result's summary, as written
    with pytest.raises(OutputError, match="not empty"):
        run_smooth([sim / "drive.bag"], out)


@pytest.mark.slow
def test_cold_start_fixes_are_rejected(tmp_path: Path) -> None:
    """The first three fixes are 64 m off (a cold start): the second pass leaves them out."""
    r, rec = _sim(tmp_path, "city", 300.0, 6, noiseless=False)
    pb, sol, traj, _ = smooth_recording(
        rec, SmootherConfig(), mag_model=_true_mag(r), declination_deg=r.params["declination_deg"]
    )
    fixes = np.flatnonzero(pb.fix_used)
    assert sol.fix_rejected[fixes[:3]].all()
    assert sol.fix_rejected.sum() <= 3 + len(r.params["gnss"]["outliers"])
    assert np.array_equal(sol.fix_used | sol.fix_rejected, pb.fix_used)  # pb is unchanged
    assert trajectory_errors(traj, r.truth)["horizontal"]["max_m"] < 8.0


def test_degenerate_inputs(tmp_path: Path) -> None:
    _, rec = _sim(tmp_path, "circles", 60.0, 1, noiseless=True)
    g = rec.gnss
    assert g is not None
    one = Recording(
        rec.imu,
        rec.mag,
        GnssSeries(
            g.stamp_ns[:1],
            g.lat_deg[:1],
            g.lon_deg[:1],
            g.alt_m[:1],
            g.fix_quality[:1],
            g.hdop[:1],
            g.num_sats[:1],
        ),
        None,
        ReadReport(["x"]),
    )
    with pytest.raises(InputError, match="at least 2 GNSS fixes"):
        smooth_recording(one, SmootherConfig(), declination_deg=0.0)
    with pytest.raises(InputError, match="withhold all"):
        smooth_recording(rec, SmootherConfig(), outages_s=[(0.0, 1000.0)], declination_deg=0.0)
    # Stationary only: the first 10 s of the circles drive. Converges, speed stays ~0.
    imu = rec.imu
    assert imu is not None
    from gnss_ins.series import ImuSeries

    k = int(np.searchsorted(imu.stamp_ns, imu.stamp_ns[0] + 9_000_000_000))
    kg = int(np.searchsorted(g.stamp_ns, imu.stamp_ns[k - 1]))
    still = Recording(
        ImuSeries(imu.stamp_ns[:k], imu.accel_mps2[:k], imu.gyro_radps[:k]),
        None,
        GnssSeries(
            g.stamp_ns[:kg],
            g.lat_deg[:kg],
            g.lon_deg[:kg],
            g.alt_m[:kg],
            g.fix_quality[:kg],
            g.hdop[:kg],
            g.num_sats[:kg],
        ),
        None,
        ReadReport(["x"]),
    )
    _, sol, _, _ = smooth_recording(still, SmootherConfig(), declination_deg=0.0)
    assert np.abs(sol.v).max() < 0.05


def test_cli_smooth_and_eval(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from gnss_ins.cli import main

    write_simulation(
        simulate(resolve_sim_config("circles", duration_s=120.0, seed=2)), tmp_path / "sim"
    )
    out = tmp_path / "run"
    assert (
        main(
            [
                "smooth",
                str(tmp_path / "sim" / "drive.bag"),
                "-o",
                str(out),
                "--quiet",
                "--gps-outage",
                "60:20",
            ]
        )
        == 0
    )
    assert "x_c" in capsys.readouterr().out
    assert main(["eval", str(out), "--truth", str(tmp_path / "sim" / "truth.csv")]) == 0
    text = capsys.readouterr().out
    assert "horizontal RMSE" in text and "outage 60 s + 20 s: max" in text
    assert "x_c: estimated 0." in text and " m, true 0.300 m (error " in text
    ev = json.loads((out / "eval.json").read_text())
    assert ev["parameters"]["x_c_m"]["true"] == 0.3
    # Known errors: one line, exit 2.
    assert main(["eval", str(out), "--truth", str(tmp_path / "sim" / "truth.csv")]) == 2
    assert "exists already" in capsys.readouterr().err
    assert (
        main(
            [
                "smooth",
                str(tmp_path / "sim" / "drive.bag"),
                "-o",
                str(tmp_path / "r2"),
                "--gps-outage",
                "60",
            ]
        )
        == 2
    )
    assert "START_S:DURATION_S" in capsys.readouterr().err


def _cut_gnss(rec: Recording, keep: np.ndarray) -> Recording:
    g = rec.gnss
    assert g is not None
    return dataclasses.replace(
        rec,
        gnss=GnssSeries(
            g.stamp_ns[keep],
            g.lat_deg[keep],
            g.lon_deg[keep],
            g.alt_m[keep],
            g.fix_quality[keep],
            g.hdop[keep],
            g.num_sats[keep],
        ),
    )


def test_gps_only_at_the_start_and_outage_at_the_end(tmp_path: Path) -> None:
    """Fixes only in the first 40 s of 120 s: the solve still converges and reports the rest
    as dead reckoning (σ growing after the last fix)."""
    r, rec = _sim(tmp_path, "city", 120.0, 3, noiseless=False)
    g = rec.gnss
    assert g is not None
    t = (g.stamp_ns - g.stamp_ns[0]) / 1e9
    early = _cut_gnss(rec, t < 40.0)
    pb, sol, traj, _ = smooth_recording(
        early, SmootherConfig(), mag_model=_true_mag(r), declination_deg=r.params["declination_deg"]
    )
    assert sol.converged and len(traj) >= 119  # states continue at 1 Hz without fixes
    assert sol.sigma_p is not None
    last_fix = int(np.flatnonzero(pb.fix_used)[-1])
    # 80 s on the IMU alone: σ 1.69× the last fix's with the default's estimated σ (the
    # simulated IMU is better than the shipped σ, which gave 3.4×)
    assert sol.sigma_p[-1, 0] > 1.5 * sol.sigma_p[last_fix, 0]
    # The same as an outage covering the end, through the outage option.
    _, sol2, _, _ = smooth_recording(
        rec,
        SmootherConfig(),
        outages_s=[(100.0, 100.0)],
        mag_model=_true_mag(r),
        declination_deg=r.params["declination_deg"],
    )
    assert sol2.converged


def test_imu_gap_is_bridged_and_reported(tmp_path: Path) -> None:
    from gnss_ins.series import ImuSeries

    r, rec = _sim(tmp_path, "city", 150.0, 3, noiseless=False)
    imu = rec.imu
    assert imu is not None
    t = (imu.stamp_ns - imu.stamp_ns[0]) / 1e9
    keep = (t < 60.0) | (t > 65.0)  # a 5 s hole
    gap = dataclasses.replace(
        rec, imu=ImuSeries(imu.stamp_ns[keep], imu.accel_mps2[keep], imu.gyro_radps[keep])
    )
    pb, sol, traj, _ = smooth_recording(
        gap, SmootherConfig(), mag_model=_true_mag(r), declination_deg=r.params["declination_deg"]
    )
    assert len(pb.imu_gaps) == 1 and pb.imu_gaps[0][1] == pytest.approx(5.05, abs=0.01)
    assert any("IMU gaps" in n for n in pb.notes)
    assert sol.converged
    ev = trajectory_errors(traj, r.truth)
    assert ev["horizontal"]["max_m"] < 15.0  # GNSS holds the gap


def test_comparison_with_the_baseline_and_report(tmp_path: Path, drives: Drives) -> None:
    write_simulation(
        simulate(resolve_sim_config("city", duration_s=240.0, seed=2)), tmp_path / "sim"
    )
    out = tmp_path / "run"
    res = run_smooth(
        [tmp_path / "sim" / "drive.bag"],
        out,
        calib_from=[drives.bag("circles", 150.0)],
        outages=[(120.0, 30.0)],
        truth=tmp_path / "sim" / "truth.csv",
    )
    comp = json.loads((out / "comparison.json").read_text())
    w = comp["withheld_fix_error_m"]
    assert w["n"] == 30 and w["smoother"]["max"] < 3.0  # measured 2.3 m
    # Aligned on the fixes they saw: the smoother models the latency (0.25 s here) itself,
    # the baseline's IMU track meets the fixes 0.25 s (+ its missing lever arm) later.
    assert abs(w["smoother"]["time_offset_s"]) < 0.03  # measured 0.006 s
    assert w["baseline"]["time_offset_s"] == pytest.approx(0.28, abs=0.04)  # measured 0.278
    # The withheld fixes carry the receiver's correlated error (the smoother removes it, a
    # dead reckoning from the last fix keeps it), so inside the outage truth decides.
    out_s, out_b = comp["truth"]["smoother"]["outages"][0], comp["truth"]["baseline"]["outages"][0]
    assert out_s["rmse_m"] < out_b["rmse_m"]  # measured 1.73 vs 2.60 m
    assert (
        comp["truth"]["smoother"]["horizontal"]["rmse_m"]
        < comp["truth"]["baseline"]["horizontal"]["rmse_m"]
    )
    assert (out / "baseline" / "trajectory.csv").exists() and (out / "calib.json").exists()
    page = (out / "report.html").read_text()
    text = re.sub(r'src="data:[^"]+"', "", page.split("<body>")[1])  # base64 may hold "http"
    assert page.count("data:image/png;base64,") >= 4 and "http" not in text
    rmse = comp["truth"]["smoother"]["horizontal"]["rmse_m"]
    assert "against the truth: horizontal RMSE" in page and f'<td class="v">{rmse:.2f} m<' in page
    assert "against the truth: outage 120 s + 30 s, max" in page
    assert res.summary["mag_calibration"]["source"].startswith("calibrated from")


@pytest.mark.slow
def test_magnetometer_calibration_fitted_in_the_graph(tmp_path: Path) -> None:
    """No calib.json: the hard iron and the soft iron's shape come out of the graph."""
    from gnss_ins.factors.residuals import soft_iron_correction

    r, rec = _sim(tmp_path, "city", 600.0, 3, noiseless=False)
    _, sol, _, _ = smooth_recording(
        rec, SmootherConfig(), declination_deg=r.params["declination_deg"]
    )
    field = float(np.linalg.norm(r.params["mag"]["earth_field_enu_t"]))
    hard = np.array(r.params["mag"]["hard_iron_t"][:2])
    assert np.linalg.norm(sol.calib[HARD] - hard) < 0.01 * field

    def shape(A: np.ndarray) -> np.ndarray:
        a = A[:2, :2]
        return a / np.sqrt(abs(np.linalg.det(a)))  # heading sees the shape, not the scale

    est = np.linalg.inv(soft_iron_correction(sol.calib))
    assert np.abs(shape(est) - shape(np.array(r.params["mag"]["soft_iron"]))).max() < 0.01


def test_sixty_second_outage_on_hills_beats_the_baseline_fivefold(tmp_path: Path) -> None:
    """On graded roads the baseline's planar dead reckoning drifts; the graph's does not."""
    from gnss_ins.baseline.core import compute_baseline
    from gnss_ins.baseline.gps import Outage
    from gnss_ins.calib.drive import calibrate_recording
    from gnss_ins.config.baseline import BaselineConfig
    from gnss_ins.config.calib import CalibConfig
    from gnss_ins.config.common import StationaryConfig

    _, circles_rec = _sim(tmp_path / "c", "circles", 150.0, 7, noiseless=False)
    cal = calibrate_recording(circles_rec, CalibConfig(), StationaryConfig(), ["circles"])
    r, rec = _sim(tmp_path / "h", "hills", 600.0, 3, noiseless=False)
    window = (300.0, 60.0)
    model = MagModel(cal.soft_iron, cal.hard_iron_t, "circles", 1.0)
    pb, _, traj, _ = smooth_recording(rec, SIM_CFG, outages_s=[window], mag_model=model)
    ours = trajectory_errors(traj, r.truth, [window], pb.first_message_ns)["outages"][0]
    base = compute_baseline(rec, cal, BaselineConfig(), [Outage(*window)])
    theirs = trajectory_errors(base.trajectory, r.truth, [window], pb.first_message_ns)
    assert ours["max_m"] < 2.5  # target 3 m; measured 1.5 m
    assert ours["max_m"] < 0.2 * theirs["outages"][0]["max_m"]  # measured 36 m
