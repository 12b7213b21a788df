"""format_rows gives exactly Python's %-formatting, whatever the numbers."""

from __future__ import annotations

import numpy as np
import pytest

from gnss_ins.io.fixedtext import format_rows


def _python(row_format: str, columns: list[np.ndarray]) -> str:
    rows = zip(*(c.tolist() for c in columns), strict=True)
    return "".join(row_format % row for row in rows)


def test_a_tum_row_of_an_hour_is_the_same_text() -> None:
    rng = np.random.default_rng(1)
    n = 36_000
    stamp = 1_711_303_740_300_000_000 + np.arange(n, dtype=np.int64) * 100_000_000
    sec, ns = np.divmod(stamp, 1_000_000_000)
    p = rng.normal(size=(n, 3)) * 1000.0
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    row = "%d.%09d %.4f %.4f %.4f %.9f %.9f %.9f %.9f\n"
    cols = [sec, ns, *p.T, *q.T]
    assert format_rows(row, cols) == _python(row, cols)


def test_signs_zeros_halves_and_magnitudes() -> None:
    """Negative zero and values rounding to zero keep their sign as Python does; exact and
    near halves round half to even on the exact binary value; 1e-12 to 1e12."""
    rng = np.random.default_rng(2)
    special = [0.0, -0.0, -1e-5, 0.99995, 0.125, 0.375, 2.5, -2.5, 1e-12, -0.00005]
    for k in range(300):
        m = int(rng.integers(1, 60))
        x = rng.normal(size=m) * 10.0 ** rng.integers(-12, 12, m)
        x = np.round(x, int(rng.integers(0, 8))) + rng.choice([0.0, 0.5, 0.25, 5e-5, 5e-10], m)
        if k == 0:
            x = np.array(special)
        i = rng.integers(-(10**15), 10**15, len(x))
        row = "%d|%07d %.0f,%.1f;%.4f %.9f\n"
        cols = [i, i, x, x, x, x]
        assert format_rows(row, cols) == _python(row, cols), x


def test_values_it_cannot_format_fall_back_to_python() -> None:
    x = np.array([1.5, np.nan, np.inf, -np.inf])
    big = np.array([1e30, 2.0, 3.0, 4.0])
    row = "%.3f %.2f\n"
    assert format_rows(row, [x, big]) == _python(row, [x, big])
    assert format_rows("%d\n", [np.zeros(0, dtype=np.int64)]) == ""


def test_formats_it_does_not_know_are_refused() -> None:
    with pytest.raises(ValueError, match=r"only %d, %0Wd and %\.Nf"):
        format_rows("%.6g\n", [np.ones(3)])
    with pytest.raises(ValueError, match="2 conversions, given 1 columns"):
        format_rows("%d %d\n", [np.ones(3, dtype=np.int64)])
    with pytest.raises(ValueError, match="not integers"):
        format_rows("%d\n", [np.ones(3)])
    with pytest.raises(ValueError, match="one length"):
        format_rows("%.1f %.1f\n", [np.ones(3), np.ones(2)])
