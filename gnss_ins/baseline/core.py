"""The baseline on one read drive: every step of the classic pipeline, no files touched.

In order, each step a function returning its record (its maths in its module):

1. stationary intervals (:mod:`gnss_ins.stationary`) → gyro and accelerometer biases, the
   vertical (mean specific force at rest), the start position (:mod:`.gps`);
2. yaw (:mod:`.yaw`): raw and calibrated magnetometer heading + declination, gyro heading,
   the complementary filter; the IMU's mounting yaw (:mod:`.dynamics`);
3. forward velocity (:mod:`.velocity`): integrated, corrected, and GPS speed;
4. ω·Ẋ against ÿ_obs and x_c (:mod:`.dynamics`);
5. dead reckoning, its alignment on the first straight stretch, the 2-m time, and the usable
   estimate (GPS where available, dead reckoning from the last fix elsewhere)
   (:mod:`.deadreckon`).

Times are float seconds since the drive's first message inside; every output carries the
integer-nanosecond stamps.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnss_ins.allan.inertial import BRIDGE_LIMIT_M, bridge_time_s
from gnss_ins.baseline.deadreckon import (
    Alignment,
    Fused,
    align_first_straight,
    dead_reckon,
    fuse_with_gps,
    gate_fixes,
    interp_rows,
    straight_runs,
    within_time_s,
)
from gnss_ins.baseline.dynamics import (
    Agreement,
    MountYaw,
    XcFit,
    agreement,
    fit_x_c,
    to_car_frame,
)
from gnss_ins.baseline.filters import lowpass, sample_rate_hz
from gnss_ins.baseline.gps import (
    GpsFixes,
    Outage,
    course_deg,
    estimate_latency_s,
    prepare_gps,
)
from gnss_ins.baseline.velocity import (
    RobustBias,
    Runs,
    corrected_velocity,
    gps_speed,
    held_bias,
    integrated_velocity,
    quiet_runs,
    robust_bias,
    runs,
    trim_runs,
)
from gnss_ins.baseline.yaw import (
    complementary_heading_deg,
    gyro_heading_deg,
    unwrap_deg,
    wrap180,
)
from gnss_ins.calib.magcal import MagCalibration, magnetic_heading_deg
from gnss_ins.config.baseline import BaselineConfig, GpsConfig
from gnss_ins.conventions import NS_PER_S
from gnss_ins.errors import CalibrationError, InputError
from gnss_ins.eval.withheld import score_withheld
from gnss_ins.fixes import outside_imu_span
from gnss_ins.gaps import gnss_coverage_warnings, refuse_long_gaps
from gnss_ins.geo import LocalFrame
from gnss_ins.geomag import earth_field
from gnss_ins.io.trajectory import output_grid
from gnss_ins.outage import check_within_drive, empty_window_warnings
from gnss_ins.recording import Recording
from gnss_ins.series import Trajectory
from gnss_ins.stationary import stationary_mask

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

START_AT_REST_S = 2.0  # a stationary interval beginning this soon: the drive starts at rest
LATERAL_BIAS_FLOOR_MPS2 = 0.05  # smallest robust sigma of the per-stop lateral means
XC_PASSES = 6  # passes of speed ↔ (x_c, mounting yaw); each shrinks the change about 4-fold


@dataclass(frozen=True)
class HeadingSeries:
    """The heading estimates of the IMU's x axis, true north, unwrapped degrees, at IMU times."""

    raw_mag: FloatArray
    calibrated_mag: FloatArray
    gyro: FloatArray
    complementary: FloatArray
    aligned: FloatArray  # complementary + the alignment rotation (what the outputs use)


@dataclass(frozen=True)
class BaselineResult:
    """Everything the baseline computed on one drive (the run folder is written from this)."""

    stamp_ns: NDArray[np.int64]  # IMU stamps
    t_s: FloatArray  # seconds since the first message
    t0_ns: int
    frame: LocalFrame
    rest: BoolArray
    heading: HeadingSeries
    yaw_rate_radps: FloatArray  # bias-free, about the vertical
    declination_deg: float
    declination_source: str
    mount: MountYaw
    speed_integrated_mps: FloatArray
    speed_corrected_mps: FloatArray
    gps: GpsFixes
    gps_speed_t_s: FloatArray
    gps_speed_mps: FloatArray
    gps_course_t_s: FloatArray
    gps_course_deg: FloatArray
    omega_xdot_mps2: FloatArray  # filtered
    y_obs_mps2: FloatArray  # filtered
    omega_dot_radps2: FloatArray
    dynamics_used: BoolArray
    agreement: Agreement
    x_c: XcFit
    alignment: Alignment
    dr_en_m: FloatArray  # pure dead reckoning (aligned), (N, 2)
    fused_en_m: FloatArray  # the usable estimate, (N, 2)
    fixes_used: BoolArray  # over gps: available fixes that passed the gate (the estimate's)
    fixes_reference: BoolArray  # over gps: valid fixes that pass the gate (the checks')
    trajectory: Trajectory  # the usable estimate on the output grid
    dead_reckoning: Trajectory  # pure dead reckoning on the output grid
    numbers: dict[str, Any] = field(default_factory=dict)


def _circular_mean_deg(a: FloatArray) -> float:
    r = np.radians(a)
    return float(np.degrees(np.arctan2(np.sin(r).mean(), np.cos(r).mean())))


def _heading_stats(diff_deg: FloatArray) -> dict[str, float | int]:
    d = wrap180(diff_deg)
    if d.size == 0:
        return {"rms_deg": float("nan"), "mean_deg": float("nan"), "std_deg": float("nan"), "n": 0}
    return {
        "rms_deg": float(np.sqrt(np.mean(d**2))),
        "mean_deg": float(np.mean(d)),
        "std_deg": float(np.std(d)),
        "n": int(d.size),
    }


def _interp_vec(t_new: NDArray[np.int64], t: NDArray[np.int64], v: FloatArray) -> FloatArray:
    return np.stack([np.interp(t_new, t, v[:, j]) for j in range(v.shape[1])], axis=1)


def _declination(cfg: BaselineConfig, frame: LocalFrame, t0_ns: int) -> tuple[float, str]:
    if cfg.yaw.declination == "config":
        return cfg.yaw.declination_deg, "config (yaw.declination_deg)"
    when = datetime.fromtimestamp(t0_ns / NS_PER_S, tz=UTC)
    f = earth_field(frame.lat_deg, frame.lon_deg, frame.alt_m, when)
    return f.declination_deg, f"World Magnetic Model ({f.model}) at the start on {when.date()}"


@dataclass(frozen=True)
class _Clock:
    """The drive's time base: IMU seconds since its first message, and the IMU's rate."""

    t0_ns: int
    t: FloatArray
    fs: float


@dataclass(frozen=True)
class _Rest:
    """Step 1: where the car stands, the biases measured there, the vertical."""

    runs: Runs  # trimmed, quiet stationary intervals (IMU indices)
    mask: BoolArray
    starts_at_rest: bool
    up: FloatArray  # the vertical in the body frame
    rate_bias: RobustBias  # of the yaw rate
    omega: FloatArray  # bias-free yaw rate
    accel_xy: FloatArray  # horizontal specific force, held biases removed


@dataclass(frozen=True)
class _Gps:
    """Step 1 (GPS): the fixes, the frame, the latency, the GPS speed at the IMU times."""

    fixes: GpsFixes
    frame: LocalFrame
    latency_s: float
    latency_corr: float
    outside: BoolArray  # over the fixes: outside the IMU's span
    in_span: BoolArray  # available and inside the span
    warnings: list[str]
    speed_t_s: FloatArray
    speed_mps: FloatArray
    speed_at_imu: FloatArray


@dataclass(frozen=True)
class _Yaw:
    """Step 2: the headings and the filtered yaw rate."""

    declination_deg: float
    declination_source: str
    raw_mag: FloatArray
    calibrated_mag: FloatArray
    gyro: FloatArray
    complementary: FloatArray  # step 5 turns it (HeadingSeries.aligned)
    omega_lp: FloatArray
    omega_dot: FloatArray


@dataclass(frozen=True)
class _Dynamics:
    """Steps 3-4: the forward speed, ω·Ẋ against ÿ_obs, x_c and the mounting yaw."""

    mount: MountYaw
    x_c: XcFit
    lateral_bias: RobustBias  # of the lateral specific force
    y_obs: FloatArray
    v_int: FloatArray
    v_corr: FloatArray
    omega_xdot: FloatArray
    used: BoolArray
    agreement: Agreement


@dataclass(frozen=True)
class _Reckoning:
    """Step 5: the gate, the alignment, dead reckoning and the usable estimate."""

    used: BoolArray  # over the fixes: what the estimate uses
    reference: BoolArray  # over the fixes: what it is checked against
    reacquired_at_s: tuple[float, ...]
    alignment: Alignment
    heading_aligned: FloatArray
    speed: FloatArray  # the dead reckoning's speed (scaled when the alignment says so)
    dr_en_m: FloatArray
    dr_error_m: FloatArray  # at the reference fixes
    within_s: float
    first_motion_s: float
    fused: Fused


def compute_baseline(
    rec: Recording,
    cal: MagCalibration,
    cfg: BaselineConfig,
    outages: Sequence[Outage] = (),
) -> BaselineResult:
    """Run the baseline on a read drive (see the module docstring): its steps in order.

    Raises:
        InputError: no IMU, magnetometer or usable GPS.
        CalibrationError: no stationary interval (the biases cannot be measured).
    """
    imu, mag = rec.imu, rec.mag
    if imu is None or mag is None or len(imu) < 10 or len(mag) < 10:
        raise InputError("the baseline needs the IMU and magnetometer streams of the drive")
    clock = _clock(rec, cfg, outages)
    rest = _rest(rec, clock, cfg)
    gps = _gps(rec, clock, rest, cfg, outages)
    yaw = _yaw(rec, clock, rest, gps.frame, cal, cfg)
    dyn = _dynamics(rec, clock, rest, gps, yaw, cfg)
    reck = _reckoning(clock, rest, gps, yaw, dyn, cfg)
    c_t, c_deg = course_deg(
        gps.fixes.t_s[reck.used],
        gps.fixes.enu_m[reck.used, :2],
        cfg.gps.course_min_speed_mps,
        cfg.gps.max_gap_s,
    )
    heading = HeadingSeries(
        yaw.raw_mag, yaw.calibrated_mag, yaw.gyro, yaw.complementary, reck.heading_aligned
    )
    traj, dr_traj = _trajectories(rec, clock, gps, yaw, dyn, reck, cfg)
    vs_course = _heading_vs_course(clock.t, heading, dyn.mount.yaw_deg, c_t, c_deg)
    numbers = _numbers(clock, rest, gps, dyn, reck, vs_course, cfg, outages)
    numbers["warnings"] = (
        gps.warnings
        + gps_heading_warnings(numbers, cfg.gps)
        + empty_window_warnings(outages, [o["fixes_withheld"] for o in numbers["gps_outages"]])
    )
    return BaselineResult(
        imu.stamp_ns,
        clock.t,
        clock.t0_ns,
        gps.frame,
        rest.mask,
        heading,
        rest.omega,
        yaw.declination_deg,
        yaw.declination_source,
        dyn.mount,
        dyn.v_int,
        dyn.v_corr,
        gps.fixes,
        gps.speed_t_s,
        gps.speed_mps,
        c_t,
        c_deg,
        dyn.omega_xdot,
        dyn.y_obs,
        yaw.omega_dot,
        dyn.used,
        dyn.agreement,
        dyn.x_c,
        reck.alignment,
        reck.dr_en_m,
        reck.fused.en_m,
        reck.used,
        reck.reference,
        traj,
        dr_traj,
        numbers,
    )


def _clock(rec: Recording, cfg: BaselineConfig, outages: Sequence[Outage]) -> _Clock:
    """The time base; refuses IMU gaps longer than configured and outages past the drive."""
    imu, mag = rec.imu, rec.mag
    assert imu is not None and mag is not None
    firsts = [int(imu.stamp_ns[0]), int(mag.stamp_ns[0])]
    lasts = [int(imu.stamp_ns[-1]), int(mag.stamp_ns[-1])]
    if rec.gnss is not None and len(rec.gnss):
        firsts.append(int(rec.gnss.stamp_ns[0]))
        lasts.append(int(rec.gnss.stamp_ns[-1]))
    t0_ns = min(firsts)
    refuse_long_gaps(
        imu.stamp_ns,
        cfg.dead_reckoning.max_imu_gap_s,
        t0_ns,
        "the baseline",
        "dead_reckoning.max_imu_gap_s",
    )
    check_within_drive(outages, (max(lasts) - t0_ns) / NS_PER_S)
    t = (imu.stamp_ns - t0_ns).astype(np.float64) / NS_PER_S
    return _Clock(t0_ns, t, sample_rate_hz(t))


def _rest(rec: Recording, clock: _Clock, cfg: BaselineConfig) -> _Rest:
    """Step 1: stationary intervals, the yaw-rate and horizontal biases, the vertical."""
    imu = rec.imu
    assert imu is not None
    t, fs, st = clock.t, clock.fs, cfg.stationary
    rest_detected = stationary_mask(imu.stamp_ns, imu.accel_mps2, imu.gyro_radps, st)
    rest_runs = trim_runs(t, runs(rest_detected), cfg.velocity.rest_trim_s)
    rest_runs = quiet_runs(
        t,
        lowpass(imu.accel_mps2[:, :2], fs, cfg.dynamics.lowpass_hz, order=2),
        rest_runs,
        cfg.velocity.rest_accel_tol_mps2,
        min_s=cfg.velocity.rest_min_s,
    )
    if not rest_runs:
        raise CalibrationError(
            f"no stationary interval in the drive (at rest for ≥ {st.min_duration_s:g} s: mean "
            f"|gyro| < {st.gyro_max_radps:g} rad/s and std |accel| < {st.accel_std_max_mps2:g} "
            "m/s²); the baseline measures the gyro and accelerometer biases at rest: record a "
            "few seconds standing still, or relax the [stationary] thresholds"
        )
    rest = np.zeros(len(t), dtype=bool)
    for s, e in rest_runs:
        rest[s:e] = True
    up = imu.accel_mps2[rest].mean(axis=0)
    up = up / np.linalg.norm(up)
    rate_raw = imu.gyro_radps @ up
    rate_bias = robust_bias(rate_raw, rest_runs)
    raw_runs = runs(rest_detected)
    starts_at_rest = bool(raw_runs) and t[raw_runs[0][0]] - t[0] <= START_AT_REST_S
    return _Rest(
        rest_runs,
        rest,
        starts_at_rest,
        up,
        rate_bias,
        rate_raw - rate_bias.bias,
        imu.accel_mps2[:, :2] - held_bias(imu.accel_mps2[:, :2], rest_runs),
    )


def _gps(
    rec: Recording, clock: _Clock, rest: _Rest, cfg: BaselineConfig, outages: Sequence[Outage]
) -> _Gps:
    """Step 1 (GPS): the fixes (latency estimated when asked), what the IMU's span holds."""
    t, gcfg = clock.t, cfg.gps
    first_rest = (float(t[rest.runs[0][0]]), float(t[rest.runs[0][1] - 1]))
    window = first_rest if rest.starts_at_rest else None
    latency = gcfg.latency_s if gcfg.latency == "config" else 0.0
    gps, frame = prepare_gps(rec.gnss, clock.t0_ns, gcfg, outages, window, latency)
    latency_corr = float("nan")
    if gcfg.latency == "estimate":
        a = gps.available
        gs_t, gs_v = gps_speed(gps.t_s[a], gps.enu_m[a, :2], gcfg.max_gap_s)
        a_x = lowpass(rest.accel_xy[:, 0], clock.fs, cfg.dynamics.lowpass_hz, order=2)
        latency, latency_corr = estimate_latency_s(t, a_x, gs_t, gs_v, gcfg.max_gap_s)
        gps, frame = prepare_gps(rec.gnss, clock.t0_ns, gcfg, outages, window, latency)
    avail = gps.available
    outside, warnings = outside_imu_span(gps.t_s, gps.valid, float(t[0]), float(t[-1]))
    warnings += gnss_coverage_warnings(
        gps.t_s[gps.valid],
        float(t[0]),
        float(t[-1]),
        bridge_time_s(),
        f"free-inertial within {BRIDGE_LIMIT_M:g} m from the shipped smoother config's [imu]",
    )
    in_span = avail & ~outside
    if in_span.sum() < 2:
        raise InputError(
            f"the baseline needs at least 2 usable GPS fixes while the IMU runs, and "
            f"{int(in_span.sum())} of the {len(gps.t_s)} GPS messages are (IMU "
            f"{t[0]:.1f}-{t[-1]:.1f} s, usable fixes {_span_text(gps.t_s[avail])}); check that "
            "the IMU and GPS files belong to the same drive, and the --gps-outage windows"
        )
    gs_t, gs_v = gps_speed(gps.t_s[avail], gps.enu_m[avail, :2], gcfg.max_gap_s)
    at_imu = np.interp(t, gs_t, gs_v) if gs_t.size else np.zeros_like(t)
    return _Gps(gps, frame, latency, latency_corr, outside, in_span, warnings, gs_t, gs_v, at_imu)


def _yaw(
    rec: Recording,
    clock: _Clock,
    rest: _Rest,
    frame: LocalFrame,
    cal: MagCalibration,
    cfg: BaselineConfig,
) -> _Yaw:
    """Step 2: raw and calibrated magnetometer, gyro and complementary headings."""
    imu, mag = rec.imu, rec.mag
    assert imu is not None and mag is not None
    t, fs = clock.t, clock.fs
    decl, decl_source = _declination(cfg, frame, clock.t0_ns)
    mag_imu = _interp_vec(imu.stamp_ns, mag.stamp_ns, mag.field_t)
    h_raw = magnetic_heading_deg(mag_imu) + decl
    h_cal = cal.heading_deg(mag_imu) + decl
    s0, e0 = rest.runs[0] if rest.starts_at_rest else (0, max(1, int(fs * 2)))
    h_gyro = gyro_heading_deg(t, rest.omega, _circular_mean_deg(h_cal[s0:e0]))
    h_comp = complementary_heading_deg(
        h_cal, h_gyro, fs, cfg.yaw.mag_lowpass_hz, cfg.yaw.gyro_highpass_hz
    )
    omega_lp = lowpass(rest.omega, fs, cfg.dynamics.lowpass_hz, order=2)
    return _Yaw(decl, decl_source, h_raw, h_cal, h_gyro, h_comp, omega_lp, np.gradient(omega_lp, t))


def _dynamics(
    rec: Recording, clock: _Clock, rest: _Rest, gps: _Gps, yaw: _Yaw, cfg: BaselineConfig
) -> _Dynamics:
    """Steps 3-4: forward velocity, then ω·Ẋ against ÿ_obs for x_c and the mounting yaw.

    The IMU x_c ahead of the axle feels ẍ_obs = Ẍ − ω²·x_c and ÿ_obs = ωẊ + ω̇·x_c: the
    speed integrates ẍ_obs + ω²·x_c with x_c from the previous pass, and each pass turns
    the car frame by the mounting-yaw correction fitted with x_c (XC_PASSES, from 0; the
    last pass fits x_c alone in the final frame). Forward accel is biased per stop (the
    zero-velocity update absorbs what is left); lateral by one robust value (the camber at
    a stop says nothing about the road).
    """
    imu = rec.imu
    assert imu is not None
    t, fs, dyn = clock.t, clock.fs, cfg.dynamics
    omega, omega_lp = rest.omega, yaw.omega_lp
    v_start = 0.0 if rest.starts_at_rest else float(gps.speed_at_imu[0])
    lag = round(dyn.se_lag_s * fs)
    estimate_mount = cfg.yaw.mount_yaw == "estimate"
    mount_deg = 0.0 if estimate_mount else cfg.yaw.mount_yaw_deg
    x_c_used, mount_se = 0.0, float("nan")
    for k in range(XC_PASSES):
        a_fwd = to_car_frame(rest.accel_xy, mount_deg)[:, 0]
        lat_raw = to_car_frame(imu.accel_mps2[:, :2], mount_deg)[:, 1]
        lat_bias = robust_bias(lat_raw, rest.runs, floor=LATERAL_BIAS_FLOOR_MPS2)
        y_obs = lowpass(lat_raw - lat_bias.bias, fs, dyn.lowpass_hz, order=2)
        a_axle = a_fwd + omega_lp**2 * x_c_used
        v_int = integrated_velocity(t, a_axle)
        v_corr = corrected_velocity(t, a_axle, rest.runs, v_start)
        xdot = v_corr if dyn.velocity == "imu" else gps.speed_at_imu
        omega_xdot = lowpass(omega * xdot, fs, dyn.lowpass_hz, order=2)
        use = (xdot >= dyn.min_speed_mps) & ~rest.mask
        last = k == XC_PASSES - 1
        fwd_lp = lowpass(a_fwd, fs, dyn.lowpass_hz, order=2) if estimate_mount else None
        xc = fit_x_c(y_obs - omega_xdot, yaw.omega_dot, use, lag, None if last else fwd_lp)
        if not np.isfinite(xc.x_c_m):
            break
        x_c_used = xc.x_c_m
        if not last:
            mount_deg += float(np.degrees(xc.mount_rad))
            mount_se = float(np.degrees(xc.mount_se_rad))
    if estimate_mount and np.isfinite(xc.x_c_m):
        mount = MountYaw(mount_deg, True, mount_se, "fitted with x_c to the lateral acceleration")
    elif estimate_mount:
        mount = MountYaw(0.0, False, float("nan"), "not enough motion to fit it")
    else:
        mount = MountYaw(mount_deg, False, float("nan"), "config (yaw.mount_yaw_deg)")
    agree = agreement(omega_xdot, y_obs, use)
    return _Dynamics(mount, xc, lat_bias, y_obs, v_int, v_corr, omega_xdot, use, agree)


def _reckoning(
    clock: _Clock, rest: _Rest, gps: _Gps, yaw: _Yaw, dyn: _Dynamics, cfg: BaselineConfig
) -> _Reckoning:
    """Step 5: gate the fixes on dead reckoning, align it on the first straight stretch,
    dead-reckon again aligned, measure how long it stays within ``within_m``, fuse."""
    t, fixes, dcfg, gcfg = clock.t, gps.fixes, cfg.dead_reckoning, cfg.gps
    v_corr, mount_yaw = dyn.v_corr, dyn.mount.yaw_deg
    start_en = np.zeros(2)  # the origin: where the car stands, or the first fix
    fix_t0 = float(fixes.t_s[fixes.available][0])
    t_start = float(t[0]) if rest.starts_at_rest else float(max(t[0], fix_t0))

    def reckon(speed: FloatArray, heading_deg: FloatArray) -> FloatArray:
        """Dead reckoning that is at the origin at ``t_start``."""
        en = dead_reckon(t, speed, heading_deg, start_en)
        out: FloatArray = en - interp_rows(np.array([t_start]), t, en)[0]
        return out

    dr0 = reckon(v_corr, yaw.complementary - mount_yaw)

    def gated(mask: BoolArray) -> tuple[BoolArray, tuple[float, ...]]:
        """The fixes of ``mask`` that pass the gate (their own chain from the start)."""
        idx = np.flatnonzero(mask & (fixes.t_s >= t[0]) & (fixes.t_s <= t[-1]))
        gate = gate_fixes(
            t,
            dr0,
            fixes.t_s[idx],
            fixes.enu_m[idx, :2],
            t_start,
            start_en,
            gcfg.gate_m,
            gcfg.gate_mps,
            gcfg.reacquire_fixes,
        )
        out = np.zeros(len(fixes.t_s), dtype=bool)
        out[idx[gate.accepted]] = True
        return out, gate.reacquired_at_s

    used, reacquired = gated(fixes.available)  # what the estimate uses
    reference, _ = gated(fixes.valid)  # what it is checked against (withheld fixes included)
    use_t, use_en = fixes.t_s[used], fixes.enu_m[used, :2]
    segments = straight_runs(
        t,
        v_corr,
        np.degrees(yaw.omega_lp),
        dcfg.straight_min_speed_mps,
        cfg.yaw.straight_max_rate_degps,
        dcfg.straight_min_s,
    )
    align = align_first_straight(t, dr0, segments, use_t, use_en)
    scale = align.scale if (dcfg.apply_scale and align.found) else 1.0
    h_aligned = yaw.complementary + align.rotation_deg
    speed = v_corr * scale
    dr = reckon(speed, h_aligned - mount_yaw)
    ref_t, ref_en = fixes.t_s[reference], fixes.enu_m[reference, :2]
    dr_err = np.linalg.norm(interp_rows(ref_t, t, dr) - ref_en, axis=1)
    within = within_time_s(ref_t, dr_err, dcfg.within_m, float(t[-1]))
    moving_idx = np.flatnonzero(v_corr > cfg.velocity.moving_min_speed_mps)
    first_move = float(t[moving_idx[0]]) if moving_idx.size else float(t[-1])
    fused = fuse_with_gps(t, dr, use_t, use_en, t_start, start_en)
    return _Reckoning(
        used, reference, reacquired, align, h_aligned, speed, dr, dr_err, within, first_move, fused
    )


def _heading_vs_course(
    t: FloatArray, heading: HeadingSeries, mount_yaw_deg: float, c_t: FloatArray, c_deg: FloatArray
) -> dict[str, dict[str, float | int]]:
    """Each heading against the GPS course while moving (the car's axis: minus the mount)."""

    def vs_course(h: FloatArray, minus_mount: bool = True) -> dict[str, float | int]:
        hh = h - (mount_yaw_deg if minus_mount else 0.0)
        return _heading_stats(np.interp(c_t, t, hh) - c_deg)

    return {
        "raw_mag": vs_course(unwrap_deg(heading.raw_mag)),
        "calibrated_mag": vs_course(unwrap_deg(heading.calibrated_mag)),
        "gyro": vs_course(heading.gyro),
        "complementary": vs_course(heading.complementary),
        "complementary_imu_axis": vs_course(heading.complementary, minus_mount=False),
        "aligned": vs_course(heading.aligned),
    }


def _trajectories(
    rec: Recording,
    clock: _Clock,
    gps: _Gps,
    yaw: _Yaw,
    dyn: _Dynamics,
    reck: _Reckoning,
    cfg: BaselineConfig,
) -> tuple[Trajectory, Trajectory]:
    """The usable estimate and pure dead reckoning on the output grid (the height: the last
    used fix's, dead reckoning at 0)."""
    imu = rec.imu
    assert imu is not None
    t, mount_yaw = clock.t, dyn.mount.yaw_deg
    alt_fix = gps.fixes.enu_m[reck.used, 2]
    last_fix = reck.fused.last_fix
    up_now = np.where(last_fix >= 0, alt_fix[np.maximum(last_fix, 0)], 0.0)
    h_rad = np.radians(reck.heading_aligned - mount_yaw)
    speed = reck.speed
    vel_enu = np.stack([speed * np.sin(h_rad), speed * np.cos(h_rad), np.zeros_like(t)], 1)
    pitch, roll = _pitch_roll(
        imu.accel_mps2, yaw.omega_lp, dyn.v_corr, t, clock.fs, mount_yaw, cfg.dynamics.lowpass_hz
    )
    grid = output_grid(imu.stamp_ns, cfg.output.rate_hz)

    def on_grid(en: FloatArray, up: FloatArray) -> Trajectory:
        enu = np.column_stack([en, up])
        return _trajectory(
            grid, imu.stamp_ns, gps.frame, enu, vel_enu, reck.heading_aligned, pitch, roll
        )

    return on_grid(reck.fused.en_m, up_now), on_grid(reck.dr_en_m, np.zeros_like(t))


def _numbers(
    clock: _Clock,
    rest: _Rest,
    gps: _Gps,
    dyn: _Dynamics,
    reck: _Reckoning,
    heading_vs_course: dict[str, dict[str, float | int]],
    cfg: BaselineConfig,
    outages: Sequence[Outage],
) -> dict[str, Any]:
    """The summary's numbers (the warnings are added after: some read these)."""
    t, fixes, gcfg, dcfg = clock.t, gps.fixes, cfg.gps, cfg.dead_reckoning
    used, reference, dr_err, xc = reck.used, reck.reference, reck.dr_error_m, dyn.x_c
    use_t, use_en = fixes.t_s[used], fixes.enu_m[used, :2]
    outage_report = _outages(outages, fixes, reference, t, reck.fused.en_m)
    dist_gps = _moving_distance(use_t, use_en, cfg.velocity.moving_min_speed_mps)
    dist_dr = float(np.sum(np.linalg.norm(np.diff(reck.dr_en_m, axis=0), axis=1)))
    align = reck.alignment
    return {
        "duration_s": float(t[-1] - t[0]),
        "distance_gps_m": dist_gps,
        "distance_dead_reckoning_m": dist_dr,
        "stationary_intervals": [
            {"start_s": float(t[s]), "end_s": float(t[e - 1])} for s, e in rest.runs
        ],
        "starts_at_rest": bool(rest.starts_at_rest),
        "vertical_in_body": rest.up.tolist(),
        "lateral_accel_bias": {
            "bias_mps2": dyn.lateral_bias.bias,
            "intervals_left_out": list(dyn.lateral_bias.rejected),
        },
        "yaw_rate_bias": {
            "bias_radps": rest.rate_bias.bias,
            "interval_means_radps": list(rest.rate_bias.interval_means),
            "intervals_left_out": list(rest.rate_bias.rejected),
        },
        "gps": {
            "latency_s": gps.latency_s,
            "latency_source": gcfg.latency,
            "latency_correlation": gps.latency_corr,
            "messages": len(fixes.t_s),
            "valid": int(fixes.valid.sum()),
            "left_out_quality_or_position": int((~fixes.valid & ~fixes.thinned).sum()),
            "left_out_thinned": int(fixes.thinned.sum()),
            "max_rate_hz": gcfg.max_rate_hz,
            "withheld_by_outages": int(fixes.withheld.sum()),
            "outside_imu_span": int((fixes.available & gps.outside).sum()),
            "left_out_by_gate": int(gps.in_span.sum() - used.sum()),
            "reacquired_at_s": list(reck.reacquired_at_s),
            "withheld_left_out_by_gate": int((fixes.withheld & ~reference).sum()),
            "used": int(used.sum()),
        },
        "heading_vs_gps_course": heading_vs_course,
        "mount_yaw": {
            "yaw_deg": dyn.mount.yaw_deg,
            "estimated": dyn.mount.estimated,
            "se_deg": dyn.mount.se_deg,
            "note": dyn.mount.note,
        },
        "velocity": {
            "integrated_end_mps": float(dyn.v_int[-1]),
            "corrected_vs_gps_rms_mps": _speed_rms(t, dyn.v_corr, gps.speed_t_s, gps.speed_mps),
            "integrated_vs_gps_rms_mps": _speed_rms(t, dyn.v_int, gps.speed_t_s, gps.speed_mps),
        },
        "alignment": {
            "found": align.found,
            "rotation_deg": align.rotation_deg,
            "scale": align.scale,
            "scale_applied": bool(dcfg.apply_scale and align.found),
            "start_s": align.start_s,
            "end_s": align.end_s,
            "fixes": align.fixes,
            "note": align.note,
        },
        "dead_reckoning": {
            "within_m": dcfg.within_m,
            "within_s": reck.within_s,
            "within_after_first_motion_s": max(reck.within_s - reck.first_motion_s, 0.0),
            "first_motion_s": reck.first_motion_s,
            # Both at the reference fixes: the end error is the one at the last of them.
            "end_error_m": float(dr_err[-1]) if dr_err.size else float("nan"),
            "max_error_m": float(dr_err.max()) if dr_err.size else float("nan"),
            "distance_ratio_gps_over_dr": dist_gps / dist_dr if dist_dr > 0 else None,
        },
        "x_c": {
            "x_c_m": xc.x_c_m,
            "se_m": xc.se_m,
            "se_independent_samples_m": xc.se_naive_m,
            "intercept_mps2": xc.intercept_mps2,
            "samples": xc.samples,
            "velocity": cfg.dynamics.velocity,
        },
        "gps_outages": outage_report,
    }


def _span_text(t_s: FloatArray) -> str:
    return f"{t_s[0]:.1f}-{t_s[-1]:.1f} s" if t_s.size else "none"


def gps_heading_warnings(n: dict[str, Any], gcfg: GpsConfig) -> list[str]:
    """Warnings for suspect GPS use and headings (x_c, mounting and latency:
    :func:`gnss_ins.runs.baseline.baseline_warnings`)."""
    out: list[str] = []
    g = n["gps"]
    available = g["valid"] - g["withheld_by_outages"] - g.get("outside_imu_span", 0)
    left = g["left_out_by_gate"]
    if available and left / available > gcfg.max_left_out_fraction:
        out.append(
            f"the gate left out {left} of {available} fixes ({left / available:.0%}): the "
            "estimate follows dead reckoning there; check the calibration (--calib) and "
            "the [gps] gate"
        )
    if g["reacquired_at_s"]:
        times = ", ".join(f"{v:.0f}" for v in g["reacquired_at_s"][:5])
        out.append(
            f"dead reckoning drifted from the GPS and the gate re-acquired it "
            f"{len(g['reacquired_at_s'])} time(s) (at {times} s)"
        )
    h = n["heading_vs_gps_course"]
    rms = {k: h[k]["rms_deg"] for k in ("raw_mag", "calibrated_mag", "gyro", "complementary")}
    if all(np.isfinite(v) for v in rms.values()):
        if _worse(rms["calibrated_mag"], rms["raw_mag"]):
            out.append(
                f"the calibrated magnetometer heading ({rms['calibrated_mag']:.1f}° RMS vs GPS "
                f"course) is worse than the raw one ({rms['raw_mag']:.1f}°): the calibration "
                "does not suit this drive"
            )
        if _worse(rms["complementary"], max(rms["calibrated_mag"], rms["gyro"])):
            out.append(
                f"the complementary heading ({rms['complementary']:.1f}° RMS) is worse than "
                f"both its inputs (magnetometer {rms['calibrated_mag']:.1f}°, gyro "
                f"{rms['gyro']:.1f}°): check the [yaw] cut-offs"
            )
    return out


HEADING_TOLERANCE_DEG = 0.3
"""Headings whose RMS against the GPS course differ by less are equally good: the RMS of a
drive's few hundred course samples moves by more between runs of the same method (the
course's own noise, the fixes the gate keeps). A simulated city drive gives 5.9° for the
calibrated magnetometer, the gyro and the complementary filter alike."""


def _worse(rms_deg: float, than_deg: float) -> bool:
    """``rms_deg`` worse than ``than_deg`` by more than :data:`HEADING_TOLERANCE_DEG`."""
    return rms_deg > than_deg + HEADING_TOLERANCE_DEG


def _moving_distance(t: FloatArray, en: FloatArray, min_speed_mps: float) -> float:
    """Length of a fix track over the steps faster than ``min_speed_mps`` (at rest a
    receiver's noise would add length)."""
    step = np.linalg.norm(np.diff(en, axis=0), axis=1)
    return float(np.sum(step[step / np.diff(t) >= min_speed_mps])) if len(t) > 1 else 0.0


def _speed_rms(t: FloatArray, v: FloatArray, gs_t: FloatArray, gs_v: FloatArray) -> float:
    if gs_t.size == 0:
        return float("nan")
    inside = (gs_t >= t[0]) & (gs_t <= t[-1])
    return float(np.sqrt(np.mean((np.interp(gs_t[inside], t, v) - gs_v[inside]) ** 2)))


def _pitch_roll(
    accel: FloatArray,
    omega: FloatArray,
    speed: FloatArray,
    t: FloatArray,
    fs: float,
    mount_yaw_deg: float,
    cutoff_hz: float,
) -> tuple[FloatArray, FloatArray]:
    """Quasi-static pitch and roll: the low-passed specific force minus the car's own
    acceleration (v̇ forwards, ω·v to the left) is gravity's reaction."""
    c, s = np.cos(np.radians(mount_yaw_deg)), np.sin(np.radians(mount_yaw_deg))
    fwd = np.gradient(lowpass(speed, fs, cutoff_hz), t)
    left = omega * speed
    g = lowpass(accel, fs, cutoff_hz, order=2)
    g[:, 0] -= c * fwd - s * left
    g[:, 1] -= s * fwd + c * left
    pitch = np.degrees(np.arctan2(g[:, 0], np.hypot(g[:, 1], g[:, 2])))
    roll = np.degrees(np.arctan2(g[:, 1], g[:, 2]))
    return pitch, roll


def _trajectory(
    grid: NDArray[np.int64],
    stamp_ns: NDArray[np.int64],
    frame: LocalFrame,
    enu: FloatArray,
    vel_enu: FloatArray,
    heading_unwrapped_deg: FloatArray,
    pitch: FloatArray,
    roll: FloatArray,
) -> Trajectory:
    """A :class:`Trajectory` on the output grid (linear interpolation, heading unwrapped)."""
    p = _interp_vec(grid, stamp_ns, enu)
    lat, lon, alt = frame.to_geodetic(p)
    return Trajectory(
        grid,
        p,
        lat,
        lon,
        alt,
        _interp_vec(grid, stamp_ns, vel_enu),
        np.mod(np.interp(grid, stamp_ns, heading_unwrapped_deg), 360.0),
        np.interp(grid, stamp_ns, pitch),
        np.interp(grid, stamp_ns, roll),
        (frame.lat_deg, frame.lon_deg, frame.alt_m),
    )


def _outages(
    outages: Sequence[Outage],
    gps: GpsFixes,
    reference: BoolArray,
    t: FloatArray,
    fused_en: FloatArray,
) -> list[dict[str, Any]]:
    """Each window, how many fixes it withheld, and the estimate's error at them: the one
    withheld-fix metric (:mod:`gnss_ins.eval.withheld`), aligned in time on the fixes used."""
    out: list[dict[str, Any]] = []
    if not outages:
        return out
    track_ns = np.round(t * NS_PER_S).astype(np.int64)
    fix_ns = np.round(gps.t_s * NS_PER_S).astype(np.int64)
    scored = reference  # withheld and used fixes that passed the quality gate
    score = score_withheld(
        track_ns, fused_en, fix_ns[scored], gps.enu_m[scored], gps.withheld[scored]
    )
    err_all = np.full(len(gps.t_s), np.nan)
    err_all[np.flatnonzero(scored & gps.withheld)] = score.errors_m
    for o in outages:
        inside = gps.withheld & o.covers(gps.t_recorded_s)
        hit = inside & reference & np.isfinite(err_all)
        entry: dict[str, Any] = {
            "start_s": o.start_s,
            "duration_s": o.duration_s,
            "fixes_withheld": int(inside.sum()),
        }
        if hit.any():
            err = err_all[hit]
            entry["error_max_m"] = float(err.max())
            entry["error_median_m"] = float(np.median(err))
            entry["error_end_m"] = float(err[-1])
            entry["error_rms_m"] = float(np.sqrt(np.mean(err**2)))
            entry["time_offset_s"] = score.offset_s
        out.append(entry)
    return out
