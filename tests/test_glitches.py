"""The single-sample glitch rule on synthetic series: spikes go, car-like content stays."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gnss_ins.glitches import imu_glitch_mask, single_sample_glitches
from gnss_ins.io.load import load_recording
from gnss_ins.limits import ACCEL_RANGE_MPS2, GLITCH_ACCEL_MPS2, GLITCH_GYRO_RADPS

G = 9.80665


def _vibrating(n: int = 2000, sigma: float = 0.25, seed: int = 7) -> np.ndarray:
    """A moving car's accelerometer axis: a slow manoeuvre plus 0.25 m/s² vibration."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 40.0
    out: np.ndarray = 1.5 * np.sin(2 * np.pi * t / 20.0) + sigma * rng.standard_normal(n)
    return out


def test_single_spikes_are_found_and_nothing_else() -> None:
    x = _vibrating()
    at = [100, 401, 402 + 3, 1500, 1998]
    for k, i in enumerate(at):
        x[i] = 140.0 * (-1) ** k
    assert np.flatnonzero(single_sample_glitches(x, GLITCH_ACCEL_MPS2)).tolist() == at


def test_vibration_alone_is_never_a_glitch() -> None:
    """Ten times the simulator's moving vibration (2.5 m/s² per sample) still passes."""
    for seed in range(5):
        assert not single_sample_glitches(_vibrating(sigma=2.5, seed=seed), GLITCH_ACCEL_MPS2).any()


def test_a_genuine_step_is_kept() -> None:
    x = _vibrating()
    x[1000:] += 60.0  # a step of 6 g: the value stays
    x[1500] -= 60.0  # and a one-sample dip back to the old level: a glitch after all
    assert np.flatnonzero(single_sample_glitches(x, GLITCH_ACCEL_MPS2)).tolist() == [1500]


@pytest.mark.parametrize("width", [2, 3])
def test_a_bump_of_two_or_more_samples_is_kept(width: int) -> None:
    """A pothole spread over two output intervals: each sample has one neighbour like it."""
    x = _vibrating()
    x[700 : 700 + width] += 80.0
    assert not single_sample_glitches(x, GLITCH_ACCEL_MPS2).any()


def test_neighbours_that_disagree_make_no_glitch() -> None:
    """A peak on a steep ramp (neighbours 40 m/s² apart) is content, not a spliced sample."""
    x = np.zeros(200)
    x[100], x[101], x[99] = 110.0, 40.0, 0.0
    assert not single_sample_glitches(x, GLITCH_ACCEL_MPS2)[100]


def test_below_the_floor_is_kept() -> None:
    """A 2.5 g one-sample peak (the real drive1's largest is 14.4 m/s², 1.5 g)."""
    x = _vibrating()
    x[900] += 2.5 * G
    assert not single_sample_glitches(x, GLITCH_ACCEL_MPS2).any()


def test_the_threshold_rises_with_a_rough_local_spread() -> None:
    """Samples differing by ~6 m/s² from one to the next: a 40 m/s² peak (above 3 g but
    below 10 spreads) is kept there; the same peak on a smooth stretch is a glitch."""
    x = _vibrating(sigma=0.05)
    rng = np.random.default_rng(3)
    x[500:700] += 4.5 * rng.standard_normal(200)
    x[600] = x[599] + 40.0
    x[601] = x[599]
    x[1200] = x[1199] + 40.0
    x[1201] = x[1199]
    assert np.flatnonzero(single_sample_glitches(x, GLITCH_ACCEL_MPS2)).tolist() == [1200]


def test_ends_and_neighbours_at_the_range_limit() -> None:
    """The first and last samples have one neighbour and are kept; a glitch at the range's
    limit is found; a stretch saturated at the limit (a hard impact) is kept, and so are its
    edges; a sample between two neighbours at the limit that jumps away from them is not."""
    x = _vibrating(200)
    x[0], x[-1] = 150.0, -150.0
    assert not single_sample_glitches(x, GLITCH_ACCEL_MPS2).any()
    lim = ACCEL_RANGE_MPS2
    x[50] = lim
    x[120:125] = lim  # saturated for 5 samples
    x[150], x[151] = -lim, lim  # two samples at opposite limits: neither has agreeing
    # neighbours (each sits between a clean sample and a saturated one)
    assert np.flatnonzero(single_sample_glitches(x, GLITCH_ACCEL_MPS2)).tolist() == [50]
    y = np.full(50, lim)
    y[25] = 0.0  # a dip between two neighbours both at the limit (they agree)
    assert np.flatnonzero(single_sample_glitches(y, GLITCH_ACCEL_MPS2)).tolist() == [25]


def test_short_series() -> None:
    for n in range(4):
        assert not single_sample_glitches(np.full(n, 100.0), GLITCH_ACCEL_MPS2).any()
    assert single_sample_glitches(np.array([0.0, 100.0, 0.0]), GLITCH_ACCEL_MPS2).tolist() == [
        False,
        True,
        False,
    ]


def test_both_sensors_any_axis() -> None:
    n = 400
    accel = np.tile([0.1, -0.2, 9.8], (n, 1)) + 0.05 * np.random.default_rng(1).standard_normal(
        (n, 3)
    )
    gyro = 0.01 * np.random.default_rng(2).standard_normal((n, 3))
    accel[10, 2] = -130.0
    accel[200, 0] = 140.0
    gyro[300, 1] = 2.0 * GLITCH_GYRO_RADPS
    gyro[350, 2] = 0.5 * GLITCH_GYRO_RADPS  # below the gyro floor: kept
    acc, gyr = imu_glitch_mask(accel, gyro)
    assert np.flatnonzero(acc).tolist() == [10, 200]
    assert np.flatnonzero(gyr).tolist() == [300]


def _largest_peak(x: np.ndarray) -> float:
    """The largest one-sample jump from both neighbours while they agree (the rule's h)."""
    prev, mid, nxt = x[:-2], x[1:-1], x[2:]
    up, down = mid - prev, mid - nxt
    h = np.where(np.sign(up) == np.sign(down), np.minimum(np.abs(up), np.abs(down)), 0.0)
    return float(np.max(np.where(np.abs(nxt - prev) * 3.0 < h, h, 0.0)))


@pytest.mark.real
def test_real_drive1_has_no_glitch_and_its_potholes_stay_far_below_the_floor(
    real_dir: Path,
) -> None:
    """drive1 (11 min of Boston streets, 26857 samples): nothing flagged; its largest
    one-sample peaks are 14.4 m/s² (z, a pothole) and 0.25 rad/s (x), under half and a
    quarter of the floors. (Every real recording reads with none: tests/io/test_real_*.)"""
    rec = load_recording([real_dir / "freecode23-2024-03-24" / "drive1" / "drive1.bag"])
    imu = rec.report.stream("imu")
    assert rec.imu is not None and imu is not None and len(rec.imu) == 26857
    assert "imu_glitches_dropped" not in imu.counts
    acc = max(_largest_peak(rec.imu.accel_mps2[:, k]) for k in range(3))
    gyr = max(_largest_peak(rec.imu.gyro_radps[:, k]) for k in range(3))
    assert acc == pytest.approx(14.4, abs=0.1) and acc < 0.5 * GLITCH_ACCEL_MPS2
    assert gyr == pytest.approx(0.246, abs=0.005) and gyr < 0.25 * GLITCH_GYRO_RADPS
