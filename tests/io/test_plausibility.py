"""Values no sensor gives, rates the estimators do not support, clocks that lie: counted,
refused or warned about, each with its evidence (issue 12)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from gnss_ins.config.common import Config, ReadConfig
from gnss_ins.errors import InputError
from gnss_ins.io.csvread import read_csv
from gnss_ins.io.load import load_recording
from gnss_ins.io.native import NativeGps
from gnss_ins.limits import IMU_MIN_RATE_HZ
from tests.bagfactory import T0_NS, ImuRow, lab_rows, write_lab_bag


def _cfg(**read: object) -> Config:
    return Config(read=dataclasses.replace(ReadConfig(), **read))  # type: ignore[arg-type]


def test_positions_out_of_range_are_dropped_and_counted(tmp_path: Path) -> None:
    """lat 142°, and 95°/200°: were kept and counted valid."""
    bag = lab_rows(n_gps=6)
    bag.gps[1].lat_deg, bag.gps[1].raw = 142.0, ""
    bag.gps[3].lat_deg, bag.gps[3].lon_deg, bag.gps[3].raw = 95.0, 200.0, ""
    rec = load_recording([write_lab_bag(tmp_path / "d.bag", bag)])
    assert rec.gnss is not None and len(rec.gnss) == 4
    assert np.all(np.abs(rec.gnss.lat_deg) <= 90)
    gps = rec.report.stream("gps")
    assert gps is not None and gps.counts["position_out_of_range_dropped"] == 2
    assert any("2 fixes with latitude beyond ±90°" in n and "142°" in n for n in rec.report.notes)


def test_raw_gga_with_impossible_angles_is_malformed() -> None:
    from gnss_ins.io.lines import LineStatus, parse_gga, with_checksum

    for lat, lon in (
        ("9530.0000", "07105.3820"),
        ("4220.0000", "20005.3820"),
        ("4275.0000", "07105.3820"),
    ):
        line = with_checksum(f"GPGGA,120000.000,{lat},N,{lon},W,1,08,1.0,10.0,M,-33.8,M,,0000")
        assert parse_gga(line) == (None, LineStatus.MALFORMED), (lat, lon)


def test_text_altitudes_that_are_no_numbers_are_counted(tmp_path: Path) -> None:
    """``"abc"`` became NaN without a count; ``"inf,M"`` became +inf."""
    bag = lab_rows(n_gps=5)
    bag.alt_as_text = True
    bag.gps[1].alt_text = "abc"
    bag.gps[2].alt_text = "inf,M"
    bag.gps[3].alt_text = ""  # empty: no height, not an error
    rec = load_recording([write_lab_bag(tmp_path / "d.bag", bag)])
    assert rec.gnss is not None
    alt = rec.gnss.alt_m
    assert alt[0] == 10.0 and alt[4] == 10.0 and np.isnan(alt[1:4]).all()
    gps = rec.report.stream("gps")
    assert gps is not None and gps.counts["altitude_invalid"] == 2
    assert any(
        "altitude: 2 values are not finite numbers (e.g. 'abc')" in n for n in rec.report.notes
    )


def test_csv_infinite_altitude_is_counted(tmp_path: Path) -> None:
    path = tmp_path / "gps.csv"
    path.write_text(
        "time,latitude,longitude,altitude,hdop,fix_quality\n"
        "1.0,42.3,-71.1,inf,0.9,1\n2.0,42.3,-71.1,12.0,nan,1\n",
        encoding="utf-8",
    )
    (gps,) = [s for s in read_csv(path) if isinstance(s, NativeGps)]
    assert np.isnan(gps.alt_m[0]) and gps.alt_m[1] == 12.0 and np.isnan(gps.hdop[1])
    assert "altitude: 1 values did not parse; set to NaN" in gps.notes
    assert "hdop: 1 values did not parse; set to NaN" in gps.notes


def test_imu_samples_beyond_the_sensor_range_are_dropped(tmp_path: Path) -> None:
    """1e6 m/s² samples were kept (and made GTSAM's system indeterminate)."""
    bag = lab_rows()
    for k in range(50, 60):
        r = bag.imu[k]
        bag.imu[k] = ImuRow(r.recv_ns, r.header_ns, accel_frd=(1e6 * (-1) ** k, 0.0, -9.81))
    bag.imu[70] = ImuRow(bag.imu[70].recv_ns, bag.imu[70].header_ns, gyro_frd=(0.0, 0.0, 40.0))
    rec = load_recording([write_lab_bag(tmp_path / "d.bag", bag)])
    assert rec.imu is not None and len(rec.imu) == 189
    assert np.abs(rec.imu.accel_mps2).max() < 20
    imu = rec.report.stream("imu")
    assert imu is not None and imu.counts["beyond_sensor_range_dropped"] == 11
    assert any(
        "11 samples beyond the sensor's range dropped (|accel| > 157 m/s² or |gyro| > 34.9 rad/s"
        in n
        for n in rec.report.notes
    )


def test_single_sample_imu_glitches_inside_the_range_are_dropped(tmp_path: Path) -> None:
    """Three samples of ±140 m/s² (inside ±16 g: kept before) and one gyro sample of 3 rad/s
    between clean neighbours: dropped, counted, noted; their magnetometer samples stay. A
    two-sample bump of the same size is kept."""
    bag = lab_rows()
    for k, value in ((40, 140.0), (90, -140.0)):
        r = bag.imu[k]
        bag.imu[k] = ImuRow(r.recv_ns, r.header_ns, accel_frd=(value, 0.1, -9.81))
    r = bag.imu[120]
    bag.imu[120] = ImuRow(r.recv_ns, r.header_ns, accel_frd=(0.05, 0.1, 130.0))
    r = bag.imu[150]
    bag.imu[150] = ImuRow(r.recv_ns, r.header_ns, gyro_frd=(0.0, 3.0, 0.0))
    for k in (170, 171):  # two samples alike: not a single-sample glitch
        r = bag.imu[k]
        bag.imu[k] = ImuRow(r.recv_ns, r.header_ns, accel_frd=(100.0, 0.1, -9.81))
    path = write_lab_bag(tmp_path / "d.bag", bag)
    rec = load_recording([path])
    assert rec.imu is not None and len(rec.imu) == 196 and len(rec.imu.raw) == 196
    assert rec.mag is not None and len(rec.mag) == 200
    assert int(np.count_nonzero(rec.imu.accel_mps2[:, 0] > 50)) == 2  # the bump
    imu = rec.report.stream("imu")
    assert imu is not None and imu.counts["imu_glitches_dropped"] == 4
    assert imu.samples == 196 and imu.messages == 200
    (note,) = [n for n in rec.report.notes if "glitches" in n]
    assert "4 single-sample IMU glitches dropped (3 accelerometer, 1 gyro" in note
    assert "at 1.00, 2.25, 3.00, 3.75 s" in note
    kept = load_recording([path], _cfg(imu_glitches="keep"))
    assert kept.imu is not None and len(kept.imu) == 200
    imu = kept.report.stream("imu")
    assert imu is not None and imu.counts["imu_glitches_kept"] == 4
    assert "imu_glitches_dropped" not in imu.counts
    assert any('kept because read.imu_glitches = "keep"' in n for n in kept.report.notes)


def test_a_1_hz_imu_is_refused_for_the_estimators(tmp_path: Path) -> None:
    bag = lab_rows(n_imu=60, n_gps=5, rate_hz=1.0)
    path = write_lab_bag(tmp_path / "slow.bag", bag)
    with pytest.raises(
        InputError,
        match=rf"slow\.bag:/imu: the IMU runs at median rate 1 Hz over 59 s \(60 samples\); the "
        rf"estimators need at least {IMU_MIN_RATE_HZ:g} Hz",
    ):
        load_recording([path])
    rec = load_recording([path], require=())  # inspect: read, with a warning
    assert any("below the recommended 20 Hz" in w for w in rec.report.warnings)
    fast = load_recording([write_lab_bag(tmp_path / "ok.bag", lab_rows())])
    assert fast.report.warnings == []


def _mag_rows(mag: tuple[float, float, float], raw: bool = False) -> list[ImuRow]:
    out = []
    for r in lab_rows().imu:
        row = ImuRow(r.recv_ns, r.header_ns, accel_frd=r.accel_frd, mag_gauss=mag)
        row.raw = None if raw else ""
        out.append(row)
    return out


def test_mag_unit_must_give_an_earth_field(tmp_path: Path) -> None:
    """µT written as tesla (median |B| 4.7e5) was taken for gauss (the rule was > 0.01)."""
    bag = lab_rows()
    bag.imu = _mag_rows((2.1e5, 0.2e5, -4.2e5))
    path = write_lab_bag(tmp_path / "ut.bag", bag)
    with pytest.raises(
        InputError, match=r"cannot tell the magnetometer unit: median \|B\| = 4\.7e\+05"
    ):
        load_recording([path])
    with pytest.raises(
        InputError,
        match=r"the magnetometer unit gauss \(forced by read\.mag_unit\) gives a median \|B\| of "
        r"4\.7e\+07 µT; the Earth's field is 20-70 µT",
    ):
        load_recording([path], _cfg(mag_unit="gauss"))
    # µT numbers (52 µT) with the raw line saying the same numbers: the raw ratio says gauss,
    # which makes 52 G: refused with the evidence.
    bag.imu = _mag_rows((21.0, 2.0, -48.0), raw=True)
    path2 = write_lab_bag(tmp_path / "ut2.bag", bag)
    with pytest.raises(
        InputError,
        match=r"unit gauss \(median \|B\| 52\.43 in the file vs 52\.43 G in \$VNYMR \(ratio 1\); "
        r"the magnitude alone says neither unit\) gives a median \|B\| of 5243 µT",
    ):
        load_recording([path2])


def test_a_weak_field_reads_with_a_warning(tmp_path: Path) -> None:
    bag = lab_rows()
    bag.imu = _mag_rows((0.08, 0.0, -0.06))  # 10 µT: qian-wil's drive reads so
    rec = load_recording([write_lab_bag(tmp_path / "weak.bag", bag)])
    assert any(
        "median |B| 10.0 µT is outside the Earth's 20-70 µT" in w for w in rec.report.warnings
    )


def test_mis_scaled_header_nanoseconds_fall_back_to_receive_time(tmp_path: Path) -> None:
    """The team's driver divided the fraction of a second by 100: stamps step 0.25 ms within
    each second and jump 0.99 s, staying within 2 s of the receive time."""
    bag = lab_rows(n_imu=400)
    for r in bag.imu:
        true_ns = r.header_ns - T0_NS
        sec, frac = divmod(true_ns, 10**9)
        r.header_ns = T0_NS + sec * 10**9 + frac // 100
    rec = load_recording([write_lab_bag(tmp_path / "scaled.bag", bag)])
    imu = rec.report.stream("imu")
    assert imu is not None
    tb = imu.decisions[0]
    assert (tb.name, tb.value) == ("time_base", "receive")
    assert "header stamps cluster: median step 0.25 ms (4000 Hz) but 400 stamps" in tb.evidence
    assert imu.rate_hz == pytest.approx(40.0, rel=1e-6) and imu.gaps["count"] == 0
    good = load_recording([write_lab_bag(tmp_path / "good.bag", lab_rows(n_imu=400))])
    assert good.report.stream("imu").decisions[0].value == "header"  # type: ignore[union-attr]


def _mis_scaled_bursty_copy(src: Path, dst: Path, seconds: float) -> Path:
    """The first ``seconds`` of a real ROS1 bag with its /imu header nanoseconds divided by
    100 (steps of 0.25 ms, jumps of 0.99 s) and its IMU receive times in bunches of 0.25 s
    (a bag recorded in bursts), every other message copied unchanged."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag1 import Writer

    burst = 250_000_000
    with AnyReader([src]) as r, Writer(dst) as w:
        out = {
            c.id: w.add_connection(c.topic, c.msgtype, msgdef=c.msgdef.data, md5sum=c.digest)
            for c in r.connections
        }
        first: int | None = None
        in_burst: dict[int, int] = {}
        for c, t, raw in r.messages():
            first = t if first is None else first
            if t - first > seconds * 1e9:
                break
            if c.topic == "/imu":
                m = r.deserialize(raw, c.msgtype)
                m.header.stamp.nanosec //= 100
                raw = r.typestore.serialize_ros1(m, c.msgtype)
                k = (t - first) // burst
                in_burst[k] = in_burst.get(k, 0) + 1
                t = first + (k + 1) * burst + in_burst[k] * 1000
            w.write(out[c.id], t, raw)
    return dst


def test_mis_scaled_headers_with_a_bursty_receive_time_are_refused(
    real_dir: Path, tmp_path: Path
) -> None:
    """Issue 21: a real bag's IMU with its header nanoseconds scaled wrong, and its receive
    times in bursts (where the receive time cannot judge the header): 5600 samples over
    140 s were read on the header, as 4001 Hz with 140 gaps of 0.99 s; now on the receive
    time, at the recording's 40 Hz on average, with a warning that the stamps are bunched."""
    src = real_dir / "freecode23-2024-03-24" / "circles" / "circle_imu.bag"
    bag = _mis_scaled_bursty_copy(src, tmp_path / "scaled.bag", 140.0)
    rec = load_recording([bag], require=("imu",))
    imu = rec.report.stream("imu")
    assert imu is not None and imu.samples == 5600
    tb = imu.decisions[0]
    assert (tb.name, tb.value) == ("time_base", "receive"), tb
    assert "header stamps cluster: median step 0.25 ms (4001 Hz) but 5600 stamps" in tb.evidence
    assert "with 140 gaps" in tb.evidence and "receive time comes in bunches too" in tb.evidence
    assert imu.rate_hz == pytest.approx(5599 / 139.75, rel=1e-3)  # 40.06 Hz: count / duration
    assert imu.gaps["bunched"]["mean_step_s"] == pytest.approx(0.02496, rel=1e-3)
    assert any("the IMU's stamps come in bunches" in w for w in rec.report.warnings)
    forced = load_recording([bag], _cfg(time_base="header"), require=("imu",))
    assert forced.report.stream("imu").rate_hz == pytest.approx(40.0, rel=2e-3)  # type: ignore[union-attr]
    good = load_recording([src], require=("imu",))
    assert good.report.stream("imu").decisions[0].value == "header"  # type: ignore[union-attr]
    assert not any("bunches" in w for w in good.report.warnings)


def test_an_imu_faster_than_any_sensor_is_warned(tmp_path: Path) -> None:
    """Stamps 0.25 ms apart throughout (a clock in the wrong unit): 4000 Hz, no VN-100's."""
    bag = lab_rows(n_imu=400)
    for i, r in enumerate(bag.imu):
        r.header_ns = r.recv_ns = T0_NS + i * 250_000
    rec = load_recording([write_lab_bag(tmp_path / "fast.bag", bag)], require=())
    assert any(
        "4e+03 Hz" in w and "faster than any IMU of its kind (800 Hz at most" in w
        for w in rec.report.warnings
    ), rec.report.warnings


def test_bursty_receive_time_keeps_good_headers(tmp_path: Path) -> None:
    """A driver that delivers in bursts: receive steps ~0 then 0.25 s; the header is right."""
    bag = lab_rows(n_imu=400)
    for i, r in enumerate(bag.imu):
        r.recv_ns = T0_NS + (i // 10) * 250_000_000 + 250_000_000 + (i % 10) * 1000
    rec = load_recording([write_lab_bag(tmp_path / "burst.bag", bag)])
    assert rec.report.stream("imu").decisions[0].value == "header"  # type: ignore[union-attr]


def test_gga_with_infinite_numbers_is_malformed() -> None:
    """float() takes "inf" and "nan": a GGA altitude of inf went into the fixes."""
    from gnss_ins.io.lines import LineStatus, parse_gga, with_checksum

    for alt, hdop in (("inf", "1.0"), ("10.0", "nan"), ("-Infinity", "1.0")):
        line = with_checksum(
            f"GPGGA,120000.000,4220.0000,N,07105.3820,W,1,08,{hdop},{alt},M,-33.8,M,,0000"
        )
        assert parse_gga(line) == (None, LineStatus.MALFORMED), (alt, hdop)


def test_magnetometer_spikes_beyond_any_field_are_dropped(tmp_path: Path) -> None:
    bag = lab_rows()
    rows = _mag_rows((0.21, 0.02, -0.48))
    for k in (10, 11, 90, 150, 199):
        rows[k].mag_gauss = (1e3, 0.0, 0.0)  # 0.1 T: no magnetometer reads that
    bag.imu = rows
    rec = load_recording([write_lab_bag(tmp_path / "spikes.bag", bag)])
    assert (
        rec.mag is not None and len(rec.mag) == 195 and rec.imu is not None and len(rec.imu) == 200
    )
    assert np.linalg.norm(rec.mag.field_t, axis=1).max() < 1e-4
    mag = rec.report.stream("mag")
    assert mag is not None and mag.counts["mag_beyond_range_dropped"] == 5
    assert any(
        "5 magnetometer samples beyond 1000 µT dropped (largest 1e+05 µT" in n
        for n in rec.report.notes
    )
