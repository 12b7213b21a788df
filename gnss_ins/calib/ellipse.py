"""Conic and quadric fits of magnetometer samples: the maths behind hard and soft iron.

A magnetometer in a car measures ``m = A f + b`` (body frame): ``f`` the Earth's field in
the body frame, ``b`` the hard iron (a constant offset, tesla) and ``A`` the soft iron (a
linear map). Driving level circles turns ``f`` through every heading at constant horizontal
strength ``H``, so the horizontal samples lie on the ellipse ``{b + A u : |u| = H}``. The
ellipse only fixes ``A Aᵀ``: a rotation to the right of ``A`` looks like a heading offset,
so the soft iron recovered here is the symmetric factor ``S`` of ``A = S Q`` (the polar
decomposition), exact when the true soft iron is symmetric.

* :func:`fit_ellipse` — the direct least-squares ellipse fit of Fitzgibbon, Pilu and Fisher
  ("Direct least square fitting of ellipses", IEEE PAMI 21(5), 1999) in the numerically
  stable form of Halíř and Flusser ("Numerically stable direct least squares fitting of
  ellipses", WSCG 1998): minimise the algebraic distance ``‖D a‖²`` of the conic
  ``a = (A, B, C, D, E, F)`` subject to ``4AC − B² = 1``, which always gives an ellipse.
  The data are centred and scaled before the fit, and the conic is turned into its centre,
  semi-axes and rotation.
* :func:`fit_min_max` — the course lab's simple method for comparison: offset
  ``(max + min)/2`` per axis, and the ratio of the half-ranges as the scale.
* :func:`fit_ellipsoid` — the 3-D version, the algebraic quadric fit
  ``xᵀMx + 2pᵀx + q = 0`` (smallest right singular vector), checked to be an ellipsoid;
  meaningful only when the samples span all three axes (the vehicle pitched and rolled).

Every shape is returned as a symmetric matrix ``L`` with the ellipse (ellipsoid) being
``{centre + L u : |u| = 1}``; the correction that maps it onto a circle of radius ``r`` is
``r L⁻¹``. Pure numpy; units are whatever the samples are in (tesla here).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gnss_ins.errors import CalibrationError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class EllipseFit:
    """An ellipse ``{centre + shape @ u : |u| = 1}`` in the plane of two sensor axes.

    Attributes:
        centre: (2,) the hard iron of the two axes, in the samples' unit.
        shape: (2, 2) symmetric positive-definite matrix ``L`` (its eigenvalues are the
            semi-axes).
        semi_axes: (major, minor) semi-axes, in the samples' unit.
        rotation_deg: angle of the major axis from the first axis towards the second,
            in (−90, 90].
        method: "direct" (conic fit) or "min-max" (the lab's method).
    """

    centre: FloatArray
    shape: FloatArray
    semi_axes: tuple[float, float]
    rotation_deg: float
    method: str

    @property
    def axis_ratio(self) -> float:
        """Minor over major semi-axis (1 for a circle)."""
        return self.semi_axes[1] / self.semi_axes[0]

    @property
    def mean_radius(self) -> float:
        """Geometric mean of the semi-axes: the radius of the circle of equal area."""
        return float(np.sqrt(self.semi_axes[0] * self.semi_axes[1]))

    def points(self, n: int = 361) -> FloatArray:
        """(n, 2) points on the ellipse, for plotting."""
        a = np.linspace(0.0, 2.0 * np.pi, n)
        u = np.stack([np.cos(a), np.sin(a)], axis=1)
        out: FloatArray = self.centre + u @ self.shape.T
        return out

    def radial_residual(self, xy: FloatArray) -> FloatArray:
        """|L⁻¹(p − centre)| − 1 for each sample: 0 on the ellipse, relative to the radius."""
        u = np.linalg.solve(self.shape, (np.asarray(xy) - self.centre).T).T
        out: FloatArray = np.linalg.norm(u, axis=1) - 1.0
        return out


def _shape_from_quadratic(Q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``L = Q^{-1/2}`` for a symmetric positive-definite Q (``pᵀQp = 1`` ⇔ ``p = L u``).

    Returns L, its eigenvalues (the semi-axes) in descending order and their eigenvectors.
    """
    w, V = np.linalg.eigh(Q)
    axes = 1.0 / np.sqrt(w)
    order = np.argsort(axes)[::-1]
    axes, V = axes[order], V[:, order]
    L: FloatArray = (V * axes) @ V.T
    return L, axes, V


def _centred(pts: FloatArray, shape: str) -> tuple[FloatArray, float, FloatArray]:
    """(mean, RMS radius, points centred and scaled to unit RMS radius) for a fit.

    Raises:
        CalibrationError: the samples do not move (nothing to fit a ``shape`` to).
    """
    mean = pts.mean(axis=0)
    scale = float(np.sqrt(np.mean(np.sum((pts - mean) ** 2, axis=1))))
    if not np.isfinite(scale) or scale <= 1e-9 * float(np.max(np.abs(pts))):
        raise CalibrationError(f"the magnetometer samples do not move: no {shape} to fit")
    unit: FloatArray = (pts - mean) / scale
    return mean, scale, unit


def fit_ellipse(xy: FloatArray) -> EllipseFit:
    """Direct least-squares ellipse fit (see the module docstring).

    Args:
        xy: (N, 2) samples of two sensor axes (any unit), N ≥ 6.

    Raises:
        CalibrationError: too few samples, or the samples do not determine an ellipse
            (collinear, or all at one point).
    """
    pts = np.asarray(xy, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 6:
        raise CalibrationError(
            f"an ellipse fit needs at least 6 two-axis samples, got shape {pts.shape}"
        )
    mean, scale, unit = _centred(pts, "ellipse")
    x, y = unit.T
    D1 = np.stack([x * x, x * y, y * y], axis=1)
    D2 = np.stack([x, y, np.ones_like(x)], axis=1)
    S1, S2, S3 = D1.T @ D1, D1.T @ D2, D2.T @ D2
    try:
        T = -np.linalg.solve(S3, S2.T)
    except np.linalg.LinAlgError:
        raise CalibrationError("the magnetometer samples are degenerate (collinear)") from None
    M = S1 + S2 @ T
    # Premultiply by the inverse of the constraint matrix [[0, 0, 2], [0, -1, 0], [2, 0, 0]].
    M = np.stack([M[2] / 2.0, -M[1], M[0] / 2.0])
    w, V = np.linalg.eig(M)
    V = np.real(V)
    cond = 4.0 * V[0] * V[2] - V[1] ** 2
    good = np.flatnonzero(cond > 0)
    if good.size == 0:
        raise CalibrationError("the magnetometer samples do not lie on an ellipse")
    a1 = V[:, good[np.argmin(np.abs(np.real(w[good])))]]
    A, B, C = a1
    Dc, Ec, Fc = T @ a1
    # Centre, then the quadratic form at the centre: (p − c)ᵀ Q (p − c) = 1.
    Qc = np.array([[A, B / 2.0], [B / 2.0, C]])
    centre_n = np.linalg.solve(2.0 * Qc, -np.array([Dc, Ec]))
    f0 = Fc + 0.5 * (Dc * centre_n[0] + Ec * centre_n[1])
    if f0 == 0.0:
        raise CalibrationError("the magnetometer samples give a degenerate conic")
    Q = Qc / -f0
    if np.any(np.linalg.eigvalsh(Q) <= 0):
        raise CalibrationError("the magnetometer samples do not lie on an ellipse")
    L_n, _, _ = _shape_from_quadratic(Q)
    return _ellipse(mean + scale * centre_n, scale * L_n, "direct")


def _ellipse(centre: FloatArray, L: FloatArray, method: str) -> EllipseFit:
    L = 0.5 * (L + L.T)
    w, V = np.linalg.eigh(L)
    order = np.argsort(w)[::-1]
    w, V = w[order], V[:, order]
    major = V[:, 0]
    angle = float(np.degrees(np.arctan2(major[1], major[0])))
    if angle <= -90.0:
        angle += 180.0
    elif angle > 90.0:
        angle -= 180.0
    return EllipseFit(
        np.asarray(centre, dtype=np.float64), L, (float(w[0]), float(w[1])), angle, method
    )


def fit_min_max(xy: FloatArray) -> EllipseFit:
    """The lab's method: centre (max + min)/2 per axis, semi-axes the half-ranges.

    The ellipse is taken as aligned with the sensor axes (rotation 0 or 90°): this method
    cannot see a rotated soft iron.
    """
    pts = np.asarray(xy, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
        raise CalibrationError(f"the min-max method needs two-axis samples, got {pts.shape}")
    hi, lo = pts.max(axis=0), pts.min(axis=0)
    half = (hi - lo) / 2.0
    if np.any(half <= 0):
        raise CalibrationError("the magnetometer samples do not move: no ellipse to fit")
    return _ellipse((hi + lo) / 2.0, np.diag(half), "min-max")


@dataclass(frozen=True)
class EllipsoidFit:
    """An ellipsoid ``{centre + shape @ u : |u| = 1}`` of three sensor axes."""

    centre: FloatArray  # (3,)
    shape: FloatArray  # (3, 3) symmetric positive definite
    semi_axes: tuple[float, float, float]  # descending

    def radial_residual(self, xyz: FloatArray) -> FloatArray:
        """|L⁻¹(p − centre)| − 1 for each sample."""
        u = np.linalg.solve(self.shape, (np.asarray(xyz) - self.centre).T).T
        out: FloatArray = np.linalg.norm(u, axis=1) - 1.0
        return out


def spread_ratio(xyz: FloatArray) -> float:
    """Smallest over largest standard deviation of the samples along their principal axes.

    Near 0 for a level circles drive (the field turns in one plane only); an ellipsoid fit
    needs a clearly three-dimensional cloud.
    """
    pts = np.asarray(xyz, dtype=np.float64)
    w = np.linalg.eigvalsh(np.cov((pts - pts.mean(axis=0)).T))
    return float(np.sqrt(max(w[0], 0.0) / w[-1])) if w[-1] > 0 else 0.0


def fit_ellipsoid(xyz: FloatArray) -> EllipsoidFit:
    """Algebraic least-squares ellipsoid fit (see the module docstring).

    Raises:
        CalibrationError: fewer than 10 samples, or the best quadric is not an ellipsoid.
    """
    pts = np.asarray(xyz, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 10:
        raise CalibrationError(
            f"an ellipsoid fit needs at least 10 three-axis samples, got {pts.shape}"
        )
    mean, scale, unit = _centred(pts, "ellipsoid")
    x, y, z = unit.T
    D = np.stack(
        [
            x * x,
            y * y,
            z * z,
            2 * x * y,
            2 * x * z,
            2 * y * z,
            2 * x,
            2 * y,
            2 * z,
            np.ones_like(x),
        ],
        axis=1,
    )
    _, _, Vt = np.linalg.svd(D, full_matrices=False)
    v = Vt[-1]
    M = np.array([[v[0], v[3], v[4]], [v[3], v[1], v[5]], [v[4], v[5], v[2]]])
    p = v[6:9]
    if np.linalg.det(M) == 0.0:
        raise CalibrationError("the magnetometer samples do not determine an ellipsoid")
    centre_n = -np.linalg.solve(M, p)
    k = float(centre_n @ M @ centre_n - v[9])  # (x − c)ᵀ M (x − c) = k
    Q = M / k
    if np.any(np.linalg.eigvalsh(Q) <= 0):
        raise CalibrationError(
            "the magnetometer samples do not lie on an ellipsoid (the best quadric is not "
            "one); drive with more pitch and roll, or use the 2-D ellipse fit"
        )
    L_n, axes, _ = _shape_from_quadratic(Q)
    axes = axes * scale
    return EllipsoidFit(
        mean + scale * centre_n,
        scale * L_n,
        (float(axes[0]), float(axes[1]), float(axes[2])),
    )
