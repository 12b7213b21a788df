"""The streaming bag writer: the same messages as write_bag, always a complete bag on close."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gnss_ins.errors import OutputError
from gnss_ins.io.load import load_recording
from gnss_ins.io.sample import make_sample_recording
from gnss_ins.io.writer import (
    GPS_TIME_TOPIC,
    GPS_VEL_TOPIC,
    RAW_LINE_MSGTYPE,
    TOPIC_TYPES,
    UERE_M,
    BagStreamWriter,
    enu_q_flu_from_vn_ypr,
    write_bag,
)
from gnss_ins.recording import Recording
from tests.io.test_writer import FORMATS, bag_path, read_back

T0_NS = 1_711_303_183_000_000_000


def stream_recording(rec: Recording, path: Path, fmt: str) -> None:
    """Write ``rec`` through BagStreamWriter, sample by sample, topics interleaved by time."""
    assert rec.imu is not None and rec.mag is not None and rec.gnss is not None
    att = rec.attitude
    assert att is not None
    events: list[tuple[int, int, int]] = []  # (stamp, order, index): IMU before GPS on ties
    events += [(int(t), 0, i) for i, t in enumerate(rec.imu.stamp_ns)]
    events += [(int(t), 1, i) for i, t in enumerate(rec.gnss.stamp_ns)]
    att_at = {int(t): i for i, t in enumerate(att.stamp_ns)}
    with BagStreamWriter(path, fmt) as w:
        for stamp, kind, i in sorted(events):
            if kind == 0:
                imu, mag = rec.imu, rec.mag
                j = att_at.get(stamp)
                q = (
                    enu_q_flu_from_vn_ypr(att.yaw_deg[j], att.pitch_deg[j], att.roll_deg[j])
                    if j is not None
                    else None
                )
                w.write_imu(stamp, tuple(imu.accel_mps2[i]), tuple(imu.gyro_radps[i]), q)
                w.write_mag(stamp, tuple(mag.field_t[i]))
                w.write_raw("imu", stamp, imu.raw[i])
            else:
                g = rec.gnss
                w.write_fix(
                    stamp,
                    g.lat_deg[i],
                    g.lon_deg[i],
                    g.alt_m[i],
                    int(g.fix_quality[i]),
                    g.hdop[i],
                )
                w.write_raw("gps", stamp, g.raw[i])


def as_plain(msg: Any) -> Any:
    """A message as nested builtins, for equality across two reads."""
    if hasattr(msg, "__dataclass_fields__"):
        return {k: as_plain(getattr(msg, k)) for k in msg.__dataclass_fields__}
    if isinstance(msg, np.ndarray):
        return msg.tolist()
    return msg


@pytest.mark.parametrize("fmt", FORMATS)
def test_stream_writes_what_write_bag_writes(tmp_path: Path, fmt: str) -> None:
    rec = make_sample_recording(8.0, seed=5)
    whole, streamed = bag_path(tmp_path, fmt, "whole"), bag_path(tmp_path, fmt, "streamed")
    write_bag(rec, whole, fmt)
    stream_recording(rec, streamed, fmt)
    a, b = read_back(whole), read_back(streamed)
    assert {t: v["type"] for t, v in a.items()} == {t: v["type"] for t, v in b.items()}
    for topic in a:
        ma = [(t, as_plain(m)) for t, m in a[topic]["msgs"]]
        mb = [(t, as_plain(m)) for t, m in b[topic]["msgs"]]
        assert ma == mb, topic
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([whole.name, streamed.name])


@pytest.mark.parametrize("fmt", FORMATS)
def test_streamed_bag_reads_back_through_the_reader(tmp_path: Path, fmt: str) -> None:
    rec = make_sample_recording(12.0, seed=2)
    path = bag_path(tmp_path, fmt)
    stream_recording(rec, path, fmt)
    back = load_recording([path])
    assert rec.imu is not None and back.imu is not None and back.gnss is not None
    assert np.array_equal(back.imu.stamp_ns, rec.imu.stamp_ns)
    assert back.imu.raw == rec.imu.raw
    assert rec.gnss is not None and back.gnss.raw == rec.gnss.raw
    imu_report = back.report.stream("imu")
    assert imu_report is not None and imu_report.counts == {"raw_ok": len(rec.imu)}


def test_velocity_time_reference_and_vdop(tmp_path: Path) -> None:
    path = tmp_path / "gps.bag"
    with BagStreamWriter(path) as w:
        w.write_fix(T0_NS, 42.3, -71.1, 10.0, 1, 1.2, vdop=2.0)
        w.write_fix(T0_NS + 1, 42.3, -71.1, 10.0, 2, math.nan)
        w.write_velocity(T0_NS + 2, 3.0, -4.0)
        w.write_time_reference(T0_NS + 3, 1_711_303_100_250_000_000)
    topics = read_back(path)
    assert {t: v["type"] for t, v in topics.items()} == {
        "/gps/fix": TOPIC_TYPES["/gps/fix"],
        GPS_VEL_TOPIC: "geometry_msgs/msg/TwistStamped",
        GPS_TIME_TOPIC: "sensor_msgs/msg/TimeReference",
    }
    (_, fix), (_, no_hdop) = topics["/gps/fix"]["msgs"]
    np.testing.assert_allclose(
        np.asarray(fix.position_covariance)[[0, 4, 8]],
        [(1.2 * UERE_M) ** 2, (1.2 * UERE_M) ** 2, (2.0 * UERE_M) ** 2],
    )
    assert no_hdop.position_covariance_type == 0 and no_hdop.status.status == 1
    (_, vel) = topics[GPS_VEL_TOPIC]["msgs"][0]
    assert (vel.twist.linear.x, vel.twist.linear.y, vel.twist.linear.z) == (3.0, -4.0, 0.0)
    (stamp, ref) = topics[GPS_TIME_TOPIC]["msgs"][0]
    assert stamp == T0_NS + 3
    assert (ref.time_ref.sec, ref.time_ref.nanosec, ref.source) == (
        1_711_303_100,
        250_000_000,
        "gps",
    )


def test_imu_without_orientation_is_flagged(tmp_path: Path) -> None:
    path = tmp_path / "imu.bag"
    with BagStreamWriter(path) as w:
        w.write_imu(T0_NS, (0.0, 0.0, 9.8), (0.0, 0.0, 0.1))
    (_, imu) = read_back(path)["/imu/data"]["msgs"][0]
    assert imu.orientation_covariance[0] == -1.0 and imu.orientation.w == 1.0


def test_quaternion_of_level_north_is_a_quarter_turn() -> None:
    # VN-100 yaw 0 (x forward pointing north), level: body x is ENU y, so enu_R_flu is a
    # +90° turn about z: q = (0, 0, sin 45°, cos 45°).
    q = enu_q_flu_from_vn_ypr(0.0, 0.0, 0.0)
    np.testing.assert_allclose(q, (0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)), atol=1e-15)


def test_exception_inside_the_block_still_leaves_a_complete_bag(tmp_path: Path) -> None:
    path = tmp_path / "cut.bag"
    with pytest.raises(KeyboardInterrupt), BagStreamWriter(path) as w:
        for k in range(5):
            w.write_raw("imu", T0_NS + k, f"$VNYMR,{k}")
        raise KeyboardInterrupt
    msgs = read_back(path)["/imu/raw"]["msgs"]
    assert [m.line for _, m in msgs] == [f"$VNYMR,{k}" for k in range(5)]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cut.bag"]  # no staging left


def test_exception_before_any_message_leaves_nothing(tmp_path: Path) -> None:
    with pytest.raises(RuntimeError, match="device"), BagStreamWriter(tmp_path / "x.bag"):
        raise RuntimeError("device failed")
    assert list(tmp_path.iterdir()) == []


def test_nothing_written_is_an_error_and_leaves_nothing(tmp_path: Path) -> None:
    w = BagStreamWriter(tmp_path / "empty", "mcap")
    with pytest.raises(OutputError, match=r"no message was written, so no bag was left at"):
        w.close()
    assert list(tmp_path.iterdir()) == []


def test_path_stays_absent_until_close(tmp_path: Path) -> None:
    path = tmp_path / "live.bag"
    w = BagStreamWriter(path)
    w.write_raw("gps", T0_NS, "$GPGGA")
    assert not path.exists()
    assert w.staging_dir.parent == tmp_path and w.staging_dir.name.startswith(".live.bag.")
    assert w.close() == path and path.is_file() and not w.staging_dir.exists()
    assert w.close() == path  # idempotent


@pytest.mark.parametrize("fmt", FORMATS)
def test_refuses_an_existing_target_at_open(tmp_path: Path, fmt: str) -> None:
    path = bag_path(tmp_path, fmt)
    if fmt == "ros1":
        path.write_bytes(b"")
    else:
        path.mkdir()
    with pytest.raises(
        OutputError, match=r"exists already; choose another name, or pass --overwrite"
    ):
        BagStreamWriter(path, fmt)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]


def test_target_appearing_while_recording_is_not_replaced(tmp_path: Path) -> None:
    path = tmp_path / "race.bag"
    w = BagStreamWriter(path)
    w.write_raw("imu", T0_NS, "$VNYMR")
    path.write_bytes(b"someone else's")
    with pytest.raises(OutputError, match=r"appeared while recording .* the complete bag is "):
        w.close()
    assert path.read_bytes() == b"someone else's"
    kept = w.staging_dir / "race.bag"
    assert [m.line for _, m in read_back(kept)["/imu/raw"]["msgs"]] == ["$VNYMR"]


def test_overwrite_replaces_at_close(tmp_path: Path) -> None:
    path = tmp_path / "again"
    path.mkdir()
    with BagStreamWriter(path, "sqlite3", overwrite=True) as w:
        w.write_raw("imu", T0_NS, "$VNYMR")
    assert read_back(path)["/imu/raw"]["type"] == RAW_LINE_MSGTYPE


def test_abort_leaves_nothing(tmp_path: Path) -> None:
    w = BagStreamWriter(tmp_path / "gone.bag")
    w.write_raw("imu", T0_NS, "$VNYMR")
    w.abort()
    assert list(tmp_path.iterdir()) == []


def test_write_after_close_and_bad_role(tmp_path: Path) -> None:
    w = BagStreamWriter(tmp_path / "c.bag")
    with pytest.raises(ValueError, match=r"role must be 'imu' or 'gps', got 'mag'"):
        w.write_raw("mag", T0_NS, "x")
    w.write_raw("imu", T0_NS, "x")
    w.close()
    with pytest.raises(OutputError, match=r"is closed; no more messages"):
        w.write_raw("imu", T0_NS + 1, "y")


def test_bad_targets_are_refused_like_write_bag(tmp_path: Path) -> None:
    with pytest.raises(OutputError, match=r"unknown bag format 'bag2'"):
        BagStreamWriter(tmp_path / "x", "bag2")
    with pytest.raises(OutputError, match=r"must not end in \.bag"):
        BagStreamWriter(tmp_path / "x.bag", "mcap")
    with pytest.raises(OutputError, match=r"does not exist; create it first"):
        BagStreamWriter(tmp_path / "no" / "x.bag")
