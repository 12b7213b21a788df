"""Simulate a drive: truth from :mod:`gnss_ins.sim.kinematics`, sensors with VN-100 errors.

Sensor models (all seeded; each sensor draws from its own random stream, so switching one
off leaves the others unchanged, and the trajectory never depends on the noise):

* IMU at ``imu.rate_hz``, mounted in the car at ``vehicle.imu_mount_*_deg``
  (car_R_imu, :func:`gnss_ins.conventions.car_R_imu_from_mounting`): gyro =
  K_g·ω + b_g(t) + n_g, accel = K_a·f + b_a(t) + n_a (IMU axes, FLU, at the IMU point),
  where K = I + D + N holds the scale-factor errors D (diagonal) and the axis
  non-orthogonality N (off-diagonal), drawn once per seed; b(t) = b₀ + random walk
  (b₀ ~ N(0, σ_b) per axis); n is white with σ = density·√rate, plus vehicle vibration
  (oscillatory: zero-mean velocity; idle level at rest rising with speed).
  Earth rotation is not simulated (below the VN-100's bias stability).
  Output in the VN-100 frame (FRD) by default. ``imu.glitch_count`` single samples may
  be replaced by in-range glitches (±``glitch_accel_mps2`` on one axis, or
  ±``glitch_gyro_radps``), from their own random stream, listed in ``truth.json``.
* Magnetometer: m = A·(R_imuᵀ m_ENU) + b + d(t) + n, the World Magnetic Model field for the
  start place and date, soft iron A and hard iron b in the IMU's axes (tesla), d a slowly
  varying Gauss-Markov disturbance (the car's own changing field); gauss or tesla.
* GNSS at ``gnss.rate_hz`` on whole seconds: the antenna (IMU + R·body_p_antenna) plus a
  first-order Gauss-Markov error (σ, τ per axis group), white error, rare outliers of
  tens of metres, an offset on the first fixes, outage windows without fixes, and a latency
  between the fix instant and its receive stamp. HDOP wanders around its mean; satellites
  follow it.
* The VN-100's own attitude (of the IMU, yaw from magnetic north): truth + a Gauss-Markov
  heading error + offset + white noise.

The truth (``truth.csv``) is the IMU's: its position, velocity and attitude (heading of the
IMU's x axis); ``truth.json`` has the mounting in the estimators' convention and the
antenna in the IMU's axes.

``noiseless=True`` keeps the kinematics, the mounting, distortions (hard/soft iron),
latency and outages, and removes every random error (scale factors, misalignment and the
magnetic disturbance included), bias, outlier, IMU glitch and the first-fix offset.
"""

from __future__ import annotations

import dataclasses
import json
from collections import Counter
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.signal import lfilter

from gnss_ins import __version__
from gnss_ins.config.common import Config, config_to_toml
from gnss_ins.config.sim import ImuConfig, SimConfig
from gnss_ins.conventions import (
    GAUSS_TO_TESLA,
    NS_PER_S,
    car_R_imu_from_mounting,
    flu_to_frd,
    frd_to_flu,
    heading_deg_from_enu_yaw,
    mount_yaw_pitch_deg,
    normal_gravity_mps2,
    vn_ypr_from_enu_R_flu,
)
from gnss_ins.errors import ConfigError
from gnss_ins.geo import LocalFrame
from gnss_ins.geomag import EarthField, earth_field
from gnss_ins.io.assemble import imu_glitches
from gnss_ins.io.lines import format_gga, format_vnymr_many
from gnss_ins.io.output import RunFolder
from gnss_ins.io.trajectory import write_trajectory_csv
from gnss_ins.io.writer import write_bag
from gnss_ins.recording import ReadReport, Recording, StreamReport
from gnss_ins.series import AttitudeSeries, GnssSeries, ImuSeries, MagSeries, Trajectory
from gnss_ins.sim.kinematics import Kinematics, Motion, point_kinematics
from gnss_ins.sim.scenario import build_scenario

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CleanSensors:
    """Noise-free sensor values (body FLU, SI, tesla) at the IMU stamps, for tests."""

    gyro_radps: FloatArray  # IMU axes, with the scale and axis errors (K·ω)
    accel_mps2: FloatArray
    mag_t: FloatArray  # distorted by hard/soft iron, noise-free, undisturbed
    gyro_bias_radps: FloatArray  # (N, 3) the bias actually added
    accel_bias_mps2: FloatArray
    antenna_enu_m: FloatArray  # at the GNSS fix instants (before outages are removed)
    gnss_error_enu_m: FloatArray  # total error added at those instants
    mag_disturbance_t: FloatArray  # (N, 3) the slowly varying field error added


@dataclass(frozen=True)
class SimResult:
    cfg: SimConfig
    truth: Trajectory  # the IMU, at the IMU stamps
    recording: Recording  # what the sensors report (as written to the bag)
    clean: CleanSensors
    params: dict[str, Any]  # truth.json


def _start_ns(cfg: SimConfig) -> tuple[int, datetime]:
    text = cfg.scenario.start_time_utc
    try:
        when = datetime.fromisoformat(text.replace("Z", "+00:00"))
    except ValueError:
        raise ConfigError(
            f"scenario.start_time_utc = {text!r} is not an ISO time such as 2024-03-24T18:00:00"
        ) from None
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    return round(when.timestamp()) * NS_PER_S, when


def _gauss_markov(
    rng: np.random.Generator, n: int, dt: float, sigma: float, tau: float, dims: int
) -> FloatArray:
    """First-order Gauss-Markov samples, stationary: x_k = φ x_{k-1} + σ√(1-φ²) w."""
    if sigma == 0.0 or n == 0:
        return np.zeros((n, dims))
    phi = np.exp(-dt / tau) if tau > 0 else 0.0
    w = rng.standard_normal((n, dims)) * sigma
    q = np.sqrt(1 - phi**2)
    x = np.empty((n, dims))
    x[0] = w[0]
    if n > 1:  # the recursion as an IIR filter, started from x[0]
        x[1:], _ = lfilter([q], [1.0, -phi], w[1:], axis=0, zi=phi * w[0][None, :])
    return x


def _sensor_matrix(
    rng: np.random.Generator, scale_sigma: float, misalignment_sigma_deg: float, zero: bool
) -> FloatArray:
    """K = I + D + N: per-axis scale errors D, axis non-orthogonality N (off-diagonal)."""
    d = rng.normal(0.0, 1.0, 3) * scale_sigma
    off = rng.normal(0.0, 1.0, (3, 3)) * np.radians(misalignment_sigma_deg)
    if zero:
        return np.eye(3)
    K: FloatArray = np.eye(3) + np.diag(d) + off * (1.0 - np.eye(3))
    return K


def _oscillation(rng: np.random.Generator, n: int) -> FloatArray:
    """Unit-variance vibration that integrates to nothing: (w_k − w_{k−1}) / √2.

    Engine and road vibration shake the IMU about a mean position: it raises the spread of
    the samples (what rest detection sees) without a velocity random walk.
    """
    w = rng.standard_normal((n + 1, 3))
    out: FloatArray = (w[1:] - w[:-1]) / np.sqrt(2.0)
    return out


def _glitches(
    rng: np.random.Generator, imu_c: ImuConfig, n: int, accel: FloatArray, gyro: FloatArray
) -> list[dict[str, Any]]:
    """Put ``imu.glitch_count`` single-sample glitches into ``accel`` / ``gyro`` (FLU, in
    place) and describe them (sample, sensor, FLU axis, value).

    The samples are drawn one per equal block of the drive, away from the block's edges
    (at least 2 samples between two glitches: each is a single sample between clean
    neighbours, as the reader's rule expects), never the first or last sample.
    """
    count = imu_c.glitch_count
    if count == 0:
        return []
    block = (n - 2) // count
    if block < 5:
        raise ConfigError(
            f"imu.glitch_count = {count} glitches do not fit {n} IMU samples (at least 5 "
            "samples each): lower imu.glitch_count or lengthen the drive"
        )
    sensors = ("accel", "gyro") if imu_c.glitch_gyro_radps > 0 else ("accel",)
    out: list[dict[str, Any]] = []
    for j in range(count):
        i = 1 + j * block + int(rng.integers(1, block - 1))
        sensor = sensors[int(rng.integers(len(sensors)))]
        axis = int(rng.integers(3))
        sign = 1.0 if rng.random() < 0.5 else -1.0
        size = imu_c.glitch_accel_mps2 if sensor == "accel" else imu_c.glitch_gyro_radps
        (accel if sensor == "accel" else gyro)[i, axis] = sign * size
        out.append({"sample": i, "sensor": sensor, "axis_flu": "xyz"[axis], "value": sign * size})
    return out


def _rms_h(err: FloatArray, outliers: NDArray[np.int64], first: int) -> float:
    """Horizontal RMS of the GNSS errors, leaving out outliers and the first fixes."""
    keep = np.ones(len(err), dtype=bool)
    keep[outliers] = False
    keep[:first] = False
    return float(np.sqrt(np.mean(np.sum(err[keep, :2] ** 2, axis=1)))) if keep.any() else 0.0


def simulate(cfg: SimConfig, noiseless: bool = False) -> SimResult:
    """Simulate the configured drive (see module docstring): the vehicle's motion, then
    each sensor (IMU, magnetometer, the VN-100's attitude, GNSS), the recording as the
    drivers write it, the truth and truth.json's parameters."""
    sc, imu_c, gn = cfg.scenario, cfg.imu, cfg.gnss
    if sc.duration_s <= 0 or imu_c.rate_hz <= 0 or gn.rate_hz <= 0:
        raise ConfigError("scenario.duration_s, imu.rate_hz and gnss.rate_hz must be positive")
    t0_ns, when = _start_ns(cfg)
    path, plan = build_scenario(cfg)
    kin = Kinematics(cfg, path, plan)
    frame = LocalFrame(sc.start_lat_deg, sc.start_lon_deg, sc.start_alt_m)
    field: EarthField = earth_field(sc.start_lat_deg, sc.start_lon_deg, sc.start_alt_m, when)
    g = normal_gravity_mps2(sc.start_lat_deg, sc.start_alt_m)
    seeds = np.random.SeedSequence(sc.seed).spawn(7)  # (the first 6 as spawn(6) gives)
    rngs = _Rngs(*(np.random.default_rng(s) for s in seeds))
    v = cfg.vehicle
    r_imu = np.array([v.x_c_m, v.imu_y_m, v.imu_z_m])
    car_R_imu = car_R_imu_from_mounting(
        v.imu_mount_yaw_deg, v.imu_mount_pitch_deg, v.imu_mount_roll_deg
    )
    K_g = _sensor_matrix(
        rngs.cal, imu_c.gyro_scale_sigma, imu_c.gyro_misalignment_sigma_deg, noiseless
    )
    K_a = _sensor_matrix(
        rngs.cal, imu_c.accel_scale_sigma, imu_c.accel_misalignment_sigma_deg, noiseless
    ) + np.diag(imu_c.accel_scale_error)
    n = int(np.floor(sc.duration_s * imu_c.rate_hz)) + 1
    k = np.arange(n)
    t = k / imu_c.rate_hz
    stamps = t0_ns + np.round(k * (NS_PER_S / imu_c.rate_hz)).astype(np.int64)
    imu = _imu(cfg, kin.motion(t), r_imu, car_R_imu, K_g, K_a, g, rngs, noiseless)
    mag_clean, mag, disturbance = _magnetometer(cfg, field, imu.enu_R_imu, rngs, noiseless)
    att = _attitude(cfg, imu.enu_R_imu, field, rngs.ahrs, noiseless)
    fixes = _gnss(
        cfg, kin, r_imu + np.array(v.body_p_antenna_m), g, frame, t0_ns, rngs.gnss, noiseless
    )
    recording = _recording(cfg, stamps, imu, mag, att, fixes.series)
    tlat, tlon, talt = frame.to_geodetic(imu.p_imu)
    heading = heading_deg_from_enu_yaw(np.radians(90.0 - att.yaw_true))
    truth = Trajectory(
        stamps,
        imu.p_imu,
        tlat,
        tlon,
        talt,
        imu.v_imu,
        heading,
        att.pitch_true,
        att.roll_true,
        (sc.start_lat_deg, sc.start_lon_deg, sc.start_alt_m),
    )
    clean = CleanSensors(
        imu.gyro_true, imu.f_imu, mag_clean, imu.b_g, imu.b_a, fixes.p_ant, fixes.err, disturbance
    )
    glitches = [
        g_ | {"stamp_ns": int(stamps[g_["sample"]]), "t_s": float(t[g_["sample"]])}
        for g_ in imu.glitches
    ]
    errors = {"gyro_K": K_g, "accel_K": K_a}
    params = _params(cfg, noiseless, when, r_imu, car_R_imu, errors, g, field, imu, fixes, glitches)
    return SimResult(cfg, truth, recording, clean, params)


@dataclass(frozen=True)
class _Rngs:
    """One generator per error source, from the scenario's seed (their order is the
    SeedSequence's spawn order: a drive is the same whatever else is simulated)."""

    imu: np.random.Generator
    mag: np.random.Generator
    gnss: np.random.Generator
    ahrs: np.random.Generator
    cal: np.random.Generator
    dist: np.random.Generator
    glitch: np.random.Generator


@dataclass(frozen=True)
class _ImuSamples:
    """The IMU at its sample times: truth, the errors drawn, and what it measures (FLU)."""

    enu_R_imu: FloatArray
    v_imu: FloatArray
    p_imu: FloatArray
    f_imu: FloatArray  # specific force in the IMU's axes, after its scale and axis errors
    gyro_true: FloatArray
    b_g: FloatArray
    b_a: FloatArray
    gyro: FloatArray
    accel: FloatArray
    glitches: list[dict[str, Any]]


def _imu(
    cfg: SimConfig,
    m: Motion,
    r_imu: FloatArray,
    car_R_imu: FloatArray,
    K_g: FloatArray,
    K_a: FloatArray,
    g: float,
    rngs: _Rngs,
    noiseless: bool,
) -> _ImuSamples:
    """The IMU at x_c on the moving car: its axis and scale errors, biases (a random walk
    from a random start), white noise, the car's vibration (growing with speed, see
    VehicleConfig) and the configured single-sample glitches."""
    imu_c, v = cfg.imu, cfg.vehicle
    n = len(m.speed_mps)
    f_car, v_imu, p_imu = point_kinematics(m, r_imu, g)
    # In the IMU's axes: x_imu = car_R_imuᵀ x_car; then the sensor's scale and axis errors.
    f_imu = f_car @ car_R_imu @ K_a.T
    gyro_true = m.omega_body_radps @ car_R_imu @ K_g.T
    enu_R_imu = m.enu_R_body @ car_R_imu
    dt = 1.0 / imu_c.rate_hz
    rng = rngs.imu

    def bias(sigma0: float, walk: float) -> FloatArray:
        if noiseless:
            return np.zeros((n, 3))
        b0 = rng.normal(0.0, sigma0, 3)
        steps = rng.normal(0.0, walk * np.sqrt(dt), (n, 3))
        steps[0] = 0.0
        return b0 + np.cumsum(steps, axis=0)

    b_g = bias(imu_c.gyro_bias_sigma_radps, imu_c.gyro_bias_walk_radps_rts)
    b_a = bias(imu_c.accel_bias_sigma_mps2, imu_c.accel_bias_walk_mps2_rts)
    sg = 0.0 if noiseless else imu_c.gyro_noise_density_radps_rthz * np.sqrt(imu_c.rate_hz)
    sa = 0.0 if noiseless else imu_c.accel_noise_density_mps2_rthz * np.sqrt(imu_c.rate_hz)
    gyro = gyro_true + b_g + rng.normal(0.0, 1.0, (n, 3)) * sg
    accel = f_imu + b_a + rng.normal(0.0, 1.0, (n, 3)) * sa
    if not noiseless:  # vehicle vibration, growing with speed (see VehicleConfig)
        level = np.clip(m.speed_mps / max(v.vibration_full_speed_mps, 1e-9), 0.0, 1.0)[:, None]
        idle_a, moving_a = v.vibration_idle_accel_mps2, v.vibration_moving_accel_mps2
        idle_g, moving_g = v.vibration_idle_gyro_radps, v.vibration_moving_gyro_radps
        accel = accel + _oscillation(rng, n) * (idle_a + (moving_a - idle_a) * level)
        gyro = gyro + _oscillation(rng, n) * (idle_g + (moving_g - idle_g) * level)
    glitches = [] if noiseless else _glitches(rngs.glitch, imu_c, n, accel, gyro)
    return _ImuSamples(enu_R_imu, v_imu, p_imu, f_imu, gyro_true, b_g, b_a, gyro, accel, glitches)


def _magnetometer(
    cfg: SimConfig, field: EarthField, enu_R_imu: FloatArray, rngs: _Rngs, noiseless: bool
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(clean, measured, disturbance) in the IMU's axes, tesla: the Earth's field through the
    soft and hard iron, white noise and the car's own slowly varying field."""
    n = len(enu_R_imu)
    dt = 1.0 / cfg.imu.rate_hz
    RT = np.swapaxes(enu_R_imu, -1, -2)
    mag_body = (RT @ field.enu_t[:, None])[..., 0]
    A, b_hi = np.array(cfg.mag.soft_iron), np.array(cfg.mag.hard_iron_t)
    mag_clean = mag_body @ A.T + b_hi
    sm = 0.0 if noiseless else cfg.mag.noise_density_t_rthz * np.sqrt(cfg.imu.rate_hz)
    mag = mag_clean + rngs.mag.normal(0.0, 1.0, (n, 3)) * sm
    mc = cfg.mag
    disturbance = _gauss_markov(
        rngs.dist, n, dt, 0.0 if noiseless else mc.disturbance_sigma_t, mc.disturbance_time_s, 3
    )
    return mag_clean, mag + disturbance, disturbance


@dataclass(frozen=True)
class _Attitude:
    """The IMU's true yaw/pitch/roll (VN-100 convention) and what the sensor reports."""

    yaw_true: FloatArray
    pitch_true: FloatArray
    roll_true: FloatArray
    yaw_vn: FloatArray
    pitch_vn: FloatArray
    roll_vn: FloatArray


def _attitude(
    cfg: SimConfig,
    enu_R_imu: FloatArray,
    field: EarthField,
    rng: np.random.Generator,
    noiseless: bool,
) -> _Attitude:
    """The VN-100's own attitude: magnetic yaw with a slowly wandering heading error and
    white noise on each angle."""
    n = len(enu_R_imu)
    dt = 1.0 / cfg.imu.rate_hz
    yaw_true, pitch_true, roll_true = vn_ypr_from_enu_R_flu(enu_R_imu)
    a_c = cfg.ahrs
    if noiseless:
        herr = np.zeros(n)
        anoise = np.zeros((n, 3))
    else:
        herr = (
            a_c.heading_offset_deg
            + _gauss_markov(rng, n, dt, a_c.heading_sigma_deg, a_c.heading_time_s, 1)[:, 0]
        )
        anoise = rng.normal(0.0, a_c.noise_deg, (n, 3))
    yaw_mag = yaw_true - field.declination_deg + herr + anoise[:, 0]
    yaw_vn = (yaw_mag + 180.0) % 360.0 - 180.0
    return _Attitude(
        yaw_true,
        pitch_true,
        roll_true,
        yaw_vn,
        pitch_true + anoise[:, 1],
        roll_true + anoise[:, 2],
    )


@dataclass(frozen=True)
class _Fixes:
    """The receiver's fixes: the series written, and what truth.json says of them."""

    series: GnssSeries
    tf: FloatArray  # every fix's time of validity, s
    p_ant: FloatArray  # the antenna's true position at each
    err: FloatArray  # each fix's error (Gauss-Markov + white + outliers + cold start)
    outlier_idx: NDArray[np.int64]
    fix_stamps: NDArray[np.int64]  # when each fix is delivered (latency and jitter)
    keep: NDArray[np.bool_]  # outside the configured outages


def _gnss(
    cfg: SimConfig,
    kin: Kinematics,
    r_ant: FloatArray,
    g: float,
    frame: LocalFrame,
    t0_ns: int,
    rng: np.random.Generator,
    noiseless: bool,
) -> _Fixes:
    """The antenna's fixes: Gauss-Markov and white error, outliers, the cold start's offset,
    HDOP and satellites, the latency and its jitter, as $GPGGA lines too."""
    sc, gn = cfg.scenario, cfg.gnss
    n_fix = int(np.floor(sc.duration_s * gn.rate_hz)) + 1
    tf = np.arange(n_fix) / gn.rate_hz
    mf = kin.motion(tf)
    _, _, p_ant = point_kinematics(mf, r_ant, g)
    dtf = 1.0 / gn.rate_hz
    if noiseless:
        err = np.zeros((n_fix, 3))
        outlier_idx = np.zeros(0, dtype=np.int64)
        jitter = np.zeros(n_fix)
    else:
        gm_h = _gauss_markov(rng, n_fix, dtf, gn.correlated_sigma_h_m, gn.correlation_time_s, 2)
        gm_v = _gauss_markov(rng, n_fix, dtf, gn.correlated_sigma_v_m, gn.correlation_time_s, 1)
        white = rng.standard_normal((n_fix, 3)) * [
            gn.white_sigma_h_m,
            gn.white_sigma_h_m,
            gn.white_sigma_v_m,
        ]
        err = np.hstack([gm_h, gm_v]) + white
        is_out = rng.random(n_fix) < gn.outlier_probability
        is_out[: gn.first_fix_count] = False
        outlier_idx = np.flatnonzero(is_out)
        mag_o = rng.uniform(gn.outlier_min_m, gn.outlier_max_m, outlier_idx.size)
        ang = rng.uniform(0, 2 * np.pi, outlier_idx.size)
        err[outlier_idx, 0] += mag_o * np.cos(ang)
        err[outlier_idx, 1] += mag_o * np.sin(ang)
        err[: gn.first_fix_count] += np.array(gn.first_fix_offset_m)
        jitter = rng.uniform(-gn.latency_jitter_s, gn.latency_jitter_s, n_fix)
    hdop = np.clip(
        gn.hdop_mean + _gauss_markov(rng, n_fix, dtf, 0.0 if noiseless else 0.2, 120.0, 1)[:, 0],
        0.6,
        9.9,
    )
    hdop = np.round(hdop, 1)
    sats = np.clip(np.round(13.0 - 3.0 * hdop), 4, 12).astype(np.int64)
    keep = np.ones(n_fix, dtype=bool)
    for start, length in gn.outages:
        keep &= ~((tf >= start) & (tf < start + length))
    lat, lon, alt = frame.to_geodetic(p_ant + err)
    fix_stamps = t0_ns + np.round((tf + gn.latency_s + jitter) * NS_PER_S).astype(np.int64)
    utc0 = (t0_ns // NS_PER_S) % 86400
    kj = np.flatnonzero(keep)
    gga = tuple(
        format_gga(
            float(utc0 + tf[j]),
            float(lat[j]),
            float(lon[j]),
            gn.fix_quality,
            int(sats[j]),
            float(hdop[j]),
            float(alt[j]),
            gn.geoid_separation_m,
            minute_decimals=5,
        )
        for j in kj
    )
    series = GnssSeries(
        fix_stamps[kj],
        lat[kj],
        lon[kj],
        alt[kj],
        np.full(kj.size, gn.fix_quality, dtype=np.int64),
        hdop[kj],
        sats[kj],
        gga,
    )
    return _Fixes(series, tf, p_ant, err, outlier_idx, fix_stamps, keep)


def _recording(
    cfg: SimConfig,
    stamps: NDArray[np.int64],
    imu: _ImuSamples,
    mag: FloatArray,
    att: _Attitude,
    gnss: GnssSeries,
) -> Recording:
    """What the drivers write: the IMU and magnetometer in the VN-100's frame and unit (as
    configured), each sample's $VNYMR line, the GNSS fixes."""
    imu_c = cfg.imu
    out = (lambda x: x) if imu_c.output_frame == "flu" else flu_to_frd
    mag_scale = 1.0 / GAUSS_TO_TESLA if cfg.mag.unit == "gauss" else 1.0
    acc_frd, gyr_frd, mag_frd_g = (
        flu_to_frd(imu.accel),
        flu_to_frd(imu.gyro),
        flu_to_frd(mag) / GAUSS_TO_TESLA,
    )
    ypr = np.column_stack([att.yaw_vn, att.pitch_vn, att.roll_vn])
    raw = tuple(format_vnymr_many(ypr, mag_frd_g, acc_frd, gyr_frd))
    return Recording(
        imu=ImuSeries(stamps, out(imu.accel), out(imu.gyro), raw),
        mag=MagSeries(stamps, out(mag) * mag_scale),
        gnss=gnss,
        attitude=AttitudeSeries(stamps, att.yaw_vn, att.pitch_vn, att.roll_vn),
        report=ReadReport(sources=["simulator"]),
    )


def _params(
    cfg: SimConfig,
    noiseless: bool,
    when: datetime,
    r_imu: FloatArray,
    car_R_imu: FloatArray,
    errors: dict[str, FloatArray],
    g: float,
    field: EarthField,
    imu: _ImuSamples,
    fixes: _Fixes,
    glitches: list[dict[str, Any]],
) -> dict[str, Any]:
    """truth.json: every parameter of the drive that an estimator could be checked on."""
    sc, imu_c, gn, v, mc = cfg.scenario, cfg.imu, cfg.gnss, cfg.vehicle, cfg.mag
    mount_yaw, mount_pitch = mount_yaw_pitch_deg(car_R_imu)
    err, outlier_idx = fixes.err, fixes.outlier_idx
    b_g, b_a = imu.b_g, imu.b_a
    return {
        "gnss_ins_version": __version__,
        "seed": sc.seed,
        "noiseless": noiseless,
        "scenario": sc.kind,
        "start_time_utc": when.isoformat(),
        "duration_s": sc.duration_s,
        "origin": {
            "lat_deg": sc.start_lat_deg,
            "lon_deg": sc.start_lon_deg,
            "alt_m": sc.start_alt_m,
        },
        "frames": "vectors in body FLU (x fwd, y left, z up), ENU navigation; bag IMU/mag in "
        f"{imu_c.output_frame.upper()}, mag unit {cfg.mag.unit}",
        "x_c_m": v.x_c_m,
        "rear_slip_s": v.rear_slip_s,
        "body_p_imu_from_cor_m": r_imu.tolist(),
        "body_p_antenna_m": list(v.body_p_antenna_m),
        "imu_p_antenna_m": (car_R_imu.T @ np.array(v.body_p_antenna_m)).tolist(),
        "imu_mounting": {
            "yaw_pitch_roll_deg": [
                v.imu_mount_yaw_deg,
                v.imu_mount_pitch_deg,
                v.imu_mount_roll_deg,
            ],
            "car_R_imu": car_R_imu.tolist(),
            "mount_yaw_deg": mount_yaw,
            "mount_pitch_deg": mount_pitch,
            "convention": "yaw_pitch_roll_deg: the IMU's attitude in the car, VN-100 style "
            "(yaw clockwise seen from above, pitch nose-up, roll right side down); "
            "mount_yaw_deg / mount_pitch_deg: the estimators' convention (positive yaw: the "
            "IMU's x axis clockwise of the car's forward axis; positive pitch: IMU x nose-up "
            "of it), see gnss_ins/conventions.py",
        },
        "imu_errors": {
            "gyro_K": errors["gyro_K"].tolist(),
            "accel_K": errors["accel_K"].tolist(),
            "model": "measured = K @ true + bias + noise, K = I + scale (diagonal) + "
            "non-orthogonality (off-diagonal), IMU axes",
        },
        "gravity_mps2": g,
        **({"imu_glitches": glitches} if glitches else {}),
        "mag": {
            "hard_iron_t": list(cfg.mag.hard_iron_t),
            "soft_iron": [list(r) for r in cfg.mag.soft_iron],
            "model": "measured = soft_iron @ field_imu + hard_iron + disturbance (+ noise), "
            "IMU axes FLU, tesla",
            "disturbance_sigma_t": 0.0 if noiseless else mc.disturbance_sigma_t,
            "disturbance_time_s": mc.disturbance_time_s,
            "earth_field_enu_t": field.enu_t.tolist(),
            "earth_field_model": field.model,
        },
        "declination_deg": field.declination_deg,
        "imu_bias": {
            "gyro_initial_radps": b_g[0].tolist(),
            "gyro_mean_radps": b_g.mean(axis=0).tolist(),
            "accel_initial_mps2": b_a[0].tolist(),
            "accel_mean_mps2": b_a.mean(axis=0).tolist(),
        },
        "gnss": {
            "latency_s": gn.latency_s,
            "outages": [{"start_s": s, "duration_s": d} for s, d in gn.outages],
            "fixes_total": len(fixes.tf),
            "fixes_written": len(fixes.series),
            "outliers": [
                {
                    "fix_time_s": float(fixes.tf[j]),
                    "stamp_ns": int(fixes.fix_stamps[j]),
                    "error_enu_m": err[j].round(3).tolist(),
                    "written": bool(fixes.keep[j]),
                }
                for j in outlier_idx
            ],
            "first_fix_offset_m": list(gn.first_fix_offset_m) if not noiseless else [0, 0, 0],
            "first_fix_count": gn.first_fix_count,
            "horizontal_error_rms_m": _rms_h(err, outlier_idx, gn.first_fix_count),
            "horizontal_error_rms_all_m": _rms_h(err, np.zeros(0, np.int64), 0),
        },
        "config": dataclasses.asdict(cfg),
    }


def as_read(result: SimResult, read: Config | None = None) -> Recording:
    """The simulated recording as the reader gives it (body FLU, tesla), without a bag: its
    single-sample IMU glitches dropped by the reader's own step
    (:func:`gnss_ins.io.assemble.imu_glitches`, as ``read`` says: by default
    ``read.imu_glitches = "drop"``), noted and counted as the reader counts them (an ``imu``
    stream of the report with ``imu_glitches_dropped`` or ``imu_glitches_kept``: a study's
    ``read_dropped``)."""
    rec = result.recording
    imu, mag = rec.imu, rec.mag
    if imu is None or mag is None:  # pragma: no cover (the simulator makes both)
        raise RuntimeError("simulator produced no IMU or magnetometer series")
    to_flu = frd_to_flu if result.cfg.imu.output_frame == "frd" else (lambda x: x)
    unit = GAUSS_TO_TESLA if result.cfg.mag.unit == "gauss" else 1.0
    counts: Counter[str] = Counter()
    said = ReadReport(sources=[])  # the reader's note on the glitches, to add below
    keep = imu_glitches(
        "simulator", imu.stamp_ns, imu.accel_mps2, imu.gyro_radps, read or Config(), counts, said
    )
    report = rec.report
    if counts:
        span_s = (int(imu.stamp_ns[-1]) - int(imu.stamp_ns[0])) / 1e9
        stream = StreamReport(
            "imu",
            "simulator",
            "simulated",
            "",
            messages=len(imu.stamp_ns),
            samples=int(np.count_nonzero(keep)),
            duration_s=span_s,
            rate_hz=(len(imu.stamp_ns) - 1) / span_s if span_s > 0 else 0.0,
            counts=dict(counts),
        )
        report = dataclasses.replace(
            report, streams=[*report.streams, stream], notes=[*report.notes, *said.notes]
        )
    return dataclasses.replace(
        rec,
        imu=ImuSeries(
            imu.stamp_ns[keep], to_flu(imu.accel_mps2[keep]), to_flu(imu.gyro_radps[keep])
        ),
        mag=MagSeries(mag.stamp_ns, to_flu(mag.field_t) * unit),
        report=report,
    )


def write_simulation(
    result: SimResult, out_dir: Path, fmt: str = "ros1", *, overwrite: bool = False
) -> dict[str, Path]:
    """Write ``drive.bag`` (or ``drive`` for ROS2), ``truth.csv``, ``truth.json`` and
    ``config.toml`` into ``out_dir``; refuses a non-empty folder unless ``overwrite`` (and
    then replaces only a previous simulation's folder). Written aside and moved into place
    when complete (:mod:`gnss_ins.io.output`)."""
    name = "drive.bag" if fmt == "ros1" else "drive"
    folder = RunFolder(out_dir, overwrite=overwrite, marker="truth.json")
    with folder, folder.writing() as stage:
        write_bag(result.recording, stage / name, fmt)
        extra = {
            f"gyro_bias_{a}_radps": result.clean.gyro_bias_radps[:, i] for i, a in enumerate("xyz")
        }
        extra |= {
            f"accel_bias_{a}_mps2": result.clean.accel_bias_mps2[:, i] for i, a in enumerate("xyz")
        }
        write_trajectory_csv(result.truth, stage / "truth.csv", extra)
        text = json.dumps(result.params, indent=2) + "\n"
        (stage / "truth.json").write_text(text, encoding="utf-8")
        (stage / "config.toml").write_text(config_to_toml(result.cfg), encoding="utf-8")
    bag, truth_csv = out_dir / name, out_dir / "truth.csv"
    truth_json, cfg_toml = out_dir / "truth.json", out_dir / "config.toml"
    return {"bag": bag, "truth_csv": truth_csv, "truth_json": truth_json, "config": cfg_toml}
