"""A bag written by the project's own writer reads back identically, in every format."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gnss_ins.io.load import load_recording
from gnss_ins.io.sample import make_sample_recording
from gnss_ins.io.writer import write_bag


@pytest.mark.parametrize(("fmt", "name"), [("ros1", "d.bag"), ("mcap", "d"), ("sqlite3", "d")])
def test_round_trip(tmp_path: Path, fmt: str, name: str) -> None:
    rec = make_sample_recording(duration_s=15.0, seed=3)
    path = tmp_path / name
    write_bag(rec, path, fmt)
    back = load_recording([path])
    assert rec.imu is not None and back.imu is not None
    assert np.array_equal(back.imu.stamp_ns, rec.imu.stamp_ns)
    assert np.array_equal(back.imu.accel_mps2, rec.imu.accel_mps2)
    assert np.array_equal(back.imu.gyro_radps, rec.imu.gyro_radps)
    assert back.imu.raw == rec.imu.raw
    assert rec.mag is not None and back.mag is not None
    assert np.array_equal(back.mag.stamp_ns, rec.mag.stamp_ns)
    assert np.array_equal(back.mag.field_t, rec.mag.field_t)
    g, h = rec.gnss, back.gnss
    assert g is not None and h is not None
    for attr in ("stamp_ns", "lat_deg", "lon_deg", "alt_m", "fix_quality", "hdop", "num_sats"):
        assert np.array_equal(getattr(h, attr), getattr(g, attr)), attr
    assert h.raw == g.raw
    # Attitude comes back from the raw lines, which print 3 decimals.
    assert rec.attitude is not None and back.attitude is not None
    assert np.array_equal(back.attitude.stamp_ns, rec.attitude.stamp_ns)
    assert np.allclose(back.attitude.yaw_deg, rec.attitude.yaw_deg, atol=6e-4)
    assert np.allclose(back.attitude.roll_deg, rec.attitude.roll_deg, atol=6e-4)
    # Nothing dropped or suspicious on the way.
    for s in back.report.streams:
        bad = {k: v for k, v in s.counts.items() if v and k not in ("raw_ok",)}
        assert not bad, (s.role, bad)
