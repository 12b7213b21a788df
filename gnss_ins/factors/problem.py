"""The drive as a smoothing problem: state times, preintegrated IMU, measurements, initial values.

States (pose, velocity, IMU bias) sit at every GNSS fix stamp (withheld fixes included, so
errors can be read at them; fixes faster than ``gnss.max_rate_hz`` thinned, counted in the
notes) and at ``state_rate_hz`` wherever fixes are missing. An IMU gap longer than
``max_imu_gap_s`` is refused with its place (:mod:`gnss_ins.gaps`). Between
consecutive states the IMU is preintegrated (GTSAM ``PreintegratedCombinedMeasurements``,
navigation frame ENU with gravity −g·e_z, body FLU), each sample pair averaged over its
interval (second order). Initial values:

* attitude: roll and pitch from gravity at rest; heading from the gyro, anchored to the GPS
  course over ±20 s windows where the car moves faster than ``heading_anchor_speed_mps``
  (headings straight from noisy low-speed course leave the solver stuck);
* position from the fixes (interpolated where none), velocity from their differences;
* gyro bias from the mean rate at rest; calibration from the priors.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import gtsam
import numpy as np
from numpy.typing import NDArray

from gnss_ins.allan.inertial import BRIDGE_LIMIT_M, bridge_time_s
from gnss_ins.config.smoother import SmootherConfig
from gnss_ins.conventions import NS_PER_S, normal_gravity_mps2
from gnss_ins.errors import InputError
from gnss_ins.factors.dense import SubSamples, sub_samples, window_mean
from gnss_ins.factors.imu import ImuDeltas, imu_deltas
from gnss_ins.factors.residuals import (
    ACCEL_SCALE,
    ARM,
    HARD,
    LATENCY,
    MOUNT,
    N_CALIB,
    PITCH_CENTRE,
    SLIP,
    SOFT,
    XC,
    wrap_rad,
)
from gnss_ins.fixes import Outage, outside_imu_span, usable_fixes
from gnss_ins.gaps import gnss_coverage_warnings, refuse_long_gaps, thin_to_rate
from gnss_ins.geo import LocalFrame
from gnss_ins.outage import check_within_drive
from gnss_ins.recording import Recording
from gnss_ins.stationary import stationary_mask

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class MagModel:
    """Magnetometer calibration used by the heading factor: m = A·m_true + b (body, tesla)."""

    soft_iron: FloatArray = field(default_factory=lambda: np.eye(3))
    hard_iron_t: FloatArray = field(default_factory=lambda: np.zeros(3))
    source: str = "none (identity)"
    sigma_deg: float | None = None  # heading σ from the calibration's residual, if known


@dataclass
class Problem:
    """Everything the solver needs, in numpy and GTSAM types."""

    t0_ns: int  # the first IMU sample
    first_message_ns: int  # the first message of any stream: outage windows count from here
    t_s: FloatArray  # (N,) state times, s since t0_ns
    frame: LocalFrame
    gravity_mps2: float
    z_enu: FloatArray  # (N, 3) fix at the state (NaN where none)
    fix_used: NDArray[np.bool_]  # (N,) a fix is there and not withheld
    fix_withheld: NDArray[np.bool_]  # (N,) a fix is there but withheld (outage)
    hdop: FloatArray  # (N,)
    omega_radps: FloatArray  # (N, 3) measured rate at the state (bias not removed)
    # (N, 3) the rate of the non-holonomic rows at the state: the mean over ±½ sub-step, as
    # the sub-samples' (vibration in ω would be an error in the variables of ω·(x_c − k·u_x))
    nhc_omega_radps: FloatArray
    accel_mps2: FloatArray  # (N, 3) measured specific force at the state (bias not removed)
    moving: NDArray[np.bool_]  # (N,) for the non-holonomic factor
    nhc_sub: SubSamples | None  # non-holonomic sub-samples between states
    stationary: NDArray[np.bool_]  # (N,) zero-velocity states
    mag_t: FloatArray  # (N, 3) averaged magnetometer (NaN where none)
    mag_model: MagModel
    declination_rad: float
    pims: list[gtsam.PreintegratedCombinedMeasurements]
    imu_deltas: ImuDeltas  # the same as arrays: what the solve's IMU factor reads
    # (N − 1, 3) each interval's mean measured specific force (m/s², IMU frame; what the
    # preintegration integrated): the accelerometer scale's effective bias −s ⊙ f̄
    accel_mean_mps2: FloatArray
    imu_gaps: list[tuple[float, float]]  # (at_s, length_s) IMU gaps over 0.5 s
    init_R: FloatArray  # (N, 3, 3)
    init_p: FloatArray
    init_v: FloatArray
    init_gyro_bias: FloatArray  # (3,)
    calib_prior: FloatArray  # (N_CALIB,)
    calib_prior_sigma: FloatArray  # (N_CALIB,) the prior's marginal σ of each unknown
    calib_prior_information: FloatArray  # (N_CALIB, N_CALIB) the prior's information matrix
    notes: list[str] = field(default_factory=list)
    fixes_unusable: int = 0  # fixes inside the IMU span left out by gnss_ins.fixes
    fixes_outside_imu: int = 0  # usable fixes before or after the IMU's span (not used)
    warnings: list[str] = field(default_factory=list)  # about the data, for the summary
    # the IMU factors' σ times this without preintegrating again (--noise auto's scale; the
    # integration σ, 1e-4 against noise of 1e-2, is scaled with them)
    imu_sigma_scale: float = 1.0

    @property
    def stamps_ns(self) -> NDArray[np.int64]:
        """The states' stamps, ns since the epoch."""
        out: NDArray[np.int64] = self.t0_ns + np.round(self.t_s * NS_PER_S).astype(np.int64)
        return out


def calib_prior_information(
    sigma: FloatArray, soft_iron_scale_sigma: float
) -> tuple[FloatArray, FloatArray]:
    """The calibration prior: independent σ per unknown, and s_xx + s_yy (the soft iron's
    scale, invisible to heading) held at 0 with ``soft_iron_scale_sigma``.

    Returns the information matrix and the marginal σ of each unknown under it.
    """
    info: FloatArray = np.diag(1.0 / sigma**2)
    u = np.zeros(len(sigma))
    u[SOFT.start], u[SOFT.start + 1] = 1.0, 1.0
    info += np.outer(u, u) / soft_iron_scale_sigma**2
    marginal: FloatArray = np.sqrt(np.diag(np.linalg.inv(info)))
    return info, marginal


def _state_times(fix_t: FloatArray, t_end: float, rate_hz: float) -> FloatArray:
    step = 1.0 / rate_hz
    grid = np.arange(0.0, t_end + 1e-9, step)
    if fix_t.size:  # grid points within 0.6 steps of a fix are left to the fix
        k = np.searchsorted(fix_t, grid)
        before = fix_t[np.clip(k - 1, 0, len(fix_t) - 1)]
        after = fix_t[np.clip(k, 0, len(fix_t) - 1)]
        grid = grid[np.minimum(np.abs(grid - before), np.abs(grid - after)) >= 0.6 * step]
    t = np.unique(np.concatenate([fix_t, grid]))
    return t[(t >= 0.0) & (t <= t_end)]


def _thinned(
    fix_t: FloatArray, inside: NDArray[np.bool_], max_rate_hz: float, notes: list[str]
) -> NDArray[np.bool_]:
    """The fixes kept at most ``max_rate_hz`` (:func:`~gnss_ins.gaps.thin_to_rate`), noted."""
    keep = np.zeros(len(fix_t), dtype=bool)
    idx = np.flatnonzero(inside)
    keep[idx] = thin_to_rate(fix_t[idx], max_rate_hz)
    dropped = int(idx.size - keep.sum())
    if dropped:
        rate = (idx.size - 1) / max(float(fix_t[idx[-1]] - fix_t[idx[0]]), 1e-9)
        notes.append(
            f"GNSS at {rate:.1f} Hz thinned to {max_rate_hz:g} Hz (gnss.max_rate_hz): "
            f"{dropped} of {idx.size} fixes not used"
        )
    return keep


def _preintegrate(
    imu_t: FloatArray,
    gyro: FloatArray,
    accel: FloatArray,
    t: FloatArray,
    params: gtsam.PreintegrationCombinedParams,
    bias: gtsam.imuBias.ConstantBias,
) -> tuple[list[gtsam.PreintegratedCombinedMeasurements], FloatArray, list[tuple[float, float]]]:
    """One preintegration per state interval; sample pairs averaged over each interval.

    Returns the preintegrations, each interval's time-weighted mean of the specific force
    integrated (N − 1, 3) and the IMU gaps."""
    g_mid = (gyro[:-1] + gyro[1:]) / 2
    a_mid = (accel[:-1] + accel[1:]) / 2
    gaps = [
        (float(imu_t[k]), float(imu_t[k + 1] - imu_t[k]))
        for k in np.flatnonzero(np.diff(imu_t) > 0.5)
    ]
    interval, pair, dt = _pieces(imu_t, t)
    mean = np.zeros((max(len(t) - 1, 0), 3))
    np.add.at(mean, interval, a_mid[pair] * dt[:, None])
    mean /= np.maximum(np.diff(t), 1e-12)[:, None]
    pims = [gtsam.PreintegratedCombinedMeasurements(params, bias) for _ in range(len(t) - 1)]
    for i, a, g, h in zip(interval.tolist(), a_mid[pair], g_mid[pair], dt.tolist(), strict=True):
        pims[i].integrateMeasurement(a, g, h)
    return pims, mean, gaps


def _pieces(imu_t: FloatArray, t: FloatArray) -> tuple[IntArray, IntArray, FloatArray]:
    """What each state interval integrates, in time order: pieces between consecutive
    instants of the IMU samples and the states, each with its interval, the IMU sample pair
    it lies in (the first pair held before the first sample, the last after the last) and
    its duration; pieces under 1 ns left out."""
    if len(t) < 2:
        return np.zeros(0, np.intp), np.zeros(0, np.intp), np.zeros(0)
    inside = imu_t[(imu_t > t[0]) & (imu_t < t[-1])]
    edges = np.union1d(t, inside)
    lo, dt = edges[:-1], np.diff(edges)
    interval = np.clip(np.searchsorted(t, lo, side="right") - 1, 0, len(t) - 2)
    pair = np.clip(np.searchsorted(imu_t, lo, side="right") - 1, 0, len(imu_t) - 2)
    keep = dt > 1e-9
    return interval[keep], pair[keep], dt[keep]


def _window_speed(ft: FloatArray, fe: FloatArray, window_s: float) -> FloatArray:
    """Horizontal speed at each fix from the displacement over a centred window."""
    if len(ft) < 2:
        return np.zeros(len(ft))
    lo = np.clip(ft - window_s / 2, ft[0], ft[-1])
    hi = np.clip(ft + window_s / 2, ft[0], ft[-1])
    span = np.maximum(hi - lo, 1e-3)
    d = np.column_stack([np.interp(hi, ft, fe[:, k]) - np.interp(lo, ft, fe[:, k]) for k in (0, 1)])
    out: FloatArray = np.hypot(d[:, 0], d[:, 1]) / span
    return out


def _circular_mean(a: FloatArray, w: FloatArray) -> float:
    return float(np.arctan2(np.sum(w * np.sin(a)), np.sum(w * np.cos(a))))


def build_problem(
    rec: Recording,
    cfg: SmootherConfig,
    *,
    outages_s: list[tuple[float, float]] | None = None,
    mag_model: MagModel | None = None,
    declination_deg: float = 0.0,
) -> Problem:
    """Turn a read recording into a :class:`Problem` (see module docstring): the fixes, the
    state times and their fixes, the vertical and the rest, the start heading, the IMU at the
    states and between them, the magnetometer, the preintegration, the calibration prior."""
    imu = rec.imu
    fx = _fixes(rec, cfg, outages_s)
    assert imu is not None
    notes = fx.notes
    t = _state_times(fx.t_s, fx.t_end, cfg.state_rate_hz)
    n = len(t)
    idx = np.clip(np.searchsorted(fx.t_s, t), 0, len(fx.t_s) - 1)
    at_fix = np.abs(fx.t_s[idx] - t) < 1e-9
    z = np.full((n, 3), np.nan)
    z[at_fix] = fx.enu[idx[at_fix]]
    used = at_fix & ~fx.withheld[idx]
    withheld = at_fix & fx.withheld[idx]
    hdop = np.where(at_fix, fx.hdop[idx], np.nan)

    g = normal_gravity_mps2(fx.frame.lat_deg, fx.frame.alt_m)
    # GNSS velocity from fix differences (withheld fixes left out).
    good = ~fx.withheld
    ft, fe = fx.t_s[good], fx.enu[good]
    vel_fix = np.gradient(fe, ft, axis=0) if len(ft) > 2 else np.zeros_like(fe)
    speed_fix = np.linalg.norm(vel_fix[:, :2], axis=1)
    lv = _level(rec, fx.imu_t, ft, fe, cfg)
    init_R = _start_heading(imu.gyro_radps, fx.imu_t, t, ft, vel_fix, lv, cfg, notes) @ lv.R_tilt
    p_state = np.column_stack([np.interp(t, ft, fe[:, k]) for k in range(3)])
    v_state = np.column_stack([np.interp(t, ft, vel_fix[:, k]) for k in range(3)])
    arm = np.array(cfg.gnss.arm_prior_m)
    p_state = p_state - np.einsum("nij,j->ni", init_R, arm)
    speed_state = np.interp(t, ft, speed_fix)
    core_f, rest_state = _rest_at_states(lv, fx.imu_t, t, ft, cfg)
    imu_t = fx.imu_t
    omega = np.column_stack([np.interp(t, imu_t, imu.gyro_radps[:, k]) for k in range(3)])
    accel = np.column_stack([np.interp(t, imu_t, imu.accel_mps2[:, k]) for k in range(3)])
    moving = (speed_state > cfg.nhc.min_speed_mps) & ~rest_state
    nhc_sub = None
    if cfg.nhc.enabled and cfg.nhc.rate_hz > cfg.state_rate_hz and n > 1:
        ss = sub_samples(
            imu_t, imu.gyro_radps, imu.accel_mps2, t, cfg.nhc.rate_hz, moving[:-1] | moving[1:]
        )
        tau = t[ss.state] + ss.dt_s
        ok = (np.interp(tau, ft, speed_fix) > cfg.nhc.min_speed_mps) & (
            np.interp(tau, imu_t, core_f) < 0.01
        )
        nhc_sub = dataclasses.replace(ss, use=ok)
    params = _imu_params(g, cfg)
    bias0 = gtsam.imuBias.ConstantBias(np.zeros(3), lv.gyro_bias)
    pims, accel_mean, gaps = _preintegrate(imu_t, imu.gyro_radps, imu.accel_mps2, t, params, bias0)
    if gaps:
        notes.append(
            f"{len(gaps)} IMU gaps over 0.5 s (longest {max(gp[1] for gp in gaps):.2f} s): "
            "bridged by holding the last sample"
        )
    c_prior, c_sigma, c_info = _calib_prior(cfg, arm)
    return Problem(
        t0_ns=fx.t0_ns,
        first_message_ns=fx.first_ns,
        t_s=t,
        frame=fx.frame,
        gravity_mps2=g,
        z_enu=z,
        fix_used=used,
        fix_withheld=withheld,
        hdop=hdop,
        omega_radps=omega,
        nhc_omega_radps=window_mean(
            imu_t, imu.gyro_radps, t, 0.5 / max(cfg.nhc.rate_hz, cfg.state_rate_hz)
        ),
        accel_mps2=accel,
        moving=moving,
        nhc_sub=nhc_sub,
        stationary=rest_state,
        mag_t=_mag_at_states(rec, fx.t0_ns, t, cfg),
        mag_model=mag_model or MagModel(),
        declination_rad=float(np.radians(declination_deg)),
        pims=pims,
        imu_deltas=imu_deltas(pims, g),
        accel_mean_mps2=accel_mean,
        imu_gaps=gaps,
        init_R=init_R,
        init_p=p_state,
        init_v=v_state,
        init_gyro_bias=lv.gyro_bias,
        calib_prior=c_prior,
        calib_prior_sigma=c_sigma,
        calib_prior_information=c_info,
        notes=notes,
        fixes_unusable=fx.unusable,
        fixes_outside_imu=fx.outside,
        warnings=fx.warnings,
    )


@dataclass(frozen=True)
class _FixSet:
    """The fixes the solve may use, in the local frame, and what was said about the rest."""

    t0_ns: int  # the IMU's first stamp: the states' time origin
    first_ns: int  # the drive's first message
    imu_t: FloatArray  # IMU seconds from t0
    t_end: float
    t_s: FloatArray  # the fixes kept (usable, inside the IMU's span, thinned)
    enu: FloatArray
    hdop: FloatArray
    withheld: BoolArray  # over t_s: inside a GPS outage
    frame: LocalFrame  # at the first kept fix
    notes: list[str]
    warnings: list[str]
    unusable: int
    outside: int


def _fixes(
    rec: Recording, cfg: SmootherConfig, outages_s: list[tuple[float, float]] | None
) -> _FixSet:
    """The usable fixes inside the IMU's span (at most gnss.max_rate_hz), the outages'
    withheld ones, the local frame; refuses a drive the smoother cannot solve."""
    imu, gnss = rec.imu, rec.gnss
    if imu is None or len(imu) < 10:
        raise InputError("the smoother needs an IMU stream (at least 10 samples)")
    if gnss is None or len(gnss) < 2:
        raise InputError(
            "the smoother needs at least 2 GNSS fixes; the recording has "
            f"{0 if gnss is None else len(gnss)}"
        )
    t0 = int(imu.stamp_ns[0])
    firsts = [t0, int(gnss.stamp_ns[0])] + (
        [int(rec.mag.stamp_ns[0])] if rec.mag is not None and len(rec.mag) else []
    )
    first_ns = min(firsts)
    refuse_long_gaps(imu.stamp_ns, cfg.max_imu_gap_s, first_ns, "the smoother", "max_imu_gap_s")
    imu_t = (imu.stamp_ns - t0) / 1e9
    t_end = float(imu_t[-1])
    fix_t_all = (gnss.stamp_ns - t0) / 1e9
    usable = usable_fixes(gnss, cfg.gnss.min_fix_quality)
    inside = (fix_t_all >= 0) & (fix_t_all <= t_end)
    if np.count_nonzero(inside & usable) < 2:
        raise InputError(
            "fewer than 2 usable GNSS fixes fall inside the IMU's time span "
            f"({np.count_nonzero(inside)} inside, {np.count_nonzero(inside & usable)} with a "
            "position and fix quality ≥ "
            f"gnss.min_fix_quality = {cfg.gnss.min_fix_quality}); check that the IMU and GPS "
            "files belong to the same drive"
        )
    unusable = int(np.count_nonzero(inside & ~usable))
    shift = (t0 - first_ns) / 1e9  # outage windows are in seconds from the first message
    outside, span_warnings = outside_imu_span(fix_t_all + shift, usable, shift, t_end + shift)
    inside &= usable
    notes: list[str] = []
    if outside.any() and not span_warnings:
        notes.append(f"{int(outside.sum())} GNSS fixes just outside the IMU's time span not used")
    if unusable:
        notes.append(
            f"{unusable} GNSS fixes left out: no position or fix quality below "
            f"{cfg.gnss.min_fix_quality} (gnss.min_fix_quality)"
        )
    span_warnings += gnss_coverage_warnings(
        fix_t_all[inside] + shift,
        shift,
        t_end + shift,
        bridge_time_s(cfg.imu),
        f"free-inertial within {BRIDGE_LIMIT_M:g} m from the [imu] noise",
    )
    inside &= _thinned(fix_t_all, inside, cfg.gnss.max_rate_hz, notes)
    fix_t = fix_t_all[inside]
    last_s = max(t_end + shift, float(gnss.stamp_ns[-1] - first_ns) / 1e9)
    check_within_drive([Outage(a, b) for a, b in outages_s or []], last_s)
    withheld_fix = np.zeros(len(fix_t), dtype=bool)
    for start, length in outages_s or []:
        withheld_fix |= (fix_t + shift >= start) & (fix_t + shift < start + length)
    if np.count_nonzero(~withheld_fix) < 2:
        raise InputError("the GPS outages withhold all but fewer than 2 fixes")
    frame = LocalFrame(
        float(gnss.lat_deg[inside][0]),
        float(gnss.lon_deg[inside][0]),
        float(np.nan_to_num(gnss.alt_m[inside][0])),
    )
    alt = np.nan_to_num(gnss.alt_m[inside], nan=frame.alt_m)
    fix_enu = frame.to_enu(gnss.lat_deg[inside], gnss.lon_deg[inside], alt)
    return _FixSet(
        t0,
        first_ns,
        imu_t,
        t_end,
        fix_t,
        fix_enu,
        gnss.hdop[inside],
        withheld_fix,
        frame,
        notes,
        span_warnings,
        unusable,
        int(outside.sum()),
    )


@dataclass(frozen=True)
class _Level:
    """Where the car stands (IMU and GNSS agree), the gyro bias there, the IMU's tilt."""

    rest: BoolArray  # over the IMU samples
    gate_speed: FloatArray  # over the used fixes: displacement speed over a window
    gyro_bias: FloatArray
    R_tilt: FloatArray  # the level frame's pitch and roll of the IMU at rest


def _level(
    rec: Recording, imu_t: FloatArray, ft: FloatArray, fe: FloatArray, cfg: SmootherConfig
) -> _Level:
    """At rest by the IMU *and* by GNSS (a car cruising on a smooth road can look still to
    the IMU alone; the GNSS speed for this gate is the displacement over a window, a
    difference of consecutive fixes being too noisy to tell rest from creeping); the
    gyro bias and the tilt from the specific force there."""
    imu = rec.imu
    assert imu is not None
    zc = cfg.zupt
    gate_speed = _window_speed(ft, fe, zc.gnss_speed_window_s)
    rest = stationary_mask(imu.stamp_ns, imu.accel_mps2, imu.gyro_radps, cfg.stationary)
    rest &= np.interp(imu_t, ft, gate_speed) < zc.gnss_speed_max_mps
    gyro_bias = imu.gyro_radps[rest].mean(axis=0) if rest.sum() > 20 else np.zeros(3)
    f_rest = imu.accel_mps2[rest].mean(axis=0) if rest.sum() > 20 else imu.accel_mps2.mean(axis=0)
    pitch = float(np.arcsin(np.clip(f_rest[0] / np.linalg.norm(f_rest), -1, 1)))
    roll = float(np.arctan2(f_rest[1], f_rest[2]))
    beta = -pitch
    cb, sb, ca, sa = np.cos(beta), np.sin(beta), np.cos(roll), np.sin(roll)
    Ry = np.array([[cb, 0, sb], [0, 1, 0], [-sb, 0, cb]])
    Rx = np.array([[1, 0, 0], [0, ca, -sa], [0, sa, ca]])
    return _Level(rest, gate_speed, gyro_bias, Ry @ Rx)


def _start_heading(
    gyro: FloatArray,
    imu_t: FloatArray,
    t: FloatArray,
    ft: FloatArray,
    vel_fix: FloatArray,
    lv: _Level,
    cfg: SmootherConfig,
    notes: list[str],
) -> FloatArray:
    """Rz(ψ) (n, 3, 3) of every state: the gyro-propagated heading anchored to the GPS
    course, the anchors' offsets averaged with a Gaussian (σ 20 s) around each state."""
    n = len(t)
    w_up = (gyro - lv.gyro_bias) @ lv.R_tilt.T
    psi_g = np.concatenate([[0.0], np.cumsum((w_up[1:, 2] + w_up[:-1, 2]) / 2 * np.diff(imu_t))])
    course = np.arctan2(vel_fix[:, 1], vel_fix[:, 0])
    anchor = np.linalg.norm(vel_fix[:, :2], axis=1) > cfg.heading_anchor_speed_mps
    psi_g_state = np.interp(t, imu_t, psi_g)
    if anchor.any():
        off = wrap_rad(course[anchor] - np.interp(ft[anchor], imu_t, psi_g))
        ta = ft[anchor]
        offset = np.empty(n)
        lo = np.searchsorted(ta, t - 100.0)  # the Gaussian (σ 20 s) is nil beyond 5σ
        hi = np.searchsorted(ta, t + 100.0)
        for i in range(n):
            a, b = lo[i], hi[i]
            w = np.exp(-0.5 * ((ta[a:b] - t[i]) / 20.0) ** 2)
            if w.sum() < 1e-3:  # no anchor near: the nearest one
                j = int(np.argmin(np.abs(ta - t[i])))
                a, b, w = j, j + 1, np.ones(1)
            offset[i] = _circular_mean(off[a:b], w)
        psi = psi_g_state + offset
    else:
        psi = psi_g_state
        notes.append("no GPS course above the anchor speed: initial heading from the gyro only")
    cp, sp = np.cos(psi), np.sin(psi)
    Rz = np.zeros((n, 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = cp, -sp, sp, cp, 1.0
    return Rz


def _rest_at_states(
    lv: _Level, imu_t: FloatArray, t: FloatArray, ft: FloatArray, cfg: SmootherConfig
) -> tuple[FloatArray, BoolArray]:
    """The IMU's rest mask eroded by one window at each end (the car creeps at the edges),
    as floats over the IMU samples, and the states at rest by it and by the GNSS gate."""
    rest = lv.rest
    edge = max(1, round(cfg.stationary.window_s / max(float(np.median(np.diff(imu_t))), 1e-3)))
    core = rest.copy()
    for shift in range(1, edge + 1):
        core[shift:] &= rest[:-shift]
        core[:-shift] &= rest[shift:]
    core_f = core.astype(float)
    rest_state = (np.interp(t, imu_t, core_f) > 0.99) & (
        np.interp(t, ft, lv.gate_speed) < cfg.zupt.gnss_speed_max_mps
    )
    return core_f, rest_state


def _mag_at_states(rec: Recording, t0_ns: int, t: FloatArray, cfg: SmootherConfig) -> FloatArray:
    """The magnetometer averaged over ``mag.average_s`` around each state (NaN: none)."""
    n = len(t)
    mag_t = np.full((n, 3), np.nan)
    if rec.mag is not None and len(rec.mag):
        mt = (rec.mag.stamp_ns - t0_ns) / 1e9
        lo = np.searchsorted(mt, t - cfg.mag.average_s / 2)
        hi = np.searchsorted(mt, t + cfg.mag.average_s / 2)
        c = np.vstack([np.zeros((1, 3)), np.cumsum(rec.mag.field_t, axis=0)])
        have = hi > lo
        mag_t[have] = (c[hi[have]] - c[lo[have]]) / (hi[have] - lo[have])[:, None]
    return mag_t


def _imu_params(g: float, cfg: SmootherConfig) -> Any:
    """GTSAM's preintegration parameters from the ``[imu]`` noise (gravity ``g`` down)."""
    params = gtsam.PreintegrationCombinedParams.MakeSharedU(g)
    nz = cfg.imu
    params.setGyroscopeCovariance(np.eye(3) * nz.gyro_noise_density_radps_rthz**2)
    params.setAccelerometerCovariance(np.eye(3) * nz.accel_noise_density_mps2_rthz**2)
    params.setIntegrationCovariance(np.eye(3) * nz.integration_sigma**2)
    params.setBiasOmegaCovariance(np.eye(3) * nz.gyro_bias_walk_radps_rts**2)
    params.setBiasAccCovariance(np.eye(3) * nz.accel_bias_walk_mps2_rts**2)
    return params


def _calib_prior(cfg: SmootherConfig, arm: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The calibration's prior mean, σ and information (CALIB's layout; an unknown the
    config holds fixed gets a σ that pins it)."""
    c_prior = np.zeros(N_CALIB)
    c_prior[ARM] = arm
    c_prior[LATENCY] = cfg.gnss.latency_prior_s
    c_prior[XC] = cfg.nhc.x_c_prior_m
    c_prior[SLIP] = cfg.nhc.rear_slip_prior_s
    c_prior[PITCH_CENTRE] = cfg.nhc.pitch_centre_prior_m
    c_sigma = np.ones(N_CALIB)
    c_sigma[ARM] = cfg.gnss.arm_prior_sigma_m if cfg.gnss.estimate_arm else 1e-4
    c_sigma[LATENCY] = cfg.gnss.latency_prior_sigma_s if cfg.gnss.estimate_latency else 1e-5
    c_sigma[XC] = cfg.nhc.x_c_prior_sigma_m
    c_sigma[MOUNT] = np.radians(cfg.nhc.mount_prior_sigma_deg)
    c_sigma[HARD] = cfg.mag.hard_iron_prior_sigma_t
    c_sigma[SOFT] = cfg.mag.soft_iron_prior_sigma
    c_sigma[SLIP] = cfg.nhc.rear_slip_prior_sigma_s
    c_sigma[PITCH_CENTRE] = (
        cfg.nhc.pitch_centre_prior_sigma_m if cfg.nhc.estimate_pitch_centre else 1e-5
    )
    c_sigma[ACCEL_SCALE] = cfg.imu.accel_scale_prior_sigma
    c_info, c_sigma = calib_prior_information(c_sigma, cfg.mag.soft_iron_scale_prior_sigma)
    return c_prior, c_sigma, c_info
