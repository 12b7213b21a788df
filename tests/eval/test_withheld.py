"""The one withheld-fix metric: time alignment on the fixes seen, then the withheld fixes."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from gnss_ins.eval.withheld import score_withheld, track_at

SPEED = 10.0  # m/s on a circle of radius 50 m
RADIUS = 50.0
DELAY_S = 0.6  # the lab's pucks: fixes ~0.6 s late
NS = 1_000_000_000


def circle(t: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    w = SPEED / RADIUS
    p = RADIUS * np.column_stack([np.cos(w * t), np.sin(w * t), np.zeros_like(t)])
    v = SPEED * np.column_stack([-np.sin(w * t), np.cos(w * t), np.zeros_like(t)])
    return p, v


def setup(delay_track_s: float = 0.0) -> dict[str, NDArray]:  # type: ignore[type-arg]
    """A perfect 1 Hz estimate and fixes stamped DELAY_S late; an outage at 100-130 s."""
    t = np.arange(0.0, 200.0, 1.0)
    p, v = circle(t - delay_track_s)
    fix_t = np.arange(0.3, 200.0, 1.0)  # fixes between the states
    z, _ = circle(fix_t - DELAY_S)
    withheld = (fix_t >= 100.0) & (fix_t < 130.0)
    return {
        "ts": (t * NS).astype(np.int64),
        "p": p,
        "v": v,
        "fs": (fix_t * NS).astype(np.int64),
        "z": z,
        "w": withheld,
    }


def test_a_perfect_estimate_of_late_fixes_scores_zero_and_reports_the_delay() -> None:
    d = setup()
    s = score_withheld(d["ts"], d["p"], d["fs"], d["z"], d["w"], track_vel_enu_mps=d["v"])
    assert s.offset_s == pytest.approx(DELAY_S, abs=0.001)
    assert s.n == 30
    assert s.stat("max") < 0.02  # 1 ms of offset at 10 m/s, plus the Hermite error
    assert s.align_median_m < 0.02
    assert s.to_dict()["time_offset_s"] == s.offset_s


def test_without_alignment_the_same_estimate_shows_delay_times_speed() -> None:
    d = setup()
    s = score_withheld(
        d["ts"], d["p"], d["fs"], d["z"], d["w"], track_vel_enu_mps=d["v"], max_offset_s=0.0
    )
    assert s.offset_s == 0.0
    chord = 2 * RADIUS * np.sin(SPEED * DELAY_S / RADIUS / 2)  # 6 m of arc
    assert s.stat("median") == pytest.approx(chord, rel=1e-3)


def test_an_estimate_in_receive_time_scores_alike_with_zero_offset() -> None:
    d = setup(delay_track_s=DELAY_S)  # the estimate itself lags like the fixes
    s = score_withheld(d["ts"], d["p"], d["fs"], d["z"], d["w"], track_vel_enu_mps=d["v"])
    assert s.offset_s == pytest.approx(0.0, abs=0.001)
    assert s.stat("max") < 0.02


def test_the_alignment_ignores_the_outage_and_its_margin() -> None:
    """A drifting estimate inside the outage (and 10 s around) does not move the offset."""
    d = setup()
    t = d["ts"] / NS
    drift = (t >= 90.0) & (t < 140.0)
    p = d["p"].copy()
    p[drift, 0] += 5.0 + 0.3 * (t[drift] - 90.0)
    s = score_withheld(d["ts"], p, d["fs"], d["z"], d["w"], track_vel_enu_mps=d["v"])
    assert s.offset_s == pytest.approx(DELAY_S, abs=0.002)
    assert s.stat("median") > 5.0  # the drift is what the withheld fixes measure


def test_linear_interpolation_sags_in_turns_hermite_does_not() -> None:
    d = setup()
    q = np.arange(0.5, 10.0, 1.0)
    truth, _ = circle(q)
    t = d["ts"] / NS
    lin = np.hypot(*(track_at(t, d["p"], None, q) - truth[:, :2]).T)
    her = np.hypot(*(track_at(t, d["p"], d["v"], q) - truth[:, :2]).T)
    assert lin.max() > 0.2 and her.max() < 1e-3
    assert np.isnan(track_at(t, d["p"], d["v"], np.array([-1.0, 500.0]))).all()


def test_too_few_fixes_to_align_leaves_the_offset_unfitted() -> None:
    d = setup()
    keep = d["w"] | (np.arange(len(d["w"])) < 3)
    s = score_withheld(d["ts"], d["p"], d["fs"][keep], d["z"][keep], d["w"][keep])
    assert s.n_align == 0 and s.offset_s == 0.0 and s.n == 30
