"""The smoother's prediction of its withheld fixes (track + bridged Gauss-Markov error, σ
from the joint marginal) on a simulated drive: the score ranks noise models as the truth
does, and its σ describe its errors."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gnss_ins.config.smoother import SmootherConfig, load_smoother_config
from gnss_ins.runs.simulate import simulate_command
from gnss_ins.smoother.drive import smooth_recording
from gnss_ins.smoother.predict import withheld_predictive
from gnss_ins.study.spec import DriveSpec
from gnss_ins.study.tasks import Drive, load_drive, smoother_withheld
from gnss_ins.tune.run import folds
from gnss_ins.tune.space import config_at

Solved = tuple[Any, Any]  # (Problem, Solution) of smooth_recording

SIM_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "smoother-sim.toml"


@pytest.fixture(scope="module")
def city(tmp_path_factory: pytest.TempPathFactory) -> tuple[Drive, list[tuple[float, float]]]:
    root = tmp_path_factory.mktemp("sim") / "city"
    simulate_command(root, scenario="city", duration_s=600.0, seed=3)
    spec = DriveSpec((str(root / "drive.bag"),), truth=str(root / "truth.csv"))
    choose = folds(spec, 4, 30.0)[0][0]
    return load_drive(spec), choose


@pytest.fixture(scope="module")
def sim_solved(city: tuple[Drive, list[tuple[float, float]]]) -> Solved:
    """The drive smoothed with the sim-matched config, the first fold withheld (read only)."""
    drive, windows = city
    pb, sol, _, _ = smooth_recording(drive.rec, load_smoother_config(SIM_CONFIG), outages_s=windows)
    return pb, sol


@pytest.mark.slow
def test_the_score_prefers_the_simulator_matched_noise_model(
    city: tuple[Drive, list[tuple[float, float]]], sim_solved: Solved
) -> None:
    """Measured (benchmarks/withheld_score_ranking.py, seed 3): NLL sim-matched 2.27,
    the shipped σ as written 2.49, GM σ/4 3.97, no GM 5.93 — the truth's order (rel. 10 s
    error 0.20, 0.65, 0.34, 0.52 m); the antenna's median error puts the sim-matched config
    last but one. The default (the shipped σ scaled by --noise auto) 2.26."""
    drive, windows = city
    sim = load_smoother_config(SIM_CONFIG)
    shipped = SmootherConfig()
    cfgs = {
        "sim": sim,
        "config": dataclasses.replace(
            shipped, noise=dataclasses.replace(shipped.noise, mode="config")
        ),
        "defaults": shipped,
        "gm_sigma/4": config_at(sim, {"gnss_gm_sigma": -math.log(4.0)}),
    }
    scores = {}
    for name, cfg in cfgs.items():
        if name == "sim":  # the module's: the same config and windows
            pb, sol = sim_solved
        else:
            pb, sol, _, _ = smooth_recording(drive.rec, cfg, outages_s=windows)
        scores[name] = smoother_withheld(drive, pb, sol, drive.withheld(tuple(windows)))
    nll = {k: s.nll for k, s in scores.items()}
    assert nll["sim"] < nll["config"] - 0.1
    assert nll["defaults"] < nll["config"] - 0.1  # auto: from the shipped σ near the sim's
    assert nll["sim"] < nll["gm_sigma/4"] - 0.5
    assert 0.7 < scores["sim"].sigma_ratio_rms < 1.1  # measured 0.87
    assert scores["gm_sigma/4"].sigma_ratio_rms > 1.4  # overconfident: measured 1.80
    assert scores["sim"].n == 120


def test_the_joint_sigma_is_below_the_position_marginal_where_fixes_are_withheld(
    city: tuple[Drive, list[tuple[float, float]]], sim_solved: Solved
) -> None:
    """At the withheld fixes the position and the two error states the bridge uses are
    anti-correlated (only their sum is measured at the seen fixes): the σ of the sum is
    smaller than the position's; elsewhere the position's σ is kept."""
    drive, windows = city
    cfg = load_smoother_config(SIM_CONFIG)
    pb, sol = sim_solved  # smooth_recording(drive.rec, cfg, outages_s=windows)
    pr = withheld_predictive(pb, sol)
    assert pr is not None and pr.gm is not None and sol.sigma_p is not None
    w = pb.fix_withheld
    ratio = pr.track_sigma_en_m[w] / sol.sigma_p[w, :2]
    assert np.all(ratio < 1.0) and np.median(ratio) < 0.9
    np.testing.assert_array_equal(pr.track_sigma_en_m[~w], sol.sigma_p[~w, :2])
    assert len(pr.gm.stamp_ns) == int(sol.fix_used.sum())
    no_marginals = replace(cfg, solver=replace(cfg.solver, marginals=False))
    pb0, sol0, _, _ = smooth_recording(drive.rec, no_marginals, outages_s=windows)
    assert withheld_predictive(pb0, sol0) is None
