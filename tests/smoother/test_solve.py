"""The solve's linear system against the cost it minimises, and its stop reasons."""

from __future__ import annotations

from pathlib import Path

import gtsam
import numpy as np
import pytest

from gnss_ins.graph.build import Problem, build_problem
from gnss_ins.io.load import load_recording
from gnss_ins.sim.run import resolve_sim_config
from gnss_ins.sim.simulate import simulate, write_simulation
from gnss_ins.smoother import solve as S  # noqa: N812 (the solve's names, as GTSAM's X, V)
from gnss_ins.smoother.config import load_smoother_config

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
