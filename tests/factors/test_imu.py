"""The IMU factor in numpy against GTSAM's own CombinedImuFactor (residual and Jacobians at
a perturbed point of a simulated drive), its SE₂(3) and SO(3) pieces against numerical
derivatives and scipy, and the pose retraction against GTSAM's Pose3."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gnss_ins.config.smoother import SmootherConfig
from gnss_ins.conventions import so3_log
from gnss_ins.factors.dense import so3_exp
from gnss_ins.factors.imu import imu_residual, se23_right_jacobian_inverse
from gnss_ins.factors.problem import Problem, build_problem
from gnss_ins.factors.residuals import preintegration_bias
from gnss_ins.io.load import load_recording
from gnss_ins.smoother.solve import initial_point, pose_retract
from tests.drives import Drives

X, V = gtsam.symbol_shorthand.X, gtsam.symbol_shorthand.V
B, C = gtsam.symbol_shorthand.B, gtsam.symbol_shorthand.C


@pytest.fixture(scope="module")
def problem(drives: Drives) -> Problem:
    return build_problem(load_recording([drives.bag("city", 60.0)]), SmootherConfig())


def test_the_imu_factor_is_gtsams(problem: Problem) -> None:
    """At a point off the start (attitudes by 3°, positions by 0.5 m, velocities by
    0.3 m/s, biases and the accelerometer's scale moved), every interval's whitened residual
    and its Jacobians on all six keys equal what GTSAM's CombinedImuFactor gives on the same
    preintegration (measured 2e-15 and 1.4e-13 relative)."""
    rng = np.random.default_rng(3)
    pt = initial_point(problem)
    n = len(pt.p)
    R = pt.R @ so3_exp(rng.normal(0, 0.05, (n, 3)))
    p = pt.p + rng.normal(0, 0.5, (n, 3))
    v = pt.v + rng.normal(0, 0.3, (n, 3))
    bias = pt.bias + rng.normal(0, 1, (n, 6)) * np.r_[[0.05] * 3, [0.002] * 3]
    scale = np.array([0.004, -0.003, 0.01])
    start = preintegration_bias(bias[:-1], scale, problem.accel_mean_mps2)
    end = preintegration_bias(bias[1:], scale, problem.accel_mean_mps2)
    rows = imu_residual(R, p, v, start, end, problem.imu_deltas, jacobians=True)
    assert rows.J is not None

    graph = gtsam.NonlinearFactorGraph()
    vals = gtsam.Values()
    for i in range(n):
        vals.insert(X(i), gtsam.Pose3(gtsam.Rot3(R[i]), p[i]))
        vals.insert(V(i), v[i])
    for i in range(n - 1):
        graph.add(
            gtsam.CombinedImuFactor(X(i), V(i), X(i + 1), V(i + 1), B(i), C(i), problem.pims[i])
        )
        vals.insert(B(i), constant_bias=gtsam.imuBias.ConstantBias(start[i, :3], start[i, 3:]))
        vals.insert(C(i), constant_bias=gtsam.imuBias.ConstantBias(end[i, :3], end[i, 3:]))
    lin = graph.linearize(vals)
    J = np.stack([lin.at(k).jacobian()[0] for k in range(n - 1)])
    b = np.stack([lin.at(k).jacobian()[1] for k in range(n - 1)])
    assert np.abs(b).max() > 100.0  # far from a solution: every term of the model counts
    np.testing.assert_allclose(rows.r, -b, rtol=0, atol=1e-13 * np.abs(b).max())
    for name, cols in (("pose i", slice(0, 6)), ("velocity i", slice(6, 9)),
                       ("pose j", slice(9, 15)), ("velocity j", slice(15, 18)),
                       ("bias i", slice(18, 24)), ("bias j", slice(24, 30))):  # fmt: skip
        ref = J[:, :, cols]
        np.testing.assert_allclose(
            rows.J[:, :, cols], ref, rtol=0, atol=1e-11 * np.abs(ref).max(), err_msg=name
        )
    assert 0.5 * np.sum(rows.r**2) == pytest.approx(graph.error(vals), rel=1e-12)


@pytest.mark.parametrize("size", [0.05, 0.5, 1.5])
def test_se23_right_jacobian_inverse(size: float) -> None:
    """Log(Exp(ξ) Exp(η)) ≈ ξ + J_r(ξ)⁻¹ η, by central differences of GTSAM's NavState
    exponential and logarithm (measured 2e-11 at |φ| 0.09, under the series; 2e-10 at 0.9)."""
    rng = np.random.default_rng(int(size * 100))
    xi = rng.normal(0, size, 9)
    X0 = gtsam.NavState.Expmap(xi)
    h = 1e-6
    num = np.zeros((9, 9))
    for k in range(9):
        e = np.zeros(9)
        e[k] = h
        up = gtsam.NavState.Logmap(X0.compose(gtsam.NavState.Expmap(e)))
        dn = gtsam.NavState.Logmap(X0.compose(gtsam.NavState.Expmap(-e)))
        num[:, k] = (up - dn) / (2 * h)
    np.testing.assert_allclose(se23_right_jacobian_inverse(xi[None])[0], num, atol=2e-9)


def test_so3_log() -> None:
    """scipy's rotation vectors back from their matrices near 0, in general, near π; NaN
    stays NaN (a non-finite IMU sample is named by the solve, not raised here)."""
    rng = np.random.default_rng(0)
    axes = rng.normal(size=(3000, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    angles = np.r_[
        np.full(1000, 1e-7), rng.uniform(1e-4, 2.5, 1000), rng.uniform(2.9, np.pi - 1e-7, 1000)
    ]
    w = axes * angles[:, None]
    np.testing.assert_allclose(so3_log(Rotation.from_rotvec(w).as_matrix()), w, rtol=0, atol=3e-15)
    assert np.isnan(so3_log(np.full((1, 3, 3), np.nan))).all()


def test_pose_retract_is_gtsams() -> None:
    rng = np.random.default_rng(1)
    n = 50
    R = Rotation.from_rotvec(rng.normal(0, 1, (n, 3))).as_matrix()
    p = rng.normal(0, 100, (n, 3))
    d = np.c_[rng.normal(0, 0.3, (n, 3)), rng.normal(0, 2, (n, 3))]
    R2, p2 = pose_retract(R, p, d)
    for i in range(n):
        ref = gtsam.Pose3(gtsam.Rot3(R[i]), p[i]).retract(d[i])
        np.testing.assert_allclose(R2[i], ref.rotation().matrix(), atol=1e-15)
        np.testing.assert_allclose(p2[i], ref.translation(), atol=1e-12)


def test_the_pieces_each_interval_integrates() -> None:
    """Irregular IMU times with a gap, states before the first sample, on a sample and past
    the last: the pieces cover every interval exactly, in time order, each inside its sample
    pair (the first pair held before the first sample, the last after the last)."""
    from gnss_ins.factors.problem import _pieces

    rng = np.random.default_rng(2)
    imu_t = np.cumsum(rng.uniform(0.01, 0.04, 400))
    imu_t[200:] += 0.8  # a gap
    t = np.r_[
        imu_t[0] - 0.05, np.sort(rng.uniform(imu_t[0], imu_t[-1], 30)), imu_t[100], imu_t[-1] + 0.1
    ]
    t = np.unique(t)
    interval, pair, dt = _pieces(imu_t, t)
    np.testing.assert_allclose(
        np.bincount(interval, dt, minlength=len(t) - 1), np.diff(t), rtol=1e-12
    )
    start = (
        t[interval] + np.r_[0.0, np.cumsum(dt)[:-1]] - np.r_[0.0, np.cumsum(np.diff(t))][interval]
    )
    end = start + dt
    assert np.all(np.diff(interval) >= 0) and np.all(dt > 0)
    inner = (pair > 0) & (pair < len(imu_t) - 2)
    assert np.all(imu_t[pair[inner]] <= start[inner] + 1e-12)
    assert np.all(end[inner] <= imu_t[pair[inner] + 1] + 1e-12)
    assert pair[0] == 0 and start[0] < imu_t[0]  # held before the first sample
    assert pair[-1] == len(imu_t) - 2 and end[-1] > imu_t[-1]  # and after the last
