"""The rear axle's slip: x_c and k on simulated city drives and on drive1.

Usage: python benchmarks/smoother_slip.py [--seeds 41,42] [--minutes 10] [--no-drive1]

Per seed, four 10-min ``city`` drives: rear-axle slip 0 and 0.03 s (``vehicle.rear_slip_s``),
each with every turn at 4.5 m/s (the stock scenario) and with turns at 3–7 m/s
(``scenario.city.turn_speed_max_mps``). Each is smoothed with the shipped defaults and with
``--noise auto``, with k estimated and with k held at 0 by its prior (σ 1e-6 s: the model
without the slip). Printed: x_c error ± σ, k ± σ and its error over σ. drive1 (real, the
magnetometer calibrated from the team's circles) the same way, without a truth.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from gnss_ins.calib.drive import calibrate_recording
from gnss_ins.config.calib import CalibConfig
from gnss_ins.config.common import Config
from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.config.smoother import SmootherConfig
from gnss_ins.factors.problem import MagModel
from gnss_ins.factors.residuals import SLIP, XC
from gnss_ins.io.load import load_recording
from gnss_ins.recording import Recording
from gnss_ins.sim.simulate import as_read, simulate
from gnss_ins.smoother.drive import mag_model_from, smooth_recording

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real" / "freecode23-2024-03-24"
SLIP_S = 0.03


def configs() -> dict[str, SmootherConfig]:
    d = SmootherConfig()
    auto = dataclasses.replace(d, noise=dataclasses.replace(d.noise, mode="auto"))
    out = {}
    for name, cfg in (("defaults", d), ("auto", auto)):
        out[name] = cfg
        held = dataclasses.replace(cfg.nhc, rear_slip_prior_sigma_s=1e-6)
        out[f"{name}, k held"] = dataclasses.replace(cfg, nhc=held)
    return out


def report(
    label: str, rec: Recording, truth: tuple[float, float] | None, mag: MagModel | None = None
) -> None:
    for name, cfg in configs().items():
        _, sol, _, _ = smooth_recording(rec, cfg, mag_model=mag)
        c, s = sol.calib, sol.sigma_calib
        if s is None:
            raise RuntimeError("the solve gave no marginals")
        text = f"{label:28s} {name:16s} x_c {c[XC]:.3f} ± {s[XC]:.3f} m"
        if truth is not None:
            text += f" (error {100 * (c[XC] - truth[0]):+5.1f} cm)"
        if not name.endswith("held"):
            text += f"  k {1000 * c[SLIP]:6.1f} ± {1000 * s[SLIP]:4.1f} ms"
            if truth is not None:
                text += f" ({(c[SLIP] - truth[1]) / s[SLIP]:+.2f}σ)"
        print(text, flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="41,42")
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--no-drive1", action="store_true")
    args = ap.parse_args()
    for seed in (int(s) for s in args.seeds.split(",") if s):
        for varied in (False, True):
            for slip in (0.0, SLIP_S):
                cfg = resolve_sim_config("city", duration_s=60.0 * args.minutes, seed=seed)
                city = cfg.scenario.city
                if varied:
                    city = dataclasses.replace(city, turn_speed_mps=3.0, turn_speed_max_mps=7.0)
                cfg = dataclasses.replace(
                    cfg,
                    vehicle=dataclasses.replace(cfg.vehicle, rear_slip_s=slip),
                    scenario=dataclasses.replace(cfg.scenario, city=city),
                )
                r = simulate(cfg)
                turns = "turns 3-7 m/s" if varied else "turns 4.5 m/s"
                label = f"city {seed}, slip {slip:g} s, {turns}"
                report(label, as_read(r), (r.params["x_c_m"], slip))
    if not args.no_drive1:
        circles = [REAL / "circles" / "circle_imu.bag", REAL / "circles" / "circle_gps.bag"]
        crec = load_recording(circles, require=("imu",))
        cal = calibrate_recording(
            crec, CalibConfig(), Config().stationary, [str(c) for c in circles]
        )
        rec = load_recording([REAL / "drive1" / "drive1.bag"])
        report("drive1", rec, None, mag_model_from(cal, SmootherConfig(), "circles"))


if __name__ == "__main__":
    main()
