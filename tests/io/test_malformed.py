"""Malformed inputs: each gets a clear error of its own class, or an exact count."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag1 import Writer
from rosbags.typesys import Stores, get_typestore

from gnss_ins.config.common import Config, ReadConfig
from gnss_ins.errors import BagError, InputError, RawLineError, TimestampError, TopicError
from gnss_ins.io.lines import with_checksum
from gnss_ins.io.load import load_recording
from tests.bagfactory import ImuRow, LabBag, imu_raw, lab_rows, write_lab_bag


def _cfg(**read: object) -> Config:
    return Config(read=dataclasses.replace(ReadConfig(), **read))  # type: ignore[arg-type]


def test_good_lab_bag_reads_exactly(tmp_path: Path) -> None:
    bag = write_lab_bag(tmp_path / "good.bag", lab_rows())
    rec = load_recording([bag])
    assert rec.imu is not None and rec.gnss is not None and rec.mag is not None
    assert len(rec.imu) == 200 and len(rec.gnss) == 5
    # FRD -> FLU at the boundary; gauss -> tesla.
    assert rec.imu.accel_mps2[0, 2] == pytest.approx(9.81, abs=0.05)
    assert rec.mag.field_t[0] == pytest.approx([0.21e-4, -0.02e-4, 0.48e-4])
    rep = rec.report.stream("imu")
    assert rep is not None and rep.counts["raw_ok"] == 200
    assert [d.value for d in rep.decisions] == ["header", "frd"]
    assert rec.gnss.fix_quality.tolist() == [1] * 5 and rec.gnss.num_sats.tolist() == [9] * 5


def test_empty_bag(tmp_path: Path) -> None:
    path = tmp_path / "empty.bag"
    ts = get_typestore(Stores.ROS1_NOETIC)
    with Writer(path) as w:
        w.add_connection("/imu", "sensor_msgs/msg/Imu", typestore=ts)
    with pytest.raises(BagError, match=r"empty\.bag: the bag holds no messages"):
        load_recording([path])


def test_truncated_bag(tmp_path: Path) -> None:
    good = write_lab_bag(tmp_path / "good.bag", lab_rows())
    cut = tmp_path / "cut.bag"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(BagError, match=r"cut\.bag: cannot read the bag .*truncated or corrupted"):
        load_recording([cut])


def test_not_a_bag(tmp_path: Path) -> None:
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"this is not a rosbag\n" * 10)
    with pytest.raises(BagError, match=r"junk\.bag: cannot read the bag"):
        load_recording([junk])


def test_missing_file_and_unknown_suffix(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such file"):
        load_recording([tmp_path / "nope.bag"])
    other = tmp_path / "drive.txt"
    other.write_text("x")
    with pytest.raises(InputError, match=r"unknown input kind '\.txt'"):
        load_recording([other])


def test_missing_gps(tmp_path: Path) -> None:
    bag = lab_rows()
    bag.gps = []
    path = write_lab_bag(tmp_path / "nogps.bag", bag)
    with pytest.raises(TopicError, match=r"no GPS stream in .*nogps\.bag .*found: .*/imu"):
        load_recording([path])
    assert load_recording([path], require=("imu",)).gnss is None


def test_unknown_layout(tmp_path: Path) -> None:
    bag = LabBag(imu=[], gps=[], extra_string_topic=True)
    path = write_lab_bag(tmp_path / "strings.bag", bag)
    with pytest.raises(TopicError, match="no IMU, magnetometer or GPS stream"):
        load_recording([path], require=())


def test_two_imu_candidates_need_a_choice(tmp_path: Path) -> None:
    bag = lab_rows()
    bag.imu_topics = ("/imu", "/imu2")
    path = write_lab_bag(tmp_path / "two.bag", bag)
    with pytest.raises(TopicError, match=r"2 candidate imu streams: .*/imu .*/imu2.*--imu-topic"):
        load_recording([path])
    rec = load_recording([path], topics={"imu": "/imu2"})
    assert rec.report.stream("imu") is not None
    assert rec.report.stream("imu").topic == "/imu2"  # type: ignore[union-attr]
    assert any("/imu (" in t for t in rec.report.other_topics)


def test_non_monotonic_stamps(tmp_path: Path) -> None:
    bag = lab_rows()
    bag.imu[50].header_ns, bag.imu[51].header_ns = bag.imu[51].header_ns, bag.imu[50].header_ns
    path = write_lab_bag(tmp_path / "swap.bag", bag)
    # auto: receive time is monotonic, so it is used and the choice is explained.
    rep = load_recording([path]).report.stream("imu")
    assert rep is not None
    assert rep.decisions[0].value == "receive" and "backwards 1 times" in rep.decisions[0].evidence
    # forced header stamps: an error naming the row, unless sorting is asked for.
    with pytest.raises(TimestampError, match=r"go backwards 1 times \(first at row 51.*sort"):
        load_recording([path], _cfg(time_base="header"))
    rec = load_recording([path], _cfg(time_base="header", time_order="sort"))
    rep = rec.report.stream("imu")
    assert rep is not None and rep.counts["reordered"] == 1
    assert rec.imu is not None and np.all(np.diff(rec.imu.stamp_ns) > 0) and len(rec.imu) == 200


def test_duplicate_messages_dropped_and_counted(tmp_path: Path) -> None:
    bag = lab_rows()
    bag.imu.insert(10, dataclasses.replace(bag.imu[10], recv_ns=bag.imu[10].recv_ns + 1))
    path = write_lab_bag(tmp_path / "dup.bag", bag)
    rec = load_recording([path])
    rep = rec.report.stream("imu")
    assert rep is not None and rep.counts["duplicate_messages_dropped"] == 1
    assert rec.imu is not None and len(rec.imu) == 200 and rep.messages == 201


def test_same_stamp_different_data_is_an_error(tmp_path: Path) -> None:
    bag = lab_rows()
    twin = dataclasses.replace(bag.imu[10], recv_ns=bag.imu[10].recv_ns + 1, gyro_frd=(0.1, 0, 0))
    bag.imu.insert(11, twin)
    path = write_lab_bag(tmp_path / "twin.bag", bag)
    with pytest.raises(TimestampError, match="1 samples share a time stamp"):
        load_recording([path])
    rep = load_recording([path], _cfg(time_order="sort")).report.stream("imu")
    assert rep is not None and rep.counts["same_stamp_dropped"] == 1


def _corrupt(line: str) -> str:
    body, cs = line.rsplit("*", 1)
    return f"{body}*{(int(cs, 16) ^ 0x01):02X}"


def test_bad_checksums_counted_below_the_limit(tmp_path: Path) -> None:
    bag = lab_rows()
    bag.imu[3].raw = _corrupt(imu_raw(bag.imu[3]))
    bag.imu[4].raw = "$VNYMR,+010.000,garbage*00"
    bag.imu[5].raw = ""
    path = write_lab_bag(tmp_path / "few.bag", bag)
    rep = load_recording([path]).report.stream("imu")
    assert rep is not None
    assert rep.counts["raw_bad_checksum"] == 1
    assert rep.counts["raw_malformed"] == 1
    assert rep.counts["raw_empty"] == 1
    assert rep.counts["raw_ok"] == 197


def test_bad_checksums_above_the_limit(tmp_path: Path) -> None:
    bag = lab_rows()
    for r in bag.imu[::2]:
        r.raw = _corrupt(imu_raw(r))
    path = write_lab_bag(tmp_path / "bad.bag", bag)
    with pytest.raises(
        RawLineError,
        match=r"100 of 200 raw lines fail their checksum.*"
        r"max_bad_checksum_fraction",
    ):
        load_recording([path])


def test_raw_lines_that_disagree_with_the_message(tmp_path: Path) -> None:
    bag = lab_rows()
    for r in bag.imu:
        r.raw = imu_raw(ImuRow(0, 0, accel_frd=(1.0, 2.0, -9.0)))
    path = write_lab_bag(tmp_path / "mism.bag", bag)
    with pytest.raises(RawLineError, match="disagree with the decoded"):
        load_recording([path])
    rep = load_recording([path], _cfg(max_raw_mismatch_fraction=1.0)).report.stream("imu")
    assert rep is not None and rep.counts["raw_mismatch_accel"] == 200


def test_gps_without_fix_is_dropped_and_counted(tmp_path: Path) -> None:
    bag = lab_rows()
    bag.gps[2].lat_deg = float("nan")
    bag.gps[2].lon_deg = float("nan")
    bag.gps[2].raw = with_checksum("GPGGA,120000.000,,,,,0,00,,,M,,M,,")
    path = write_lab_bag(tmp_path / "nofix.bag", bag)
    rec = load_recording([path])
    rep = rec.report.stream("gps")
    assert rep is not None and rep.counts["no_position_dropped"] == 1
    assert rec.gnss is not None and len(rec.gnss) == 4


def test_ambiguous_frame_and_unit_can_be_forced(tmp_path: Path) -> None:
    bag = lab_rows()
    for r in bag.imu:
        r.accel_frd = (9.81, 0.0, 0.0)  # gravity on x: cannot tell
    path = write_lab_bag(tmp_path / "sideways.bag", bag)
    with pytest.raises(InputError, match=r"cannot tell the IMU axes.*read\.imu_frame"):
        load_recording([path], _cfg(max_raw_mismatch_fraction=1.0))
    rec = load_recording(
        [path], _cfg(imu_frame="frd", mag_unit="gauss", max_raw_mismatch_fraction=1.0)
    )
    rep = rec.report.stream("imu")
    assert rep is not None and rep.decisions[1].overridden


@pytest.mark.real
def test_sqlite3_without_definitions_names_msg_dir(real_dir: Path) -> None:
    bag = real_dir / "qian-wil-2025-03-26" / "data_going_in_circles2"
    with pytest.raises(BagError, match=r"no message definition for /imu .*--msg-dir DIR"):
        load_recording([bag])
    with pytest.raises(BagError, match="not a folder"):
        load_recording([bag], msg_dirs=[real_dir / "nope"])


def test_the_same_file_twice(tmp_path: Path) -> None:
    """Before: ValueError (truth value ambiguous) from comparing streams holding arrays."""
    path = write_lab_bag(tmp_path / "drive.bag", lab_rows())
    with pytest.raises(InputError, match=r"drive\.bag: the same file is given twice"):
        load_recording([path, path])
    with pytest.raises(InputError, match=r"the same file is given twice"):
        load_recording([path, tmp_path / "." / "drive.bag"])


def test_two_copies_of_a_file_name_both_candidates(tmp_path: Path) -> None:
    """Equal content in two files: the raw-line streams must not be compared by value."""
    from gnss_ins.io.sample import make_sample_recording
    from gnss_ins.io.writer import write_bag

    a, b = tmp_path / "a.bag", tmp_path / "b.bag"
    write_bag(make_sample_recording(2.0), a)
    b.write_bytes(a.read_bytes())
    with pytest.raises(TopicError, match=r"2 candidate imu streams: .*a\.bag:/imu/data.*b\.bag"):
        load_recording([a, b])


def _sqlite3_without_definitions(tmp_path: Path) -> Path:
    """A humble-style sqlite3 bag: our writer's bag with its message definitions removed."""
    import sqlite3

    from gnss_ins.io.sample import make_sample_recording
    from gnss_ins.io.writer import write_bag

    folder = tmp_path / "drive_db3"
    write_bag(make_sample_recording(3.0), folder, "sqlite3")
    (db,) = folder.glob("*.db3")
    con = sqlite3.connect(db)
    con.execute("DELETE FROM message_definitions")
    con.commit()
    con.close()
    return folder


def test_msg_dir_with_flat_msg_files(tmp_path: Path) -> None:
    """``--msg-dir`` holding RawLine.msg itself (copied out of a workspace), not <pkg>/msg/."""
    bag = _sqlite3_without_definitions(tmp_path)
    with pytest.raises(BagError, match=r"no message definition for /imu/raw \(gnss_ins_msgs/msg/"):
        load_recording([bag])
    flat = tmp_path / "copied"
    flat.mkdir()
    (flat / "RawLine.msg").write_text("std_msgs/Header header\nstring line\n", encoding="utf-8")
    rec = load_recording([bag], msg_dirs=[flat])
    imu = rec.report.stream("imu")
    assert imu is not None and imu.counts["raw_ok"] == 120
    nested = tmp_path / "ws" / "gnss_ins_msgs" / "msg"
    nested.mkdir(parents=True)
    (nested / "RawLine.msg").write_text("std_msgs/Header header\nstring line\n", encoding="utf-8")
    rec2 = load_recording([bag], msg_dirs=[tmp_path / "ws"])
    assert rec2.report.stream("imu").counts["raw_ok"] == 120  # type: ignore[union-attr]
