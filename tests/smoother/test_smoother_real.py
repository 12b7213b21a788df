"""The smoother on the real drive1 (freecode23): converges, bridges an outage, plausible sensors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gnss_ins.io.load import load_recording
from gnss_ins.smoother.config import SmootherConfig
from gnss_ins.smoother.run import smooth_recording, withheld_score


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
    assert 0.0 < c[4] < 1.0  # x_c
    assert np.linalg.norm(c[0:3]) < 2.5  # antenna arm
    assert 0.0 < c[3] < 1.5  # GNSS latency
    assert -9.0 < np.degrees(c[5]) < -5.0  # mounting yaw


@pytest.mark.real
def test_drive1_outage_beats_the_baseline(real_dir: Path, tmp_path: Path) -> None:
    """The whole command, as a user runs it: calibrated from the circles, baseline alongside."""
    from gnss_ins.smoother.run import run_smooth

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
    assert 0.0 < res.summary["x_c_m"] < 1.0
    # Every estimate plausible but the rear-axle slip; the two the drive cannot see are the
    # antenna's height (only p_z + l_z shows on level roads): posterior σ 0.65 of the
    # prior's, and the accelerometer's z scale (only b_z − s_z·g shows: f_z ≈ g
    # throughout), 0.67. The slip comes out inward of the turns (measured −0.045 ± 0.012 s,
    # 2.2 prior σ out, σ 0.62 of the prior's): not tyre slip, and said so three ways.
    warnings = res.summary["warnings"]
    starts = (
        "the rear-axle slip is estimated inward",
        "x_c, lever arm and latency",
        "antenna arm z",
        "rear-axle slip",  # barely determined
        "accelerometer scale error z",
        "rear-axle slip",  # beyond 2 prior σ
    )
    assert len(warnings) == len(starts), warnings
    assert all(w.startswith(t) for w, t in zip(warnings, starts, strict=True)), warnings
    assert "barely determined" in warnings[3] and "prior σ from its prior" in warnings[5]
    assert res.summary["rear_slip_s"] < -2 * res.summary["rear_slip_sigma_s"]
    obs = res.summary["calibration_observability"]
    assert obs["arm_z_m"] == pytest.approx(0.65, abs=0.05)
    assert obs["accel_scale_z"] == pytest.approx(0.67, abs=0.05)
    assert obs["rear_slip_s"] == pytest.approx(0.62, abs=0.05)
    poor = ("arm_z_m", "accel_scale_z", "rear_slip_s")
    assert max(v for k, v in obs.items() if k not in poor) < 0.5
    corr = {(c["a"], c["b"]): c["r"] for c in res.summary["calibration_correlations"]}
    assert corr[("arm_z_m", "p_z_m")] < -0.3  # measured −0.43: they trade, their sum is seen
    assert ("arm_x_m", "latency_s") in corr and ("soft_iron_dxx", "soft_iron_dyy") in corr
