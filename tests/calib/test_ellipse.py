"""The conic and quadric fits against synthetic samples with known centre and shape."""

from __future__ import annotations

import numpy as np
import pytest

from gnss_ins.calib.ellipse import (
    fit_ellipse,
    fit_ellipsoid,
    fit_min_max,
    spread_ratio,
)
from gnss_ins.errors import CalibrationError

H_T = 20e-6  # horizontal field, tesla
HARD_T = np.array([4e-6, -6e-6])
SOFT = np.array([[1.08, 0.05], [0.05, 0.93]])  # symmetric: recoverable exactly
NOISELESS_TOL = 1e-9  # relative; the fit is exact up to rounding on noiseless samples


def _ring(n: int = 720, turns: float = 2.0, noise_t: float = 0.0, seed: int = 0) -> np.ndarray:
    a = np.linspace(0.0, turns * 2.0 * np.pi, n, endpoint=False)
    u = H_T * np.stack([np.cos(a), np.sin(a)], axis=1)
    rng = np.random.default_rng(seed)
    out: np.ndarray = u @ SOFT.T + HARD_T + rng.normal(0.0, noise_t, (n, 2))
    return out


def test_noiseless_ellipse_recovers_centre_and_shape_exactly() -> None:
    fit = fit_ellipse(_ring())
    assert fit.centre == pytest.approx(HARD_T, rel=NOISELESS_TOL, abs=1e-15)
    assert fit.shape / H_T == pytest.approx(SOFT, rel=NOISELESS_TOL)
    w = np.linalg.eigvalsh(SOFT)
    assert fit.axis_ratio == pytest.approx(w[0] / w[1], rel=1e-9)
    assert np.max(np.abs(fit.radial_residual(_ring()))) < 1e-9


def test_rotation_is_that_of_the_major_axis() -> None:
    # SOFT's major eigenvector: angle atan2(v_y, v_x) of the larger eigenvalue's vector.
    _, v = np.linalg.eigh(SOFT)
    expected = np.degrees(np.arctan2(v[1, 1], v[0, 1]))
    expected = (expected + 90.0) % 180.0 - 90.0
    assert fit_ellipse(_ring()).rotation_deg == pytest.approx(expected, abs=1e-6)


def test_noisy_partial_arc_stays_close() -> None:
    """Half a turn with 0.1 µT noise (the VN-100's level): centre within 2 % of the field."""
    fit = fit_ellipse(_ring(n=400, turns=0.75, noise_t=1e-7))
    assert np.linalg.norm(fit.centre - HARD_T) < 0.02 * H_T


def test_min_max_is_biased_by_a_rotated_soft_iron() -> None:
    """The lab's method sees only axis-aligned ellipses: its centre is right on a full
    turn, its scale is not (the rotation leaks into both axes)."""
    mm = fit_min_max(_ring())
    assert mm.centre == pytest.approx(HARD_T, abs=0.01 * H_T)
    assert mm.rotation_deg in (0.0, 90.0)
    direct = fit_ellipse(_ring())
    assert abs(mm.axis_ratio - direct.axis_ratio) > 0.01


def test_ellipse_points_lie_on_the_fit() -> None:
    fit = fit_ellipse(_ring())
    assert np.max(np.abs(fit.radial_residual(fit.points(50)))) < 1e-9


@pytest.mark.parametrize(
    ("samples", "match"),
    [
        (np.zeros((3, 2)), "at least 6"),
        (np.ones((50, 2)) * 1e-5, "do not move"),
        (np.stack([np.linspace(0, 1e-5, 50)] * 2, axis=1), "degenerate|ellipse"),
    ],
    ids=["too-few", "constant", "collinear"],
)
def test_degenerate_samples_are_refused(samples: np.ndarray, match: str) -> None:
    with pytest.raises(CalibrationError, match=match):
        fit_ellipse(samples)


def _sphere(n: int = 4000, seed: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1)[:, None]
    soft = np.array([[1.08, 0.05, 0.02], [0.05, 0.93, -0.03], [0.02, -0.03, 1.01]])
    hard = np.array([4e-6, -6e-6, 2e-6])
    return (50e-6 * u) @ soft.T + hard, soft, hard


def test_ellipsoid_recovers_a_tumbled_sensor() -> None:
    m, soft, hard = _sphere()
    fit = fit_ellipsoid(m)
    assert fit.centre == pytest.approx(hard, abs=1e-12)
    assert fit.shape / 50e-6 == pytest.approx(soft, rel=1e-8)
    assert spread_ratio(m) > 0.7


def test_level_circles_do_not_excite_the_ellipsoid() -> None:
    xy = _ring()
    flat = np.column_stack([xy, np.full(len(xy), -45e-6)])
    assert spread_ratio(flat) < 1e-6


def test_ellipsoid_refuses_too_few_samples() -> None:
    with pytest.raises(CalibrationError, match="at least 10"):
        fit_ellipsoid(np.zeros((5, 3)))
