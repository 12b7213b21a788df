"""drive1's lateral model, hypothesis by hypothesis: x_c, slip and outages in both noise modes.

Usage: python benchmarks/lateral_model.py [--real DIR] [--workers 2]
    [--variant NAME ...] [--modes config auto] [--no-outages] [--scale KEY=FACTOR ...]

Each variant changes the data or the smoother in one way (:data:`VARIANTS`); ``--scale``
multiplies config numbers for every variant (``nhc.rate_hz=0.5``). For each variant and
noise mode the whole drive is smoothed (x_c, rear slip k, pitch centre d and latency with
their σ), then the drive again with a 30 s outage at each of the outage study's five places
(starts 69.8, 168, 301.2, 486.4, 598.6 s: ``benchmarks/real_drive1_outages.py``), scored by
the one withheld-fix metric as the study scores it (every fix of the drive inside the
outage, :func:`gnss_ins.study.tasks.smoother_withheld`): the median over the places of each
place's median is the outage study's number. Calibrated from the team's circles, as the
outage study is.

Measured (2026-12-25; x_c ± σ in m, k in ms, outage median in m; config / auto):

| variant | x_c | k | outages |
|---|---|---|---|
| base (nhc.rate_hz 5) | 0.765 ± 0.073 / 1.172 ± 0.142 | −45 / −10 | 0.844 / 0.657 |
| gyro read 40 ms earlier / later | 0.663 / 1.027; 0.866 / 1.317 | −23 / −4; −66 / −16 | |
| rate averaged ±0.2 / ±0.3 s | 0.949 / 1.241; 1.132 / 1.296 | | 0.85 / 0.68; 0.85 / 0.69 |
| vertical row off (σ 10 m/s) | 1.404 ± 0.105 / 1.569 ± 0.042 | +28 / +55 | – / 1.278 |
| lateral row off (σ 10 m/s) | 0.156 ± 0.102 / 0.122 ± 0.015 | | – / 2.020 |
| pitch centre estimated (d) | 1.389 ± 0.104 / 1.336 ± 0.148 | +27 / +3 | 0.919 / 0.706 |
| d, its rate lagged by 50 / 100 / 200 ms | 1.39 / 1.35 (each) | | – / 0.70, 0.70, 0.69 |
| nhc.rate_hz 2.5 | 1.051 ± 0.095 / 1.267 ± 0.170 | −14 / −4 | 0.839 / 0.583 |
| nhc.rate_hz 2.5, d estimated | 1.370 ± 0.113 / 1.329 ± 0.181 | +21 / 0 | 0.943 / 0.579 |
| nhc.rate_hz 10 | – / 1.022 ± 0.104 | – / −23 | – / 0.829 |
| rate_hz 3.33 / 2 | – / 1.215 ± 0.159; 1.275 ± 0.184 | – / −7; −3 | – / 0.622; 0.559 |
| rate_hz 3.33 / 2, d | – / 1.332 ± 0.164; 1.321 ± 0.191 | – / +1; −1 | – / 0.648; 0.611 |

Per place (auto, held) at 5 / 3.33 / 2.5 / 2 Hz: 301 s 0.66 / 0.62 / 0.58 / 0.54 m, but 70 s
1.07 / 1.15 / 1.22 / 1.23 and 168 s 0.41 / 0.45 / 0.48 / 0.50 m: the mean over the places
1.14 / 1.15 / 1.16 / 1.16 m — fewer rows move the median's place, they do not help overall.
d came out 1.23 ± 0.15 m (config) and 1.13 ± 0.37 m (auto) ahead of the rear axle with the
rate at 5 Hz. The vertical row's ω_y·x_c term pulled x_c towards the point about which the
IMU's vertical velocity follows its pitch rate (0.12-0.16 m from the IMU on its own); the
tighter the row (config) the more, and averaging the rate over a wider window (less
vibration in ω_y) weakened the pull — the gap between the modes and the window's effect.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from gnss_ins.calib.drive import calibrate_recording
from gnss_ins.config.calib import CalibConfig
from gnss_ins.config.common import Config
from gnss_ins.config.smoother import SmootherConfig, scaled_values
from gnss_ins.factors import dense, problem
from gnss_ins.factors.residuals import CALIB, LATENCY, PITCH_CENTRE, SLIP, XC
from gnss_ins.io.load import load_recording
from gnss_ins.recording import Recording
from gnss_ins.smoother.drive import mag_model_from, smooth_recording
from gnss_ins.study.tasks import _make_drive, smoother_withheld

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"
STARTS_S = (69.8, 168.0, 301.2, 486.4, 598.6)
OUTAGE_S = 30.0


def shift_gyro(rec: Recording, shift_s: float) -> Recording:
    """The gyro read ``shift_s`` later than the accelerometer: ω(t) ← ω_m(t − shift_s)
    (linear interpolation; the ends held)."""
    imu = rec.imu
    if imu is None:
        raise SystemExit("the drive has no IMU")
    t = (imu.stamp_ns - imu.stamp_ns[0]) / 1e9
    g = np.stack([np.interp(t - shift_s, t, imu.gyro_radps[:, k]) for k in range(3)], -1)
    return dataclasses.replace(rec, imu=dataclasses.replace(imu, gyro_radps=g))


Change = tuple[Callable[[Recording], Recording], Callable[[SmootherConfig], SmootherConfig]]


def _same(x: Any) -> Any:
    return x


VARIANTS: dict[str, Change] = {"base": (_same, _same)}
LAG_S: dict[str, float] = {}
WINDOW: dict[str, float] = {}  # the non-holonomic rows' rate averaged over this × ±½ step


def _nhc(**kw: Any) -> Callable[[SmootherConfig], SmootherConfig]:
    return lambda c: dataclasses.replace(c, nhc=dataclasses.replace(c.nhc, **kw))


VARIANTS["pitch"] = (_same, _nhc(estimate_pitch_centre=True))
for _sd in (0.3, 0.6):
    VARIANTS[f"pitch{_sd}"] = (
        _same,
        _nhc(estimate_pitch_centre=True, pitch_centre_prior_sigma_m=_sd),
    )
VARIANTS["no_vertical"] = (_same, _nhc(sigma_vertical_mps=10.0))
VARIANTS["no_lateral"] = (_same, _nhc(sigma_lateral_mps=10.0))
for _xc in (0.8, 1.0, 1.2, 1.4):
    VARIANTS[f"x_c={_xc}"] = (_same, _nhc(x_c_prior_m=_xc, x_c_prior_sigma_m=0.01))
for _ms in (-100, -50, 50, 100, 200):
    VARIANTS[f"lag{_ms:+d}ms"] = (_same, _same)
    LAG_S[f"lag{_ms:+d}ms"] = _ms / 1000.0
for _w in (0.5, 2.0, 3.0):
    for _base, _change in (("", _same), ("pitch", VARIANTS["pitch"][1])):
        VARIANTS[f"{_base}window×{_w:g}"] = (_same, _change)
        WINDOW[f"{_base}window×{_w:g}"] = _w


def _gyro(shift_s: float) -> Callable[[Recording], Recording]:
    return lambda r: shift_gyro(r, shift_s)


for _ms in (-60, -40, -20, 20, 40, 60):
    VARIANTS[f"gyro{_ms:+d}ms"] = (_gyro(_ms / 1000.0), _same)


def _drive(real: Path) -> tuple[Recording, Any]:
    team = real / "freecode23-2024-03-24"
    circles = [team / "circles" / "circle_imu.bag", team / "circles" / "circle_gps.bag"]
    crec = load_recording(circles, require=("imu",))
    cal = calibrate_recording(crec, CalibConfig(), Config().stationary, [str(c) for c in circles])
    return load_recording([team / "drive1" / "drive1.bag"]), cal


_CACHE: dict[str, Any] = {}
_WINDOW_MEAN = dense.window_mean


def _lagged_window_mean(x_t: Any, x: Any, t: Any, half_s: float) -> Any:
    """The non-holonomic rows' rate taken ``LAG_S[variant]`` earlier: the lateral velocity
    lagging the yaw rate (a tyre's relaxation)."""
    return _WINDOW_MEAN(x_t, x, t - _CACHE.get("lag", 0.0), half_s * _CACHE.get("window", 1.0))


def _task(
    real: Path, variant: str, mode: str, start: float | None, scale: dict[str, float]
) -> dict[str, Any]:
    if "drive" not in _CACHE:
        _CACHE["drive"] = _drive(real)
    rec, cal = _CACHE["drive"]
    _CACHE["lag"] = LAG_S.get(variant, 0.0)
    _CACHE["window"] = WINDOW.get(variant, 1.0)
    for module in (dense, problem):  # the states' and the sub-samples' rates
        setattr(module, "window_mean", _lagged_window_mean)  # noqa: B010 (mypy: not exported)
    change_rec, change_cfg = VARIANTS[variant]
    cfg = scaled_values(SmootherConfig(), scale)
    cfg = change_cfg(dataclasses.replace(cfg, noise=dataclasses.replace(cfg.noise, mode=mode)))
    mag = mag_model_from(cal, cfg, "the team's circles")
    outages = [] if start is None else [(start, OUTAGE_S)]
    pb, sol, _, _ = smooth_recording(change_rec(rec), cfg, outages_s=outages, mag_model=mag)
    sc = sol.sigma_calib if sol.sigma_calib is not None else np.full(len(CALIB), np.nan)
    out: dict[str, Any] = {"variant": variant, "mode": mode, "start": start}
    for name, i in (("x_c", XC), ("k", SLIP), ("latency", LATENCY), ("d", PITCH_CENTRE)):
        out[name], out[name + "_sigma"] = float(sol.calib[i]), float(sc[i])
    if sol.noise is not None:
        out["scales"] = {k: round(v, 2) for k, v in sol.noise.scales.items()}
    if start is not None:
        drive = _make_drive(rec, None, None)  # scored as the outage study scores
        withheld = drive.withheld(((start, OUTAGE_S),))
        out["median_m"] = smoother_withheld(drive, pb, sol, withheld).stat("median")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--real", type=Path, default=REAL)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--variant", nargs="+", default=["base"], choices=sorted(VARIANTS))
    ap.add_argument("--modes", nargs="+", default=["config", "auto"], choices=["config", "auto"])
    ap.add_argument("--no-outages", action="store_true")
    ap.add_argument("--scale", nargs="*", default=[], metavar="KEY=FACTOR",
                    help="multiply a config number, e.g. nhc.sigma_vertical_mps=3")  # fmt: skip
    args = ap.parse_args()
    scale = {k: float(v) for k, v in (a.split("=") for a in args.scale)}
    starts: list[float | None] = [None] + ([] if args.no_outages else list(STARTS_S))
    jobs = [(v, m, s) for v in args.variant for m in args.modes for s in starts]
    with ProcessPoolExecutor(args.workers) as ex:
        res = list(ex.map(_task, *zip(*[(args.real, *j, scale) for j in jobs], strict=True)))
    for v in args.variant:
        for m in args.modes:
            rs = [r for r in res if r["variant"] == v and r["mode"] == m]
            full = next(r for r in rs if r["start"] is None)
            meds = [r["median_m"] for r in rs if r["start"] is not None]
            outs = (
                f"; outages median {np.median(meds):.3f} m [{', '.join(f'{x:.2f}' for x in meds)}]"
                if meds
                else ""
            )
            print(
                f"{v:>12} {m:>6}: x_c {full['x_c']:.3f} ± {full['x_c_sigma']:.3f} m, k "
                f"{1e3 * full['k']:+.1f} ± {1e3 * full['k_sigma']:.1f} ms, pitch centre "
                f"{full['d']:.3f} ± {full['d_sigma']:.3f} m, latency "
                f"{full['latency']:.3f} s{outs} {full.get('scales', '')}",
                flush=True,
            )


if __name__ == "__main__":
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    main()
