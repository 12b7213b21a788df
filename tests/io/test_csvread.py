"""Tests of :mod:`gnss_ins.io.csvread`: exact time parsing, each layout on small synthetic
files, every malformed-input branch, and every CSV of the real recordings."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gnss_ins.errors import CsvError
from gnss_ins.io.csvread import (
    GPS_TOPIC,
    IMU_TOPIC,
    KNOWN_LAYOUTS,
    exact_int,
    ns_from_seconds_text,
    read_csv,
)
from gnss_ins.io.lines import format_gga, format_vnymr
from gnss_ins.io.native import NativeGps, NativeImu, NativeStream

VNYMR = format_vnymr((1.0, 2.0, 3.0), (0.1, 0.2, 0.3), (0.1, 0.2, -9.8), (0.01, 0.02, 0.03))
GGA = format_gga(12 * 3600 + 1.0, 42.3, -71.1, 2, 9, 1.0, 20.0)


def _write(tmp_path: Path, text: str, name: str = "data.csv") -> Path:
    path = tmp_path / name
    with open(path, "w", newline="") as fh:  # keep "\r\n" inside quoted cells as written
        fh.write(text)
    return path


def _imu(streams: list[NativeStream]) -> NativeImu:
    imus = [s for s in streams if isinstance(s, NativeImu)]
    assert len(imus) == 1, streams
    return imus[0]


def _gps(streams: list[NativeStream]) -> NativeGps:
    gpss = [s for s in streams if isinstance(s, NativeGps)]
    assert len(gpss) == 1, streams
    return gpss[0]


# --- exact time parsing ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "ns"),
    [
        ("1711303746.5309517", 1711303746530951700),
        ("1711303746", 1711303746000000000),
        ("1711303746.", 1711303746000000000),
        (" 0.000000001 ", 1),
        (".5", 500_000_000),
        ("-1.25", -1_250_000_000),
        ("1.5e3", 1_500_000_000_000),
        ("0.1234567894", 123456789),  # beyond 1 ns: rounded half-even
        ("0.1234567895", 123456790),
    ],
)
def test_ns_from_seconds_text_is_exact(text: str, ns: int) -> None:
    assert ns_from_seconds_text(text) == ns


def test_ns_from_seconds_text_beats_float() -> None:
    text = "1711303746.5309517"
    assert int(float(text) * 1e9) != 1711303746530951700  # what a float would lose
    assert ns_from_seconds_text(text) == 1711303746530951700


@pytest.mark.parametrize("text", ["", "abc", "nan", "inf", "1.2.3", "-"])
def test_ns_from_seconds_text_rejects(text: str) -> None:
    with pytest.raises(ValueError, match="not"):
        ns_from_seconds_text(text)


def test_exact_int_accepts_float_text() -> None:
    assert exact_int("1729521988.0") == 1729521988
    assert exact_int("570443003.0") == 570443003
    assert exact_int("12") == 12
    for bad in ("12.5", "", "nan"):
        with pytest.raises(ValueError, match="not"):
            exact_int(bad)


# --- each layout, synthetic -------------------------------------------------------------


def test_compact_layout(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        "seq,stamp,elapsed_time,yaw,pitch,roll,mag_x,mag_y,mag_z,accel_x,accel_y,accel_z,"
        "gyro_x,gyro_y,gyro_z\n"
        "1,1711303746.5309517,0,1.625,0.537,-3.61,0.368,0.0938,-0.048,0.05,0.715,-9.885,"
        "-0.00309,0.0002,0.000486\n"
        "2,1711303746.555727,0.0247,1.626,0.536,-3.607,0.368,0.0899,-0.0491,0.071,0.684,"
        "-9.933,0.003189,-0.00145,0.000732\n",
    )
    streams = read_csv(path)
    assert len(streams) == 1
    imu = _imu(streams)
    assert imu.origin.msgtype == "csv/compact"
    assert imu.origin.topic == IMU_TOPIC
    assert imu.origin.source == str(path)
    assert imu.recv_ns.tolist() == [1711303746530951700, 1711303746555727000]
    assert imu.header_ns is None
    assert imu.ypr_deg is not None
    np.testing.assert_array_equal(imu.ypr_deg[0], [1.625, 0.537, -3.61])
    assert imu.mag is not None
    np.testing.assert_array_equal(imu.mag[0], [0.368, 0.0938, -0.048])  # as given (gauss)
    np.testing.assert_array_equal(imu.accel[1], [0.071, 0.684, -9.933])
    np.testing.assert_array_equal(imu.gyro[0], [-0.00309, 0.0002, 0.000486])
    assert imu.raw is None
    assert imu.skipped == {}


ROS1_IMU_HEADER = (
    "Time,Header.seq,Header.stamp.secs,Header.stamp.nsecs,Header.frame_id,"
    "IMU.header.stamp.secs,IMU.header.stamp.nsecs,IMU.orientation.x,IMU.orientation.y,"
    "IMU.orientation.z,IMU.orientation.w,IMU.orientation_covariance,"
    "IMU.angular_velocity.x,IMU.angular_velocity.y,IMU.angular_velocity.z,"
    "IMU.linear_acceleration.x,IMU.linear_acceleration.y,IMU.linear_acceleration.z,"
    "MagField.magnetic_field.x,MagField.magnetic_field.y,MagField.magnetic_field.z,raw\n"
)


def _ros1_imu_row(time_s: str, secs: int, nsecs: int, raw_cell: str) -> str:
    return (
        f'{time_s},0,{secs},{nsecs},IMU1_Frame,0,0,0,0,0,1,"(0.0, 0.0, 0.0)",'
        f"0.01,0.02,0.03,0.1,0.2,-9.8,1e-05,2e-05,3e-05,{raw_cell}\n"
    )


def test_ros1_flattened_imu_with_multiline_raw(tmp_path: Path) -> None:
    quoted = f'"{VNYMR}\r\n"'  # the raw line's own \r\n, inside the quotes
    path = _write(
        tmp_path,
        ROS1_IMU_HEADER
        + _ros1_imu_row("1700075610.1019955", 1700075610, 96237421, quoted)
        + _ros1_imu_row("1700075610.128345", 1700075610, 121277093, quoted),
    )
    imu = _imu(read_csv(path))
    assert imu.origin.msgtype == "csv/ros1-flattened"
    assert imu.recv_ns.tolist() == [1700075610101995500, 1700075610128345000]
    assert imu.header_ns is not None
    assert imu.header_ns.tolist() == [1700075610096237421, 1700075610121277093]
    np.testing.assert_array_equal(imu.accel, [[0.1, 0.2, -9.8]] * 2)
    np.testing.assert_array_equal(imu.gyro, [[0.01, 0.02, 0.03]] * 2)
    assert imu.mag is not None
    np.testing.assert_array_equal(imu.mag[0], [1e-05, 2e-05, 3e-05])
    assert imu.raw == [VNYMR, VNYMR]
    assert imu.raw_field == "raw"


def test_ros1_flattened_gps_with_bytes_repr_raw(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        "Time,header.seq,header.stamp.secs,header.stamp.nsecs,header.frame_id,latitude,"
        "longitude,altitude,utm_easting,utm_northing,zone,letter,hdop,gpgga_read\n"
        f"1711483802.2307956,1,1711483802,0,GPS1_Frame,42.3,-71.1,20.0,1,2,19,T,1.5,"
        f"\"b'{GGA}\\r\\n'\"\n",
    )
    gps = _gps(read_csv(path))
    assert gps.origin.msgtype == "csv/ros1-flattened"
    assert gps.origin.topic == GPS_TOPIC
    assert gps.recv_ns.tolist() == [1711483802230795600]
    assert gps.header_ns is not None
    assert gps.header_ns.tolist() == [1711483802000000000]
    assert gps.lat_deg.tolist() == [42.3]
    assert gps.lon_deg.tolist() == [-71.1]
    assert gps.alt_m.tolist() == [20.0]
    assert gps.hdop.tolist() == [1.5]
    assert gps.fix_quality.tolist() == [-1]  # no fix column: unknown
    assert gps.raw == [GGA]
    assert gps.raw_field == "gpgga_read"


def _headerless_row(sec: int, nsec: int, gga: str, quoted: bool) -> str:
    raw = f'"{gga}"' if quoted else gga
    return f"{sec},{nsec},GPS1_Frame,42.3,-71.1,8.9,323957.9,4695427.3,19,T,1.26,{raw}\n"


@pytest.mark.parametrize("quoted", [False, True])
def test_headerless_ros2_gps(tmp_path: Path, quoted: bool) -> None:
    path = _write(
        tmp_path,
        _headerless_row(1763554077, 123027086, GGA, quoted)
        + _headerless_row(1763554078, 126000881, GGA, quoted),
    )
    gps = _gps(read_csv(path))
    assert gps.origin.msgtype == "csv/ros2-headerless"
    assert gps.recv_ns.tolist() == [1763554077123027086, 1763554078126000881]
    assert gps.header_ns is None
    assert gps.hdop.tolist() == [1.26, 1.26]
    assert gps.alt_m.tolist() == [8.9, 8.9]
    assert gps.raw == [GGA, GGA]
    assert any("header stamp" in n for n in gps.notes)


def test_tidy_imu_and_gps(tmp_path: Path) -> None:
    imu_path = _write(
        tmp_path,
        "t,frame_id,gyro_x,gyro_y,gyro_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,raw_vnymr\n"
        "1763590172.7504675,imu1_Frame,0.01,0.02,0.03,0.1,0.2,-9.8,1e-05,2e-05,3e-05,"
        f'"{VNYMR}\n"\n',
        "x_imu.csv",
    )
    gps_path = _write(
        tmp_path,
        "t,frame_id,latitude,longitude,altitude,utm_easting,utm_northing,zone,letter,hdop,"
        "raw_gpgga\n"
        f'1763590170.2813318,GPS1_Frame,42.3,-71.1,9.1,1,2,19,T,0.96,"{GGA}\n"\n',
        "x_gps.csv",
    )
    imu = _imu(read_csv(imu_path))
    assert imu.origin.msgtype == "csv/tidy"
    assert imu.recv_ns.tolist() == [1763590172750467500]
    assert imu.header_ns is None
    np.testing.assert_array_equal(imu.accel, [[0.1, 0.2, -9.8]])
    assert imu.raw == [VNYMR]
    assert imu.raw_field == "raw_vnymr"
    gps = _gps(read_csv(gps_path))
    assert gps.origin.msgtype == "csv/tidy"
    assert gps.recv_ns.tolist() == [1763590170281331800]
    assert gps.raw == [GGA]
    assert gps.raw_field == "raw_gpgga"


def test_merged_rows_go_to_their_stream(tmp_path: Path) -> None:
    header = (
        "timestamp_sec_gps,timestamp_nanosec_gps,timestamp_sec_imu,timestamp_nanosec_imu,"
        "latitude,longitude,altitude,utm_easting,utm_northing,zone,letter,"
        "orientation_x,orientation_y,orientation_z,orientation_w,"
        "linear_acceleration_x,linear_acceleration_y,linear_acceleration_z,"
        "angular_velocity_x,angular_velocity_y,angular_velocity_z,"
        "magnetic_field_x,magnetic_field_y,magnetic_field_z\n"
    )
    imu_row = (
        ",,1729521988.0,{ns}.0,,,,,,,,0,0,0,1,"
        "0.09,0.137,-10.19,-0.001,-0.0007,-0.0003,1e-05,2e-05,3e-05\n"
    )
    gps_row = (
        "1729521992.0,538662087.0,,,42.3377,-71.0899,10.9,327834.4,4689391.8,19.0,T"
        + "," * 13
        + "\n"
    )
    path = _write(
        tmp_path,
        header
        + imu_row.format(ns=570443003)
        + gps_row
        + imu_row.format(ns=597935642)
        + ",,,,,,,,,,,,,,,,,,,,,,,\n",  # a blank row: counted, not lost
    )
    streams = read_csv(path)
    assert [type(s) for s in streams] == [NativeImu, NativeGps]
    imu, gps = _imu(streams), _gps(streams)
    assert imu.origin.msgtype == gps.origin.msgtype == "csv/merged"
    assert imu.recv_ns.tolist() == [1729521988570443003, 1729521988597935642]
    assert gps.recv_ns.tolist() == [1729521992538662087]
    assert gps.lat_deg.tolist() == [42.3377]
    assert np.isnan(gps.hdop).all()  # no hdop column
    assert imu.skipped == gps.skipped == {"blank_rows": 1}


def test_altitude_with_unit_takes_leading_number_and_notes_it(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        "time,latitude,longitude,altitude,hdop,fix_quality\n"
        '1.0,42.3,-71.1,"23.6,M",0.9,2\n'
        "2.0,,,,,\n",  # no fix: NaN and fix unknown, kept
    )
    gps = _gps(read_csv(path))
    assert gps.alt_m[0] == 23.6
    assert np.isnan(gps.alt_m[1])
    assert np.isnan(gps.lat_deg[1]) and np.isnan(gps.lon_deg[1]) and np.isnan(gps.hdop[1])
    assert gps.fix_quality.tolist() == [2, -1]
    assert any("23.6,M" in n and "leading number" in n for n in gps.notes)


def test_new_team_names_are_mapped(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        "/header/stamp/sec,/header/stamp/nanosec,/imu/Accel X,/imu/Accel Y,"
        "/imu/Accel Z,/imu/Gyro_X,/imu/Gyro_Y,/imu/Gyro_Z\n"
        "1700000000,5,0.1,0.2,-9.8,0.01,0.02,0.03\n",
    )
    imu = _imu(read_csv(path))
    assert imu.recv_ns.tolist() == [1_700_000_000_000_000_005]
    np.testing.assert_array_equal(imu.accel, [[0.1, 0.2, -9.8]])
    assert imu.mag is None and imu.ypr_deg is None and imu.raw is None


def test_nanosecond_time_column(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        "%time,field.linear_acceleration.x,field.linear_acceleration.y,"
        "field.linear_acceleration.z,field.angular_velocity.x,field.angular_velocity.y,"
        "field.angular_velocity.z\n"
        "1700000000123456789,0.1,0.2,-9.8,0.01,0.02,0.03\n",
    )
    assert _imu(read_csv(path)).recv_ns.tolist() == [1700000000123456789]


def test_order_and_duplicates_are_kept(tmp_path: Path) -> None:
    rows = "".join(f"{t},0.1,0.2,-9.8,0.01,0.02,0.03\n" for t in ("2.0", "1.0", "1.0", "3.0"))
    path = _write(tmp_path, "t,acc_x,acc_y,acc_z,gyro_x,gyro_y,gyro_z\n" + rows)
    assert _imu(read_csv(path)).recv_ns.tolist() == [2 * 10**9, 10**9, 10**9, 3 * 10**9]


# --- skipped rows are counted -----------------------------------------------------------

TIDY_IMU_HEADER = "t,acc_x,acc_y,acc_z,gyro_x,gyro_y,gyro_z\n"


def test_unparsable_row_is_counted_not_lost(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        TIDY_IMU_HEADER
        + "1.0,0.1,0.2,-9.8,0.01,0.02,0.03\n"
        + "2.0,abc,0.2,-9.8,0.01,0.02,0.03\n"  # accel x does not parse
        + "oops,0.1,0.2,-9.8,0.01,0.02,0.03\n"  # time does not parse
        + "4.0,0.1,0.2,-9.8,0.01,0.02,0.03\n",
    )
    imu = _imu(read_csv(path))
    assert imu.recv_ns.tolist() == [1 * 10**9, 4 * 10**9]
    assert imu.skipped == {"unparsable_rows": 2}


def test_blank_short_and_nonfinite_rows_are_counted(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        "\n"  # a blank line before the header
        + TIDY_IMU_HEADER
        + "1.0,0.1,0.2,-9.8,0.01,0.02,0.03\n"
        + "\n"
        + "2.0,0.1,0.2\n"  # truncated
        + "3.0,nan,0.2,-9.8,0.01,0.02,0.03\n",
    )
    imu = _imu(read_csv(path))
    assert len(imu.recv_ns) == 1
    assert imu.skipped == {"blank_rows": 2, "wrong_column_count_rows": 1, "nonfinite_rows": 1}


def test_unparsable_gps_row_is_counted(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        "t,latitude,longitude,hdop\n1.0,42.3,-71.1,0.9\n2.0,north,-71.1,0.9\n3.0,42.3,-71.1,x\n",
    )
    gps = _gps(read_csv(path))
    assert len(gps.recv_ns) == 2
    assert gps.skipped == {"unparsable_rows": 1}
    assert np.isnan(gps.hdop[1])
    assert any("hdop: 1 values did not parse" in n for n in gps.notes)


def test_headerless_row_with_other_count_is_counted(tmp_path: Path) -> None:
    path = _write(
        tmp_path,
        _headerless_row(1763554077, 1, GGA, quoted=False)
        + "1763554078,2,GPS1_Frame,42.3,-71.1\n"  # truncated
        + _headerless_row(1763554079, 3, "no sentence", quoted=True)
        + _headerless_row(1763554080, 4, GGA, quoted=False),
    )
    gps = _gps(read_csv(path))
    assert gps.recv_ns.tolist() == [1763554077_000000001, 1763554080_000000004]
    assert gps.skipped == {"unparsable_rows": 1, "wrong_column_count_rows": 1}


# --- malformed files --------------------------------------------------------------------


def test_empty_file(tmp_path: Path) -> None:
    with pytest.raises(CsvError, match=r"data\.csv: the file is empty \(0 bytes"):
        read_csv(_write(tmp_path, ""))


def test_whitespace_only_file(tmp_path: Path) -> None:
    with pytest.raises(CsvError, match="the file is empty"):
        read_csv(_write(tmp_path, "\n  \r\n\n"))


def test_commas_only_file(tmp_path: Path) -> None:
    with pytest.raises(CsvError, match="only 2 blank rows"):
        read_csv(_write(tmp_path, ",,\n,,\n"))


def test_header_only(tmp_path: Path) -> None:
    with pytest.raises(CsvError, match="only a header row"):
        read_csv(_write(tmp_path, TIDY_IMU_HEADER))


def test_unknown_layout(tmp_path: Path) -> None:
    path = _write(tmp_path, "speed,rpm,throttle\n1,2,3\n")
    with pytest.raises(CsvError, match="unknown CSV layout") as info:
        read_csv(path)
    message = str(info.value)
    assert str(path) in message
    assert "speed,rpm,throttle" in message  # the header seen
    for layout in KNOWN_LAYOUTS:  # and every layout known
        assert layout in message


def test_headerless_wrong_column_count(tmp_path: Path) -> None:
    row = f"1763554077,1,GPS1_Frame,42.3,-71.1,8.9,1.26,{GGA}\n"  # utm, zone, letter lost
    with pytest.raises(CsvError, match=r"headerless ROS2 GPS CSV with 22 columns.*expected 12"):
        read_csv(_write(tmp_path, row))


def test_headerless_without_gga(tmp_path: Path) -> None:
    with pytest.raises(CsvError, match="unknown CSV layout: no header row"):
        read_csv(_write(tmp_path, "1763554077,1,0.1,0.2,-9.8\n"))


def test_unclosed_quote(tmp_path: Path) -> None:
    text = TIDY_IMU_HEADER + '1.0,0.1,0.2,-9.8,0.01,0.02,"0.03\n2.0,0.1,0.2,-9.8,0.01,0.02,0.03\n'
    with pytest.raises(CsvError, match="malformed CSV"):
        read_csv(_write(tmp_path, text))


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(CsvError, match="cannot read the CSV file"):
        read_csv(tmp_path / "nope.csv")


def test_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "latin.csv"
    path.write_bytes(TIDY_IMU_HEADER.encode() + b"1.0,0.1,0.2,-9.8,0.01,0.02,0.03\xff\n")
    with pytest.raises(CsvError, match="not UTF-8"):
        read_csv(path)


def test_accel_without_gyro(tmp_path: Path) -> None:
    with pytest.raises(CsvError, match="accel columns but no gyro columns"):
        read_csv(_write(tmp_path, "t,acc_x,acc_y,acc_z\n1.0,0.1,0.2,-9.8\n"))


def test_missing_axis(tmp_path: Path) -> None:
    with pytest.raises(CsvError, match=r"gyro columns for axes x, y, z expected, \['z'\]"):
        read_csv(_write(tmp_path, "t,acc_x,acc_y,acc_z,gyro_x,gyro_y\n1,0,0,0,0,0\n"))


def test_ambiguous_columns(tmp_path: Path) -> None:
    text = "t,acc_x,accel_x,acc_y,acc_z,gyro_x,gyro_y,gyro_z\n1,0,0,0,0,0,0,0\n"
    with pytest.raises(CsvError, match="several accel x columns"):
        read_csv(_write(tmp_path, text))


def test_no_time_column(tmp_path: Path) -> None:
    with pytest.raises(CsvError, match="no time column for the IMU samples"):
        read_csv(_write(tmp_path, "acc_x,acc_y,acc_z,gyro_x,gyro_y,gyro_z\n0,0,0,0,0,0\n"))


def test_no_usable_row(tmp_path: Path) -> None:
    text = TIDY_IMU_HEADER + "x,0,0,0,0,0,0\ny,0,0,0,0,0,0\n"
    with pytest.raises(CsvError, match=r"no usable sample in 2 data rows.*unparsable_rows"):
        read_csv(_write(tmp_path, text))


# --- the real recordings ----------------------------------------------------------------

# path under ../shared/data/real -> (IMU rows, GPS rows, layout), counts from its README.
REAL_CSVS: dict[str, tuple[int, int, str]] = {
    "freecode23-2024-03-24/drive1/town_imu.csv": (26857, 0, "csv/compact"),
    "muhammadrafikh-r-2023-11-15/csv_circles/imu.csv": (5445, 0, "csv/ros1-flattened"),
    "muhammadrafikh-r-2023-11-15/csv_circles/gps.csv": (0, 85, "csv/ros1-flattened"),
    "muhammadrafikh-r-2023-11-15/csv_driving/gps.csv": (0, 633, "csv/ros1-flattened"),
    "olive326-2025-11-19/csv/circle_data_0_imu.csv": (2530, 0, "csv/tidy"),
    "olive326-2025-11-19/csv/circle_data_0_gps.csv": (0, 66, "csv/tidy"),
    "olive326-2025-11-19/csv/driving_data_0_gps.csv": (0, 2455, "csv/tidy"),
    "pateltirths1012-2024-03-30/csv_circles/imu.csv": (1771, 0, "csv/ros1-flattened"),
    "pateltirths1012-2024-03-30/csv_circles/gps.csv": (0, 55, "csv/ros1-flattened"),
    "pateltirths1012-2024-03-30/csv_driving/gps.csv": (0, 249, "csv/ros1-flattened"),
    "rhoque1234-2025-11-19/gpsdriving1.csv": (0, 880, "csv/ros2-headerless"),
    "sazgar001-2024-03-26/going_in_circles_imu.csv": (3788, 0, "csv/ros1-flattened"),
    "sazgar001-2024-03-26/going_in_circles_gps.csv": (0, 95, "csv/ros1-flattened"),
    "sazgar001-2024-03-26/data_driving_gps.csv": (0, 755, "csv/ros1-flattened"),
    "aryaman-2024-10-21/data_going_in_circles.csv": (3987, 98, "csv/merged"),
}

GRAVITY_Z_FRD_MPS2 = -9.8  # accel z at rest in the VN-100's FRD frame
MEAN_ACCEL_Z_TOL_MPS2 = 0.5  # car tilt, accel bias and driving shift the mean this much
BOSTON_LAT_DEG = (42.2, 42.5)
BOSTON_LON_DEG = (-71.3, -70.9)


@pytest.mark.real
def test_every_real_csv_is_listed(real_dir: Path) -> None:
    found = {p.relative_to(real_dir).as_posix() for p in real_dir.rglob("*.csv")}
    assert found == set(REAL_CSVS)


@pytest.mark.real
@pytest.mark.parametrize("rel", sorted(REAL_CSVS))
def test_real_csv(real_dir: Path, rel: str) -> None:
    n_imu, n_gps, layout = REAL_CSVS[rel]
    streams = read_csv(real_dir / rel)
    imus = [s for s in streams if isinstance(s, NativeImu)]
    gpss = [s for s in streams if isinstance(s, NativeGps)]
    assert (len(imus), len(gpss)) == (int(n_imu > 0), int(n_gps > 0))
    for imu in imus:
        assert imu.origin.msgtype == layout
        assert len(imu.recv_ns) == n_imu
        assert imu.recv_ns.dtype == np.int64
        assert imu.header_ns is None or imu.header_ns.dtype == np.int64
        assert imu.accel.shape == imu.gyro.shape == (n_imu, 3)
        assert float(np.mean(imu.accel[:, 2])) == pytest.approx(
            GRAVITY_Z_FRD_MPS2, abs=MEAN_ACCEL_Z_TOL_MPS2
        )
        if imu.raw is not None:
            assert len(imu.raw) == n_imu
            assert all(line.startswith("$VNYMR") for line in imu.raw)
        assert imu.skipped == {}
    for gps in gpss:
        assert gps.origin.msgtype == layout
        assert len(gps.recv_ns) == n_gps
        assert gps.recv_ns.dtype == np.int64
        assert gps.header_ns is None or gps.header_ns.dtype == np.int64
        assert gps.fix_quality.dtype == np.int64
        lat_min, lat_max = BOSTON_LAT_DEG
        lon_min, lon_max = BOSTON_LON_DEG
        assert lat_min < np.nanmin(gps.lat_deg) <= np.nanmax(gps.lat_deg) < lat_max
        assert lon_min < np.nanmin(gps.lon_deg) <= np.nanmax(gps.lon_deg) < lon_max
        if gps.raw is not None:
            assert len(gps.raw) == n_gps
            assert all(line.startswith("$GPGGA") for line in gps.raw)
        assert gps.skipped == {}


@pytest.mark.real
@pytest.mark.parametrize(
    ("rel", "kind", "recv_ns", "header_ns"),
    [
        ("freecode23-2024-03-24/drive1/town_imu.csv", NativeImu, 1711303746530951700, None),
        (
            "pateltirths1012-2024-03-30/csv_circles/imu.csv",
            NativeImu,
            1711824202804603000,
            1711824202797421455,
        ),
        ("aryaman-2024-10-21/data_going_in_circles.csv", NativeImu, 1729521988570443003, None),
        ("aryaman-2024-10-21/data_going_in_circles.csv", NativeGps, 1729521992538662087, None),
        ("rhoque1234-2025-11-19/gpsdriving1.csv", NativeGps, 1763554077123027086, None),
    ],
)
def test_real_first_stamps_are_exact(
    real_dir: Path, rel: str, kind: type, recv_ns: int, header_ns: int | None
) -> None:
    (stream,) = [s for s in read_csv(real_dir / rel) if isinstance(s, kind)]
    assert int(stream.recv_ns[0]) == recv_ns
    if header_ns is None:
        assert stream.header_ns is None
    else:
        assert stream.header_ns is not None
        assert int(stream.header_ns[0]) == header_ns


def test_empty_altitude_cells_are_counted(real_dir: Path, tmp_path: Path) -> None:
    """Issue 21: a GPS CSV with its altitude column emptied read as NaN altitudes without a
    word (the docstring said they were counted)."""
    import csv

    src = real_dir / "sazgar001-2024-03-26" / "data_driving_gps.csv"
    with src.open(newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    k = rows[0].index("altitude")
    for r in rows[1::2]:  # every other data row
        r[k] = ""
    damaged = tmp_path / "gps.csv"
    with damaged.open("w", newline="", encoding="utf-8") as f:
        csv.writer(f).writerows(rows)
    (gps,) = read_csv(damaged)
    assert isinstance(gps, NativeGps)
    empty = len(rows[1::2])
    assert f"altitude: {empty} of {len(rows) - 1} cells empty; set to NaN" in gps.notes
    assert int(np.count_nonzero(np.isnan(gps.alt_m))) == empty
    assert not any("hdop" in n for n in gps.notes)  # the full columns say nothing
