"""Every custom factor's Jacobians against numerical derivatives, GTSAM's perturbations."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from gnss_ins.conventions import enu_R_flu_from_vn_ypr
from gnss_ins.graph.factors import (
    N_CALIB,
    gnss_residual,
    mag_heading_residual,
    mount_matrix,
    nhc_between_residual,
    nhc_residual,
    wrap_rad,
)
from tests.sim.strapdown import so3_exp

YAWS = [0.0, 37.0, 179.9, -179.9, 90.0]  # VN yaw, degrees: includes the ±180° seam


def _states(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    R = np.stack(
        [enu_R_flu_from_vn_ypr(y, rng.uniform(-5, 5), rng.uniform(-5, 5)) for y in YAWS[:n]]
    )
    p = rng.normal(0, 50, (n, 3))
    v = rng.normal(0, 5, (n, 3))
    w = rng.normal(0, 0.3, (n, 3))
    return R, p, v, w


def _calib(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    c = np.zeros(N_CALIB)
    c[0:3] = rng.normal(0, 0.8, 3)
    c[3] = 0.3
    c[4] = 0.35
    c[5:7] = np.radians([6.0, -2.0])
    c[7:9] = rng.normal(0, 3e-6, 2)
    c[9:12] = rng.normal(0, 0.05, 3)
    return c


def _num_pose(
    f: Callable[[np.ndarray, np.ndarray], np.ndarray], R: np.ndarray, p: np.ndarray
) -> np.ndarray:
    """d f / d [δθ, δt] with R ← R Exp(δθ), p ← p + R δt, per state."""
    n = len(R)
    m = f(R, p).reshape(n, -1).shape[1]
    J = np.zeros((n, m, 6))
    h = 1e-6
    for k in range(6):
        d = np.zeros(6)
        d[k] = h
        Rp = np.stack([Ri @ so3_exp(d[:3]) for Ri in R])
        Rm = np.stack([Ri @ so3_exp(-d[:3]) for Ri in R])
        pp = p + np.einsum("nij,j->ni", R, d[3:])
        pm = p - np.einsum("nij,j->ni", R, d[3:])
        diff = f(Rp, pp) - f(Rm, pm)
        if m == 1 and diff.ndim == 1:
            diff = diff[:, None]
        J[:, :, k] = wrap_rad(diff.reshape(n, m)) / (2 * h)
    return J


def _num_vec(f: Callable[[np.ndarray], np.ndarray], x: np.ndarray, n: int) -> np.ndarray:
    cols = []
    h = 1e-7 * max(1.0, float(np.abs(x).max()))
    for k in range(x.shape[-1]):
        d = np.zeros_like(x)
        d[..., k] = h
        cols.append(wrap_rad((f(x + d) - f(x - d)).reshape(n, -1)) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gnss_jacobians(seed: int) -> None:
    R, p, v, w = _states(5, seed)
    c = _calib(seed)
    z = p + np.random.default_rng(seed).normal(0, 2, p.shape)
    a = np.random.default_rng(seed + 9).normal(0, 3, p.shape)  # a constant input
    _, Jp, Jv, Jc = gnss_residual(R, p, v, w, z, c, a)
    num = _num_pose(lambda RR, pp: gnss_residual(RR, pp, v, w, z, c, a)[0], R, p)
    assert np.allclose(Jp, num, atol=1e-6)
    num_v = _num_vec(lambda vv: gnss_residual(R, p, vv, w, z, c, a)[0], v, 5)
    assert np.allclose(Jv, num_v, atol=1e-6)
    h = 1e-6
    for k in range(N_CALIB):
        cp, cm = c.copy(), c.copy()
        cp[k] += h
        cm[k] -= h
        num = (gnss_residual(R, p, v, w, z, cp, a)[0] - gnss_residual(R, p, v, w, z, cm, a)[0]) / (
            2 * h
        )
        assert np.allclose(Jc[:, :, k], num, atol=1e-6), k


def test_gnss_residual_value() -> None:
    """Antenna 1 m above a level IMU, no latency: the residual is p + (0,0,1) − z."""
    R = np.eye(3)[None]
    c = np.zeros(N_CALIB)
    c[0:3] = [0.0, 0.0, 1.0]
    r, *_ = gnss_residual(
        R, np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), c
    )
    assert r.tolist() == [[0.0, 0.0, 1.0]]
    # With latency δ the fix shows where the antenna was δ earlier: p − δ v.
    c[3] = 0.5
    r, *_ = gnss_residual(
        R, np.zeros((1, 3)), np.array([[10.0, 0, 0]]), np.zeros((1, 3)), np.zeros((1, 3)), c
    )
    assert r[0] == pytest.approx([-5.0, 0.0, 1.0])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_nhc_jacobians(seed: int) -> None:
    R, _, v, w = _states(5, seed)
    c = _calib(seed)
    _, Jp, Jv, Jc = nhc_residual(R, v, w, c)
    num = _num_pose(lambda RR, pp: nhc_residual(RR, v, w, c)[0], R, np.zeros((5, 3)))
    assert np.allclose(Jp, num, atol=1e-6)
    assert np.allclose(Jv, _num_vec(lambda vv: nhc_residual(R, vv, w, c)[0], v, 5), atol=1e-6)
    h = 1e-6
    for k in range(N_CALIB):
        cp, cm = c.copy(), c.copy()
        cp[k] += h
        cm[k] -= h
        d = (nhc_residual(R, v, w, cp)[0] - nhc_residual(R, v, w, cm)[0]) / (2 * h)
        assert np.allclose(Jc[:, :, k], d, atol=1e-6), k


def test_nhc_is_zero_for_a_car_that_does_not_skid() -> None:
    """IMU x_c ahead of the rear axle, mounted 5° yawed: the truth gives zero residual."""
    yaw_m = np.radians(5.0)
    M = mount_matrix(yaw_m, 0.0)  # IMU -> vehicle
    s, w_z, x_c = 6.0, 0.3, 0.4
    # vehicle-frame velocity of the IMU point: centre velocity (s,0,0) + ω × (x_c,0,0)
    u_veh = np.array([s, w_z * x_c, 0.0])
    u_imu = M.T @ u_veh
    w_imu = M.T @ np.array([0.0, 0.0, w_z])
    R = enu_R_flu_from_vn_ypr(33.0, 1.0, -2.0)[None]
    c = np.zeros(N_CALIB)
    c[4], c[5] = x_c, yaw_m
    r, *_ = nhc_residual(R, (R[0] @ u_imu)[None], w_imu[None], c)
    assert np.abs(r).max() < 1e-12


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_mag_heading_jacobians(seed: int) -> None:
    R, _, _, _ = _states(5, seed)
    c = _calib(seed)
    rng = np.random.default_rng(seed)
    A_inv = np.linalg.inv(np.eye(3) + rng.normal(0, 0.05, (3, 3)))
    b = rng.normal(0, 5e-6, 3)
    m = rng.normal(0, 3e-5, (5, 3))
    decl = np.radians(-14.1)
    _, Jp, Jc = mag_heading_residual(R, m, A_inv, b, decl, c)
    num = _num_pose(
        lambda RR, pp: mag_heading_residual(RR, m, A_inv, b, decl, c)[0], R, np.zeros((5, 3))
    )
    assert np.allclose(Jp, num, atol=1e-5)
    for k, h in ((7, 1e-11), (8, 1e-11), (9, 1e-6), (10, 1e-6), (11, 1e-6)):
        cp, cm = c.copy(), c.copy()
        cp[k] += h
        cm[k] -= h
        d = wrap_rad(
            mag_heading_residual(R, m, A_inv, b, decl, cp)[0]
            - mag_heading_residual(R, m, A_inv, b, decl, cm)[0]
        ) / (2 * h)
        assert np.allclose(Jc[:, 0, k], d, rtol=1e-4, atol=1e-4), k


@pytest.mark.parametrize("heading_deg", [0.0, 90.0, 179.99, 180.01, 271.0])
def test_mag_heading_residual_is_zero_at_the_truth(heading_deg: float) -> None:
    """A level body at true heading h sees the field at magnetic azimuth h − D."""
    decl = -14.1
    field_enu = np.array([np.sin(np.radians(decl)), np.cos(np.radians(decl)), -2.3]) * 2e-5
    R = enu_R_flu_from_vn_ypr(heading_deg, 0.0, 0.0)[None]
    m = R[0].T @ field_enu
    r, *_ = mag_heading_residual(
        R, m[None], np.eye(3), np.zeros(3), np.radians(decl), np.zeros(N_CALIB)
    )
    assert abs(r[0]) < 1e-9


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_nhc_between_jacobians(seed: int) -> None:
    """W.r.t. state i, through the IMU increments (ΔR, ΔV held fixed: they are data)."""
    R, _, v, w = _states(5, seed)
    c = _calib(seed)
    rng = np.random.default_rng(seed + 20)
    dR = np.stack([so3_exp(rng.normal(0, 0.3, 3)) for _ in range(5)])
    dV = rng.normal(0, 2, (5, 3))
    dt = rng.uniform(0.1, 0.9, 5)
    g = np.array([0.0, 0.0, -9.8])

    def f(RR: np.ndarray, vv: np.ndarray, cc: np.ndarray) -> np.ndarray:
        return nhc_between_residual(RR, vv, dR, dV, dt, g, w, cc)[0]

    _, Jp, Jv, Jc = nhc_between_residual(R, v, dR, dV, dt, g, w, c)
    assert np.allclose(Jp, _num_pose(lambda RR, pp: f(RR, v, c), R, np.zeros((5, 3))), atol=1e-6)
    assert np.allclose(Jv, _num_vec(lambda vv: f(R, vv, c), v, 5), atol=1e-6)
    h = 1e-6
    for k in range(N_CALIB):
        cp, cm = c.copy(), c.copy()
        cp[k] += h
        cm[k] -= h
        assert np.allclose(Jc[:, :, k], (f(R, v, cp) - f(R, v, cm)) / (2 * h), atol=1e-6), k


def test_nhc_between_equals_the_factor_at_the_propagated_state() -> None:
    R, _, v, w = _states(3, 4)
    c = _calib(4)
    dR = np.stack([so3_exp(np.array([0.0, 0.0, 0.2]))] * 3)
    dV = np.array([[1.0, 0.0, 9.8 * 0.5]] * 3)
    dt = np.full(3, 0.5)
    g = np.array([0.0, 0.0, -9.8])
    r, *_ = nhc_between_residual(R, v, dR, dV, dt, g, w, c)
    v_tau = v + 0.5 * g + np.einsum("nij,nj->ni", R, dV[0:3])
    r_ref, *_ = nhc_residual(R @ dR, v_tau, w, c)
    assert np.allclose(r, r_ref)
