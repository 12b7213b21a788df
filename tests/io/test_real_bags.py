"""Every real bag in ../shared/data/real reads, with the README's counts and physical sanity."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gnss_ins.io.load import load_recording
from gnss_ins.runs.inspect import inspect_inputs

# name: (paths relative to the real folder, IMU messages, GPS messages), from its README.
BAGS: dict[str, tuple[list[str], int, int]] = {
    "freecode23-circles": (
        [
            "freecode23-2024-03-24/circles/circle_imu.bag",
            "freecode23-2024-03-24/circles/circle_gps.bag",
        ],
        6001,
        147,
    ),
    "freecode23-drive1": (["freecode23-2024-03-24/drive1/drive1.bag"], 26857, 664),
    "freecode23-town-gps": (["freecode23-2024-03-24/drive1/town_gps.bag"], 0, 664),
    "rhoque1234": (["rhoque1234-2025-11-19/going_in_circles1"], 2983, 74),
    "olive326-circles": (["olive326-2025-11-19/circle_data"], 2530, 66),
    "olive326-idle": (["olive326-2025-11-19/idle_car"], 696, 17),
    "olive326-engine": (["olive326-2025-11-19/engine_on"], 1468, 37),
    "rohx17-circles": (
        [
            "rohx17-2024-04-01/IMU_data_going_in_circles.bag",
            "rohx17-2024-04-01/GPS_data_going_in_circles.bag",
        ],
        3991,
        77,
    ),
    "rohx17-drive": (["rohx17-2024-04-01/GPS_data_driving.bag"], 0, 834),
    "pateltirths1012": (["pateltirths1012-2024-03-30/data_going_in_circles.bag"], 1771, 55),
    "muhammadrafikh-r": (["muhammadrafikh-r-2023-11-15/data_going_in_circles.bag"], 5445, 85),
    "qian-wil": (["qian-wil-2025-03-26/data_going_in_circles2"], 3671, 73),
    "srirangam-r": (["srirangam-r-2024-10-21/data_going_in_circles"], 2551, 64),
    "yashwakde1": (["yashwakde1-2024-10-21/data_going_in_circles"], 5340, 134),
    "d0stmalone": (["d0stmalone-2023-11-23/data_going_in_circles.bag"], 3807, 95),
    "sujai-rajan": (["sujai-rajan-2023-03-15/data_going_in_circles.bag"], 6164, 154),
    "iftekharaziz1": (["iftekharaziz1-2024-12-03/lab5_cal.bag"], 3678, 91),
}

# |B| outside 20-70 µT even with the unit right: the raw $VNYMR line (always gauss) agrees.
MAG_EXCEPTIONS = {
    "qian-wil": (8.0, 13.0),  # raw lines say ~0.10 G: a strongly distorted mounting
    "iftekharaziz1": (60.0, 80.0),  # raw lines say ~0.72 G
}


def _msg_dirs(real_dir: Path, first: str) -> list[Path]:
    d = real_dir / first.split("/")[0] / "msg"
    return [d] if d.is_dir() else []


@pytest.mark.real
@pytest.mark.parametrize("name", sorted(BAGS))
def test_real_bag_counts_and_physics(real_dir: Path, name: str) -> None:
    rels, n_imu, n_gps = BAGS[name]
    rec = load_recording(
        [real_dir / r for r in rels], msg_dirs=_msg_dirs(real_dir, rels[0]), require=()
    )
    imu_rep, gps_rep = rec.report.stream("imu"), rec.report.stream("gps")
    if n_imu:
        assert rec.imu is not None and imu_rep is not None and rec.mag is not None
        assert imu_rep.messages == n_imu
        dropped = sum(v for k, v in imu_rep.counts.items() if k.endswith("_dropped"))
        assert imu_rep.samples + dropped == n_imu
        assert "imu_glitches_dropped" not in imu_rep.counts  # none in any real recording
        assert np.all(np.diff(rec.imu.stamp_ns) > 0)
        # Body FLU: gravity reaction on +z, |g| ≈ 9.8 (accelerometer scale errors up to ~6 %).
        g = rec.imu.accel_mps2.mean(axis=0)
        assert 9.2 < np.linalg.norm(g) < 10.6
        assert g[2] > 9.0
        b_ut = float(np.median(np.linalg.norm(rec.mag.field_t, axis=1))) * 1e6
        lo, hi = MAG_EXCEPTIONS.get(name, (20.0, 70.0))
        assert lo < b_ut < hi
        assert 19.0 < imu_rep.rate_hz < 43.0
    else:
        assert rec.imu is None
    if n_gps:
        assert rec.gnss is not None and gps_rep is not None
        assert gps_rep.messages == n_gps
        assert len(rec.gnss) == n_gps
        assert np.all(np.abs(rec.gnss.lat_deg - 42.34) < 0.1)
        assert np.all(np.abs(rec.gnss.lon_deg + 71.1) < 0.1)


@pytest.mark.real
def test_time_base_decisions_follow_the_readme_quirks(real_dir: Path) -> None:
    """GPS header stamps that are seconds-of-day or hours off fall back to receive time."""
    cases = {
        "d0stmalone-2023-11-23/data_going_in_circles.bag": "seconds-of-day",
        "iftekharaziz1-2024-12-03/lab5_cal.bag": "h from receive time",
        "muhammadrafikh-r-2023-11-15/data_going_in_circles.bag": "seconds-of-day",
    }
    for rel, phrase in cases.items():
        rep = load_recording([real_dir / rel], require=()).report.stream("gps")
        assert rep is not None
        tb = next(d for d in rep.decisions if d.name == "time_base")
        assert tb.value == "receive"
        assert phrase in tb.evidence
    imu = load_recording([real_dir / "freecode23-2024-03-24/drive1/drive1.bag"]).report
    tb = next(d for d in imu.streams[0].decisions if d.name == "time_base")
    assert tb.value == "header"


@pytest.mark.real
@pytest.mark.parametrize(
    ("rel", "unit"),
    [
        ("freecode23-2024-03-24/circles/circle_imu.bag", "gauss"),
        ("rhoque1234-2025-11-19/going_in_circles1", "tesla"),
        ("sujai-rajan-2023-03-15/data_going_in_circles.bag", "gauss"),
        ("d0stmalone-2023-11-23/data_going_in_circles.bag", "tesla"),  # raw line empty
    ],
)
def test_mag_unit_decided(real_dir: Path, rel: str, unit: str) -> None:
    rep = load_recording([real_dir / rel], require=()).report.stream("mag")
    assert rep is not None
    assert next(d for d in rep.decisions if d.name == "mag_unit").value == unit


@pytest.mark.real
def test_raw_lines_cross_checked(real_dir: Path) -> None:
    rec = load_recording([real_dir / "freecode23-2024-03-24/drive1/drive1.bag"])
    rep = rec.report.stream("imu")
    assert rep is not None
    assert rep.counts["raw_ok"] == 26857
    assert rep.counts.get("raw_mismatch_accel", 0) == 0
    assert rep.counts.get("raw_mismatch_gyro", 0) == 0
    assert rec.attitude is not None and len(rec.attitude) == 26857
    gps = rec.report.stream("gps")
    assert gps is not None and gps.counts["raw_ok"] == 664
    assert rec.gnss is not None and set(np.unique(rec.gnss.fix_quality)) == {1, 2}
    # rohx17's lines carry no checksum: counted, not rejected.
    r2 = load_recording([real_dir / "rohx17-2024-04-01/IMU_data_going_in_circles.bag"], require=())
    rep2 = r2.report.stream("imu")
    assert rep2 is not None and rep2.counts["raw_no_checksum"] == 3991


@pytest.mark.real
def test_qian_wil_zero_sample_dropped_and_counted(real_dir: Path) -> None:
    """One message has all-zero values (its raw line has a garbage prefix): dropped, counted."""
    base = real_dir / "qian-wil-2025-03-26"
    rec = load_recording([base / "data_going_in_circles2"], msg_dirs=[base / "msg"])
    rep = rec.report.stream("imu")
    assert rep is not None and rep.counts["all_zero_dropped"] == 1
    assert rec.imu is not None and len(rec.imu) == 3670
    assert any("string" in n for n in rec.report.notes)  # altitude "23.6,M"
    assert rec.gnss is not None and abs(float(rec.gnss.alt_m[0]) - 23.6) < 1e-9


@pytest.mark.real
def test_imu_and_gps_in_separate_bags_and_stationary(real_dir: Path) -> None:
    base = real_dir / "olive326-2025-11-19"
    report = inspect_inputs([base / "idle_car"])
    inp = report["inputs"][0]
    assert inp["stationary_intervals"], "a parked car must show a stationary interval"
    assert inp["stationary_intervals"][0]["duration_s"] > 10
    assert inp["gps_fix_histogram"] == {"2": 17}
    assert 9.5 < inp["physical"]["gravity_mps2"] < 9.9
