"""A turned IMU: the smoother finds the mounting (yaw and pitch) the simulator put in."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.eval.metrics import trajectory_at
from gnss_ins.factors.residuals import MOUNT_PITCH, MOUNT_YAW
from gnss_ins.sim.simulate import as_read, simulate
from gnss_ins.smoother.drive import smooth_recording
from tests.smoother.test_smoother import SIM_CFG

MOUNT_TOL_DEG = 0.1  # measured: within 0.07° over seeds 1-3 at ±5° yaw, 3° pitch


@pytest.mark.parametrize("yaw_deg", [5.0, -5.0])
def test_a_turned_imu_is_found(yaw_deg: float) -> None:
    cfg = resolve_sim_config("city", duration_s=600.0, seed=2)
    vehicle = dataclasses.replace(cfg.vehicle, imu_mount_yaw_deg=yaw_deg, imu_mount_pitch_deg=3.0)
    r = simulate(dataclasses.replace(cfg, vehicle=vehicle))
    _, sol, traj, _ = smooth_recording(as_read(r), SIM_CFG)
    mount = r.params["imu_mounting"]
    yaw, pitch = np.degrees(sol.calib[MOUNT_YAW]), np.degrees(sol.calib[MOUNT_PITCH])
    assert yaw == pytest.approx(mount["mount_yaw_deg"], abs=MOUNT_TOL_DEG)
    assert pitch == pytest.approx(mount["mount_pitch_deg"], abs=MOUNT_TOL_DEG)
    # The sign means what the conventions say: IMU x clockwise of the car's axis for yaw > 0.
    assert np.sign(yaw) == np.sign(yaw_deg)
    # The trajectory's heading is the IMU's (truth.csv too), not the car's.
    dh = traj.heading_deg - trajectory_at(r.truth, traj.stamp_ns)[1]
    assert np.sqrt(np.mean(((dh + 180) % 360 - 180) ** 2)) < 0.2
