"""The smoother on the real drive1 (freecode23): converges, bridges an outage, plausible sensors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gnss_ins.config.smoother import SmootherConfig
from gnss_ins.factors.residuals import ARM, LATENCY, MOUNT_YAW, XC
from gnss_ins.io.load import load_recording
from gnss_ins.smoother.drive import smooth_recording
from gnss_ins.smoother.predict import withheld_score


@pytest.mark.slow
@pytest.mark.real
def test_drive1_outage_and_calibration(real_dir: Path) -> None:
    rec = load_recording([real_dir / "freecode23-2024-03-24" / "drive1" / "drive1.bag"])
    pb, sol, traj, _ = smooth_recording(rec, SmootherConfig(), outages_s=[(200.0, 30.0)])
    assert sol.converged
    assert len(traj) >= 660 and np.max(np.diff(traj.stamp_ns)) < 1.6e9
    assert np.count_nonzero(pb.fix_withheld) >= 28
    score = withheld_score(pb, sol)
    assert score.stat("median") < 3.0  # measured 0.85 m
    assert abs(score.offset_s) < 0.05  # the smoother models the puck's latency itself
    c = sol.calib
    # Physically plausible, and the ~7° mounting the data README reports.
    # x_c: ahead of the rear axle, inside a car's wheelbase (about 2.7 m); measured 1.18 m
    # with the default (auto), 0.76 m with the shipped σ as written (the README's drive1)
    assert 0.0 < c[XC] < 2.5
    assert np.linalg.norm(c[ARM]) < 2.5  # antenna arm
    assert 0.0 < c[LATENCY] < 1.5  # GNSS latency
    assert -9.0 < np.degrees(c[MOUNT_YAW]) < -5.0  # mounting yaw


@pytest.mark.slow
@pytest.mark.real
def test_drive1_outage_beats_the_baseline(real_dir: Path, tmp_path: Path) -> None:
    """The whole command, as a user runs it: calibrated from the circles, baseline alongside."""
    from gnss_ins.runs.smooth import run_smooth

    team = real_dir / "freecode23-2024-03-24"
    res = run_smooth(
        [team / "drive1" / "drive1.bag"],
        tmp_path / "run",
        calib_from=[team / "circles" / "circle_imu.bag", team / "circles" / "circle_gps.bag"],
        outages=[(400.0, 30.0)],
    )
    w = res.summary["comparison"]["withheld_fix_error_m"]
    assert w["smoother"]["median"] < 3.0  # measured 0.82 m
    assert w["smoother"]["median"] < w["baseline"]["median"] / 3  # baseline: 14.5 m
    assert 0.0 < res.summary["x_c_m"] < 2.5  # inside the wheelbase, as above
    # The default (--noise auto): every estimate plausible. The rear-axle slip is barely
    # determined (−0.010 ± 0.018 s, σ 0.90 of the prior's; with the shipped σ as written it
    # came out inward, −0.045 ± 0.012 s), and the GNSS white σ runs to its clip (the data
    # ask ×0.054: the puck's error is smoother than white + Gauss-Markov), both warned; the
    # accelerometer's scale repeats its prior (the sensor's specification: not warned).
    warnings = res.summary["warnings"]
    starts = ("rear-axle slip", "noise auto, gnss")
    assert len(warnings) == len(starts), warnings
    assert all(w.startswith(t) for w, t in zip(warnings, starts, strict=True)), warnings
    assert "barely determined" in warnings[0] and "clipped to ×0.1" in warnings[1]
    assert abs(res.summary["rear_slip_s"]) < 2 * res.summary["rear_slip_sigma_s"]
    obs = res.summary["calibration_observability"]
    assert obs["rear_slip_s"] == pytest.approx(0.90, abs=0.05)
    assert obs["accel_scale_z"] == pytest.approx(0.69, abs=0.05)
    poor = ("rear_slip_s", "accel_scale_x", "accel_scale_y", "accel_scale_z")
    assert max(v for k, v in obs.items() if k not in poor) < 0.5  # arm z: 0.32
    corr = {(c["a"], c["b"]): c["r"] for c in res.summary["calibration_correlations"]}
    assert corr[("arm_z_m", "p_z_m")] < 0.0  # they trade (measured −0.18)
    assert ("arm_x_m", "latency_s") in corr and ("soft_iron_dxx", "soft_iron_dyy") in corr
