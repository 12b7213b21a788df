"""Does the withheld-fix score rank noise models as the truth does? (issue 14)

On simulated city drives (default seeds 1-4: the development seeds), the shipped defaults,
the simulator-matched config (configs/smoother-sim.toml) and deliberately mis-set
variants of it are each smoothed with the same K outage windows withheld (tune's choosing
windows: :func:`gnss_ins.tune.run.folds`). Each is scored at the withheld fixes — the
antenna's median error (the old score), the model's prediction (track + bridged
Gauss-Markov error) median, its mean negative log-likelihood (tune's score) and RMS(r/σ)
— and against the truth (relative 10 s error, horizontal RMSE). A score fit for tuning
orders the configs as the truth columns do.

    .venv/bin/python benchmarks/withheld_score_ranking.py [--seeds 1,2,3,4] [--duration 600]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from gnss_ins.config.smoother import SmootherConfig, load_smoother_config
from gnss_ins.runs.simulate import simulate_command
from gnss_ins.study.run import StudyOptions
from gnss_ins.study.spec import DriveSpec
from gnss_ins.tune.run import folds, held_out
from gnss_ins.tune.space import config_at

SIM_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "smoother-sim.toml"
KEYS = (
    "withheld_median_m",
    "prediction_median_m",
    "withheld_nll",
    "error_over_sigma_rms",
    "relative_10s_rms_m",
    "horizontal_rmse_m",
)


def configs() -> dict[str, SmootherConfig]:
    sim = load_smoother_config(SIM_CONFIG)
    ln4 = 1.3862943611198906
    return {
        "defaults": SmootherConfig(),
        "sim-matched": sim,
        "sim gm σ/4": config_at(sim, {"gnss_gm_sigma": -ln4}),
        "sim gm τ/4": config_at(sim, {"gnss_gm_tau": -ln4}),
        "sim imu ×4": config_at(sim, {"imu_white": ln4}),
        "sim no gm": replace(sim, gnss=replace(sim.gnss, correlated=False)),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="1,2,3,4")
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--windows", type=int, default=4)
    args = ap.parse_args()
    cfgs = configs()
    print(f"{'seed':>4} {'config':12s} " + " ".join(f"{k:>20s}" for k in KEYS) + "  time_s")
    means: dict[str, list[list[float]]] = {n: [] for n in cfgs}
    with tempfile.TemporaryDirectory() as tmp:
        for seed in (int(s) for s in args.seeds.split(",")):
            folder = Path(tmp) / f"city{seed}"
            simulate_command(folder, scenario="city", duration_s=args.duration, seed=seed)
            drive = DriveSpec((str(folder / "drive.bag"),), truth=str(folder / "truth.csv"))
            choose = folds(drive, args.windows, 30.0)[0][0]  # one set of K windows
            for name, cfg in cfgs.items():
                t = time.perf_counter()
                d = held_out(drive, cfg, StudyOptions(smoother=cfg), [choose]).to_dict()
                took = time.perf_counter() - t
                row = [float(d[k]) for k in KEYS]
                means[name].append(row)
                print(
                    f"{seed:>4} {name:12s} "
                    + " ".join(f"{v:>20.3f}" for v in row)
                    + f"  {took:6.1f}",
                    flush=True,
                )
    print(f"{'mean':>4}")
    for name, rows in means.items():
        cols = [sum(r[i] for r in rows) / len(rows) for i in range(len(KEYS))]
        print(f"{'':>4} {name:12s} " + " ".join(f"{v:>20.3f}" for v in cols))


if __name__ == "__main__":
    main()
