"""Covariances of least-squares fits to time-correlated samples (Newey-West HAC).

A fit θ̂ minimising Σ r_i(θ)² with Jacobian J (rows J_i = ∂r_i/∂θ) and scores
u_i = J_i r_i has the sandwich covariance

    cov θ̂ = (JᵀJ)⁻¹ S (JᵀJ)⁻¹,   S = Σ_i u_i u_iᵀ + Σ_{k=1..L} w_k Σ_i (u_i u_{i−k}ᵀ + u_{i−k} u_iᵀ)

with Bartlett weights w_k = 1 − k / (L + 1) (Newey & West, Econometrica 55(3), 1987):
consistent when the samples' errors are correlated in time up to about L samples, where
the textbook (JᵀJ)⁻¹ σ² assumes independent samples and is far too small for filtered or
slowly disturbed signals.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def newey_west_meat(u: FloatArray, lag_samples: int) -> FloatArray:
    """S of the module docstring for scores ``u`` (N, P) in time order, up to ``lag_samples``.

    S_ab = Σ_{|k| ≤ L} w_|k| c_ab(k), c_ab(k) = Σ_i u_{i+k,a} u_{i,b}: the Bartlett-weighted
    sum of every pair's cross-correlation, by Parseval from one FFT of the scores (zero
    padded past N + L, so no lag wraps round): O(N log N P + N P²) where the sum over lags is
    O(N P² L) — a 60-minute drive's magnetometer fit has L ≈ 3600 samples."""
    u = np.asarray(u, dtype=np.float64)
    n = len(u)
    lags = min(lag_samples, n - 1)
    if lags < 1:
        S0: FloatArray = u.T @ u
        return S0
    size = 1 << int(np.ceil(np.log2(n + lags + 1)))
    k = np.arange(lags + 1)
    v = np.zeros(size)
    v[k] = 1.0 - k / (lag_samples + 1.0)
    v[size - k[1:]] = v[k[1:]]
    V = np.fft.rfft(v).real  # v is even: its transform is real
    F = np.fft.rfft(u, size, axis=0)
    m = np.full(len(V), 2.0)  # each bin stands for itself and its mirror, but 0 and size/2
    m[0] = 1.0
    m[-1] = 1.0
    S: FloatArray = ((F * (m * V)[:, None]).T @ np.conj(F)).real / size
    return 0.5 * (S + S.T)


def sandwich_covariance(J: FloatArray, r: FloatArray, lag_samples: int) -> FloatArray:
    """cov θ̂ of the module docstring from the Jacobian (N, P) and residuals (N,)."""
    J = np.asarray(J, dtype=np.float64)
    bread = np.linalg.inv(J.T @ J)
    out: FloatArray = bread @ newey_west_meat(J * np.asarray(r)[:, None], lag_samples) @ bread
    return out


def correlation_lag(r: FloatArray, below: float = 0.05, longest: int | None = None) -> int:
    """The first lag (samples) at which the autocorrelation of ``r`` falls below ``below``
    (``longest``, default a quarter of the samples, when it never does)."""
    x = np.asarray(r, dtype=np.float64) - float(np.mean(r))
    n = len(x)
    cap = longest if longest is not None else max(1, n // 4)
    size = 1 << int(np.ceil(np.log2(2 * n)))
    f = np.fft.rfft(x, size)
    acf = np.fft.irfft(f * np.conj(f), size)[:n]
    if acf[0] <= 0:
        return 1
    rho = acf / acf[0]
    low = np.flatnonzero(rho[1 : cap + 1] < below)
    return int(low[0] + 1) if low.size else cap
