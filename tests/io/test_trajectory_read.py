"""Reading trajectory CSVs (``smooth --truth``, ``eval``): damaged or wrong files are one line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gnss_ins.errors import CsvError, InputError
from gnss_ins.io.sample import make_sample_recording
from gnss_ins.io.trajectory import TRAJECTORY_COLUMNS, load_truth, read_trajectory_csv
from gnss_ins.io.writer import write_bag

ROW = "1000," + ",".join(["0.5"] * (len(TRAJECTORY_COLUMNS) - 1))


def _truth_json(folder: Path) -> None:
    origin = {"lat_deg": 42.0, "lon_deg": -71.0, "alt_m": 0.0}
    (folder / "truth.json").write_text(json.dumps({"origin": origin}), encoding="utf-8")


def test_a_bag_given_as_truth(tmp_path: Path) -> None:
    """``smooth --truth drive.bag`` in a simulator folder: UnicodeDecodeError before."""
    _truth_json(tmp_path)
    bag = tmp_path / "drive.bag"
    write_bag(make_sample_recording(2.0), bag)
    with pytest.raises(CsvError, match=r"drive\.bag: not a trajectory CSV \(byte \d+ is not UTF-8"):
        load_truth(bag)


def test_non_utf8_bytes_in_a_truth_csv(tmp_path: Path) -> None:
    path = tmp_path / "truth.csv"
    path.write_bytes((",".join(TRAJECTORY_COLUMNS) + "\n" + ROW + "\n").encode() + b"\xff\xfe\n")
    with pytest.raises(CsvError, match=r"truth\.csv: not a trajectory CSV \(byte \d+ is not UTF-8"):
        read_trajectory_csv(path)


def test_nul_bytes_and_short_rows(tmp_path: Path) -> None:
    path = tmp_path / "truth.csv"
    path.write_text(",".join(TRAJECTORY_COLUMNS) + "\n" + ROW + "\n" + ROW[:20] + "\n")
    with pytest.raises(CsvError, match=r"row 3 has 5 fields, the header 13"):
        read_trajectory_csv(path)
    path.write_text(",".join(TRAJECTORY_COLUMNS) + "\n" + ROW + "\0\0\n")
    with pytest.raises(CsvError, match=r"truth\.csv: a row does not parse"):
        read_trajectory_csv(path)


def test_non_utf8_truth_json(tmp_path: Path) -> None:
    (tmp_path / "truth.json").write_bytes(b'{"origin": "\xe9"}')
    (tmp_path / "truth.csv").write_text(",".join(TRAJECTORY_COLUMNS) + "\n" + ROW + "\n")
    with pytest.raises(InputError, match=r"truth\.json: not a JSON text file \(byte 12"):
        load_truth(tmp_path / "truth.csv")
