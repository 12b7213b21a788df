"""``gnss-ins tune`` on simulated city drives: from the shipped defaults, how close does it
get to the simulator-matched config (configs/smoother-sim.toml)?

For each seed (default 41, 42: never used while developing), a 600 s city drive is
simulated; tune runs from the shipped defaults (all parameters, 4 + 4 windows of 30 s);
then the shipped defaults, the tuned config and the simulator-matched config are each
smoothed once with the same held-out windows withheld and scored against the truth
(relative 10 s error, horizontal RMSE) and at the withheld fixes (the antenna's median error,
the prediction's median error, tune's score: the mean negative log-likelihood, and the
prediction's error/σ RMS).

    .venv/bin/python benchmarks/tune_sim.py [--seeds 41,42] [--workers 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from gnss_ins.config.smoother import SmootherConfig, load_smoother_config
from gnss_ins.runs.simulate import simulate_command
from gnss_ins.study.engine import LocalEngine
from gnss_ins.study.run import StudyOptions
from gnss_ins.study.spec import DriveSpec
from gnss_ins.tune.run import TuneOptions, held_out, run_tune, starting_config

SIM_CONFIG = Path(__file__).resolve().parents[1] / "configs" / "smoother-sim.toml"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="41,42")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--refine-runs", type=int, default=20)
    args = ap.parse_args()
    sim_cfg = load_smoother_config(SIM_CONFIG)
    keys = (
        "relative_10s_rms_m",
        "horizontal_rmse_m",
        "withheld_median_m",
        "prediction_median_m",
        "withheld_nll",
        "error_over_sigma_rms",
    )
    print(f"{'seed':>4} {'config':11s} " + " ".join(f"{k:>20s}" for k in keys))
    with tempfile.TemporaryDirectory() as tmp:
        for seed in (int(s) for s in args.seeds.split(",")):
            folder = Path(tmp) / f"city{seed}"
            simulate_command(folder, scenario="city", duration_s=args.duration, seed=seed)
            drive = folder / "drive.bag"
            start, origins = starting_config(SmootherConfig(), "default", None)
            opts = TuneOptions(
                StudyOptions(smoother=start),
                origins,
                refine_runs=args.refine_runs,
                truth=folder / "truth.csv",
            )
            t = time.perf_counter()
            res = run_tune([drive], opts, LocalEngine(args.workers))
            took = time.perf_counter() - t
            ds = DriveSpec((str(drive),), truth=str(folder / "truth.csv"))
            rows = {
                "defaults": res.held_out["start"],
                "tuned": res.held_out["tuned"],
                "sim-matched": held_out(ds, sim_cfg, opts.study, res.report),
            }
            for name, h in rows.items():
                d = h.to_dict()
                print(f"{seed:>4} {name:11s} " + " ".join(f"{d[k]:>20.3f}" for k in keys))
            chosen = ", ".join(
                f"{p.name} ×{2.718281828 ** res.search.best.get(p.name, 0):.2f}" for p in res.params
            )
            print(f"     tuned in {took:.0f} s, {res.search.runs} runs: {chosen}")


if __name__ == "__main__":
    main()
