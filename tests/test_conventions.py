"""Frames and units: the one FRD -> FLU conversion and the attitude conventions."""

from __future__ import annotations

import numpy as np
import pytest

from gnss_ins.conventions import (
    enu_R_flu_from_vn_ypr,
    enu_yaw_rad_from_heading,
    frd_to_flu,
    heading_deg_from_enu_yaw,
    ned_R_frd_from_ypr,
    seconds_since,
)


def test_frd_to_flu_gravity_and_yaw_rate() -> None:
    # At rest the VN-100 reads specific force -g on its z (down): +g on FLU z (up).
    assert frd_to_flu([0.1, 0.2, -9.8]) == pytest.approx([0.1, -0.2, 9.8])
    # Turning left (counter-clockwise seen from above): gyro_z < 0 in FRD, > 0 in FLU.
    many = frd_to_flu(np.array([[0, 0, -0.3], [1, 2, 3]]))
    assert many.tolist() == [[0, 0, 0.3], [1, -2, -3]]
    with pytest.raises(ValueError, match="length 3"):
        frd_to_flu([1, 2])


@pytest.mark.parametrize(
    ("yaw", "forward_enu"),
    [(0, [0, 1, 0]), (90, [1, 0, 0]), (180, [0, -1, 0]), (-90, [-1, 0, 0])],
)
def test_vn_yaw_points_forward(yaw: float, forward_enu: list[float]) -> None:
    R = enu_R_flu_from_vn_ypr(yaw, 0, 0)
    assert R[:, 0] == pytest.approx(forward_enu, abs=1e-12)
    assert R[:, 2] == pytest.approx([0, 0, 1], abs=1e-12)  # level: body up is ENU up


def test_vn_pitch_and_roll_signs() -> None:
    # Nose up (positive pitch in NED/FRD) lifts body x above the horizon.
    assert enu_R_flu_from_vn_ypr(0, 10, 0)[2, 0] == pytest.approx(np.sin(np.radians(10)))
    # Right wing down (positive roll) tilts body-left (FLU y) upwards.
    assert enu_R_flu_from_vn_ypr(0, 0, 10)[2, 1] == pytest.approx(np.sin(np.radians(10)))


def test_rotations_are_proper() -> None:
    rng = np.random.default_rng(1)
    ypr = rng.uniform(-180, 180, (50, 3)) * [1, 0.45, 1]
    R = ned_R_frd_from_ypr(ypr[:, 0], ypr[:, 1], ypr[:, 2])
    assert R.shape == (50, 3, 3)
    assert np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)


def test_heading_enu_yaw_round_trip() -> None:
    h = np.array([0.0, 45.0, 90.0, 180.0, 270.0, 359.5])
    assert heading_deg_from_enu_yaw(enu_yaw_rad_from_heading(h)) == pytest.approx(h)
    assert enu_yaw_rad_from_heading(0.0) == pytest.approx(np.pi / 2)  # north = +90° from east


def test_seconds_since_is_exact_for_large_stamps() -> None:
    t0 = 1_711_303_746_530_951_680
    s = seconds_since(np.array([t0, t0 + 25_000_001], dtype=np.int64), t0)
    assert s.tolist() == [0.0, 0.025000001]
