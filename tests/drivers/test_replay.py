"""What a replay plays: raw topics first, the lab's raw fields, lines rebuilt when none."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from drivers.replay import Replay, replay_script
from gnss_ins.errors import DriverError, InputError
from gnss_ins.io.lines import LineStatus, parse_gga, parse_vnymr, split_sentence
from gnss_ins.io.sample import make_sample_recording
from gnss_ins.io.writer import write_bag
from tests.drivers.conftest import CIRCLES


def lines(items: list[tuple[float, bytes]]) -> list[str]:
    return [b.decode().strip() for _, b in items]


def test_our_own_bag_replays_its_raw_topics(tmp_path: Path) -> None:
    rec = make_sample_recording(2.0, seed=1)
    path = tmp_path / "s.bag"
    write_bag(rec, path)
    script = replay_script([path])
    assert rec.imu is not None and rec.gnss is not None
    assert lines(script.imu) == list(rec.imu.raw) and lines(script.gps) == list(rec.gnss.raw)
    assert all(b.endswith(b"\r\n") for _, b in script.imu)
    assert script.imu[0][0] == 0.0 and script.imu[1][0] == pytest.approx(0.025)
    assert script.duration_s == pytest.approx(1.975, abs=1e-9) and script.notes == []


def test_a_lab_recording_replays_its_composite_raw_fields(real_dir: Path) -> None:
    script = replay_script(
        [real_dir / CIRCLES / "circle_imu.bag", real_dir / CIRCLES / "circle_gps.bag"]
    )
    assert len(script.imu) == 6001 and len(script.gps) == 147 and script.notes == []
    assert all(parse_vnymr(b.strip())[1] is LineStatus.OK for _, b in script.imu[:50])
    # Both devices keep their relative timing: the first GGA came 6 ms after the first line.
    assert script.gps[0][0] == pytest.approx(0.006, abs=0.001)


def test_list_repr_lines_get_their_checksum_back(tmp_path: Path) -> None:
    vn = "$VNYMR,-015.739,+000.672,-003.275,+00.3535,+00.1071,-00.1040,+00.107,+00.545,-09.926,+00.000383,+00.000857,+00.000568"  # noqa: E501
    path = tmp_path / "imu.csv"
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "frame_id", "gyro_x", "gyro_y", "gyro_z", "acc_x", "acc_y", "acc_z"])
        w.writerow(["t", "frame_id", "gyro_x", "gyro_y", "gyro_z", "acc_x", "acc_y", "acc_z"][:0])
    values = ["0.000383", "0.000857", "0.000568", "0.107", "0.545", "-9.926"]  # the line's (FRD)
    rows = [[f"1711303183.{k:03d}", "imu", *values, str(vn.split(","))] for k in range(0, 100, 25)]
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            ["t", "frame_id", "gyro_x", "gyro_y", "gyro_z", "acc_x", "acc_y", "acc_z", "raw_vnymr"]
        )
        w.writerows(rows)
    script = replay_script([path])
    assert lines(script.imu) == [vn + "*6A"] * 4
    assert script.notes == ["4 raw lines had lost their checksum; added"]


def test_lines_are_rebuilt_when_the_recording_kept_none(tmp_path: Path) -> None:
    path = tmp_path / "gps.csv"
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "frame_id", "latitude", "longitude", "altitude", "hdop"])
        w.writerow(["1711303183.0", "gps", "42.337", "-71.0895", "10.5", ""])
        w.writerow(["1711303184.0", "gps", "42.3371", "-71.0896", "10.6", "1.2"])
    script = replay_script([path])
    assert script.imu == [] and len(script.gps) == 2
    assert script.notes == [
        "gps: the recording keeps no raw lines; 2 were rebuilt from the samples"
    ]
    first, status = parse_gga(script.gps[0][1].strip())
    assert status is LineStatus.OK and first is not None
    assert first.lat_deg == pytest.approx(42.337, abs=1e-6) and first.utc_s_of_day == 64783.0
    assert ",,10.5," in script.gps[0][1].decode()  # unknown HDOP is an empty field, not "nan"
    second, _ = parse_gga(script.gps[1][1].strip())
    assert second is not None and second.hdop == 1.2
    assert split_sentence(script.gps[1][1].strip())[1] is LineStatus.OK


def test_nothing_to_replay(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"nothing to replay"):
        replay_script([])
    with pytest.raises(InputError, match=r"no such file"):
        replay_script([tmp_path / "absent.bag"])


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"speed": 0.0}, r"--speed 0: give the time scale"),
        ({"speed": -2.0}, r"--speed -2: give the time scale"),
        ({"speed": math.nan}, r"--speed nan: give the time scale"),
        ({"speed": math.inf}, r"--speed inf: give the time scale"),
        ({"speed": 1e9}, r"--speed 1e\+09: at most 1000"),
        ({"imu_baud": 0}, r"--imu-baud 0: the VN-100 talks at 9600, "),
        ({"imu_baud": 123}, r"--imu-baud 123: the VN-100 talks at"),
        ({"gps_baud": -4800}, r"--gps-baud -4800: a serial GNSS receiver talks at 1200, "),
    ],
)
def test_replay_refuses_numbers_no_device_has(
    tmp_path: Path, options: dict[str, float], match: str
) -> None:
    rec = make_sample_recording(1.0)
    path = tmp_path / "s.bag"
    write_bag(rec, path)
    with pytest.raises(DriverError, match=match):
        Replay(replay_script([path]), **options)  # type: ignore[arg-type]  # floats for ints too
