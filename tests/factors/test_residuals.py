"""Every custom factor's Jacobians against numerical derivatives, GTSAM's perturbations."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import pytest

from gnss_ins.config.sim import ScenarioConfig, SimConfig, VehicleConfig
from gnss_ins.conventions import enu_R_flu_from_vn_ypr, mount_matrix
from gnss_ins.factors.dense import increments, sub_samples
from gnss_ins.factors.residuals import (
    ACCEL_SCALE,
    ARM,
    HARD,
    LATENCY,
    MOUNT,
    MOUNT_YAW,
    N_CALIB,
    PITCH_CENTRE,
    SLIP,
    SOFT,
    XC,
    Increments,
    antenna_enu,
    gnss_residual,
    imu_rate_and_acceleration,
    mag_heading_residual,
    nhc_between_residual,
    nhc_residual,
    wrap_rad,
)
from gnss_ins.sim.kinematics import Kinematics, point_kinematics
from gnss_ins.sim.scenario import build_scenario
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
    c[ARM] = rng.normal(0, 0.8, 3)
    c[LATENCY] = 0.3
    c[XC] = 0.35
    c[MOUNT] = np.radians([6.0, -2.0])
    c[HARD] = rng.normal(0, 3e-6, 2)
    c[SOFT] = rng.normal(0, 0.05, 3)
    c[SLIP] = 0.2  # s: ten times a car's, so that every slip term counts at the tolerances
    c[ACCEL_SCALE] = rng.normal(0, 0.02, 3)
    c[PITCH_CENTRE] = 1.1  # m: the vertical row's lever x_c − d differs from x_c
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


def _num_bias(f: Callable[[np.ndarray], np.ndarray], bias: np.ndarray, n: int) -> np.ndarray:
    cols = []
    h = 1e-6
    for k in range(6):
        d = np.zeros_like(bias)
        d[:, k] = h
        cols.append(wrap_rad((f(bias + d) - f(bias - d)).reshape(n, -1)) / (2 * h))
    return np.stack(cols, axis=-1)


def _bias(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed + 50)
    return np.column_stack([rng.normal(0, 0.1, (n, 3)), rng.normal(0, 5e-3, (n, 3))])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gnss_jacobians(seed: int) -> None:
    """Pose, velocity (−δ·I), bias (½δ²a and ω), calibration: all against numerics."""
    R, p, v, w = _states(5, seed)
    c = _calib(seed)
    c[LATENCY] = 0.64  # drive1's latency: the velocity block is 64 % of the position block
    z = p + np.random.default_rng(seed).normal(0, 2, p.shape)
    f = np.random.default_rng(seed + 9).normal(0, 3, p.shape) + np.array([0.0, 0.0, 9.8])
    b = _bias(5, seed)
    g = 9.8

    def res(RR, pp, vv, bb, cc):  # type: ignore[no-untyped-def]
        return gnss_residual(RR, pp, vv, bb, w, f, g, z, cc)[0]

    _, Jp, Jv, Jb, Jc = gnss_residual(R, p, v, b, w, f, g, z, c)
    assert np.allclose(Jp, _num_pose(lambda RR, pp: res(RR, pp, v, b, c), R, p), atol=1e-6)
    assert np.allclose(Jv, _num_vec(lambda vv: res(R, p, vv, b, c), v, 5), atol=1e-6)
    assert np.allclose(Jv, -0.64 * np.eye(3))
    assert np.allclose(Jb, _num_bias(lambda bb: res(R, p, v, bb, c), b, 5), atol=1e-6)
    assert np.abs(Jb).max() > 0.05  # ½δ² R on the accelerometer bias
    h = 1e-6
    for k in range(N_CALIB):
        cp, cm = c.copy(), c.copy()
        cp[k] += h
        cm[k] -= h
        num = (res(R, p, v, b, cp) - res(R, p, v, b, cm)) / (2 * h)
        assert np.allclose(Jc[:, :, k], num, atol=1e-6), k


def test_gnss_residual_is_the_antenna_prediction() -> None:
    """The factor's residual is the one antenna prediction minus the fix, plus the GNSS error."""
    R, p, v, w = _states(5, 3)
    c = _calib(3)
    f = np.random.default_rng(2).normal(0, 3, p.shape)
    b = _bias(5, 3)
    e = np.random.default_rng(4).normal(0, 1, p.shape)
    z = p + 1.0
    omega, a = imu_rate_and_acceleration(R, w, f, b, 9.8, c[ACCEL_SCALE])
    ant = antenna_enu(R, p, v, omega, a, c[ARM], float(c[LATENCY]))
    r = gnss_residual(R, p, v, b, w, f, 9.8, z, c, e)[0]
    assert np.allclose(r, ant + e - z, atol=1e-12)
    f_true = (1.0 + c[ACCEL_SCALE]) * f - b[:, 0:3]
    assert np.allclose(a, np.einsum("nij,nj->ni", R, f_true) - [0.0, 0.0, 9.8])


def test_gnss_residual_value() -> None:
    """Antenna 1 m above a level IMU, no latency: the residual is p + (0,0,1) − z."""
    R = np.eye(3)[None]
    c = np.zeros(N_CALIB)
    c[ARM] = [0.0, 0.0, 1.0]
    z3, b6, still = np.zeros((1, 3)), np.zeros((1, 6)), np.array([[0.0, 0.0, 9.8]])
    r, *_ = gnss_residual(R, z3, z3, b6, z3, still, 9.8, z3, c)
    assert r.tolist() == [[0.0, 0.0, 1.0]]
    # With latency δ the fix shows where the antenna was δ earlier: p − δ v.
    c[LATENCY] = 0.5
    r, *_ = gnss_residual(R, z3, np.array([[10.0, 0, 0]]), b6, z3, still, 9.8, z3, c)
    assert r[0] == pytest.approx([-5.0, 0.0, 1.0])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_nhc_jacobians(seed: int) -> None:
    R, _, v, w = _states(5, seed)
    c = _calib(seed)
    b = _bias(5, seed)
    _, Jp, Jv, Jb, Jc = nhc_residual(R, v, b, w, c)
    num = _num_pose(lambda RR, pp: nhc_residual(RR, v, b, w, c)[0], R, np.zeros((5, 3)))
    assert np.allclose(Jp, num, atol=1e-6)
    assert np.allclose(Jv, _num_vec(lambda vv: nhc_residual(R, vv, b, w, c)[0], v, 5), atol=1e-6)
    assert np.allclose(Jb, _num_bias(lambda bb: nhc_residual(R, v, bb, w, c)[0], b, 5), atol=1e-6)
    assert np.abs(Jb).max() > 0.1  # ω = ω_m − b_g, through x_c
    h = 1e-6
    for k in range(N_CALIB):
        cp, cm = c.copy(), c.copy()
        cp[k] += h
        cm[k] -= h
        d = (nhc_residual(R, v, b, w, cp)[0] - nhc_residual(R, v, b, w, cm)[0]) / (2 * h)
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
    c[XC], c[MOUNT_YAW] = x_c, yaw_m
    r, *_ = nhc_residual(R, (R[0] @ u_imu)[None], np.zeros((1, 6)), w_imu[None], c)
    assert np.abs(r).max() < 1e-12


def test_nhc_vertical_row_pivots_about_the_pitch_centre() -> None:
    """A body pitching at ω_y about a point d ahead of the rear axle (on its springs): the
    IMU, x_c ahead, moves vertically by −ω_y (x_c − d); with c[PITCH_CENTRE] = d the
    vertical row vanishes, held at 0 (pitching about the rear axle) it is off by −ω_y d."""
    s, w_y, x_c, d = 8.0, 0.05, 1.4, 1.2
    u = np.array([s, 0.0, -w_y * (x_c - d)])  # (ω × (x_c − d) e_x)_z = −ω_y (x_c − d)
    w = np.array([0.0, w_y, 0.0])
    R = enu_R_flu_from_vn_ypr(-21.0, 0.5, 1.0)[None]
    c = np.zeros(N_CALIB)
    c[XC], c[PITCH_CENTRE] = x_c, d
    r, *_ = nhc_residual(R, (R[0] @ u)[None], np.zeros((1, 6)), w[None], c)
    assert np.abs(r).max() < 1e-12
    c[PITCH_CENTRE] = 0.0
    r0, *_ = nhc_residual(R, (R[0] @ u)[None], np.zeros((1, 6)), w[None], c)
    assert r0[0, 1] == pytest.approx(w_y * d)
    assert r0[0, 0] == pytest.approx(0.0, abs=1e-12)


def _slipping_circle(slip_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The simulator's car on its left circle (5 m/s, 20 m radius), the rear axle slipping
    ``slip_s``: the IMU's (R, v, ω) at three instants of the steady part, and x_c."""
    cfg = SimConfig(
        scenario=dataclasses.replace(ScenarioConfig(), kind="circles", duration_s=150.0),
        vehicle=dataclasses.replace(VehicleConfig(), x_c_m=0.4, rear_slip_s=slip_s),
    )
    path, plan = build_scenario(cfg)
    m = Kinematics(cfg, path, plan).motion(np.array([60.0, 70.0, 80.0]))
    _, v_imu, _ = point_kinematics(m, np.array([0.4, 0.0, 0.0]), 9.8)
    return m.enu_R_body, v_imu, m.omega_body_radps, 0.4


@pytest.mark.parametrize("slip_s", [0.0, 0.03, 0.1])
def test_nhc_is_zero_for_the_simulated_car_whose_rear_axle_slips(slip_s: float) -> None:
    """The factor with the true x_c and k vanishes on the simulator's slipping car (to the
    k² of u_x = s cos χ); without k the lateral row is the rear axle's velocity −k s²κ
    (−1.25·k m/s): negative y, to the right, outward of this left turn."""
    R, v, w, x_c = _slipping_circle(slip_s)
    c = np.zeros(N_CALIB)
    c[XC], c[SLIP] = x_c, slip_s
    r, *_ = nhc_residual(R, v, np.zeros((3, 6)), w, c)
    s, kappa = 5.0, 1.0 / 20.0
    chi = np.arcsin(slip_s * s * kappa)
    assert np.abs(r).max() < slip_s * s**2 * kappa * (1 - np.cos(chi)) + 1e-9
    c[SLIP] = 0.0
    r0, *_ = nhc_residual(R, v, np.zeros((3, 6)), w, c)
    np.testing.assert_allclose(r0[:, 0], -slip_s * s**2 * kappa, atol=1e-9)
    np.testing.assert_allclose(r0[:, 1], 0.0, atol=1e-9)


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
    """W.r.t. state i: pose, velocity, calibration, and the bias through the IMU increments
    (re-integrated at the perturbed bias) and through ω at τ."""
    R, _, v, _ = _states(5, seed)
    c = _calib(seed)
    rng = np.random.default_rng(seed + 20)
    imu_t = np.arange(0.0, 6.0, 0.025)
    gyro = rng.normal(0, 0.3, (len(imu_t), 3))
    accel = rng.normal(0, 1.0, (len(imu_t), 3)) + np.array([0.0, 0.0, 9.8])
    ss = sub_samples(imu_t, gyro, accel, np.arange(0.0, 6.0, 1.0), 5.0, np.ones(5, dtype=bool))
    pick = np.array([1, 7, 10, 12, 19])  # sub-samples at several places of their interval
    st = ss.state[pick]
    b = _bias(6, seed)
    g = np.array([0.0, 0.0, -9.8])
    w = ss.omega_radps[pick]

    def f(RR: np.ndarray, vv: np.ndarray, bb: np.ndarray, cc: np.ndarray) -> np.ndarray:
        bfull = b.copy()
        bfull[st] = bb
        inc = increments(ss, bfull[:, 0:3], bfull[:, 3:6], cc[ACCEL_SCALE])
        return nhc_between_residual(RR, vv, bb, inc.select(pick), ss.dt_s[pick], g, w, cc)[0]

    inc = increments(ss, b[:, 0:3], b[:, 3:6], c[ACCEL_SCALE])
    sel = inc.select(pick)
    bs = b[st]
    _, Jp, Jv, Jb, Jc = nhc_between_residual(R, v, bs, sel, ss.dt_s[pick], g, w, c)
    num = _num_pose(lambda RR, pp: f(RR, v, bs, c), R, np.zeros((5, 3)))
    assert np.allclose(Jp, num, atol=1e-6)
    assert np.allclose(Jv, _num_vec(lambda vv: f(R, vv, bs, c), v, 5), atol=1e-6)
    # The bias of every pick's state at once: each pick is the only one of its state here.
    assert len(set(st.tolist())) == len(st)
    assert np.allclose(Jb, _num_bias(lambda bb: f(R, v, bb, c), bs, 5), atol=1e-5)
    assert np.abs(Jb[:, :, 0:3]).max() > 0.1  # the accelerometer bias moves v(τ)
    assert np.abs(Jc[:, :, ACCEL_SCALE]).max() > 0.5  # so does the scale (through f_m ≈ g)
    h = 1e-6
    for k in range(N_CALIB):
        cp, cm = c.copy(), c.copy()
        cp[k] += h
        cm[k] -= h
        assert np.allclose(Jc[:, :, k], (f(R, v, bs, cp) - f(R, v, bs, cm)) / (2 * h), atol=1e-6), k


def test_nhc_between_equals_the_factor_at_the_propagated_state() -> None:
    R, _, v, w = _states(3, 4)
    c = _calib(4)
    dR = np.stack([so3_exp(np.array([0.0, 0.0, 0.2]))] * 3)
    dV = np.array([[1.0, 0.0, 9.8 * 0.5]] * 3)
    dt = np.full(3, 0.5)
    g = np.array([0.0, 0.0, -9.8])
    zero = np.zeros((3, 3, 3))
    b = _bias(3, 4)
    r, *_ = nhc_between_residual(R, v, b, Increments(dR, dV, zero, zero, zero, zero), dt, g, w, c)
    v_tau = v + 0.5 * g + np.einsum("nij,nj->ni", R, dV[0:3])
    r_ref, *_ = nhc_residual(R @ dR, v_tau, b, w, c)
    assert np.allclose(r, r_ref)


def test_calibration_layout_names_units_and_blocks() -> None:
    """One layout: each name ends in its unit, the blocks are the names' spans (the vector's
    order unchanged), and the report's table and summary keys cover it."""
    from gnss_ins.factors.residuals import CALIB, CALIB_LAYOUT, MOUNT_PITCH, sigma_key
    from gnss_ins.report.smoother import CALIB_TABLE, SHORT

    suffix = {"m": "_m", "s": "_s", "rad": "_rad", "T": "_t"}
    for u in CALIB_LAYOUT:
        assert u.name.endswith(suffix[u.unit]) if u.unit else not u.name.endswith("_m"), u
        assert u.scale > 0 and u.label and u.short and u.table_row
    blocks = [ARM, LATENCY, XC, MOUNT, HARD, SOFT, MOUNT_YAW, MOUNT_PITCH, SLIP, ACCEL_SCALE]
    before = [slice(0, 3), 3, 4, slice(5, 7), slice(7, 9), slice(9, 12), 5, 6, 12, slice(13, 16)]
    assert blocks == before
    assert (PITCH_CENTRE, N_CALIB) == (16, 17)
    assert sorted(CALIB_TABLE) == sorted(CALIB)
    assert set(CALIB) <= set(SHORT)
    summary = {u.summary for u in CALIB_LAYOUT if u.summary}
    assert summary == {
        "x_c_m",
        "rear_slip_s",
        "pitch_centre_m",
        "gnss_latency_s",
        "imu_mounting_yaw_deg",
    }
    assert sigma_key("imu_mounting_yaw_deg") == "imu_mounting_yaw_sigma_deg"
    from gnss_ins.config.smoother import SmootherConfig

    cfg = SmootherConfig()
    for u in CALIB_LAYOUT:  # every switch is a boolean of the smoother's config
        for key in u.switches:
            section, leaf = key.split(".")
            assert isinstance(getattr(getattr(cfg, section), leaf), bool), key
