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
    assert res.summary["warnings"] == []  # every estimate plausible and observed
