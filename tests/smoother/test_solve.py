"""The solve's linear system against the cost it minimises, and its stop reasons."""

from __future__ import annotations

import dataclasses
import json
import re
from collections.abc import Callable
from pathlib import Path

import gtsam
import numpy as np
import pytest

from gnss_ins.errors import SolverError
from gnss_ins.graph.build import Problem, build_problem
from gnss_ins.io.load import load_recording
from gnss_ins.recording import Recording
from gnss_ins.series import ImuSeries
from gnss_ins.sim.run import resolve_sim_config
from gnss_ins.sim.simulate import simulate, write_simulation
from gnss_ins.smoother import solve as S  # noqa: N812 (the solve's names, as GTSAM's X, V)
from gnss_ins.smoother.config import SmootherConfig, load_smoother_config
from gnss_ins.smoother.run import run_smooth, smooth_recording, solver_warnings

SIM_CFG = load_smoother_config(
    Path(__file__).resolve().parents[2] / "configs" / "smoother-sim.toml"
)

# Tangent directions per variable kind: (key maker, slice of its tangent, step scale).
KINDS = {
    "rotation": (S.X, slice(0, 3), 1e-3),
    "translation": (S.X, slice(3, 6), 0.1),
    "velocity": (S.V, slice(0, 3), 0.05),
    "accel bias": (S.B, slice(0, 3), 1e-2),
    "gyro bias": (S.B, slice(3, 6), 1e-4),
    "gnss error": (S.E, slice(0, 3), 0.1),
}
CALIB_KINDS = {
    "lever arm": (slice(0, 3), 0.05),
    "latency": (slice(3, 4), 0.01),
    "x_c": (slice(4, 5), 0.05),
    "mounting": (slice(5, 7), 1e-3),
    "hard iron": (slice(7, 9), 1e-7),
    "soft iron": (slice(9, 12), 1e-3),
}


@pytest.fixture(scope="module")
def problem(tmp_path_factory: pytest.TempPathFactory) -> Problem:
    root = tmp_path_factory.mktemp("grad")
    write_simulation(simulate(resolve_sim_config("city", duration_s=150.0, seed=4)), root)
    return build_problem(load_recording([root / "drive.bag"]), SIM_CFG, declination_deg=0.0)


def _direction(graph: S.DriveGraph, kind: str, rng: np.random.Generator) -> gtsam.VectorValues:
    """A random tangent direction that moves one kind of variable only."""
    n = graph.n
    parts = {"x": np.zeros((n, 6)), "v": np.zeros((n, 3)), "b": np.zeros((n, 6))}
    e = np.zeros((graph.gnss_states.size, 3))
    c = np.zeros(graph.problem.calib_prior.size)
    if kind in CALIB_KINDS:
        cols, scale = CALIB_KINDS[kind]
        c[cols] = rng.normal(0, scale, cols.stop - cols.start)
    else:
        key, cols, scale = KINDS[kind]
        target = e if key is S.E else parts[{S.X: "x", S.V: "v", S.B: "b"}[key]]
        target[:, cols] = rng.normal(0, scale, (len(target), cols.stop - cols.start))
    d = gtsam.VectorValues()
    for i in range(n):
        d.insert(S.X(i), parts["x"][i])
        d.insert(S.V(i), parts["v"][i])
        d.insert(S.B(i), parts["b"][i])
    for j, i in enumerate(graph.gnss_states.tolist()):
        d.insert(S.E(i), e[j])
    d.insert(S.C, c)
    return d


def _gradients(
    graph: S.DriveGraph, at: S.Iterate, used: np.ndarray
) -> dict[str, tuple[float, float]]:
    """Per kind of variable, along a random direction d: (the assembled linear system's
    gradient · d, the central difference of the total cost along d)."""
    lin = graph.linear_system(at)
    grad = lin.gradientAtZero()  # −Aᵀb: the gradient of the whitened cost, tangent space
    rng = np.random.default_rng(7)
    out = {}
    h = 3e-4
    for kind in [*KINDS, *CALIB_KINDS]:
        d = _direction(graph, kind, rng)
        up = graph.at(at.values.retract(d.scale(h)), used).cost
        dn = graph.at(at.values.retract(d.scale(-h)), used).cost
        out[kind] = (float(grad.dot(d)), (up - dn) / (2 * h))
    return out


def _mismatch(g: dict[str, tuple[float, float]]) -> dict[str, float]:
    """|model − numeric| in units of (3e-3 |numeric| + 2e-8): above 1 fails (the central
    difference's own error is ~1.5e-3 relative, its rounding ~1e-8)."""
    return {k: abs(m - n) / (3e-3 * abs(n) + 2e-8) for k, (m, n) in g.items()}


def test_gradient_equals_finite_difference_of_the_cost(problem: Problem) -> None:
    """At the initial point and at the converged one, for every kind of variable: the
    assembled linear system's gradient is the derivative of the total cost (GTSAM's factors
    and the project's robust rows together). Measured worst: 0.02 of the bound initially,
    0.5 converged; without the GNSS rows' velocity and bias blocks the converged velocity
    gradient is 5e-5 against a true 0.07 (350 times the bound)."""
    graph = S.DriveGraph(problem, SIM_CFG)
    used = problem.fix_used.copy()
    start = graph.at(S.initial_values(problem, SIM_CFG), used)
    initial = _mismatch(_gradients(graph, start, used))
    assert max(initial.values()) < 1.0, initial
    lm = S.levenberg_marquardt(graph, start.values, used, lambda _l: None)
    assert lm.stop_reason.startswith("converged")
    assert np.abs(_gradients(graph, lm.final, lm.fix_used)["velocity"][1]) < 1e-3  # at a minimum
    final = _mismatch(_gradients(graph, lm.final, lm.fix_used))
    assert max(final.values()) < 1.0, final


@pytest.fixture(scope="module")
def short_drive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("short")
    write_simulation(simulate(resolve_sim_config("city", duration_s=120.0, seed=3)), root)
    return root / "drive.bag"


def _with_accel(bag: Path, change: Callable[[np.ndarray], None]) -> Recording:
    rec = load_recording([bag])
    imu = rec.imu
    assert imu is not None
    accel = imu.accel_mps2.copy()
    change(accel)
    return dataclasses.replace(rec, imu=ImuSeries(imu.stamp_ns, accel, imu.gyro_radps))


def test_a_converged_drive_says_why_it_stopped(short_drive: Path, tmp_path: Path) -> None:
    res = run_smooth([short_drive], tmp_path / "run", baseline=False)
    s = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert s["converged"] and s["stop_reason"] in S.STOP_REASONS[:3]
    assert not any("did not converge" in w for w in s["warnings"])
    assert s["stop_reason"] in (tmp_path / "run" / "report.html").read_text()
    assert res.solution.iterations < 15


def test_the_iteration_limit_is_a_warning(
    short_drive: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from gnss_ins.cli import main

    cfg = tmp_path / "s.toml"
    cfg.write_text("[solver]\nmax_iterations = 2\n")
    out = tmp_path / "run"
    args = ["smooth", str(short_drive), "-o", str(out), "--smoother-config", str(cfg)]
    assert main([*args, "--no-baseline", "--quiet"]) == 0
    printed = capsys.readouterr().out
    s = json.loads((out / "summary.json").read_text())
    assert s["stop_reason"] == S.ITERATION_LIMIT and not s["converged"] and s["iterations"] == 2
    assert s["warnings"][0].startswith("the solve did not converge (iteration limit")
    assert "(iteration limit" in printed and "warning: the solve did not converge" in printed


def test_a_drive_that_cannot_converge(short_drive: Path) -> None:
    """Ten accelerometer samples of ±1e6 m/s²: no trajectory fits both the IMU and the
    fixes; the solve runs to its limit and says so (a warning, not a silent number)."""

    def absurd(a: np.ndarray) -> None:
        a[1000:1010] = np.where(np.arange(10)[:, None] % 2, 1e6, -1e6)

    rec = _with_accel(short_drive, absurd)
    cfg = dataclasses.replace(
        SmootherConfig(), solver=dataclasses.replace(SmootherConfig().solver, max_iterations=15)
    )
    _, sol, _, _ = smooth_recording(rec, cfg, declination_deg=0.0)
    assert sol.stop_reason == S.ITERATION_LIMIT and not sol.converged
    assert solver_warnings(sol)


def test_a_stalled_solve_is_a_warning(short_drive: Path) -> None:
    """With every tolerance off the solve can only end where no step lowers the cost (the
    gradient test off too: a negative tolerance never passes)."""
    rec = load_recording([short_drive])
    zero = dataclasses.replace(
        SmootherConfig().solver,
        relative_tolerance=0.0,
        step_tolerance=0.0,
        gradient_tolerance=-1.0,
    )
    _, sol, _, _ = smooth_recording(
        rec, dataclasses.replace(SmootherConfig(), solver=zero), declination_deg=0.0
    )
    assert sol.stop_reason == S.STALLED and not sol.converged
    assert "stalled" in solver_warnings(sol)[0]
    assert sol.iterations < 40


def test_non_finite_imu_samples_give_one_line(short_drive: Path) -> None:
    def nan(a: np.ndarray) -> None:
        a[1000:1010] = np.nan

    rec = _with_accel(short_drive, nan)
    with pytest.raises(SolverError) as info:
        smooth_recording(rec, SmootherConfig(), declination_deg=0.0)
    text = str(info.value)
    assert "\n" not in text and "GTSAM" not in text and "Indeterminant" not in text
    assert re.search(r"singular near the [\w ]+ of state 2[45] \(2[45]\.\d s after", text), text
    assert "absurd IMU samples" in text and "not finite" in text


def test_gtsam_indeterminate_text_becomes_the_state_and_the_cause(problem: Problem) -> None:
    graph = S.DriveGraph(problem, SIM_CFG)
    key = S.V(17)
    gtsam_text = (
        f"\nIndeterminant linear system detected while working near variable\n{key} "
        "(Symbol: v17).\n\nThrown when a linear system is ill-posed.  The most common cause "
        "for this\nerror is having underconstrained variables.\n"
    )
    err = graph.indeterminate(RuntimeError(gtsam_text), "system of the marginals")
    assert isinstance(err, SolverError) and "\n" not in str(err)
    t = problem.t_s[17]
    assert f"near the velocity of state 17 ({t:.1f} s after the first IMU sample)" in str(err)


def test_solve_leaves_the_problem_as_it_was(problem: Problem) -> None:
    """Solving twice gives the same answer: the solve changes nothing it was given."""
    before = problem.fix_used.copy()
    cfg = dataclasses.replace(SIM_CFG, solver=dataclasses.replace(SIM_CFG.solver, marginals=False))
    a = S.solve(problem, cfg)
    b = S.solve(problem, cfg)
    assert np.array_equal(problem.fix_used, before)
    assert a.fix_rejected.any()  # the cold-start fixes: rejected inside the solve
    assert np.array_equal(a.fix_rejected, b.fix_rejected) and np.array_equal(a.p, b.p)
