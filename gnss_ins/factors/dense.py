"""Non-holonomic sub-samples between states: where they are and the IMU increments to them.

States sit at the fixes (1 Hz) but a turn lasts a few seconds, so the non-holonomic factor,
which makes x_c observable through ω·x_c, is also placed at ``nhc.rate_hz`` between
states. Sub-sample k of interval i (time τ) is reached from state i through the IMU samples
in between: the increments ΔR, ΔV are integrated (sample pairs averaged, as in the
preintegration) with the *current* bias of state i at every evaluation, so the residual is
exact at each iteration; their bias Jacobians are carried along, so the rows have
the bias block too. The integration is vectorised over all sub-samples: each one's
segment from the previous sub-sample (or from the state) is integrated in lock-step, then
the segments are composed along each interval.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gnss_ins.factors.residuals import Increments, skew

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class SubSamples:
    """The sub-samples of every interval, and the IMU segments that lead to each."""

    state: IntArray  # (K,) the interval's first state i
    dt_s: FloatArray  # (K,) τ − t_i
    omega_radps: FloatArray  # (K, 3) rate at τ, averaged over one sub-step (bias not removed)
    use: NDArray[np.bool_]  # (K,) carries a factor (the car moves at τ)
    prev: IntArray  # (K,) the previous sub-sample of the same interval, −1 for the state
    levels: tuple[IntArray, ...]  # sub-samples by their place in the interval (compose order)
    seg_gyro: FloatArray  # (K, L, 3) sample-pair means over the segment ending at τ
    seg_accel: FloatArray  # (K, L, 3)
    seg_dt: FloatArray  # (K, L) piece durations (0 pads)

    def __len__(self) -> int:
        return len(self.state)


def window_mean(x_t: FloatArray, x: FloatArray, t: FloatArray, half_s: float) -> FloatArray:
    """Mean of the samples of x within ±half_s of each t (the nearest sample if none)."""
    c = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0)])
    lo = np.searchsorted(x_t, t - half_s)
    hi = np.searchsorted(x_t, t + half_s)
    near = np.clip(np.searchsorted(x_t, t), 0, len(x_t) - 1)
    empty = hi <= lo
    lo = np.where(empty, near, lo)
    hi = np.where(empty, near + 1, hi)
    out: FloatArray = (c[hi] - c[lo]) / (hi - lo)[:, None]
    return out


def sub_samples(
    imu_t: FloatArray,
    gyro: FloatArray,
    accel: FloatArray,
    t: FloatArray,
    rate_hz: float,
    intervals: NDArray[np.bool_],
) -> SubSamples:
    """Sub-samples at multiples of 1/rate_hz after t_i inside each selected interval.

    ``imu_t, gyro, accel``: the IMU (s since t0, body FLU); ``t``: the state times;
    ``intervals`` (len(t) − 1,) selects the intervals to fill. All sub-samples are marked
    used; the caller narrows ``use`` (the chain of increments needs every one).
    """
    step = 1.0 / rate_hz
    st: list[IntArray] = []
    off: list[FloatArray] = []
    for k in range(1, int(np.ceil(rate_hz * float(np.max(np.diff(t), initial=0.0)))) + 1):
        d = k * step
        ok = intervals & (t[:-1] + d < t[1:] - 0.25 * step)
        st.append(np.flatnonzero(ok))
        off.append(np.full(int(ok.sum()), d))
    state = np.concatenate(st) if st else np.zeros(0, dtype=np.intp)
    dt = np.concatenate(off) if off else np.zeros(0)
    order = np.lexsort((dt, state))
    state, dt = state[order], dt[order]
    tau = t[state] + dt
    first = np.ones(len(state), dtype=bool)
    first[1:] = state[1:] != state[:-1]
    prev = np.where(first, -1, np.arange(len(state)) - 1)
    start = np.where(first, t[state], np.concatenate([[0.0], tau[:-1]]))
    idx = np.arange(len(state))
    place = idx - np.maximum.accumulate(np.where(first, idx, 0))
    levels = tuple(np.flatnonzero(place == k) for k in range(int(place.max(initial=-1)) + 1))

    # Pieces: IMU sample pairs [imu_t[j], imu_t[j+1]] clipped to [start, τ].
    nk = len(imu_t) - 1
    g_mid = (gyro[:-1] + gyro[1:]) / 2
    a_mid = (accel[:-1] + accel[1:]) / 2
    j0 = np.clip(np.searchsorted(imu_t, start, side="right") - 1, 0, nk - 1)
    j1 = np.clip(np.searchsorted(imu_t, tau, side="left") - 1, 0, nk - 1)
    n_len = int(np.max(j1 - j0 + 1, initial=1))
    j = j0[:, None] + np.arange(n_len)[None, :]
    inside = j <= j1[:, None]
    j = np.minimum(j, nk - 1)
    lo = np.maximum(imu_t[j], start[:, None])
    hi = np.minimum(imu_t[j + 1], tau[:, None])
    # The first and last pairs also cover time before the first / after the last sample.
    lo = np.where((j == 0) & (start[:, None] < imu_t[0]), start[:, None], lo)
    hi = np.where((j == nk - 1) & (tau[:, None] > imu_t[-1]), tau[:, None], hi)
    seg_dt = np.where(inside, np.maximum(hi - lo, 0.0), 0.0)
    omega = window_mean(imu_t, gyro, tau, step / 2)
    use = np.ones(len(state), dtype=bool)
    return SubSamples(state, dt, omega, use, prev, levels, g_mid[j], a_mid[j], seg_dt)


def so3_exp(w: FloatArray) -> FloatArray:
    """Exp of rotation vectors (N, 3) → (N, 3, 3) (Rodrigues, series near zero)."""
    th2 = np.sum(w * w, axis=-1)
    th = np.sqrt(th2)
    small = th < 1e-4
    a = np.where(small, 1.0 - th2 / 6.0, np.sin(th) / np.where(small, 1.0, th))
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(th)) / np.where(small, 1.0, th2))
    W = skew(w)
    out: FloatArray = np.eye(3)[None] + a[:, None, None] * W + b[:, None, None] * (W @ W)
    return out


def so3_exp_and_right_jacobian(w: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Exp(w) and the right Jacobian Jr(w) of rotation vectors (N, 3), both (N, 3, 3):
    Exp(w + δ) ≈ Exp(w) Exp(Jr δ) (Rodrigues; series near zero)."""
    th2 = np.sum(w * w, axis=-1)
    th = np.sqrt(th2)
    small = th < 1e-4
    safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th2 / 6.0, np.sin(th) / safe)
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(th)) / (safe * safe))
    c = np.where(small, 1.0 / 6.0 - th2 / 120.0, (th - np.sin(th)) / (safe * safe * safe))
    W = skew(w)
    W2 = W @ W
    eye = np.eye(3)[None]
    exp: FloatArray = eye + a[:, None, None] * W + b[:, None, None] * W2
    jr: FloatArray = eye - b[:, None, None] * W + c[:, None, None] * W2
    return exp, jr


def so3_right_jacobian(w: FloatArray) -> FloatArray:
    """Right Jacobian Jr of SO(3) at rotation vectors (N, 3): Exp(w + δ) ≈ Exp(w) Exp(Jr δ)."""
    return so3_exp_and_right_jacobian(w)[1]


def increments(
    ss: SubSamples, accel_bias: FloatArray, gyro_bias: FloatArray, accel_scale: FloatArray
) -> Increments:
    """ΔR, ΔV from each sub-sample's state to it, for per-state biases (N,3) and the
    accelerometer's scale error s (3,) (specific force (1 + s) ⊙ f_m − b_a), with their bias
    and scale Jacobians (the preintegration recursion of Forster et al., 2017, on each
    segment, then the segments composed along the interval; ΔV is linear in b_a and s, so
    ∂ΔV/∂s = Σ ΔR_j diag(f_m,j) h_j is exact)."""
    return Increments(*_increments(ss, accel_bias, gyro_bias, accel_scale, jacobians=True))


def propagate(
    ss: SubSamples, accel_bias: FloatArray, gyro_bias: FloatArray, accel_scale: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """ΔR (K,3,3) and ΔV (K,3) of :func:`increments` without the Jacobians (a third of
    the work): the pose between the states (:mod:`gnss_ins.smoother.trajectory`)."""
    R_cum, V_cum, *_ = _increments(ss, accel_bias, gyro_bias, accel_scale, jacobians=False)
    return R_cum, V_cum


def _increments(
    ss: SubSamples,
    accel_bias: FloatArray,
    gyro_bias: FloatArray,
    accel_scale: FloatArray,
    *,
    jacobians: bool,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """ΔR, ΔV, JR, JVa, JVg, JVs by the recursion of :func:`increments`; the Jacobians stay
    zero unless ``jacobians``."""
    k = len(ss)
    ba = accel_bias[ss.state]
    bg = gyro_bias[ss.state]
    eye = np.broadcast_to(np.eye(3), (k, 3, 3))
    dR = eye.copy()
    dV = np.zeros((k, 3))
    JR = np.zeros((k, 3, 3))  # ∂ΔR/∂b_g (right perturbation)
    JVa = np.zeros((k, 3, 3))  # ∂ΔV/∂b_a
    JVg = np.zeros((k, 3, 3))  # ∂ΔV/∂b_g
    JVs = np.zeros((k, 3, 3))  # ∂ΔV/∂s
    gain = 1.0 + np.asarray(accel_scale, dtype=np.float64)
    for piece in range(ss.seg_dt.shape[1]):
        h = ss.seg_dt[:, piece, None]
        f_m = ss.seg_accel[:, piece]
        f = gain * f_m - ba
        phi = (ss.seg_gyro[:, piece] - bg) * h
        hh = h[..., None]
        dV += (dR @ (f * h)[..., None])[..., 0]
        if jacobians:
            JVa -= dR * hh
            JVs += dR * (f_m * h)[:, None, :]  # ΔR diag(f_m) h
            JVg -= (dR @ skew(f) @ JR) * hh
            step, jr = so3_exp_and_right_jacobian(phi)
            JR = np.swapaxes(step, -1, -2) @ JR - jr * hh
        else:
            step = so3_exp(phi)
        dR = dR @ step
    R_cum, V_cum = dR.copy(), dV.copy()
    JR_cum, JVa_cum, JVg_cum, JVs_cum = JR.copy(), JVa.copy(), JVg.copy(), JVs.copy()
    for level in ss.levels[1:]:
        p = ss.prev[level]
        Rp = R_cum[p]
        V_cum[level] = V_cum[p] + (Rp @ dV[level][..., None])[..., 0]
        if jacobians:
            JVa_cum[level] = JVa_cum[p] + Rp @ JVa[level]
            JVs_cum[level] = JVs_cum[p] + Rp @ JVs[level]
            JVg_cum[level] = JVg_cum[p] - Rp @ skew(dV[level]) @ JR_cum[p] + Rp @ JVg[level]
            JR_cum[level] = np.swapaxes(dR[level], -1, -2) @ JR_cum[p] + JR[level]
        R_cum[level] = Rp @ dR[level]
    return R_cum, V_cum, JR_cum, JVa_cum, JVg_cum, JVs_cum


def corrected(
    ref: Increments,
    ref_bias: FloatArray,
    bias: FloatArray,
    ref_scale: FloatArray,
    accel_scale: FloatArray,
) -> Increments:
    """The increments ``ref`` (integrated at the biases ``ref_bias`` (K, 6) and the
    accelerometer scale ``ref_scale`` (3,)) moved to ``bias`` (K, 6) and ``accel_scale`` to
    first order, as GTSAM's preintegration does:

        ΔR(b) = ΔR(b̄) Exp(J_R δb_g),   ΔV(b) = ΔV(b̄) + J_Va δb_a + J_Vg δb_g + J_Vs δs,

    δb = b − b̄, δs = s − s̄. The Jacobians are those of this model at b: ∂ΔR/∂b_g =
    Jr(J_R δb_g) J_R (right perturbation), the ΔV ones unchanged. Integrating once and
    correcting replaces a re-integration at every evaluation (the increments' error is
    second order in δb, δs)."""
    dba = bias[:, 0:3] - ref_bias[:, 0:3]
    dbg = bias[:, 3:6] - ref_bias[:, 3:6]
    ds = np.asarray(accel_scale, dtype=np.float64) - ref_scale
    phi = (ref.dR_dbg @ dbg[..., None])[..., 0]
    step, jr = so3_exp_and_right_jacobian(phi)
    dV = (
        ref.dV
        + (ref.dV_dba @ dba[..., None])[..., 0]
        + (ref.dV_dbg @ dbg[..., None])[..., 0]
        + ref.dV_ds @ ds
    )
    return Increments(ref.dR @ step, dV, jr @ ref.dR_dbg, ref.dV_dba, ref.dV_dbg, ref.dV_ds)
