"""Non-holonomic sub-samples: their placement and IMU increments against GTSAM's own."""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from gnss_ins.factors.dense import corrected, increments, so3_exp, so3_right_jacobian, sub_samples
from gnss_ins.factors.problem import _preintegrate

NO_SCALE = np.zeros(3)


def _imu(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.02, 0.03, 1000))  # ~40 Hz with jitter
    gyro = np.column_stack([0.3 * np.sin(t), 0.2 * np.cos(0.7 * t), 0.5 * np.sin(0.3 * t)])
    accel = np.column_stack([np.sin(t), 0.5 * np.cos(t), 9.8 + 0.1 * np.sin(2 * t)])
    return t, gyro + rng.normal(0, 0.01, gyro.shape), accel + rng.normal(0, 0.05, accel.shape)


@pytest.mark.parametrize("rate_hz", [2.0, 5.0, 10.0])
def test_increments_match_gtsam_preintegration(rate_hz: float) -> None:
    imu_t, gyro, accel = _imu(int(rate_hz))
    t = np.arange(1.0, 20.0, 1.0)
    ss = sub_samples(imu_t, gyro, accel, t, rate_hz, np.ones(len(t) - 1, dtype=bool))
    assert len(ss) == (len(t) - 1) * (int(rate_hz) - 1)
    assert np.all((ss.dt_s > 0) & (ss.dt_s < 1.0))
    ba = np.tile([0.02, -0.01, 0.03], (len(t), 1))
    bg = np.tile([1e-3, -2e-3, 4e-4], (len(t), 1))
    inc = increments(ss, ba, bg, NO_SCALE)
    dR, dV = inc.dR, inc.dV
    params = gtsam.PreintegrationCombinedParams.MakeSharedU(9.8)

    def pim(a: float, b: float, i: int) -> gtsam.PreintegratedCombinedMeasurements:
        bias = gtsam.imuBias.ConstantBias(ba[i], bg[i])
        (out,), _, _ = _preintegrate(imu_t, gyro, accel, np.array([a, b]), params, bias)
        return out

    for k in range(len(ss)):
        i = int(ss.state[k])
        # GTSAM over the same segments: state -> first sub-sample -> ... -> this one.
        taus = t[i] + ss.dt_s[(ss.state == i) & (ss.dt_s <= ss.dt_s[k] + 1e-12)]
        R_ref, V_ref = np.eye(3), np.zeros(3)
        for a, b in zip(np.concatenate([[t[i]], taus[:-1]]), taus, strict=True):
            seg = pim(a, b, i)
            V_ref = V_ref + R_ref @ seg.deltaVij()
            R_ref = R_ref @ seg.deltaRij().matrix()
        assert np.allclose(dR[k], R_ref, atol=1e-5)  # GTSAM integrates θ in the tangent
        assert np.allclose(dV[k], V_ref, atol=5e-5)
        # And close to one preintegration over the whole span (a first-order scheme: the
        # split at the sub-samples changes it at second order).
        whole = pim(t[i], t[i] + ss.dt_s[k], i)
        assert np.allclose(dR[k], whole.deltaRij().matrix(), atol=2e-5)
        assert np.allclose(dV[k], whole.deltaVij(), atol=5e-3)


def test_sub_samples_only_in_selected_intervals_and_before_the_next_state() -> None:
    imu_t, gyro, accel = _imu(0)
    t = np.array([0.5, 1.5, 2.0, 3.5, 4.5])
    pick = np.array([True, True, False, True])
    ss = sub_samples(imu_t, gyro, accel, t, 4.0, pick)
    assert set(ss.state.tolist()) == {0, 1, 3}
    tau = t[ss.state] + ss.dt_s
    assert np.all(tau < t[ss.state + 1])
    # Interval 1 (0.5 s long) holds 0.25 s only: 0.5 s would sit on the next state.
    assert np.allclose(ss.dt_s[ss.state == 1], [0.25])


def test_so3_exp_is_a_rotation_and_matches_gtsam() -> None:
    w = np.random.default_rng(1).normal(0, 1, (20, 3))
    w[0] = 0.0
    w[1] = [1e-9, 0, 0]
    Rs = so3_exp(w)
    for wi, Ri in zip(w, Rs, strict=True):
        assert np.allclose(Ri, gtsam.Rot3.Expmap(wi).matrix(), atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1])
def test_increment_bias_jacobians_against_numerical_derivatives(seed: int) -> None:
    """∂ΔR/∂b_g (right perturbation), ∂ΔV/∂b_a, ∂ΔV/∂b_g and ∂ΔV/∂s of every sub-sample."""
    imu_t, gyro, accel = _imu(seed)
    t = np.arange(1.0, 8.0, 1.0)
    ss = sub_samples(imu_t, gyro, accel, t, 5.0, np.ones(len(t) - 1, dtype=bool))
    rng = np.random.default_rng(seed)
    ba = rng.normal(0, 0.05, (len(t), 3))
    bg = rng.normal(0, 3e-3, (len(t), 3))
    s = rng.normal(0, 0.02, 3)
    inc = increments(ss, ba, bg, s)
    h = 1e-6
    for k in range(3):
        d = np.zeros((len(t), 3))
        d[:, k] = h
        up, dn = increments(ss, ba, bg + d, s), increments(ss, ba, bg - d, s)
        rot = np.stack(
            [
                gtsam.Rot3.Logmap(gtsam.Rot3(a.T @ b)) / (2 * h)
                for a, b in zip(dn.dR, up.dR, strict=True)
            ]
        )
        assert np.allclose(inc.dR_dbg[:, :, k], rot, atol=1e-6)
        assert np.allclose(inc.dV_dbg[:, :, k], (up.dV - dn.dV) / (2 * h), atol=1e-6)
        up, dn = increments(ss, ba + d, bg, s), increments(ss, ba - d, bg, s)
        assert np.allclose(inc.dV_dba[:, :, k], (up.dV - dn.dV) / (2 * h), atol=1e-6)
        up, dn = increments(ss, ba, bg, s + d[0]), increments(ss, ba, bg, s - d[0])
        assert np.allclose(inc.dV_ds[:, :, k], (up.dV - dn.dV) / (2 * h), atol=1e-6)
    assert np.abs(inc.dV_ds[:, 2, 2]).max() > 1.0  # ≈ 9.8 m/s² × τ on the z axis


def test_corrected_increments_follow_the_scale_exactly() -> None:
    """ΔV is linear in b_a and s (ΔR does not depend on them): the first-order correction
    to another scale is the re-integration there."""
    imu_t, gyro, accel = _imu(3)
    t = np.arange(1.0, 8.0, 1.0)
    ss = sub_samples(imu_t, gyro, accel, t, 5.0, np.ones(len(t) - 1, dtype=bool))
    b = np.zeros((len(t), 6))
    b[:, 0:3] = [0.05, -0.02, 0.1]
    s0, s1 = np.zeros(3), np.array([0.01, -0.005, -0.02])
    ref = increments(ss, b[:, 0:3], b[:, 3:6], s0)
    moved = corrected(ref, b[ss.state], b[ss.state], s0, s1)
    exact = increments(ss, b[:, 0:3], b[:, 3:6], s1)
    assert np.allclose(moved.dV, exact.dV, atol=1e-12)
    assert np.allclose(moved.dR, exact.dR, atol=1e-12)


def test_so3_right_jacobian_against_numerical_derivatives() -> None:
    w = np.random.default_rng(4).normal(0, 0.8, (6, 3))
    w[0] = [1e-6, 0.0, 0.0]
    J = so3_right_jacobian(w)
    h = 1e-7
    for k in range(3):
        d = np.zeros(3)
        d[k] = h
        for i, wi in enumerate(w):
            num = gtsam.Rot3.Logmap(gtsam.Rot3(so3_exp(wi[None])[0].T @ so3_exp((wi + d)[None])[0]))
            assert np.allclose(J[i][:, k], num / h, atol=1e-6)
