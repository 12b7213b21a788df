"""Real CSV exports go through the same decisions as bags, and agree with the bags they mirror."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gnss_ins.errors import TimestampError
from gnss_ins.io.load import load_recording


@pytest.mark.real
def test_town_imu_csv_equals_drive1_bag(real_dir: Path) -> None:
    """drive1.bag was rebuilt from town_imu.csv: the two must read to the same series."""
    d = real_dir / "freecode23-2024-03-24" / "drive1"
    csv = load_recording([d / "town_imu.csv", d / "town_gps.bag"])
    bag = load_recording([d / "drive1.bag"])
    assert csv.imu is not None and bag.imu is not None
    assert len(csv.imu) == len(bag.imu) == 26857
    # The CSV printed float seconds: its stamps are the bag's to well under a microsecond.
    assert np.max(np.abs(csv.imu.stamp_ns - bag.imu.stamp_ns)) < 1_000
    assert np.array_equal(csv.imu.accel_mps2, bag.imu.accel_mps2)
    assert np.array_equal(csv.imu.gyro_radps, bag.imu.gyro_radps)
    assert csv.mag is not None and bag.mag is not None
    assert np.allclose(csv.mag.field_t, bag.mag.field_t, rtol=0, atol=1e-12)
    assert csv.attitude is not None and bag.attitude is not None
    assert np.allclose(csv.attitude.yaw_deg, bag.attitude.yaw_deg, atol=1e-9)
    assert csv.gnss is not None and bag.gnss is not None
    assert np.array_equal(csv.gnss.lat_deg, bag.gnss.lat_deg)


@pytest.mark.real
@pytest.mark.parametrize(
    ("rels", "n_imu", "n_gps", "unit"),
    [
        (
            [
                "olive326-2025-11-19/csv/circle_data_0_imu.csv",
                "olive326-2025-11-19/csv/circle_data_0_gps.csv",
            ],
            2530,
            66,
            "tesla",
        ),
        (["aryaman-2024-10-21/data_going_in_circles.csv"], 3987, 98, "tesla"),
        (
            [
                "sazgar001-2024-03-26/going_in_circles_imu.csv",
                "sazgar001-2024-03-26/going_in_circles_gps.csv",
            ],
            3788,
            95,
            "tesla",
        ),
        (
            [
                "muhammadrafikh-r-2023-11-15/csv_circles/imu.csv",
                "muhammadrafikh-r-2023-11-15/csv_circles/gps.csv",
            ],
            5445,
            85,
            "tesla",
        ),
    ],
)
def test_csv_pairs_assemble(
    real_dir: Path, rels: list[str], n_imu: int, n_gps: int, unit: str
) -> None:
    rec = load_recording([real_dir / r for r in rels])
    assert rec.imu is not None and len(rec.imu) == n_imu  # (no IMU glitch dropped)
    assert rec.gnss is not None and len(rec.gnss) == n_gps
    assert rec.imu.accel_mps2[:, 2].mean() > 9.0  # FRD converted to FLU
    mag = rec.report.stream("mag")
    assert mag is not None
    assert next(d.value for d in mag.decisions if d.name == "mag_unit") == unit
    assert rec.mag is not None
    assert 20 < np.median(np.linalg.norm(rec.mag.field_t, axis=1)) * 1e6 < 70


def test_csv_backwards_rows_are_an_error(tmp_path: Path) -> None:
    f = tmp_path / "imu.csv"
    rows = ["t,frame_id,gyro_x,gyro_y,gyro_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,raw_vnymr"]
    for i in (0, 1, 3, 2, 4, 5, 6, 7):
        rows.append(f"{1700000000 + i * 0.025:.3f},imu,0,0,0.001,0.1,0.2,-9.8,2e-5,1e-6,4e-5,")
    f.write_text("\n".join(rows) + "\n")
    with pytest.raises(TimestampError, match=r"imu\.csv:csv:imu .*go backwards 1 times"):
        load_recording([f], require=("imu",))
