r"""The preintegrated IMU factor between consecutive states, for every interval at once.

GTSAM preintegrates the IMU (``CombinedImuFactor``'s measurements, its tangent-space
preintegration); this module evaluates that factor's residual and exact Jacobians in numpy,
for all intervals in one pass, as GTSAM 4.3 defines them, so the solve needs no GTSAM values,
no per-factor linearisation and no per-factor Python call (:mod:`gnss_ins.smoother.solve`).

Interval i (from state i to j = i + 1, Δt) carries the preintegrated increments
δ = (θ, Δp, Δv) at the preintegration's bias b̂ and their bias Jacobians H (9×6, over
accelerometer then gyro). GTSAM's tangent preintegration corrects them *linearly*,
δ(b) = δ̂ + H (b − b̂), so H is read exactly by differencing GTSAM's own prediction
(:func:`imu_deltas`). With gravity g (ENU, (0, 0, −g)):

    R_p = R_i Exp(θ),   p_p = p_i + v_i Δt + ½ g Δt² + R_i Δp,   v_p = v_i + g Δt + R_i Δv

and the residual is the extended pose's logarithm (SE₂(3): rotation, position, velocity)
of the state at j against the prediction, then the bias walk:

    r = [ Log(X_jᵀ X_p) ;  b_i − b_j ],   Log(R, p, v) = (φ, J_l(φ)⁻¹ p, J_l(φ)⁻¹ v),
    φ = Log(R).

Whitened by the factor's own square-root information (GTSAM's noise model of the
preintegrated covariance; ``imu_sigma_scale`` divides it, :mod:`gnss_ins.smoother.solve`).

Jacobians, on GTSAM's tangent spaces (pose: rotation then translation in the body frame,
Pose3's retraction; velocity and biases additive): a perturbation that moves E = X_jᵀX_p
to E·Exp(η) moves r by J_r(r)⁻¹ η, one that moves it to Exp(ζ)·E by J_l(r)⁻¹ ζ (SE₂(3)'s
right and left Jacobians, :func:`se23_right_jacobian_inverse`). State i's rotation φ_i,
translation δt_i and velocity δv_i give η = (ΔRᵀφ_i, ΔRᵀ(δt_i − [Δp]×φ_i) + Δt R_pᵀδv_i,
−ΔRᵀ[Δv]×φ_i + R_pᵀδv_i); the bias b_i gives η = (J_r(θ) H_θ, ΔRᵀ H_p, ΔRᵀ H_v)·δb; state
j gives ζ = −(φ_j, δt_j, R_jᵀ δv_j).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gtsam
import numpy as np
from numpy.typing import NDArray

from gnss_ins.conventions import so3_log
from gnss_ins.factors.dense import so3_exp_and_right_jacobian
from gnss_ins.factors.residuals import mv, skew

FloatArray = NDArray[np.float64]

ROWS = 15  # rotation, position, velocity, then the bias walk (accelerometer, gyro)
COLUMNS = 30  # pose i (6), velocity i (3), pose j (6), velocity j (3), bias b_i (6), b_j (6)
SERIES_BELOW_RAD = 0.1  # the Jacobians' coefficients by their series below this angle
# Bias steps for reading H from GTSAM's prediction (exact for any step: δ is linear in b)
BIAS_STEP = np.array([0.1, 0.1, 0.1, 0.01, 0.01, 0.01])


@dataclass(frozen=True)
class ImuDeltas:
    """Every interval's preintegration as arrays (module docstring)."""

    dt: FloatArray  # (N,) Δt
    delta: FloatArray  # (N, 9) θ, Δp, Δv at bias_hat
    H: FloatArray  # (N, 9, 6) ∂δ/∂(b_a, b_g)
    bias_hat: FloatArray  # (N, 6) the bias each was integrated at
    sqrt_info: FloatArray  # (N, 15, 15) the factor's square-root information
    gravity: FloatArray  # (3,) ENU

    def __len__(self) -> int:
        return len(self.dt)


def imu_deltas(pims: list[Any], gravity_mps2: float) -> ImuDeltas:
    """The preintegrations ``pims`` (GTSAM's, one per interval) as :class:`ImuDeltas`: δ̂
    and H from GTSAM's prediction from the identity state at rest (H by differences, exact
    since the correction is linear), the square-root information from the factor's own noise
    model (not quite its covariance's Cholesky: GTSAM builds it from the preintegration's
    information, to ~1e-3 of the ill-conditioned covariance's)."""
    n = len(pims)
    g = np.array([0.0, 0.0, -gravity_mps2])
    dt, bias_hat = np.zeros(n), np.zeros((n, 6))
    rot, pos, vel = np.zeros((n, 7, 3, 3)), np.zeros((n, 7, 3)), np.zeros((n, 7, 3))
    sqrt_info = np.zeros((n, ROWS, ROWS))
    origin = gtsam.NavState(gtsam.Rot3(), np.zeros(3), np.zeros(3))
    biases: dict[tuple[float, ...], list[Any]] = {}  # the stepped biases, made once per b̂
    for i, pim in enumerate(pims):
        bh = np.asarray(pim.biasHatVector(), dtype=np.float64)
        key = tuple(bh.tolist())
        if key not in biases:
            steps = [bh] + [bh + BIAS_STEP[k] * np.eye(6)[k] for k in range(6)]
            biases[key] = [gtsam.imuBias.ConstantBias(b[:3], b[3:]) for b in steps]
        for k, b in enumerate(biases[key]):
            state = pim.predict(origin, b)
            rot[i, k] = state.attitude().matrix()
            pos[i, k] = state.position()
            vel[i, k] = state.velocity()
        dt[i], bias_hat[i] = pim.deltaTij(), bh
        noise: Any = gtsam.CombinedImuFactor(0, 1, 2, 3, 4, 5, pim).noiseModel()  # Gaussian
        sqrt_info[i] = noise.R()
    theta = so3_log(rot.reshape(-1, 3, 3)).reshape(n, 7, 3)
    t = dt[:, None, None]
    d = np.concatenate([theta, pos - 0.5 * g * t**2, vel - g * t], axis=2)  # (n, 7, 9)
    H = np.swapaxes((d[:, 1:] - d[:, :1]) / BIAS_STEP[None, :, None], 1, 2)
    return ImuDeltas(dt, d[:, 0], H, bias_hat, sqrt_info, g)


# ---------------------------------------------------------------------------------------
# SO(3) and SE₂(3) pieces (rotation vectors (N, 3); matrices (N, 3, 3))


def _coefficients(phi: FloatArray) -> tuple[FloatArray, ...]:
    """The angle's coefficients of SO(3)'s J_l⁻¹ (c0) and of Barfoot's Q (a1, a2, a3: State
    Estimation for Robotics, eq. 7.86), by their series below :data:`SERIES_BELOW_RAD`."""
    th2 = np.sum(phi * phi, axis=-1)
    th = np.sqrt(th2)
    small = th < SERIES_BELOW_RAD
    t = np.where(small, 1.0, th)
    t2, s, c = t * t, np.sin(t), np.cos(t)
    c0 = np.where(small, 1 / 12 + th2 / 720 + th2 * th2 / 30240, 1 / t2 - (1 + c) / (2 * t * s))
    a1 = np.where(small, 1 / 6 - th2 / 120 + th2 * th2 / 5040, (t - s) / (t2 * t))
    a2 = np.where(small, 1 / 24 - th2 / 720 + th2 * th2 / 40320, (t2 / 2 + c - 1) / (t2 * t2))
    a3 = np.where(
        small,
        1 / 120 - th2 / 2520 + th2 * th2 / 120960,
        (2 * t - 3 * s + t * c) / (2 * t2 * t2 * t),
    )
    return c0, a1, a2, a3


def _jl_inverse(W: FloatArray, c0: FloatArray) -> FloatArray:
    """SO(3)'s J_l(φ)⁻¹ = I − ½[φ]× + c0 [φ]×² from W = [φ]× and its coefficient c0."""
    out: FloatArray = np.eye(3)[None] - 0.5 * W + c0[:, None, None] * (W @ W)
    return out


def _q(W: FloatArray, P: FloatArray, a1: FloatArray, a2: FloatArray, a3: FloatArray) -> FloatArray:
    """Barfoot's Q(θ, ρ) of SE(3)'s left Jacobian from [θ]× = W and [ρ]× = P (N, 3, 3)."""
    WP, PW = W @ P, P @ W
    WPW = WP @ W
    WW = W @ W
    out: FloatArray = (
        0.5 * P
        + a1[:, None, None] * (WP + PW + WPW)
        + a2[:, None, None] * (WW @ P + PW @ W - 3 * WPW)
        + a3[:, None, None] * (WPW @ W + WW @ PW)
    )
    return out


def se23_right_jacobian_inverse(xi: FloatArray) -> FloatArray:
    """J_r(ξ)⁻¹ of SE₂(3) at ξ = (φ, ρ, ν) (N, 9) → (N, 9, 9): Log(Exp(ξ)Exp(η)) ≈ ξ +
    J_r(ξ)⁻¹ η. J_r(ξ) = J_l(−ξ); J_l = [[J, 0, 0], [Q(φ,ρ), J, 0], [Q(φ,ν), 0, J]] (J
    SO(3)'s left Jacobian, Q Barfoot's), so J_l⁻¹ has J⁻¹ on the diagonal and
    −J⁻¹ Q J⁻¹ below it."""
    m = -xi
    W = skew(m[:, 0:3])
    c0, a1, a2, a3 = _coefficients(m[:, 0:3])
    Ji = _jl_inverse(W, c0)
    out = np.zeros((len(xi), 9, 9))
    for k in range(3):
        out[:, 3 * k : 3 * k + 3, 3 * k : 3 * k + 3] = Ji
    for k in (1, 2):
        Q = _q(W, skew(m[:, 3 * k : 3 * k + 3]), a1, a2, a3)
        out[:, 3 * k : 3 * k + 3, 0:3] = -Ji @ Q @ Ji
    return out


# ---------------------------------------------------------------------------------------
# The factor


@dataclass(frozen=True)
class Prediction:
    """Each interval's end state predicted from its start (module docstring), with the
    bias-corrected increments δ (N, 9), ΔR = Exp(θ) and J_r(θ)."""

    R: FloatArray
    p: FloatArray
    v: FloatArray
    delta: FloatArray
    dR: FloatArray
    jr_theta: FloatArray


def imu_prediction(
    R: FloatArray, p: FloatArray, v: FloatArray, b_start: FloatArray, d: ImuDeltas
) -> Prediction:
    """The state at each interval's end predicted from the state at its start (R (N, 3, 3),
    p, v (N, 3)) and the interval's bias ``b_start`` (N, 6): GTSAM's ``predict``."""
    dt = d.dt[:, None]
    corr = d.delta + mv(d.H, b_start - d.bias_hat)
    dR, jr_theta = so3_exp_and_right_jacobian(corr[:, 0:3])
    Rp = R @ dR
    pp = p + v * dt + 0.5 * d.gravity * dt**2 + mv(R, corr[:, 3:6])
    vp = v + d.gravity * dt + mv(R, corr[:, 6:9])
    return Prediction(Rp, pp, vp, corr, dR, jr_theta)


@dataclass(frozen=True)
class ImuRows:
    """The IMU factors' whitened residuals (N, 15) and, when asked, Jacobians (N, 15, 30)
    in GTSAM's key order (pose i, velocity i, pose j, velocity j, b_i, b_j)."""

    r: FloatArray
    J: FloatArray | None


def imu_residual(
    R: FloatArray,
    p: FloatArray,
    v: FloatArray,
    b_start: FloatArray,
    b_end: FloatArray,
    d: ImuDeltas,
    *,
    jacobians: bool = False,
) -> ImuRows:
    """Every IMU factor (module docstring) for the states' attitudes R (n, 3, 3), positions
    p and velocities v (n, 3), and each interval's bias at its start ``b_start`` and at its
    end ``b_end`` (n − 1, 6: accelerometer, gyro), whitened by the factor's own noise."""
    pr = imu_prediction(R[:-1], p[:-1], v[:-1], b_start, d)
    Rp, pp, vp, dR, jr_theta = pr.R, pr.p, pr.v, pr.dR, pr.jr_theta
    dp, dv = pr.delta[:, 3:6], pr.delta[:, 6:9]
    Rj, pj, vj = R[1:], p[1:], v[1:]
    dt = d.dt[:, None]
    RjT = np.swapaxes(Rj, 1, 2)
    phi = so3_log(RjT @ Rp)
    jl_inv = _jl_inverse(skew(phi), _coefficients(phi)[0])
    r = np.concatenate(
        [phi, mv(jl_inv, mv(RjT, pp - pj)), mv(jl_inv, mv(RjT, vp - vj)), b_start - b_end],
        axis=1,
    )
    rw = mv(d.sqrt_info, r)
    if not jacobians:
        return ImuRows(rw, None)
    n = len(r)
    xi = r[:, 0:9]
    jr_inv = se23_right_jacobian_inverse(xi)
    jl_inv9 = se23_right_jacobian_inverse(-xi)  # J_l(ξ) = J_r(−ξ)
    dRT = np.swapaxes(dR, 1, 2)
    RpT = np.swapaxes(Rp, 1, 2)
    eta_i = np.zeros((n, 9, 9))  # rows θ, p, v of η; columns φ_i, δt_i, δv_i
    eta_i[:, 0:3, 0:3] = dRT
    eta_i[:, 3:6, 0:3] = -dRT @ skew(dp)
    eta_i[:, 3:6, 3:6] = dRT
    eta_i[:, 3:6, 6:9] = dt[:, :, None] * RpT
    eta_i[:, 6:9, 0:3] = -dRT @ skew(dv)
    eta_i[:, 6:9, 6:9] = RpT
    eta_b = np.concatenate(
        [jr_theta @ d.H[:, 0:3], dRT @ d.H[:, 3:6], dRT @ d.H[:, 6:9]], axis=1
    )  # (n, 9, 6)
    zeta_j = np.zeros((n, 9, 9))
    zeta_j[:, 0:3, 0:3] = np.eye(3)
    zeta_j[:, 3:6, 3:6] = np.eye(3)
    zeta_j[:, 6:9, 6:9] = RjT
    J = np.zeros((n, ROWS, COLUMNS))
    J[:, 0:9, 0:9] = jr_inv @ eta_i
    J[:, 0:9, 9:18] = -jl_inv9 @ zeta_j
    J[:, 0:9, 18:24] = jr_inv @ eta_b
    J[:, 9:15, 18:24] = np.eye(6)
    J[:, 9:15, 24:30] = -np.eye(6)
    return ImuRows(rw, d.sqrt_info @ J)
