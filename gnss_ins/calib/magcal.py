"""Magnetometer hard / soft iron calibration: the fit, its checks, and ``calib.json``.

Model (body FLU, tesla, as the simulator's ``truth.json`` states it)::

    measured = soft_iron @ field_body + hard_iron
    corrected = soft_iron⁻¹ (measured − hard_iron)

The 2-D methods fit the horizontal components (x, y) of a level circles drive (see
:mod:`gnss_ins.calib.ellipse`) and leave z alone (``hard_iron[2] = 0``, identity third row
and column): heading needs only x and y. The soft iron is scaled so that the corrected
circle's radius is the World Magnetic Model's horizontal intensity at the drive (or, without
a position, so that det = 1). Magnetic heading, clockwise from magnetic north, is
``atan2(corrected_y, corrected_x)`` (x forward, y left).

Refusals (:class:`~gnss_ins.errors.CalibrationError`): the data turn through less than
``min_rotation_deg`` (gyro), or the calibrated field covers less than ``min_coverage`` of the
heading sectors, or the fit is degenerate.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from gnss_ins import __version__
from gnss_ins.calib.ellipse import (
    EllipseFit,
    fit_ellipse,
    fit_ellipsoid,
    fit_min_max,
    spread_ratio,
)
from gnss_ins.config.calib import CALIB_METHODS, CalibConfig
from gnss_ins.errors import CalibrationError, InputError
from gnss_ins.hac import sandwich_covariance
from gnss_ins.limits import MAX_FIELD_T

FloatArray = NDArray[np.float64]

FRAME = "body FLU (x forward, y left, z up), tesla"
MODEL = (
    "measured = soft_iron @ field_body + hard_iron; "
    "corrected = inv(soft_iron) @ (measured - hard_iron)"
)
SECTORS = 36
MIN_SAMPLES = 50
CALIB_FORMAT = "gnss-ins magnetometer calibration"
SOFT_IRON_GAIN_RANGE = (0.1, 10.0)
"""Plausible singular values of the soft-iron matrix (a gain of 10 either way)."""


def wrap_deg(angle_deg: FloatArray | float) -> FloatArray:
    """Angles wrapped to (−180, 180]."""
    a = np.asarray(angle_deg, dtype=np.float64)
    out: FloatArray = 180.0 - np.mod(180.0 - a, 360.0)
    return out


def ellipse_points(
    centre: Sequence[float], semi_axes: Sequence[float], rotation_deg: float, n: int = 361
) -> FloatArray:
    """(n, 2) points of an ellipse: centre, (major, minor) semi-axes, major-axis angle."""
    a = np.linspace(0.0, 2.0 * np.pi, n)
    c, s = np.cos(np.radians(rotation_deg)), np.sin(np.radians(rotation_deg))
    u = np.stack([semi_axes[0] * np.cos(a), semi_axes[1] * np.sin(a)], axis=1)
    out: FloatArray = np.asarray(centre[:2], dtype=np.float64) + u @ np.array([[c, -s], [s, c]]).T
    return out


def magnetic_heading_deg(field_t: FloatArray) -> FloatArray:
    """Heading of body x clockwise from magnetic north, [0, 360), from level x, y components."""
    f = np.asarray(field_t, dtype=np.float64)
    out: FloatArray = np.mod(np.degrees(np.arctan2(f[..., 1], f[..., 0])), 360.0)
    return out


@dataclass(frozen=True)
class MagCalibration:
    """A magnetometer calibration (see the module docstring for the model).

    Attributes:
        hard_iron_t: (3,) offset, tesla, body FLU.
        soft_iron: (3, 3) linear map, body FLU.
        method: "ellipse", "min-max" or "ellipsoid".
        residual_rms_t: RMS of |corrected| − radius over the samples used, tesla.
        radius_t: the corrected field's radius (horizontal intensity for the 2-D methods).
        details: everything else calib.json reports (axes, rotation, comparison, counts).
        sources: the files the calibration was computed from.
        used_in_fit: (N,) which of the samples given to :func:`calibrate_magnetometer` the
            fit used (not at rest, not an outlier); None for a calibration read from a file.
            Not in calib.json: the figures mark the samples left out with it.
    """

    hard_iron_t: FloatArray
    soft_iron: FloatArray
    method: str
    residual_rms_t: float
    radius_t: float
    details: dict[str, Any] = field(default_factory=dict)
    sources: tuple[str, ...] = ()
    used_in_fit: NDArray[np.bool_] | None = field(default=None, compare=False, repr=False)

    def correct(self, field_t: FloatArray) -> FloatArray:
        """Corrected field (N, 3) from measured samples (N, 3), body FLU, tesla."""
        m = np.asarray(field_t, dtype=np.float64) - self.hard_iron_t
        out: FloatArray = np.asarray(np.linalg.solve(self.soft_iron, m.T).T, dtype=np.float64)
        return out

    def ellipse_points(self, n: int = 361) -> FloatArray:
        """(n, 2) x, y points of the ellipse this calibration maps onto its circle, tesla."""
        a = np.linspace(0.0, 2.0 * np.pi, n)
        u = self.radius_t * np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
        out: FloatArray = (u @ self.soft_iron.T + self.hard_iron_t)[:, :2]
        return out

    def heading_deg(self, field_t: FloatArray) -> FloatArray:
        """Calibrated magnetic heading of body x, degrees clockwise from magnetic north."""
        return magnetic_heading_deg(self.correct(field_t))

    def to_dict(self) -> dict[str, Any]:
        """The content of ``calib.json``."""
        return {
            "format": CALIB_FORMAT,
            "version": __version__,
            "frame": FRAME,
            "model": MODEL,
            "method": self.method,
            "hard_iron_t": [float(v) for v in self.hard_iron_t],
            "soft_iron": [[float(v) for v in row] for row in self.soft_iron],
            "fit_residual_rms_t": self.residual_rms_t,
            "fit_residual_relative": self.residual_rms_t / self.radius_t,
            "radius_t": self.radius_t,
            **self.details,
            "sources": list(self.sources),
        }


def calibration_from_dict(data: Any, where: str) -> MagCalibration:
    """Validate and build a calibration from parsed ``calib.json`` content.

    Raises:
        CalibrationError: a key is missing or a value has the wrong shape, or the soft iron
            is singular; the message names ``where`` and the key.
    """
    if not isinstance(data, dict) or data.get("format") != CALIB_FORMAT:
        raise CalibrationError(
            f"{where}: not a gnss-ins calibration (expected a JSON object with "
            f'"format": "{CALIB_FORMAT}"); make one with gnss-ins calibrate'
        )
    for key in ("method", "hard_iron_t", "soft_iron", "fit_residual_rms_t", "radius_t"):
        if key not in data:
            raise CalibrationError(f"{where}: key {key!r} is missing; re-run gnss-ins calibrate")
    try:
        hard = np.asarray(data["hard_iron_t"], dtype=np.float64)
        soft = np.asarray(data["soft_iron"], dtype=np.float64)
        residual = float(data["fit_residual_rms_t"])
        radius = float(data["radius_t"])
    except (TypeError, ValueError) as err:
        raise CalibrationError(f"{where}: a value is not numeric ({err})") from None
    if hard.shape != (3,) or not np.all(np.isfinite(hard)):
        raise CalibrationError(
            f"{where}: hard_iron_t must be 3 finite numbers, got {hard.tolist()}"
        )
    if soft.shape != (3, 3) or not np.all(np.isfinite(soft)):
        raise CalibrationError(
            f"{where}: soft_iron must be a finite 3×3 matrix, got {soft.tolist()}"
        )
    if abs(np.linalg.det(soft)) < 1e-6:
        raise CalibrationError(f"{where}: soft_iron is singular (det {np.linalg.det(soft):.3g})")
    _check_plausible(where, hard, soft, residual, radius)
    if data["method"] not in CALIB_METHODS:
        raise CalibrationError(
            f"{where}: method {data['method']!r} is not one of {', '.join(CALIB_METHODS)}"
        )
    core = {"format", "version", "frame", "model", "method", "hard_iron_t", "soft_iron"}
    core |= {"fit_residual_rms_t", "fit_residual_relative", "radius_t", "sources"}
    return MagCalibration(
        hard,
        soft,
        str(data["method"]),
        residual,
        radius,
        {k: v for k, v in data.items() if k not in core},
        tuple(str(s) for s in data.get("sources", [])),
    )


def _check_plausible(
    where: str, hard: FloatArray, soft: FloatArray, residual: float, radius: float
) -> None:
    """Refuse values no magnetometer calibration can have, naming the key."""
    fix = "re-run gnss-ins calibrate"
    if not np.isfinite(radius) or not 0.0 < radius <= MAX_FIELD_T:
        raise CalibrationError(
            f"{where}: radius_t = {radius!r} must be a field strength in tesla, above 0 and at "
            f"most {MAX_FIELD_T:g} (Earth: 2e-5-7e-5); {fix}"
        )
    if not np.isfinite(residual) or not 0.0 <= residual < radius:
        raise CalibrationError(
            f"{where}: fit_residual_rms_t = {residual!r} must be a finite RMS, at least 0 and "
            f"below radius_t ({radius:.3g}); {fix}"
        )
    b = float(np.linalg.norm(hard))
    if b > MAX_FIELD_T:
        raise CalibrationError(
            f"{where}: hard_iron_t has magnitude {b:.3g} T, more than {MAX_FIELD_T:g} T (a "
            f"magnetometer saturates far below); the values must be in tesla; {fix}"
        )
    gains = np.linalg.svd(soft, compute_uv=False)
    lo, hi = SOFT_IRON_GAIN_RANGE
    if gains.min() < lo or gains.max() > hi:
        raise CalibrationError(
            f"{where}: soft_iron has gains {gains.min():.3g} to {gains.max():.3g} (singular "
            f"values), outside the plausible {lo:g} to {hi:g}; {fix}"
        )


def load_calibration(path: Path) -> MagCalibration:
    """Read ``calib.json`` (as written by ``gnss-ins calibrate``)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as err:
        raise InputError(
            f"{path}: cannot read the calibration ({err.strerror}); check the path"
        ) from None
    except UnicodeDecodeError as err:
        raise CalibrationError(
            f"{path}: not a calibration file (byte {err.start} is not UTF-8 text); give the "
            "calib.json written by gnss-ins calibrate"
        ) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise CalibrationError(
            f"{path}: not valid JSON ({err}); re-run gnss-ins calibrate"
        ) from None
    return calibration_from_dict(data, str(path))


def _robust_fit(xy: FloatArray, k_mad: float) -> tuple[EllipseFit, NDArray[np.bool_]]:
    """Direct ellipse fit, leaving out radial outliers beyond ``k_mad`` robust sigmas."""
    keep = np.ones(len(xy), dtype=bool)
    fit = fit_ellipse(xy)
    for _ in range(5):
        if k_mad <= 0:
            break
        r = fit.radial_residual(xy)
        med = float(np.median(r[keep]))
        sigma = 1.4826 * float(np.median(np.abs(r[keep] - med)))
        new = np.abs(r - med) <= k_mad * max(sigma, 1e-12)
        if np.array_equal(new, keep):
            break
        keep = new
        if keep.sum() < MIN_SAMPLES:
            raise CalibrationError(
                f"only {int(keep.sum())} magnetometer samples agree with one ellipse; the "
                "data are too disturbed to calibrate (raise calib.outlier_mad to keep more)"
            )
        fit = fit_ellipse(xy[keep])
    return fit, keep


def _coverage(headings_deg: FloatArray) -> float:
    """Fraction of the 36 ten-degree heading sectors that hold at least one sample."""
    bins = np.floor(np.mod(headings_deg, 360.0) / (360.0 / SECTORS)).astype(np.int64)
    return len(np.unique(bins)) / SECTORS


def _planar(fit: EllipseFit, radius_t: float) -> tuple[FloatArray, FloatArray]:
    """3-D hard iron and soft iron of a horizontal fit (z untouched)."""
    hard = np.array([fit.centre[0], fit.centre[1], 0.0])
    soft = np.eye(3)
    soft[:2, :2] = fit.shape / radius_t
    return hard, soft


def _heading_stats(diff_deg: FloatArray) -> dict[str, float]:
    d = wrap_deg(diff_deg)
    return {"rms_deg": float(np.sqrt(np.mean(d**2))), "max_deg": float(np.max(np.abs(d)))}


def calibrate_magnetometer(
    field_t: FloatArray,
    cfg: CalibConfig,
    *,
    use: NDArray[np.bool_] | None = None,
    rotation_deg: float | None = None,
    horizontal_t: float | None = None,
    total_t: float | None = None,
    sources: Sequence[str] = (),
) -> MagCalibration:
    """Fit hard and soft iron to magnetometer samples of a circles drive.

    Args:
        field_t: (N, 3) measured field, body FLU, tesla.
        cfg: the ``[calib]`` section.
        use: (N,) samples to fit (e.g. those not at rest); all when None.
        rotation_deg: how far the data turn (gyro yaw max − min, degrees); None skips the
            check (no IMU).
        horizontal_t, total_t: the World Magnetic Model's horizontal and total intensity at
            the drive, tesla (None without a position: the soft iron then keeps det = 1).
        sources: input files, recorded in calib.json.

    Raises:
        CalibrationError: not enough rotation or coverage, too few samples, or a degenerate fit.
    """
    m_all = np.asarray(field_t, dtype=np.float64)
    sel = np.ones(len(m_all), dtype=bool) if use is None else np.asarray(use, dtype=bool)
    m = m_all[sel]
    _refuse_too_little(rotation_deg, len(m), cfg)
    fit, keep = _robust_fit(m[:, :2], cfg.outlier_mad)
    kept = m[keep]
    simple = fit_min_max(kept[:, :2])
    use_wmm = cfg.soft_iron_scale == "wmm" and horizontal_t is not None
    details: dict[str, Any] = {}
    ellipsoid = _try_ellipsoid(kept, cfg, total_t)
    details["ellipsoid"] = ellipsoid[0]
    if cfg.method == "ellipsoid":
        if ellipsoid[1] is None:
            raise CalibrationError(
                f"the ellipsoid fit is not possible: {ellipsoid[0]['reason']}; use "
                'calib.method = "ellipse"'
            )
        hard, soft, radius = ellipsoid[1]
        chosen = None
    else:
        chosen = fit if cfg.method == "ellipse" else simple
        radius = horizontal_t if use_wmm and horizontal_t is not None else chosen.mean_radius
        hard, soft = _planar(chosen, radius)
    cal = MagCalibration(hard, soft, cfg.method, 0.0, float(radius))
    corrected = cal.correct(kept)
    horiz = corrected if cfg.method == "ellipsoid" else corrected[:, :2]
    residual = np.linalg.norm(horiz, axis=1) - radius
    heading_cal = magnetic_heading_deg(corrected)
    coverage = _coverage(heading_cal)
    if coverage < cfg.min_coverage:
        raise CalibrationError(
            f"the calibrated magnetometer points into only {round(coverage * SECTORS)} of "
            f"{SECTORS} heading sectors ({coverage:.0%}; calib.min_coverage is "
            f"{cfg.min_coverage:.0%}): the data hold less than a full turn; drive full circles"
        )
    heading_raw = magnetic_heading_deg(kept)
    comparison = _compare_methods(
        {"ellipse": fit, "min-max": simple}, kept, float(radius), heading_cal
    )
    refit = fit_ellipse(horiz[:, :2]) if cfg.method != "ellipsoid" else None

    def refit_2d(xy: FloatArray) -> tuple[FloatArray, FloatArray]:
        f = fit_ellipse(xy) if cfg.method == "ellipse" else fit_min_max(xy)
        h, sm = _planar(f, float(radius) if use_wmm else f.mean_radius)
        return h[:2], sm[:2, :2]

    details.update(
        {
            "fit": {
                "semi_axes_t": list(chosen.semi_axes)
                if chosen
                else list(ellipsoid[0]["semi_axes_t"]),
                "axis_ratio": chosen.axis_ratio if chosen else None,
                "rotation_deg": chosen.rotation_deg if chosen else None,
                "corrected_axis_ratio": refit.axis_ratio if refit else None,
            },
            "scale": "wmm horizontal intensity" if use_wmm else "unit area (det = 1)",
            "heading_error_removed": _heading_stats(heading_raw - heading_cal),
            "sigma": calibration_sigma(kept[:, :2], hard[:2], soft[:2, :2], float(radius), refit_2d)
            if cfg.method != "ellipsoid"
            else {"method": "not computed for the ellipsoid fit"},
            "rotation_turned_deg": rotation_deg,
            "heading_coverage": coverage,
            "samples": {
                "total": len(m_all),
                "left_out_at_rest": int((~sel).sum()),
                "left_out_outliers": int((~keep).sum()),
                "used": int(keep.sum()),
            },
            "comparison": comparison,
            "config": {k: getattr(cfg, k) for k in cfg.__dataclass_fields__},
        }
    )
    return MagCalibration(
        hard,
        soft,
        cfg.method,
        float(np.sqrt(np.mean(residual**2))),
        float(radius),
        details,
        tuple(sources),
        used_in_fit=_used_in_fit(sel, keep),
    )


def _refuse_too_little(rotation_deg: float | None, n_samples: int, cfg: CalibConfig) -> None:
    """A calibration needs the data to turn through ``calib.min_rotation_deg`` (None: no IMU
    to tell) and :data:`MIN_SAMPLES` samples while moving."""
    if rotation_deg is not None and rotation_deg < cfg.min_rotation_deg:
        shown = math.floor(rotation_deg * 10.0) / 10.0  # never rounded up to the limit
        raise CalibrationError(
            f"the calibration data turn through only {shown:.1f}° (the gyro's yaw rate "
            f"integrated over the IMU time stamps, max − min) but at least "
            f"{cfg.min_rotation_deg:g}° is needed (calib.min_rotation_deg): drive at least one "
            "full circle"
        )
    if n_samples < MIN_SAMPLES:
        raise CalibrationError(
            f"only {n_samples} magnetometer samples while moving (need {MIN_SAMPLES}); record "
            "the circles drive for longer, or set calib.moving_only = false"
        )


def _compare_methods(
    others: dict[str, EllipseFit], kept: FloatArray, radius: float, heading_cal: FloatArray
) -> dict[str, Any]:
    """Each planar method's fit of the same samples, its residual and how far its heading
    is from the chosen calibration's."""
    comparison: dict[str, Any] = {}
    for name, other in others.items():
        h, s = _planar(other, radius)
        c = MagCalibration(h, s, name, 0.0, radius).correct(kept)
        comparison[name] = {
            "hard_iron_t": [float(other.centre[0]), float(other.centre[1])],
            "semi_axes_t": list(other.semi_axes),
            "axis_ratio": other.axis_ratio,
            "rotation_deg": other.rotation_deg,
            "residual_rms_t": float(
                np.sqrt(np.mean((np.linalg.norm(c[:, :2], axis=1) - radius) ** 2))
            ),
            "heading_difference_to_chosen": _heading_stats(magnetic_heading_deg(c) - heading_cal),
        }
    return comparison


SIGMA_PARAMS = ("hard_iron_x", "hard_iron_y", "soft_iron_xx", "soft_iron_xy", "soft_iron_yy")


def _radial_residual(theta: FloatArray, xy: FloatArray, radius_t: float) -> FloatArray:
    """|S⁻¹ (m − c)| − R for θ = (c_x, c_y, s_xx, s_xy, s_yy), S symmetric (2-D)."""
    S = np.array([[theta[2], theta[3]], [theta[3], theta[4]]])
    c = np.linalg.solve(S, (xy - theta[:2]).T).T
    out: FloatArray = np.linalg.norm(c, axis=1) - radius_t
    return out


def _removed_rms_deg(theta: FloatArray, xy: FloatArray) -> float:
    """RMS of the heading error a 2-D calibration θ removes from the samples ``xy``."""
    S = np.array([[theta[2], theta[3]], [theta[3], theta[4]]])
    c = np.linalg.solve(S, (xy - theta[:2]).T).T
    d = wrap_deg(magnetic_heading_deg(xy) - magnetic_heading_deg(c))
    return float(np.sqrt(np.mean(d**2)))


MIN_PART_TURNS = 1.0  # each part of a batch-means σ holds at least this many turns


def _turns(theta: FloatArray, xy: FloatArray, smooth: int = 21) -> FloatArray:
    """(N,) turns the car has made up to each sample: the calibrated heading unwrapped,
    smoothed over ``smooth`` samples (the noise's jitter would add up), its |change| summed."""
    S = np.array([[theta[2], theta[3]], [theta[3], theta[4]]])
    c = np.linalg.solve(S, (xy - theta[:2]).T).T
    h = np.unwrap(np.arctan2(c[:, 1], c[:, 0]))
    k = min(smooth, len(h))
    hs = np.convolve(np.pad(h, (k // 2, k - 1 - k // 2), mode="edge"), np.ones(k) / k, "valid")
    out: FloatArray = np.abs(np.diff(hs, prepend=hs[0])).cumsum() / (2 * np.pi)
    return out


def calibration_sigma(
    xy_t: FloatArray,
    hard_xy_t: FloatArray,
    soft_2x2: FloatArray,
    radius_t: float,
    refit: Callable[[FloatArray], tuple[FloatArray, FloatArray]],
) -> dict[str, Any]:
    """σ of a 2-D calibration from time-ordered samples: the larger of two estimates.

    * Batch means: the drive cut into K consecutive parts of at least
      :data:`MIN_PART_TURNS` turns each (K ≥ 3), each calibrated alone (``refit``: samples →
      2-D hard iron, soft iron, the same method and scale); σ = the parts' standard
      deviation / √K, times Student's t over the normal 68 % quantile for K − 1 degrees
      of freedom (×1.32 for 3 parts, → 1 for many) so that ±σ holds 68 % of the errors.
      A car's slow field disturbances (lights, fans, passing traffic: tens of seconds)
      shift each part's centre by their average over it, which no per-sample noise model
      sees. Consecutive parts share some of a disturbance, so on short drives the hard
      iron's σ is still too small (simulated 150 s circles: error/σ RMS 1.5-1.8).
    * The covariance of the radial least-squares fit r_i = |S⁻¹(m_i − c)| − R in θ = (c_x,
      c_y, s_xx, s_xy, s_yy), Newey-West over one turn (:mod:`gnss_ins.hac`): the floor
      for a short drive.

    The heading error removed gets its σ from the same parts (batch means) or through the
    gradient of the fit (delta method), whichever is larger.
    """
    off = 0.5 * (soft_2x2[0, 1] + soft_2x2[1, 0])
    theta = np.array([hard_xy_t[0], hard_xy_t[1], soft_2x2[0, 0], off, soft_2x2[1, 1]])
    steps = np.array([1e-3, 1e-3, 1e-4, 1e-4, 1e-4]) * np.array([radius_t] * 2 + [1.0] * 3)
    r = _radial_residual(theta, xy_t, radius_t)
    J = np.empty((len(xy_t), 5))
    grad = np.empty(5)
    for k in range(5):
        d = np.zeros(5)
        d[k] = steps[k]
        J[:, k] = (
            _radial_residual(theta + d, xy_t, radius_t)
            - _radial_residual(theta - d, xy_t, radius_t)
        ) / (2 * steps[k])
        grad[k] = (_removed_rms_deg(theta + d, xy_t) - _removed_rms_deg(theta - d, xy_t)) / (
            2 * steps[k]
        )
    turns = _turns(theta, xy_t)
    rev = int(np.clip(round(len(xy_t) / max(turns[-1], 1e-9)), 1, max(1, len(xy_t) // 4)))
    cov = sandwich_covariance(J, r, rev)
    sd_fit = np.sqrt(np.maximum(np.diag(cov), 0.0))
    removed_fit = float(np.sqrt(max(float(grad @ cov @ grad), 0.0)))
    k_parts = int(turns[-1] // MIN_PART_TURNS)
    sd_parts = np.full(5, np.nan)
    removed_parts = float("nan")
    if k_parts >= 3:
        edges = np.searchsorted(turns, np.linspace(0.0, turns[-1], k_parts + 1)[1:-1])
        thetas, removed = [], []
        for part in np.split(xy_t, edges):
            h, sm = refit(part)
            t = np.array([h[0], h[1], sm[0, 0], 0.5 * (sm[0, 1] + sm[1, 0]), sm[1, 1]])
            thetas.append(t)
            removed.append(_removed_rms_deg(t, part))
        # With K − 1 degrees of freedom ±σ holds 68 % when scaled by Student's t.
        # Student's t quantile: scipy.special's (what scipy.stats.t.ppf calls; scipy.stats
        # itself costs ~0.8 s CPU to import, in every process that calibrates)
        from scipy.special import stdtrit

        t68 = float(stdtrit(k_parts - 1, 0.8413) / 0.9998)  # → 1 for many parts
        sd_parts = t68 * np.std(np.array(thetas), axis=0, ddof=1) / np.sqrt(k_parts)
        removed_parts = t68 * float(np.std(removed, ddof=1) / np.sqrt(k_parts))
    sd = np.fmax(sd_fit, sd_parts)
    return {
        "hard_iron_t": [float(sd[0]), float(sd[1]), None],
        "soft_iron": [[float(sd[2]), float(sd[3])], [float(sd[3]), float(sd[4])]],
        "heading_error_removed_rms_deg": float(np.fmax(removed_fit, removed_parts)),
        "parts": k_parts if k_parts >= 3 else 0,
        "from_parts": [bool(v) for v in sd_parts > sd_fit],
        "fit_covariance": {"params": list(SIGMA_PARAMS), "matrix": cov.tolist()},
        "method": f"the larger of the spread of {k_parts} parts' calibrations / √{k_parts} "
        "(batch means, each part ≥ 1 turn, Student-t scaled for 68 %) and the radial "
        "least-squares fit's covariance (Newey-West over one turn); hard iron z is not "
        "fitted (2-D)"
        if k_parts >= 3
        else "the radial least-squares fit's covariance (Newey-West over one turn; too few "
        "turns for batch means: σ may be too small); hard iron z is not fitted (2-D)",
    }


def _used_in_fit(sel: NDArray[np.bool_], keep: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """The samples the fit used, over all given: those selected (``sel``) and kept."""
    out = np.zeros(len(sel), dtype=bool)
    out[np.flatnonzero(sel)[keep]] = True
    return out


def _try_ellipsoid(
    m: FloatArray, cfg: CalibConfig, total_t: float | None
) -> tuple[dict[str, Any], tuple[FloatArray, FloatArray, float] | None]:
    """The 3-D fit when the samples span three axes: (report, (hard, soft, radius) or None)."""
    spread = spread_ratio(m)
    if spread < cfg.ellipsoid_min_spread:
        return {
            "excited": False,
            "spread_ratio": spread,
            "reason": f"the samples span too little of the third axis (spread ratio "
            f"{spread:.2f} < calib.ellipsoid_min_spread {cfg.ellipsoid_min_spread:.2f}): a "
            "level drive does not excite z",
        }, None
    try:
        fit = fit_ellipsoid(m)
    except CalibrationError as err:
        return {"excited": True, "spread_ratio": spread, "reason": str(err)}, None
    radius = total_t if total_t is not None else float(np.prod(fit.semi_axes) ** (1 / 3))
    soft = fit.shape / radius
    res = (fit.radial_residual(m)) * radius
    return {
        "excited": True,
        "spread_ratio": spread,
        "hard_iron_t": fit.centre.tolist(),
        "soft_iron": soft.tolist(),
        "semi_axes_t": list(fit.semi_axes),
        "residual_rms_t": float(np.sqrt(np.mean(res**2))),
    }, (fit.centre, soft, float(radius))
