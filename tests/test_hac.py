"""Newey-West's meat by FFT against its defining sum over lags."""

from __future__ import annotations

import numpy as np
import pytest

from gnss_ins.hac import newey_west_meat


def _by_lags(u: np.ndarray, lags: int) -> np.ndarray:
    S = u.T @ u
    for k in range(1, min(lags, len(u) - 1) + 1):
        G = u[k:].T @ u[:-k]
        S = S + (1.0 - k / (lags + 1.0)) * (G + G.T)
    return S


@pytest.mark.parametrize(
    ("n", "p", "lags"),
    [(1, 2, 3), (2, 2, 5), (10, 3, 0), (10, 3, 2), (10, 3, 20), (1000, 5, 37), (4096, 4, 4095)],
)
def test_the_meat_is_the_sum_over_lags(n: int, p: int, lags: int) -> None:
    """Correlated scores (a random walk beside white noise), lags from none to past the
    series' length: equal to the sum to 1e-13 of its largest entry (measured 3e-15)."""
    rng = np.random.default_rng(n + lags)
    u = rng.normal(size=(n, p)) + np.cumsum(rng.normal(size=(n, p)), axis=0) / np.sqrt(n)
    want = _by_lags(u, lags)
    got = newey_west_meat(u, lags)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-13 * np.abs(want).max())
    np.testing.assert_array_equal(got, got.T)
