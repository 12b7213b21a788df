"""The bag writer (every format read back by rosbags alone) and the sample drive."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from gnss_ins.conventions import GAUSS_TO_TESLA, enu_R_flu_from_vn_ypr, frd_to_flu
from gnss_ins.errors import OutputError
from gnss_ins.io.lines import LineStatus, parse_gga, parse_vnymr
from gnss_ins.io.sample import make_sample_recording
from gnss_ins.io.writer import RAW_LINE_MSGTYPE, UERE_M, write_bag
from gnss_ins.recording import ReadReport, Recording
from gnss_ins.series import GnssSeries

FORMATS = ["ros1", "mcap", "sqlite3"]
EXPECTED_TYPES = {
    "/imu/data": "sensor_msgs/msg/Imu",
    "/imu/mag": "sensor_msgs/msg/MagneticField",
    "/gps/fix": "sensor_msgs/msg/NavSatFix",
    "/imu/raw": RAW_LINE_MSGTYPE,
    "/gps/raw": RAW_LINE_MSGTYPE,
}
# The $VNYMR fields' last digits (half of one unit, plus float slack).
TOL_ACCEL_MPS2 = 0.5e-3 + 1e-9
TOL_GYRO_RADPS = 0.5e-6 + 1e-12
TOL_MAG_T = 0.5e-4 * GAUSS_TO_TESLA + 1e-15
TOL_ANGLE_DEG = 0.5e-3 + 1e-9


def bag_path(tmp_path: Path, fmt: str, name: str = "drive") -> Path:
    return tmp_path / (f"{name}.bag" if fmt == "ros1" else name)


@pytest.fixture(scope="module")
def sample() -> Recording:
    return make_sample_recording(20)


def read_back(path: Path) -> dict[str, Any]:
    """Every topic's type and messages (deserialized), by rosbags with no default typestore."""
    out: dict[str, Any] = {}
    with AnyReader([path]) as reader:
        for conn in reader.connections:
            out[conn.topic] = {"type": conn.msgtype, "msgs": []}
        for conn, stamp_ns, data in reader.messages():
            msg = reader.deserialize(data, conn.msgtype)
            out[conn.topic]["msgs"].append((stamp_ns, msg))
    return out


def header_ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


@pytest.fixture(scope="module", params=FORMATS)
def written(
    request: pytest.FixtureRequest, sample: Recording, tmp_path_factory: pytest.TempPathFactory
) -> tuple[str, Path, dict[str, Any]]:
    fmt = request.param
    path = bag_path(tmp_path_factory.mktemp(fmt), fmt)
    write_bag(sample, path, fmt)
    return fmt, path, read_back(path)


def test_topics_and_types(written: tuple[str, Path, dict[str, Any]]) -> None:
    _, _, topics = written
    assert {t: v["type"] for t, v in topics.items()} == EXPECTED_TYPES


def test_counts_stamps_and_receive_times(
    written: tuple[str, Path, dict[str, Any]], sample: Recording
) -> None:
    _, _, topics = written
    assert sample.imu is not None and sample.mag is not None and sample.gnss is not None
    series_stamps = {
        "/imu/data": sample.imu.stamp_ns,
        "/imu/mag": sample.mag.stamp_ns,
        "/gps/fix": sample.gnss.stamp_ns,
        "/imu/raw": sample.imu.stamp_ns,
        "/gps/raw": sample.gnss.stamp_ns,
    }
    for topic, stamps in series_stamps.items():
        msgs = topics[topic]["msgs"]
        assert len(msgs) == len(stamps), topic
        assert [header_ns(m) for _, m in msgs] == stamps.tolist(), topic
        assert [recv for recv, _ in msgs] == stamps.tolist(), topic


def test_first_imu_mag_and_fix_values(
    written: tuple[str, Path, dict[str, Any]], sample: Recording
) -> None:
    _, _, topics = written
    assert sample.imu is not None and sample.mag is not None and sample.gnss is not None
    assert sample.attitude is not None
    _, imu = topics["/imu/data"]["msgs"][0]
    acc, gyr = imu.linear_acceleration, imu.angular_velocity
    np.testing.assert_array_equal([acc.x, acc.y, acc.z], sample.imu.accel_mps2[0])
    np.testing.assert_array_equal([gyr.x, gyr.y, gyr.z], sample.imu.gyro_radps[0])
    assert imu.header.frame_id == "imu_link"

    # The orientation is enu_R_flu of the attitude sample with the same stamp.
    q = imu.orientation
    x, y, z, w = q.x, q.y, q.z, q.w
    R = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    att = sample.attitude
    expected = enu_R_flu_from_vn_ypr(att.yaw_deg[0], att.pitch_deg[0], att.roll_deg[0])
    np.testing.assert_allclose(R, expected, atol=1e-12)
    assert imu.orientation_covariance[0] != -1.0

    _, mag = topics["/imu/mag"]["msgs"][0]
    b = mag.magnetic_field
    np.testing.assert_array_equal([b.x, b.y, b.z], sample.mag.field_t[0])

    _, fix = topics["/gps/fix"]["msgs"][0]
    g = sample.gnss
    assert (fix.latitude, fix.longitude, fix.altitude) == (g.lat_deg[0], g.lon_deg[0], g.alt_m[0])
    assert fix.status.status == 0  # GGA quality 1: STATUS_FIX
    sigma_h = 1.2 * UERE_M
    np.testing.assert_allclose(
        np.asarray(fix.position_covariance)[[0, 4]], [sigma_h**2, sigma_h**2]
    )
    assert fix.position_covariance_type == 1  # APPROXIMATED


def test_raw_lines(written: tuple[str, Path, dict[str, Any]], sample: Recording) -> None:
    _, _, topics = written
    assert sample.imu is not None and sample.gnss is not None
    assert [m.line for _, m in topics["/imu/raw"]["msgs"]] == list(sample.imu.raw)
    assert [m.line for _, m in topics["/gps/raw"]["msgs"]] == list(sample.gnss.raw)


def test_each_format_embeds_the_custom_definition(
    written: tuple[str, Path, dict[str, Any]],
) -> None:
    _, path, _ = written
    with AnyReader([path]) as reader:
        conn = next(c for c in reader.connections if c.topic == "/imu/raw")
        assert "string line" in conn.msgdef.data
        assert RAW_LINE_MSGTYPE in reader.typestore.types


def test_without_attitude_orientation_is_flagged_absent(tmp_path: Path, sample: Recording) -> None:
    rec = Recording(sample.imu, None, None, None, ReadReport(sources=["test"]))
    path = tmp_path / "no_att.bag"
    write_bag(rec, path)
    topics = read_back(path)
    assert set(topics) == {"/imu/data", "/imu/raw"}
    _, imu = topics["/imu/data"]["msgs"][0]
    assert imu.orientation_covariance[0] == -1.0
    assert (imu.orientation.x, imu.orientation.y, imu.orientation.z, imu.orientation.w) == (
        0.0,
        0.0,
        0.0,
        1.0,
    )


def test_fix_status_and_covariance_mapping(tmp_path: Path) -> None:
    quality = np.array([0, 1, 2, 4, 5, -1], np.int64)
    n = len(quality)
    stamps = 1_000_000_000 + np.arange(n, dtype=np.int64) * 1_000_000_000
    hdop = np.array([np.nan, 1.0, 2.0, 0.8, 0.9, np.nan])
    gnss = GnssSeries(
        stamp_ns=stamps,
        lat_deg=np.full(n, 42.0),
        lon_deg=np.full(n, -71.0),
        alt_m=np.full(n, 5.0),
        fix_quality=quality,
        hdop=hdop,
        num_sats=np.full(n, 7, np.int64),
    )
    path = tmp_path / "fix"
    write_bag(Recording(None, None, gnss, None, ReadReport(sources=["test"])), path, "mcap")
    topics = read_back(path)
    assert set(topics) == {"/gps/fix"}  # no raw lines, no raw topic
    fixes = [m for _, m in topics["/gps/fix"]["msgs"]]
    assert [f.status.status for f in fixes] == [-1, 0, 1, 2, 2, 0]
    assert [f.position_covariance_type for f in fixes] == [0, 1, 1, 1, 1, 0]
    assert fixes[0].position_covariance.tolist() == [0.0] * 9
    assert fixes[2].position_covariance[0] == pytest.approx((2.0 * UERE_M) ** 2)


@pytest.mark.parametrize("fmt", FORMATS)
def test_refuses_to_overwrite(tmp_path: Path, fmt: str, sample: Recording) -> None:
    path = bag_path(tmp_path, fmt)
    write_bag(sample, path, fmt)
    with pytest.raises(
        OutputError, match=r"exists already; choose another name, or pass --overwrite to replace it"
    ):
        write_bag(sample, path, fmt)


@pytest.mark.parametrize("fmt", FORMATS)
def test_overwrite_replaces(tmp_path: Path, fmt: str, sample: Recording) -> None:
    path = bag_path(tmp_path, fmt)
    write_bag(make_sample_recording(2), path, fmt)
    write_bag(sample, path, fmt, overwrite=True)
    assert sample.imu is not None
    assert len(read_back(path)["/imu/data"]["msgs"]) == len(sample.imu)
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # no staging left


def test_unknown_format(tmp_path: Path, sample: Recording) -> None:
    with pytest.raises(OutputError, match=r"unknown bag format 'bag2'.*ros1, mcap, sqlite3"):
        write_bag(sample, tmp_path / "x", "bag2")


def test_path_must_suit_the_format(tmp_path: Path, sample: Recording) -> None:
    with pytest.raises(OutputError, match=r"ros1 bag must be a file ending in \.bag"):
        write_bag(sample, tmp_path / "x.mcap", "ros1")
    with pytest.raises(OutputError, match=r"must not end in \.bag"):
        write_bag(sample, tmp_path / "x.bag", "mcap")


def test_missing_folder(tmp_path: Path, sample: Recording) -> None:
    with pytest.raises(OutputError, match=r"does not exist; create it first"):
        write_bag(sample, tmp_path / "no" / "x.bag")


def test_empty_recording(tmp_path: Path) -> None:
    empty = Recording(None, None, None, None, ReadReport(sources=["test"]))
    with pytest.raises(OutputError, match=r"nothing to write"):
        write_bag(empty, tmp_path / "x.bag")


@pytest.mark.parametrize("fmt", FORMATS)
def test_failure_midway_removes_partial_output(
    tmp_path: Path, fmt: str, sample: Recording, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = bag_path(tmp_path, fmt)
    write_bag(make_sample_recording(2), path, fmt)
    before = read_back(path)
    calls = {"n": 0}
    from rosbags.rosbag1 import Writer as Ros1Writer
    from rosbags.rosbag2 import Writer as Ros2Writer

    writer: Any = Ros1Writer if fmt == "ros1" else Ros2Writer  # the bag's own writer fails
    original = writer.write

    def failing(self: Any, connection: Any, timestamp: int, data: bytes) -> None:
        calls["n"] += 1
        if calls["n"] > 100:
            raise RuntimeError("disk full (simulated)")
        original(self, connection, timestamp, data)

    monkeypatch.setattr(writer, "write", failing)
    with pytest.raises(RuntimeError, match="disk full"):
        write_bag(sample, path, fmt, overwrite=True)
    with pytest.raises(RuntimeError, match="disk full"):
        calls["n"] = 0
        write_bag(sample, bag_path(tmp_path, fmt, "other"), fmt)
    monkeypatch.undo()
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]  # nothing partial left
    after = read_back(path)  # the old bag is untouched
    assert {t: len(v["msgs"]) for t, v in after.items()} == {
        t: len(v["msgs"]) for t, v in before.items()
    }


# The sample drive.


def test_sample_at_rest_and_field_strength(sample: Recording) -> None:
    assert sample.imu is not None and sample.mag is not None
    at_rest = sample.imu.stamp_ns < sample.imu.stamp_ns[0] + 4_000_000_000
    accel_norm = np.linalg.norm(sample.imu.accel_mps2[at_rest], axis=1)
    np.testing.assert_allclose(accel_norm, 9.81, atol=0.05)
    np.testing.assert_allclose(sample.imu.gyro_radps[at_rest], 0.0, atol=2e-3)
    field_ut = np.linalg.norm(sample.mag.field_t, axis=1) * 1e6
    assert np.all((field_ut > 20) & (field_ut < 70))


def test_sample_circles(sample: Recording) -> None:
    assert sample.imu is not None
    driving = sample.imu.stamp_ns > sample.imu.stamp_ns[0] + 8_000_000_000
    np.testing.assert_allclose(sample.imu.gyro_radps[driving, 2], 0.25, atol=2e-3)
    # Centripetal: v * omega = 5 m/s * 0.25 rad/s to the left (+y in FLU).
    np.testing.assert_allclose(sample.imu.accel_mps2[driving, 1], 1.25, atol=0.05)


def test_sample_stamps_and_rates() -> None:
    rec = make_sample_recording(10)
    assert rec.imu is not None and rec.gnss is not None
    assert rec.imu.stamp_ns[0] == 1_711_303_746_000_000_000
    assert rec.imu.stamp_ns.dtype == np.int64
    assert set(np.diff(rec.imu.stamp_ns).tolist()) == {25_000_000}
    assert set(np.diff(rec.gnss.stamp_ns).tolist()) == {1_000_000_000}
    assert len(rec.imu) == 400 and len(rec.gnss) == 10


def test_sample_is_seeded() -> None:
    a, b, c = (
        make_sample_recording(3, seed=1),
        make_sample_recording(3, seed=1),
        make_sample_recording(3),
    )
    assert a.imu is not None and b.imu is not None and c.imu is not None
    np.testing.assert_array_equal(a.imu.accel_mps2, b.imu.accel_mps2)
    assert not np.array_equal(a.imu.accel_mps2, c.imu.accel_mps2)


def test_sample_vnymr_lines_agree_with_series(sample: Recording) -> None:
    assert sample.imu is not None and sample.mag is not None and sample.attitude is not None
    for i, line in enumerate(sample.imu.raw):
        vn, status = parse_vnymr(line)
        assert status is LineStatus.OK, line
        assert vn is not None
        np.testing.assert_allclose(
            frd_to_flu(vn.accel_mps2), sample.imu.accel_mps2[i], rtol=0, atol=TOL_ACCEL_MPS2
        )
        np.testing.assert_allclose(
            frd_to_flu(vn.gyro_radps), sample.imu.gyro_radps[i], rtol=0, atol=TOL_GYRO_RADPS
        )
        np.testing.assert_allclose(
            frd_to_flu(vn.mag_gauss) * GAUSS_TO_TESLA, sample.mag.field_t[i], rtol=0, atol=TOL_MAG_T
        )
        att = sample.attitude
        np.testing.assert_allclose(
            [vn.yaw_deg, vn.pitch_deg, vn.roll_deg],
            [att.yaw_deg[i], att.pitch_deg[i], att.roll_deg[i]],
            rtol=0,
            atol=TOL_ANGLE_DEG,
        )


def test_sample_gga_lines_agree_with_series(sample: Recording) -> None:
    assert sample.gnss is not None
    g = sample.gnss
    for i, line in enumerate(g.raw):
        gga, status = parse_gga(line)
        assert status is LineStatus.OK, line
        assert gga is not None
        # 5 decimals of minutes: 1e-5 / 60 degrees.
        assert gga.lat_deg == pytest.approx(g.lat_deg[i], abs=0.5e-5 / 60 + 1e-12)
        assert gga.lon_deg == pytest.approx(g.lon_deg[i], abs=0.5e-5 / 60 + 1e-12)
        assert gga.alt_m == pytest.approx(g.alt_m[i], abs=0.05 + 1e-9)
        assert (gga.fix_quality, gga.num_sats, gga.hdop) == (1, 9, 1.2)


def test_overwrite_replaces_only_bags(tmp_path: Path) -> None:
    """--overwrite never removes a folder of other files, nor a device (as root: /dev/null)."""
    rec = make_sample_recording(1.0)
    folder = tmp_path / "photos"
    folder.mkdir()
    (folder / "kept.jpg").write_bytes(b"x")
    with pytest.raises(OutputError, match=r"photos is a folder but not a ROS2 bag"):
        write_bag(rec, folder, "mcap", overwrite=True)
    assert (folder / "kept.jpg").read_bytes() == b"x"
    with pytest.raises(OutputError, match=r"/dev/null is not a file \(a device or a pipe\?\)"):
        write_bag(rec, Path("/dev/null"), "mcap", overwrite=True)
    bag = tmp_path / "bag"
    write_bag(rec, bag, "mcap")
    write_bag(rec, bag, "mcap", overwrite=True)  # a ROS2 bag folder is replaced
    assert (bag / "metadata.yaml").is_file()


def test_ros1_messages_packed_at_once_are_what_rosbags_serialises() -> None:
    """The batch writer's ROS1 Imu, MagneticField and RawLine messages (packed with numpy,
    not built one by one): each deserialises to the series' values and serialises back to
    the same bytes; an IMU sample without an attitude of its stamp says orientation unknown."""
    import dataclasses

    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from gnss_ins.io.writer import RAW_LINE_MSGDEF, BagMessages

    rec = make_sample_recording(2.0)
    assert rec.imu is not None and rec.mag is not None and rec.attitude is not None
    att = rec.attitude
    keep = np.arange(len(att)) % 3 != 0  # every third sample has no attitude of its stamp
    att = dataclasses.replace(
        att,
        stamp_ns=att.stamp_ns[keep],
        yaw_deg=att.yaw_deg[keep],
        pitch_deg=att.pitch_deg[keep],
        roll_deg=att.roll_deg[keep],
    )
    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(get_types_from_msg(RAW_LINE_MSGDEF, RAW_LINE_MSGTYPE))
    msgs = BagMessages(store)
    topics = [
        ("sensor_msgs/msg/Imu", msgs.imu(rec.imu, att)),
        ("sensor_msgs/msg/MagneticField", msgs.mag(rec.mag)),
        (RAW_LINE_MSGTYPE, msgs.raw(rec.imu.stamp_ns, rec.imu.raw, "imu_link")),
    ]
    for msgtype, messages in topics:
        for i, (stamp, data) in enumerate(messages):
            assert isinstance(data, bytes)
            m = store.deserialize_ros1(data, msgtype)
            assert store.serialize_ros1(m, msgtype) == data
            assert (m.header.seq, m.header.frame_id) == (i, "imu_link")
            assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == stamp
            if msgtype == "sensor_msgs/msg/Imu":
                w = m.angular_velocity
                assert [w.x, w.y, w.z] == list(rec.imu.gyro_radps[i])
                unknown = m.orientation_covariance[0] == -1.0
                assert unknown == (i % 3 == 0)
            elif msgtype == RAW_LINE_MSGTYPE:
                assert m.line == rec.imu.raw[i]
