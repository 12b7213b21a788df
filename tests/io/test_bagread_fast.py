"""The fast bag paths read exactly what the reference path (rosbags, message by message) reads.

Way 1 (ROS1 without rosbags' reader) and way 2 (rosbags' raw messages, decoded per
connection) are compared with ``read_bag(..., fast=False)``: every native stream, and the
assembled recording (series, reports, counts), must be equal, arrays exactly.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from gnss_ins.config.common import Config
from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.errors import BagError
from gnss_ins.io import bagread, ros1raw
from gnss_ins.io.assemble import assemble
from gnss_ins.io.bagread import read_bag
from gnss_ins.io.columnar import FastPathError, MessageBatch, decode_columns
from gnss_ins.io.ros1raw import read_ros1
from gnss_ins.io.sample import make_sample_recording
from gnss_ins.io.writer import write_bag
from gnss_ins.sim.simulate import simulate, write_simulation

from .test_real_bags import BAGS, _msg_dirs


def assert_same(a: Any, b: Any, where: str = "") -> None:
    """Deep equality of dataclasses, lists, dicts and arrays (exact, NaN equal to NaN)."""
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray), where
        assert a.dtype == b.dtype and a.shape == b.shape, where
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), where
    elif dataclasses.is_dataclass(a) and not isinstance(a, type):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            assert_same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, list | tuple):
        assert type(a) is type(b) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, dict):
        assert list(a) == list(b), where
        for k in a:
            assert_same(a[k], b[k], f"{where}[{k}]")
    else:
        assert type(a) is type(b) and a == b, (where, a, b)


@pytest.fixture
def no_fallback(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fail if any connection is deserialized message by message on the fast paths."""

    def refuse(*args: object) -> None:
        raise AssertionError(f"per-message fallback used for {args[1]}")

    monkeypatch.setattr(bagread, "_one_by_one", refuse)


def _check(paths: list[Path], msg_dirs: list[Path] | None = None) -> None:
    """Fast and reference reads of ``paths`` give equal streams and recordings."""
    dirs = msg_dirs or []
    fast = [read_bag(p, dirs) for p in paths]
    slow = [read_bag(p, dirs, fast=False) for p in paths]
    assert_same(fast, slow, "contents")
    streams_f = [s for c in fast for s in c.streams]
    streams_s = [s for c in slow for s in c.streams]
    names = [str(p) for p in paths]
    rec_f = assemble(streams_f, Config(), names, require=())
    rec_s = assemble(streams_s, Config(), names, require=())
    assert_same(rec_f, rec_s, "recording")


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 2-minute simulated city drive (ROS1), also written as mcap and sqlite3."""
    out = tmp_path_factory.mktemp("sim")
    write_simulation(simulate(resolve_sim_config("city", duration_s=120, seed=5)), out / "s")
    rec = read_bag(out / "s" / "drive.bag")
    assert rec.streams
    from gnss_ins.io.load import load_recording

    back = load_recording([out / "s" / "drive.bag"])
    for fmt in ("mcap", "sqlite3"):
        write_bag(back, out / fmt, fmt)
    return out


def test_sim_ros1_takes_way_1(sim_dir: Path, no_fallback: None) -> None:
    bag = sim_dir / "s" / "drive.bag"
    contents = bagread._read_ros1_raw(bag, bag, {})
    assert {type(s).__name__ for s in contents.streams} == {
        "NativeImu",
        "NativeMag",
        "NativeGps",
        "NativeRawLines",
    }
    _check([bag])


@pytest.mark.parametrize("fmt", ["mcap", "sqlite3"])
def test_sim_ros2_takes_way_2(sim_dir: Path, fmt: str, no_fallback: None) -> None:
    _check([sim_dir / fmt])


@pytest.mark.parametrize(("fmt", "name"), [("ros1", "d.bag"), ("mcap", "d"), ("sqlite3", "d")])
def test_writer_bags(tmp_path: Path, fmt: str, name: str, no_fallback: None) -> None:
    write_bag(make_sample_recording(duration_s=20.0, seed=4), tmp_path / name, fmt)
    _check([tmp_path / name])


def test_topic_choice(sim_dir: Path) -> None:
    bag = sim_dir / "s" / "drive.bag"
    fast = read_bag(bag, topics={"imu": "/nothing"})
    slow = read_bag(bag, topics={"imu": "/nothing"}, fast=False)
    assert_same(fast, slow)
    assert any("imu not chosen" in t for t in fast.other_topics)


def _ros1_bag(
    path: Path,
    compression: str | None,
    frame_ids: list[str],
    *,
    chunk_bytes: int = 1 << 20,
    slots: list[int] | None = None,
) -> None:
    """A ROS1 bag of MagneticField messages with the given frame ids (their lengths vary),
    in chunks of about ``chunk_bytes``; message ``i`` at time slot ``slots[i]`` (default
    ``i``: in time order)."""
    store = get_typestore(Stores.ROS1_NOETIC)
    Mag = store.types["sensor_msgs/msg/MagneticField"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    Vec = store.types["geometry_msgs/msg/Vector3"]
    writer = Ros1Writer(path)
    writer.chunk_threshold = chunk_bytes
    if compression:
        writer.set_compression(getattr(Ros1Writer.CompressionFormat, compression))
    with writer:
        conn = writer.add_connection("/mag", Mag.__msgtype__, typestore=store)
        for i, frame in enumerate(frame_ids):
            t = 1_700_000_000 * 10**9 + (slots[i] if slots else i) * 25_000_000
            msg = Mag(
                Header(i, Time(t // 10**9, t % 10**9), frame),
                Vec(0.2 + i * 1e-3, -0.1, 0.4),
                np.zeros(9),
            )
            writer.write(conn, t, store.serialize_ros1(msg, Mag.__msgtype__))


@pytest.mark.parametrize("compression", [None, "BZ2", "LZ4"])
def test_ros1_compression_and_varying_strings(tmp_path: Path, compression: str | None) -> None:
    bag = tmp_path / "m.bag"
    _ros1_bag(bag, compression, [f"mag{'x' * (i % 7)}" for i in range(300)])
    if compression == "LZ4":  # way 1 reads none and bz2 chunks only; way 2 takes it
        with pytest.raises(FastPathError, match="compression lz4"):
            read_ros1(bag)
    else:
        assert len(read_ros1(bag).recv_ns) == 1
    _check([bag])


@pytest.mark.parametrize("compression", [None, "BZ2"])
def test_ros1_read_a_run_of_chunks_at_a_time(
    tmp_path: Path, compression: str | None, monkeypatch: pytest.MonkeyPatch, no_fallback: None
) -> None:
    """Way 1 decodes the chunks a run at a time: one chunk per run, messages out of time
    order across the chunks (rosbags sorts them), gives what the reference reads."""
    bag = tmp_path / "m.bag"
    slots = np.random.default_rng(3).permutation(400).tolist()
    slots[5] = slots[6]  # two messages at the same time keep their order in the file
    frames = [f"mag{'x' * (i % 5)}" for i in range(400)]
    _ros1_bag(bag, compression, frames, chunk_bytes=2_000, slots=slots)
    assert len(read_ros1(bag).chunks) > 20
    slow = read_bag(bag, fast=False)
    for run_bytes in (1, 7_000):
        monkeypatch.setattr(ros1raw, "SEGMENT_BYTES", run_bytes)
        assert_same(read_bag(bag), slow, f"runs of {run_bytes} bytes")


def _non_utf8(bag: Path, messages: int, damaged: int) -> None:
    """A ROS1 MagneticField bag whose first ``damaged`` frame ids hold a byte 0xFF."""
    _ros1_bag(bag, None, ["magframe"] * messages)
    data = bytearray(bag.read_bytes())
    at = -1
    for _ in range(damaged):
        at = data.index(b"\x08\x00\x00\x00magframe", at + 1)  # a message's frame id
        data[at + 4] = 0xFF
    bag.write_bytes(bytes(data))


def test_ros1_non_utf8_string_falls_back_and_drops_the_message(tmp_path: Path) -> None:
    """One glitch byte in a string: that message is dropped and counted, both ways alike
    (the whole bag was refused before)."""
    bag = tmp_path / "m.bag"
    _non_utf8(bag, 300, 2)
    _check([bag])
    (stream,) = read_bag(bag).streams
    assert len(stream.recv_ns) == 298 and stream.skipped == {"undecodable_dropped": 2}


def test_ros1_many_undecodable_messages_are_an_error(tmp_path: Path) -> None:
    bag = tmp_path / "m.bag"
    _non_utf8(bag, 100, 3)
    with pytest.raises(BagError, match=r"3 of 100 messages on /mag do not decode") as fast:
        read_bag(bag)
    with pytest.raises(BagError, match="cannot read the bag") as slow:
        read_bag(bag, fast=False)
    assert str(fast.value) == str(slow.value)


def test_truncated_ros1_bag_same_error(tmp_path: Path, sim_dir: Path) -> None:
    data = (sim_dir / "s" / "drive.bag").read_bytes()
    bag = tmp_path / "cut.bag"
    bag.write_bytes(data[: len(data) // 2])
    with pytest.raises(FastPathError):
        read_ros1(bag)
    with pytest.raises(BagError) as fast:
        read_bag(bag)
    with pytest.raises(BagError) as slow:
        read_bag(bag, fast=False)
    assert str(fast.value) == str(slow.value)


# ---------------------------------------------------------------------------------------
# The columnar decoder on its own, against rosbags' deserializers.


def _cdr_batch(msgs: list[Any], msgtype: str) -> tuple[MessageBatch, Any]:
    store = get_typestore(Stores.ROS2_HUMBLE)
    return MessageBatch.from_messages([bytes(store.serialize_cdr(m, msgtype)) for m in msgs]), store


def test_cdr_strings_of_varying_length_and_sequences() -> None:
    store = get_typestore(Stores.ROS2_HUMBLE)
    Fix = store.types["sensor_msgs/msg/NavSatFix"]
    Status = store.types["sensor_msgs/msg/NavSatStatus"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    msgs = [
        Fix(
            Header(Time(i, 7 * i), "g" * (i % 5)),
            Status(i % 3 - 1, 1),
            42.0 + i,
            -71.0,
            3.5,
            np.arange(9.0),
            1,
        )
        for i in range(40)
    ]
    batch, store = _cdr_batch(msgs, Fix.__msgtype__)
    want = ["header.stamp.nanosec", "header.frame_id", "latitude", "status.status"]
    got = decode_columns(
        store.fielddefs, Fix.__msgtype__, batch, cdr=True, want=want, max_sequence=10**6
    )
    assert got["header.frame_id"] == [m.header.frame_id for m in msgs]
    assert got["latitude"].tolist() == [m.latitude for m in msgs]
    assert got["status.status"].tolist() == [m.status.status for m in msgs]
    assert got["header.stamp.nanosec"].tolist() == [m.header.stamp.nanosec for m in msgs]


@pytest.mark.parametrize("cdr", [True, False])
def test_sequences_of_numbers_and_alignment(cdr: bool) -> None:
    store = get_typestore(Stores.ROS2_HUMBLE if cdr else Stores.ROS1_NOETIC)
    msgdef = "uint8[] a\nfloat64 b\nstring c\nfloat32[] d\nint16 e\nfloat64[2] f\nuint8 g\n"
    store.register(get_types_from_msg(msgdef, "test_msgs/msg/Mixed"))
    Mixed = store.types["test_msgs/msg/Mixed"]
    msgs = [
        Mixed(
            np.arange(i % 5, dtype=np.uint8),
            i / 3,
            "c" * (i % 3),
            np.ones(i % 4, dtype=np.float32),
            -i,
            np.array([i, 1.5]),
            i % 256,
        )
        for i in range(30)
    ]
    serialize = store.serialize_cdr if cdr else store.serialize_ros1
    batch = MessageBatch.from_messages([bytes(serialize(m, Mixed.__msgtype__)) for m in msgs])
    got = decode_columns(
        store.fielddefs,
        Mixed.__msgtype__,
        batch,
        cdr=cdr,
        want=["b", "c", "e", "g"],
        max_sequence=store.max_sequence_length,
    )
    assert got["b"].tolist() == [m.b for m in msgs]
    assert got["c"] == [m.c for m in msgs]
    assert got["e"].tolist() == [m.e for m in msgs]
    assert got["g"].tolist() == [m.g for m in msgs]
    with pytest.raises(FastPathError, match="sequence longer"):
        decode_columns(store.fielddefs, Mixed.__msgtype__, batch, cdr=cdr, want=[], max_sequence=2)


def test_sequence_of_messages_is_refused() -> None:
    store = get_typestore(Stores.ROS2_HUMBLE)
    Arr = store.types["std_msgs/msg/Float64MultiArray"]
    Layout = store.types["std_msgs/msg/MultiArrayLayout"]
    batch, store = _cdr_batch([Arr(Layout([], 0), np.arange(2.0))], Arr.__msgtype__)
    with pytest.raises(FastPathError, match="sequence of strings or messages"):
        decode_columns(store.fielddefs, Arr.__msgtype__, batch, cdr=True, want=[], max_sequence=9)


def test_cdr_big_endian_and_short_messages_are_refused() -> None:
    store = get_typestore(Stores.ROS2_HUMBLE)
    Vec = store.types["geometry_msgs/msg/Vector3"]
    good = bytes(store.serialize_cdr(Vec(1.0, 2.0, 3.0), Vec.__msgtype__))
    defs = store.fielddefs
    for bad, match in (
        (b"\x00\x00" + good[2:], "little-endian"),
        (good[:3], "shorter than its header"),
        (good[:-8], "past the end"),
        (good + b"\x00" * 8, "longer than their type"),
    ):
        batch = MessageBatch.from_messages([good, bad])
        with pytest.raises(FastPathError, match=match):
            decode_columns(defs, Vec.__msgtype__, batch, cdr=True, want=["x"], max_sequence=9)
    ok = decode_columns(
        defs,
        Vec.__msgtype__,
        MessageBatch.from_messages([good, good]),
        cdr=True,
        want=["x", "z"],
        max_sequence=9,
    )
    assert ok["z"].tolist() == [3.0, 3.0]


# ---------------------------------------------------------------------------------------
# Real recordings.


@pytest.mark.real
@pytest.mark.parametrize("name", sorted(BAGS))
def test_real_bags_fast_equals_reference(real_dir: Path, name: str, no_fallback: None) -> None:
    rels = BAGS[name][0]
    _check([real_dir / r for r in rels], _msg_dirs(real_dir, rels[0]))
