"""Damaged bags: inverted bytes anywhere give a one-line BagError or a clean read.

Inverting 64 bytes in the middle of an mcap made rosbags raise ``OverflowError`` (a record
length seeking past any file); in ROS1 bags an ``AssertionError`` (chunk index vs messages),
in sqlite3 bags ``apsw.NoMemError``. None of them may escape as a traceback.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gnss_ins.errors import BagError, GnssInsError
from gnss_ins.io.load import load_recording
from gnss_ins.io.sample import make_sample_recording
from gnss_ins.io.writer import write_bag


def _bag_file(tmp_path: Path, fmt: str) -> tuple[Path, Path]:
    """(what to pass to the reader, the file holding the messages) of a 10-s sample bag."""
    target = tmp_path / ("good.bag" if fmt == "ros1" else f"good_{fmt}")
    write_bag(make_sample_recording(10.0), target, fmt)
    if target.is_file():
        return target, target
    (data,) = [f for f in target.iterdir() if f.suffix in (".mcap", ".db3")]
    return target, data


def _invert(path: Path, at: int, n: int) -> None:
    d = bytearray(path.read_bytes())
    for i in range(at, min(at + n, len(d))):
        d[i] ^= 0xFF
    path.write_bytes(bytes(d))


def test_mcap_with_64_inverted_bytes_mid_file(tmp_path: Path) -> None:
    """The issue's case: rosbags' OverflowError became a traceback."""
    _, data = _bag_file(tmp_path, "mcap")
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(data.read_bytes())
    # 64 bytes at this offset hit a chunk's record length (OverflowError before the fix).
    _invert(bad, len(data.read_bytes()) // 2 + 500, 64)
    with pytest.raises(
        BagError, match=r"bad\.mcap: cannot read the bag .*corrupted.*repair it \(mcap recover\)"
    ) as err:
        load_recording([bad])
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("fmt", ["mcap", "ros1", "sqlite3"])
def test_inverted_bytes_anywhere_give_a_bag_error_or_a_read(tmp_path: Path, fmt: str) -> None:
    _, data = _bag_file(tmp_path, fmt)
    good = data.read_bytes()
    rng = np.random.default_rng(11)
    outcomes: dict[str, int] = {}
    for trial in range(40):
        bad = tmp_path / f"bad{data.suffix}"
        bad.write_bytes(good)
        _invert(bad, int(rng.integers(0, len(good) - 64)), 64 if trial % 2 else 5)
        try:
            load_recording([bad])
            kind = "read"
        except GnssInsError as err:
            assert "\n" not in str(err), str(err)
            kind = type(err).__name__
        outcomes[kind] = outcomes.get(kind, 0) + 1
    assert sum(outcomes.values()) == 40
    assert outcomes.get("BagError", 0) > 0  # the damage is found, not only survived


def test_corrupt_metadata_yaml_is_one_line(tmp_path: Path) -> None:
    target, _ = _bag_file(tmp_path, "mcap")
    meta = target / "metadata.yaml"
    meta.write_text(meta.read_text(encoding="utf-8")[:200] + "\n  - : [\n", encoding="utf-8")
    with pytest.raises(BagError, match=r"metadata\.yaml") as err:
        load_recording([target])
    assert "\n" not in str(err.value)


def test_a_glitch_byte_in_a_raw_string_drops_one_message(tmp_path: Path) -> None:
    """A serial glitch (byte 0xFF) copied into a driver's raw-line string: that message is
    dropped and counted; before, the whole bag was refused."""
    from tests.bagfactory import imu_raw, lab_rows, write_lab_bag

    bag = lab_rows()
    bag.imu[5].raw = imu_raw(bag.imu[5]).replace("VNYMR", "VNYMQ")
    data = write_lab_bag(tmp_path / "a.bag", bag).read_bytes()
    at = data.index(b"VNYMQ") + 4
    glitch = tmp_path / "glitch.bag"
    glitch.write_bytes(data[:at] + b"\xff" + data[at + 1 :])
    rec = load_recording([glitch])
    assert rec.imu is not None and len(rec.imu) == 199
    imu = rec.report.stream("imu")
    assert imu is not None and imu.messages == 200 and imu.counts["undecodable_dropped"] == 1
