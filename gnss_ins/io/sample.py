"""A small synthetic drive for the demo and the tests (not the simulator).

A car at 42.3370 N, 71.0897 W (Boston) stands still for 5 s, speeds up to 5 m/s in 2 s, and
drives left-hand circles of 20 m radius (yaw rate 0.25 rad/s) for the rest of the drive,
level (pitch and roll 0). The series are the truth plus small seeded Gaussian noise; the
raw ``$VNYMR`` lines say the same values in the sensor's frame (FRD) and units (gauss),
rounded to the format's precision, and the GGA sentences the fixes.

Run ``python -m gnss_ins.io.sample`` to write ``data/sample_circles.bag`` (30 s: 60 s of
uncompressed messages would make 1.9 MB).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from gnss_ins.conventions import GAUSS_TO_TESLA, NS_PER_S, STANDARD_GRAVITY_MPS2, flu_to_frd
from gnss_ins.io.lines import format_gga, format_vnymr_many
from gnss_ins.io.writer import write_bag
from gnss_ins.recording import ReadReport, Recording
from gnss_ins.series import AttitudeSeries, GnssSeries, ImuSeries, MagSeries

T0_NS = 1_711_303_746_000_000_000
IMU_RATE_HZ = 40
ORIGIN_LAT_DEG, ORIGIN_LON_DEG, ALT_M = 42.3370, -71.0897, 10.0
STILL_S, RAMP_S, SPEED_MPS, RADIUS_M = 5.0, 2.0, 5.0, 20.0
DECLINATION_DEG = -14.0  # Boston, east positive: magnetic north lies 14° west of true north
EARTH_FIELD_T = (20e-6, -48e-6)  # horizontal (towards magnetic north), vertical (ENU z): 52 µT
HARD_IRON_T = np.array([3.0e-6, -2.0e-6, 1.5e-6])  # body FLU
ACCEL_SIGMA_MPS2, GYRO_SIGMA_RADPS, MAG_SIGMA_T, GPS_SIGMA_M = 0.01, 3e-4, 5e-8, 1.0
EARTH_RADIUS_M = 6_378_137.0


def _cumtrapz(y: NDArray[np.float64], dt: float) -> NDArray[np.float64]:
    return np.concatenate([[0.0], np.cumsum((y[1:] + y[:-1]) * dt / 2.0)])


def make_sample_recording(duration_s: float = 60.0, seed: int = 0) -> Recording:
    """A synthetic drive of ``duration_s`` seconds (IMU 40 Hz, GPS 1 Hz), seeded noise."""
    if not duration_s > 0:
        raise ValueError(f"duration_s must be positive, got {duration_s}")
    rng = np.random.default_rng(seed)
    n = round(duration_s * IMU_RATE_HZ)
    dt = 1.0 / IMU_RATE_HZ
    t = np.arange(n) * dt
    stamp_ns = T0_NS + np.arange(n, dtype=np.int64) * (NS_PER_S // IMU_RATE_HZ)

    # Kinematics: speed ramp, constant curvature, ENU yaw from north (heading 0) turning left.
    ramp = np.clip((t - STILL_S) / RAMP_S, 0.0, 1.0)
    speed = SPEED_MPS * ramp
    fwd_accel = np.where((ramp > 0) & (ramp < 1), SPEED_MPS / RAMP_S, 0.0)
    yaw_rate = speed / RADIUS_M
    enu_yaw = np.pi / 2 + _cumtrapz(yaw_rate, dt)
    east_m = _cumtrapz(speed * np.cos(enu_yaw), dt)
    north_m = _cumtrapz(speed * np.sin(enu_yaw), dt)

    # IMU in body FLU: specific force = acceleration + gravity's reaction (+g on z).
    zeros = np.zeros(n)
    accel = np.column_stack([fwd_accel, speed * yaw_rate, zeros + STANDARD_GRAVITY_MPS2])
    gyro = np.column_stack([zeros, zeros, yaw_rate])
    accel = accel + rng.normal(0.0, ACCEL_SIGMA_MPS2, (n, 3))
    gyro = gyro + rng.normal(0.0, GYRO_SIGMA_RADPS, (n, 3))

    # Magnetometer: the Earth field (ENU) seen in the level body frame, plus hard iron.
    decl = np.radians(DECLINATION_DEG)
    h_t, z_t = EARTH_FIELD_T
    b_east, b_north = h_t * np.sin(decl), h_t * np.cos(decl)
    c, s = np.cos(enu_yaw), np.sin(enu_yaw)
    field = np.column_stack([c * b_east + s * b_north, -s * b_east + c * b_north, zeros + z_t])
    field = field + HARD_IRON_T + rng.normal(0.0, MAG_SIGMA_T, (n, 3))

    # The sensor's attitude: yaw clockwise from magnetic north, in [-180, 180).
    magnetic_heading = 90.0 - np.degrees(enu_yaw) - DECLINATION_DEG
    yaw_deg = np.mod(magnetic_heading + 180.0, 360.0) - 180.0
    pitch_deg = roll_deg = zeros

    # The sensor's own lines: FRD frame, gauss.
    mag_frd_g = flu_to_frd(field) / GAUSS_TO_TESLA
    accel_frd, gyro_frd = flu_to_frd(accel), flu_to_frd(gyro)
    ypr = np.column_stack([yaw_deg, np.zeros(n), np.zeros(n)])
    raw_imu = tuple(format_vnymr_many(ypr, mag_frd_g, accel_frd, gyro_frd))

    # GPS at 1 Hz, on the IMU's time grid, with ~1 m of horizontal noise.
    k = np.arange(0, n, IMU_RATE_HZ)
    m = len(k)
    e_m = east_m[k] + rng.normal(0.0, GPS_SIGMA_M, m)
    n_m = north_m[k] + rng.normal(0.0, GPS_SIGMA_M, m)
    lat = ORIGIN_LAT_DEG + np.degrees(n_m / EARTH_RADIUS_M)
    lon = ORIGIN_LON_DEG + np.degrees(e_m / (EARTH_RADIUS_M * np.cos(np.radians(ORIGIN_LAT_DEG))))
    alt = ALT_M + rng.normal(0.0, 1.5, m)
    utc_s = (stamp_ns[k] % (86400 * NS_PER_S)) / NS_PER_S
    raw_gga = tuple(
        format_gga(float(u), float(la), float(lo), 1, 9, 1.2, float(al), minute_decimals=5)
        for u, la, lo, al in zip(utc_s, lat, lon, alt, strict=True)
    )

    return Recording(
        imu=ImuSeries(stamp_ns, accel, gyro, raw=raw_imu),
        mag=MagSeries(stamp_ns, field),
        gnss=GnssSeries(
            stamp_ns=stamp_ns[k],
            lat_deg=lat,
            lon_deg=lon,
            alt_m=alt,
            fix_quality=np.ones(m, np.int64),
            hdop=np.full(m, 1.2),
            num_sats=np.full(m, 9, np.int64),
            raw=raw_gga,
        ),
        attitude=AttitudeSeries(stamp_ns, yaw_deg, pitch_deg, roll_deg),
        report=ReadReport(sources=["sample"]),
    )


def main(argv: list[str] | None = None) -> None:
    """Write the sample drive as a ROS1 bag (``data/sample_circles.bag`` by default)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("path", nargs="?", type=Path, default=Path("data/sample_circles.bag"))
    parser.add_argument("--duration-s", type=float, default=30.0)
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args(argv)
    write_bag(make_sample_recording(args.duration_s), args.path, "ros1", overwrite=args.overwrite)


if __name__ == "__main__":
    main()
