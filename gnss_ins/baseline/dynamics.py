"""Car dynamics from the IMU: mounting yaw, ω·Ẋ against ÿ_obs, and x_c.

A point a distance ``x_c`` ahead of the car's centre of rotation (the rear axle) on the
car's axis, with the car turning at ω about the vertical and the axle moving forwards at
Ẋ (no side slip), feels in the car frame::

    ẍ_obs = Ẍ − ω² x_c          ÿ_obs = ω Ẋ + ω̇ x_c

(e.g. the course lab's dead-reckoning handout; the simulator's test of a steady circle).
So ÿ_obs against ω·Ẋ tests the heading rate and the speed together, and the least-squares
fit of the residual ``ÿ_obs − ω Ẋ`` on ``[ω̇, 1]`` gives ``x_c`` (the constant absorbs a
left-over lateral accelerometer bias). Filtered signals are strongly correlated in time,
so the standard error of ``x_c`` is the heteroscedasticity-and-autocorrelation-consistent
one of Newey and West (Econometrica 55(3), 1987: Bartlett weights up to a lag of
``se_lag_s``), not the textbook formula that assumes independent samples.

The IMU need not point along the car (drive1's is about 7° off): the car's forward axis in
the IMU frame, ``mount_yaw`` δ counter-clockwise from IMU x, is fitted with x_c. In a frame
turned by δ too little the forward acceleration leaks into the lateral one,
``ÿ ≈ ωẊ + ω̇x_c + δ·ẍ + c``, so the same least squares over [ω̇, ẍ, 1] gives the
correction; a few passes (each turning the frame by the last correction) converge. The
estimate uses only the IMU and the speed, not the magnetometer or the heading.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gnss_ins.hac import newey_west_meat

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class MountYaw:
    """The car's forward axis in the IMU frame."""

    yaw_deg: float  # counter-clockwise about z up from IMU x; 0 when not estimated
    estimated: bool
    se_deg: float  # Newey-West standard error of the last correction (nan: not estimated)
    note: str


def to_car_frame(xy: FloatArray, mount_yaw_deg: float) -> FloatArray:
    """(N, 2) IMU-frame x, y components in the car frame (forward, left)."""
    c, s = np.cos(np.radians(mount_yaw_deg)), np.sin(np.radians(mount_yaw_deg))
    v = np.asarray(xy, dtype=np.float64)
    return np.stack([c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1]], axis=1)


@dataclass(frozen=True)
class Agreement:
    """How well ω·Ẋ explains the observed lateral acceleration."""

    correlation: float
    rms_difference_mps2: float
    slope: float  # least-squares ÿ_obs ≈ slope · ωẊ (1 when they agree)
    samples: int

    def to_dict(self) -> dict[str, float | int]:
        return {
            "correlation": self.correlation,
            "rms_difference_mps2": self.rms_difference_mps2,
            "slope": self.slope,
            "samples": self.samples,
        }


def agreement(omega_xdot: FloatArray, y_obs: FloatArray, use: BoolArray) -> Agreement:
    """Correlation, RMS difference and slope of ÿ_obs against ω·Ẋ on the samples ``use``."""
    p, q = omega_xdot[use], y_obs[use]
    if len(p) < 3 or np.std(p) == 0 or np.std(q) == 0:
        return Agreement(float("nan"), float("nan"), float("nan"), len(p))
    return Agreement(
        float(np.corrcoef(p, q)[0, 1]),
        float(np.sqrt(np.mean((q - p) ** 2))),
        float(p @ q / (p @ p)),
        len(p),
    )


@dataclass(frozen=True)
class XcFit:
    """x_c (and optionally a mounting-yaw correction δ) from
    ÿ_obs − ω·Ẋ = ω̇·x_c + δ·ẍ_obs + c."""

    x_c_m: float
    se_m: float  # Newey-West standard error
    se_naive_m: float  # the independent-samples formula, for comparison
    intercept_mps2: float
    samples: int
    mount_rad: float = 0.0  # δ: the car's axis is this much further counter-clockwise
    mount_se_rad: float = float("nan")


def fit_x_c(
    residual_mps2: FloatArray,
    omega_dot_radps2: FloatArray,
    use: BoolArray,
    lag_samples: int,
    forward_mps2: FloatArray | None = None,
) -> XcFit:
    """Least squares of the residual on [ω̇, (ẍ_obs), 1] over ``use``, with HAC errors.

    With ``forward_mps2`` (the forward acceleration in the current car frame) the fit also
    finds a small mounting-yaw error δ: in a frame turned δ too little (clockwise of the
    car's axis) the lateral axis sees ``ÿ ≈ ÿ_car + δ·ẍ_car``.
    """
    r = np.asarray(residual_mps2, dtype=np.float64)[use]
    cols = [np.asarray(omega_dot_radps2, dtype=np.float64)[use]]
    if forward_mps2 is not None:
        cols.append(np.asarray(forward_mps2, dtype=np.float64)[use])
    n = len(r)
    if n < 10 or any(np.std(c) == 0 for c in cols):
        return XcFit(float("nan"), float("nan"), float("nan"), float("nan"), n)
    X = np.stack([*cols, np.ones(n)], axis=1)
    beta, *_ = np.linalg.lstsq(X, r, rcond=None)
    e = r - X @ beta
    XtX_inv = np.linalg.inv(X.T @ X)
    naive = float(np.sqrt(XtX_inv[0, 0] * (e @ e) / (n - X.shape[1])))
    cov = XtX_inv @ newey_west_meat(X * e[:, None], lag_samples) @ XtX_inv
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    mount = (float(beta[1]), float(se[1])) if forward_mps2 is not None else (0.0, float("nan"))
    return XcFit(float(beta[0]), float(se[0]), naive, float(beta[-1]), n, *mount)
