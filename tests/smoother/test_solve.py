"""The solve's linear system against the cost it minimises, and its stop reasons."""

from __future__ import annotations

import dataclasses
import json
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from gnss_ins.config.sim import resolve_sim_config
from gnss_ins.config.smoother import SmootherConfig, load_smoother_config
from gnss_ins.errors import SolverError
from gnss_ins.factors.problem import Problem, build_problem
from gnss_ins.factors.residuals import (
    ACCEL_SCALE,
    ARM,
    HARD,
    LATENCY,
    MOUNT,
    SLIP,
    SOFT,
    XC,
)
from gnss_ins.io.load import load_recording
from gnss_ins.recording import Recording
from gnss_ins.runs.smooth import run_smooth
from gnss_ins.series import ImuSeries
from gnss_ins.sim.simulate import simulate, write_simulation
from gnss_ins.smoother import solve as S  # noqa: N812 (the solve's names, as GTSAM's X, V)
from gnss_ins.smoother.drive import smooth_recording, solver_warnings
from gnss_ins.smoother.linear import (
    BLOCK_RHS,
    Layout,
    Normal,
    RowBlock,
    ridged_covariance,
    sparse_rows,
)

SIM_CFG = load_smoother_config(
    Path(__file__).resolve().parents[2] / "configs" / "smoother-sim.toml"
)

# Tangent directions per variable kind: (first column of the state block, width, scale).
KINDS = {
    "rotation": (0, 3, 1e-3),
    "translation": (3, 3, 0.1),
    "velocity": (6, 3, 0.05),
    "accel bias": (9, 3, 1e-2),
    "gyro bias": (12, 3, 1e-4),
    "gnss error": (15, 3, 0.1),
}
CALIB_KINDS = {
    "lever arm": (ARM, 0.05),
    "latency": (slice(LATENCY, LATENCY + 1), 0.01),
    "x_c": (slice(XC, XC + 1), 0.05),
    "mounting": (MOUNT, 1e-3),
    "hard iron": (HARD, 1e-7),
    "soft iron": (SOFT, 1e-3),
    "rear slip": (slice(SLIP, SLIP + 1), 0.01),
    "accel scale": (ACCEL_SCALE, 1e-3),
}


@pytest.fixture(scope="module")
def problem(tmp_path_factory: pytest.TempPathFactory) -> Problem:
    root = tmp_path_factory.mktemp("grad")
    write_simulation(simulate(resolve_sim_config("city", duration_s=150.0, seed=4)), root)
    return build_problem(load_recording([root / "drive.bag"]), SIM_CFG, declination_deg=0.0)


@pytest.fixture(scope="module")
def solved(problem: Problem) -> S.Solution:
    """``problem`` solved with the sim-matched config, no marginals (shared: read only)."""
    base = dataclasses.replace(SIM_CFG, solver=dataclasses.replace(SIM_CFG.solver, marginals=False))
    return S.solve(problem, base)


def _direction(graph: S.DriveGraph, kind: str, rng: np.random.Generator) -> np.ndarray:
    """A random tangent direction (the linear system's layout) moving one kind only."""
    L = graph.layout
    d = np.zeros(L.size)
    if kind in CALIB_KINDS:
        cols, scale = CALIB_KINDS[kind]
        d[L.n_state + cols.start : L.n_state + cols.stop] = rng.normal(
            0, scale, cols.stop - cols.start
        )
    else:
        lo, width, scale = KINDS[kind]
        d[: L.n_state].reshape(L.n, L.s)[:, lo : lo + width] = rng.normal(0, scale, (L.n, width))
    return d


def _gradients(graph: S.DriveGraph, at: S.Iterate) -> dict[str, tuple[float, float]]:
    """Per kind of variable, along a random direction d: (the assembled linear system's
    gradient · d, the central difference of the total cost along d)."""
    at, normal = graph.normal(at)
    grad = -normal.g  # −Aᵀb: the gradient of the whitened cost, tangent space
    rng = np.random.default_rng(7)
    out = {}
    h = 3e-4
    for kind in [*KINDS, *CALIB_KINDS]:
        d = _direction(graph, kind, rng)
        up = graph.retract(at, h * d, at.fix_used).cost
        dn = graph.retract(at, -h * d, at.fix_used).cost
        out[kind] = (float(grad @ d), (up - dn) / (2 * h))
    return out


def _mismatch(g: dict[str, tuple[float, float]], floor: float = 2e-8) -> dict[str, float]:
    """|model − numeric| in units of (3e-3 |numeric| + floor): above 1 fails (the central
    difference's own error is ~1.5e-3 relative, its rounding ~1e-8)."""
    return {k: abs(m - n) / (3e-3 * abs(n) + floor) for k, (m, n) in g.items()}


def test_gradient_equals_finite_difference_of_the_cost(problem: Problem) -> None:
    """At the initial point and at the converged one, for every kind of variable: the
    assembled linear system's gradient is the derivative of the total cost (GTSAM's factors,
    the numpy priors and chain, and the project's robust rows together). Measured worst:
    0.36 of the bound initially; converged (11 iterations, the magnetometer's rows with the
    loss's curvature from the 5th: :data:`~gnss_ins.smoother.solve.CURVATURE_FROM`), where
    the gradients are 1e-8-1e-3 of the initial ones, 0.005 of a bound with a 5e-8 floor;
    without the GNSS rows' velocity and bias blocks the converged velocity gradient was
    5e-5 against a true 0.07 (350 times; measured before the curvature switch)."""
    graph = S.DriveGraph(problem, SIM_CFG)
    start = graph.start_iterate(problem.fix_used)
    g0 = _gradients(graph, start)
    initial = _mismatch(g0)
    assert max(initial.values()) < 1.0, initial
    lm = S.levenberg_marquardt(graph, start, lambda _l: None)
    assert lm.stop_reason.startswith("converged")
    g1 = _gradients(graph, lm.final)
    # at a minimum: along the velocities the derivative fell ×1e-8 (1.1e-8 of the start's),
    # and a Gauss-Newton step of the reweighted rows, linearised again there, would gain
    # 3.2e-7 of the cost (the solver's zero gradient: below gradient_tolerance, 1e-6)
    assert abs(g1["velocity"][1]) < 1e-7 * abs(g0["velocity"][1])
    graph.curvature = False
    _, normal = graph.normal(graph.at(lm.final.point, lm.fix_used, jacobians=True))
    gain = S._gauss_newton_decrease(normal)
    assert gain < SIM_CFG.solver.gradient_tolerance * lm.final.cost
    final = _mismatch(g1, floor=5e-8)
    assert max(final.values()) < 1.0, final


def test_the_normal_equations_are_the_rows_products(problem: Problem) -> None:
    """The block sums (normal equations, band, border) equal AᵀA and Aᵀb of the same rows
    as one sparse matrix; the damped step solves (AᵀA + λ diag AᵀA) δ = Aᵀb; the covariance
    blocks are those of (AᵀA)⁻¹, and so is the factor's log-determinant; the normal
    equations of two sets of rows add up to those of both."""
    graph = S.DriveGraph(problem, SIM_CFG)
    _, normal = graph.normal(graph.start_iterate(problem.fix_used))
    A, b = sparse_rows(graph.layout, normal.rows)
    N = (A.T @ A).toarray()
    x = np.random.default_rng(3).normal(size=graph.layout.size)
    np.testing.assert_allclose(normal.multiply(x), N @ x, rtol=1e-9, atol=1e-9 * np.abs(N).max())
    np.testing.assert_allclose(normal.g, A.T @ b, rtol=1e-9, atol=1e-6)
    assert normal.half_bb == pytest.approx(0.5 * float(b @ b), rel=1e-12)
    step, predicted = normal.step(1e-3)
    lhs = (N + 1e-3 * np.diag(np.diag(N))) @ step
    np.testing.assert_allclose(lhs, normal.g, rtol=1e-7, atol=1e-7 * np.abs(normal.g).max())
    assert predicted == pytest.approx(normal.half_bb - normal.error(step), rel=1e-6)
    fac = normal.factor(0.0)
    assert fac.log_det() == pytest.approx(np.linalg.slogdet(N)[1], rel=1e-9)
    half = len(normal.rows) // 2  # the normal equations of two sets of rows add up
    both = Normal.of(graph.layout, normal.rows[:half]).plus(
        Normal.of(graph.layout, normal.rows[half:])
    )
    np.testing.assert_allclose(both.band(), normal.band(), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(both.g, normal.g, rtol=1e-12, atol=1e-12)
    assert both.half_bb == pytest.approx(normal.half_bb, rel=1e-12)
    cov = fac.covariance()
    d = np.sqrt(np.diag(N))  # the reference inverse in the same (Jacobi) scaling
    inv = np.linalg.inv(N / np.outer(d, d)) / np.outer(d, d)
    s, ns = graph.layout.s, graph.layout.n_state
    for k in (0, 17, graph.n - 1):
        block = inv[k * s : (k + 1) * s, k * s : (k + 1) * s]
        np.testing.assert_allclose(cov.state[k], block, rtol=1e-5, atol=1e-6 * np.abs(block).max())
        if k + 1 < graph.n:  # state k against k + 1
            block = inv[k * s : (k + 1) * s, (k + 1) * s : (k + 2) * s]
            np.testing.assert_allclose(
                cov.state_next[k], block, rtol=1e-5, atol=1e-6 * np.abs(block).max()
            )
        np.testing.assert_allclose(
            # measured 7e-6 at E_z × arm z: a pair only whose sum is seen (condition ~1e10);
            # 6.6e-5 at b_a,z × arm z (3e-7, 6 % of the block's largest): the z scale and
            # the z bias are one effective bias but for the walk and f̄'s changes
            cov.state_calib[k],
            inv[k * s : (k + 1) * s, ns:],
            rtol=3e-5,
            atol=3e-6 * np.abs(inv[k * s : (k + 1) * s, ns:]).max(),
        )
    np.testing.assert_allclose(
        np.diag(cov.calib), np.diag(inv[ns:, ns:]), rtol=3e-5
    )  # arm z: 1.6e-5
    # Σ aᵢᵀΣaᵢ over some of the rows: the trace of the inverse against their AᵀA (3e-11)
    some = [blk for blk in normal.rows if blk.group in ("nhc", "mag")]
    A_some, _ = sparse_rows(graph.layout, some)
    want = float(np.sum(inv * (A_some.T @ A_some).toarray()))
    assert cov.hat_trace(some) == pytest.approx(want, rel=1e-10)
    # off the diagonal in units of the σ products (correlations): 1.4e-4 relative at
    # entries of 1e-9..4e-8, 4e-6 of their σ products (the scale with bias and arm)
    sd = np.sqrt(np.diag(inv[ns:, ns:]))
    np.testing.assert_allclose(
        cov.calib / np.outer(sd, sd), inv[ns:, ns:] / np.outer(sd, sd), rtol=0, atol=2e-5
    )


def test_the_curvature_rows_change_the_model_not_the_gradient_nor_the_marginals(
    problem: Problem,
) -> None:
    """Near the minimum the magnetometer's rows carry the Cauchy loss's own curvature
    (rows.py): the gradient is the reweighted rows' (to rounding), each row's curvature
    max(ρ'', ¼w) is at most its weight w and below it in the loss's tails (this drive,
    solved with the declination at 0 instead of −14°, has many there), and the system the
    solve returns for the marginals is the reweighted rows' — the blocks swapped in the
    normal equations as if summed from those rows."""
    graph = S.DriveGraph(problem, SIM_CFG)
    lm = S.levenberg_marquardt(graph, graph.start_iterate(problem.fix_used), lambda _l: None)
    assert graph.curvature  # switched on during the solve
    at = graph.at(lm.final.point, lm.fix_used, jacobians=True)
    _, curved = graph.normal(at)
    ((used, plain),) = at.evaluation.swaps
    assert used.group == plain.group == "mag" and used in curved.rows
    graph.curvature = False
    _, reweighted = graph.normal(graph.at(lm.final.point, lm.fix_used, jacobians=True))
    # the gradient: 1.4e-14 of its largest entry
    np.testing.assert_allclose(curved.g, reweighted.g, rtol=0, atol=1e-13 * np.abs(curved.g).max())
    ratio = (used.A[:, 0, :] ** 2).sum(axis=1) / (plain.A[:, 0, :] ** 2).sum(axis=1)  # c / w
    assert ratio.max() <= 1.0 + 1e-12 and ratio.min() == pytest.approx(0.25)
    assert np.mean(ratio < 0.99) > 0.5  # many rows in the tails (measured 87 %)
    swapped = graph.reweighted(at, curved)
    for name in ("T_diag", "T_next", "B", "Dc", "g"):
        a, b = getattr(swapped, name), getattr(reweighted, name)
        # measured: 1e-20 of the largest entry, or less
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-15 * np.abs(b).max(), err_msg=name)
    assert swapped.half_bb == pytest.approx(reweighted.half_bb, rel=1e-12)
    kept = lm.normal  # what the marginals were taken from
    np.testing.assert_allclose(
        kept.band(), reweighted.band(), rtol=0, atol=1e-15 * np.abs(reweighted.band()).max()
    )


def test_the_damped_step_does_not_depend_on_the_units(problem: Problem) -> None:
    """Marquardt's damping: the hard iron in µT instead of tesla (its Jacobian columns
    × 1e-6, the unknown × 1e6) gives the same step, unknown for unknown, at any λ."""
    graph = S.DriveGraph(problem, SIM_CFG)
    _, normal = graph.normal(graph.start_iterate(problem.fix_used))
    L = graph.layout
    hard = L.n_state + 7 + np.arange(2)
    k = 1e-6
    rows = []
    for blk in normal.rows:
        if blk.A_calib is not None:
            Ac = blk.A_calib.copy()
            Ac[:, :, np.isin(blk.calib_columns(L.c), [7, 8])] *= k
            blk = dataclasses.replace(blk, A_calib=Ac)
        rows.append(blk)
    micro = Normal.of(L, rows)
    for lam in (1e-5, 1e-2, 10.0):
        d_t, _ = normal.step(lam)
        d_u, _ = micro.step(lam)
        d_u[hard] *= k  # back to tesla
        np.testing.assert_allclose(d_u, d_t, rtol=1e-6, atol=1e-9 * np.abs(d_t).max())


def test_an_undetermined_unknown_is_named_not_raised() -> None:
    """Two unknowns only their sum is measured of: the undamped system is singular; the
    marginals come from the ridge and both are named undetermined (VIF), the others not."""
    layout = Layout(3, 15, 2)
    rng = np.random.default_rng(0)
    A = rng.normal(size=(3, 20, 15))
    A[:, :, 4] = A[:, :, 3]  # columns 3 and 4 of every state: only their sum is seen
    Ac = rng.normal(size=(3, 20, 2))
    rows = [RowBlock("prior", np.arange(3), A, rng.normal(size=(3, 20)), A_calib=Ac)]
    normal = Normal.of(layout, rows)
    fac, ridge = S.undamped_factor(normal)
    assert ridge > 0
    bad = ridged_covariance(normal, fac, ridge).undetermined
    expect = np.zeros(47, dtype=bool)
    expect[[3, 4, 18, 19, 33, 34]] = True
    np.testing.assert_array_equal(bad, expect)


def _chain_rows(alone: np.ndarray) -> tuple[Layout, list[RowBlock]]:
    """120 states of 15 unknowns: ``alone`` (n, k, 15) each state's own rows, the first
    unknown of each state tied to the next state's to 1e-5, and one calibration unknown known
    to 1 (as the positions of dense states are tied by the IMU and known by the fixes)."""
    n, s = alone.shape[0], alone.shape[2]
    chain = -np.eye(s)[0][None, None, :] / 1e-5 * np.ones((n - 1, 1, 1))
    rows = [
        RowBlock("prior", np.arange(n), alone, np.zeros(alone.shape[:2])),
        RowBlock("prior", np.arange(n - 1), chain, np.zeros((n - 1, 1)), A_next=-chain),
        RowBlock(
            "prior",
            np.zeros(1, np.intp),
            np.zeros((1, 1, s)),
            np.ones((1, 1)),
            A_calib=np.ones((1, 1, 1)),
        ),
    ]
    return Layout(n, s, 1), rows


def test_tightly_chained_unknowns_are_determined() -> None:
    """Unknowns tied to their neighbours to 1e-5 and each known to 1 alone (as the positions
    of dense states are by the IMU and the fixes): their VIF is large (1.6e8 inside the
    chain, above the old rule's 1e8) but they are determined: none undetermined, the σ that
    of the dense inverse."""
    n, s = 120, 15
    layout, rows = _chain_rows(np.broadcast_to(np.eye(s), (n, s, s)).copy())
    normal = Normal.of(layout, rows)
    fac, ridge = S.undamped_factor(normal)
    cov = ridged_covariance(normal, fac, ridge)
    x = np.arange(n) * s
    assert ridge == 0.0 and cov.vif[x].max() > 1e8
    assert not cov.undetermined.any()
    A_dense = sparse_rows(layout, rows)[0].toarray()[:, x]
    want = np.diag(np.linalg.inv(A_dense.T @ A_dense))
    np.testing.assert_allclose(cov.state[:, 0, 0], want, rtol=1e-5)  # cond 4e10: 7e-7 seen


def test_a_weak_chain_beside_an_undetermined_unknown() -> None:
    """The chain above beside a column nothing touches (the last of each state: the system
    singular, so the marginals need a ridge): the untouched unknowns are undetermined, the
    chain's are not, though the ridge moves their variance by 2 % (measured)."""
    n, s = 120, 15
    alone = np.zeros((n, s - 1, s))
    alone[:, :, : s - 1] = np.eye(s - 1)  # every unknown but the last known to 1 alone
    layout, rows = _chain_rows(alone)
    normal = Normal.of(layout, rows)
    fac, ridge = S.undamped_factor(normal)
    cov = ridged_covariance(normal, fac, ridge)
    x = np.arange(n) * s
    assert ridge > 0 and cov.ridge_share is not None
    assert 0.005 < cov.ridge_share[x].max() < 0.05  # the ridge's share of the chain's
    bad = cov.undetermined
    assert not bad[x].any() and bad[x + s - 1].all() and bad.sum() == n


def test_every_stop_reason_is_reached(problem: Problem, solved: S.Solution) -> None:
    """Each stop reason from a configuration that must reach it first."""
    base = dataclasses.replace(SIM_CFG, solver=dataclasses.replace(SIM_CFG.solver, marginals=False))

    def stop(**solver: float) -> S.Solution:
        cfg = dataclasses.replace(base, solver=dataclasses.replace(base.solver, **solver))
        return S.solve(problem, cfg)

    assert stop(relative_tolerance=0.5).stop_reason == S.CONVERGED_COST
    assert stop(step_tolerance=1e12, relative_tolerance=1e-15).stop_reason == S.CONVERGED_STEP
    sol = stop(max_iterations=1)
    assert sol.stop_reason == S.ITERATION_LIMIT and sol.iterations == 1
    # From the solution with the cost and step tests off: nothing is left to gain.
    done = solved  # S.solve(problem, base), the module's
    cfg = dataclasses.replace(
        base, solver=dataclasses.replace(base.solver, relative_tolerance=0.0, step_tolerance=0.0)
    )
    again = S.solve(problem, cfg, start=done.point)
    assert again.stop_reason in (S.CONVERGED_GRADIENT, S.STALLED)
    assert again.final_cost == pytest.approx(done.final_cost, rel=1e-6)


def test_a_large_damping_is_not_a_zero_gradient(problem: Problem, solved: S.Solution) -> None:
    """Five iterations in (the cost still falling), at λ = lambda_max the damped model
    predicts almost nothing (≈ ‖g‖²/λ): the old test took that for a zero gradient. The
    gradient test looks at the undamped step, so the solve goes on to the solution."""
    base = dataclasses.replace(SIM_CFG, solver=dataclasses.replace(SIM_CFG.solver, marginals=False))
    early = S.solve(
        problem,
        dataclasses.replace(base, solver=dataclasses.replace(base.solver, max_iterations=5)),
    )
    heavy = dataclasses.replace(base, solver=dataclasses.replace(base.solver, initial_lambda=1e5))
    graph = S.DriveGraph(problem, heavy, early.point)
    start = graph.start_iterate(early.fix_used)
    _, normal = graph.normal(start)
    tol = base.solver.gradient_tolerance * start.cost
    assert normal.step(1e5)[1] < tol  # what the old test took for a zero gradient
    assert S._gauss_newton_decrease(normal) > 100 * tol  # the gradient is not zero
    lm = S.levenberg_marquardt(graph, start, lambda _l: None)
    ref = solved  # S.solve(problem, base), the module's
    assert lm.stop_reason != S.CONVERGED_GRADIENT or lm.iterations > 1
    assert lm.final.cost == pytest.approx(ref.final_cost, rel=1e-4)


def test_a_fix_left_out_that_fits_comes_back(problem: Problem, solved: S.Solution) -> None:
    """A warm start that leaves out good fixes (as a solve that rejected them early would):
    the gross-error test at the settled point finds them consistent and uses them again."""
    base = dataclasses.replace(SIM_CFG, solver=dataclasses.replace(SIM_CFG.solver, marginals=False))
    ref = solved  # S.solve(problem, base), the module's
    good = np.flatnonzero(ref.fix_used)[40:45]
    graph = S.DriveGraph(problem, base)
    start = graph.start_iterate(ref.fix_used & ~np.isin(np.arange(graph.n), good))
    lm = S.levenberg_marquardt(graph, start, lambda _l: None)
    assert lm.readmitted >= 5 and lm.fix_used[good].all()
    np.testing.assert_array_equal(lm.fix_rejected, ref.fix_rejected)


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
    args = ["smooth", str(short_drive), "-o", str(out), "--config", str(cfg)]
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


def test_a_singular_column_becomes_the_state_and_the_cause(problem: Problem) -> None:
    graph = S.DriveGraph(problem, SIM_CFG)
    column = 17 * graph.layout.s + 7  # velocity y of state 17
    err = graph.indeterminate(column, "system of the marginals")
    assert isinstance(err, SolverError) and "\n" not in str(err)
    t = problem.t_s[17]
    assert f"near the velocity of state 17 ({t:.1f} s after the first IMU sample)" in str(err)
    calib = graph.indeterminate(graph.layout.n_state + 4, "linear system of the solve")
    assert "near the calibration's x_c_m" in str(calib)


def test_solve_leaves_the_problem_as_it_was(problem: Problem) -> None:
    """Solving twice gives the same answer: the solve changes nothing it was given."""
    before = problem.fix_used.copy()
    cfg = dataclasses.replace(SIM_CFG, solver=dataclasses.replace(SIM_CFG.solver, marginals=False))
    a = S.solve(problem, cfg)
    b = S.solve(problem, cfg)
    assert np.array_equal(problem.fix_used, before)
    assert a.fix_rejected.any()  # the cold-start fixes: rejected inside the solve
    assert np.array_equal(a.fix_rejected, b.fix_rejected) and np.array_equal(a.p, b.p)


@pytest.mark.parametrize(
    ("duration_s", "mode", "outage"),
    [
        (180.0, "auto", None),  # the sim-matched config under auto: marginals singular before
        (300.0, "config", (30.0, 300.0)),  # GNSS in the first 30 s only
    ],
)
def test_an_awkward_drive_returns_its_solution_and_its_sigma(
    tmp_path: Path, duration_s: float, mode: str, outage: tuple[float, float] | None
) -> None:
    """Drives whose marginals GTSAM found singular (or that barely constrain the states)
    return their solution; every σ is a number or named undetermined, never an error."""
    write_simulation(simulate(resolve_sim_config("city", duration_s=duration_s, seed=5)), tmp_path)
    cfg = dataclasses.replace(SIM_CFG, noise=dataclasses.replace(SIM_CFG.noise, mode=mode))
    # the declination from the WMM, as `smooth` does (the sim's is -14°); the drive with GNSS
    # in its first 30 s takes 14 iterations (40 is the limit)
    rec = load_recording([tmp_path / "drive.bag"])
    _, sol, _, _ = smooth_recording(rec, cfg, outages_s=[outage] if outage else None)
    assert sol.converged and sol.sigma_p is not None and sol.sigma_calib is not None
    assert np.isfinite(sol.sigma_p).all() and not sol.undetermined
    if outage is not None:  # the σ grows through the 270 s without GNSS (measured 1.7 → 4.6 m)
        assert sol.sigma_p[-1, :2].max() > 2.5 * sol.sigma_p[10, :2].max()


def test_a_20_hz_receiver_under_noise_auto_has_every_sigma(tmp_path: Path) -> None:
    """Fixes at 20 Hz (states at 6.67 Hz, gnss.max_rate_hz), the default config, ``--noise
    auto``: the positions' VIF passes 1e8 (tied to each other by the IMU to a millimetre; a
    300 s drive's median 1.8e8, max 8.4e8), yet every σ is a number. Under the old rule
    (VIF over 1e8: undetermined) all the positions were named undetermined."""
    cfg = resolve_sim_config("city", duration_s=120.0, seed=1)
    cfg = dataclasses.replace(cfg, gnss=dataclasses.replace(cfg.gnss, rate_hz=20.0))
    write_simulation(simulate(cfg), tmp_path)
    _, sol, _, _ = smooth_recording(load_recording([tmp_path / "drive.bag"]), SmootherConfig())
    assert sol.noise is not None and sol.converged
    assert sol.sigma_p is not None and np.isfinite(sol.sigma_p).all() and not sol.undetermined
    assert sol.covariance is not None and sol.covariance.vif.max() > 1e8
    assert sol.sigma_p[:, :2].max() < 3.0


def test_the_imu_rows_on_the_accelerometer_scale(problem: Problem) -> None:
    """The IMU factors' rows on the scale, −(J_B,a + J_C,a) diag(f̄), against the central
    difference of the whitened residual with B(i), C(i) moved by the scale."""
    graph = S.DriveGraph(problem, SIM_CFG)
    pt = dataclasses.replace(graph.start, calib=graph.start.calib.copy())
    pt.calib[ACCEL_SCALE] = [0.004, -0.003, -0.02]
    imu = graph.builtin_rows(pt)[0]
    assert imu.group == "imu" and imu.A_calib is not None
    # nothing else of the calibration enters the IMU factors
    assert imu.calib_columns(graph.layout.c).tolist() == list(
        range(ACCEL_SCALE.start, ACCEL_SCALE.stop)
    )
    h = 1e-6
    for j, k in enumerate(range(ACCEL_SCALE.start, ACCEL_SCALE.stop)):
        up, dn = pt.calib.copy(), pt.calib.copy()
        up[k] += h
        dn[k] -= h
        r_up = -graph.builtin_rows(dataclasses.replace(pt, calib=up))[0].b
        r_dn = -graph.builtin_rows(dataclasses.replace(pt, calib=dn))[0].b
        num = (r_up - r_dn) / (2 * h)
        scale = np.abs(num).max()
        assert scale > 1.0  # the scale moves the IMU rows (f̄_z ≈ g on z)
        np.testing.assert_allclose(imu.A_calib[:, :, j], num, atol=1e-5 * scale)


def test_many_right_hand_sides_solve_as_one(problem: Problem) -> None:
    """The block path of the banded solves (≥ BLOCK_RHS columns) gives LAPACK's solution
    of each column alone, and the undamped factor is made once per linearisation."""
    graph = S.DriveGraph(problem, SIM_CFG)
    _, normal = graph.normal(graph.start_iterate(problem.fix_used))
    fac = normal.factor()
    assert normal.factor() is fac and normal.factor(1e-3) is not fac
    X = np.random.default_rng(5).normal(size=(graph.layout.size, BLOCK_RHS + 3))
    many = fac.solve(X)
    for j in (0, BLOCK_RHS + 2):
        one = fac.solve(X[:, j])
        np.testing.assert_allclose(many[:, j], one, rtol=1e-9, atol=1e-9 * np.abs(one).max())


def test_a_trial_cost_is_the_linearised_cost(problem: Problem) -> None:
    """The cost at a trial point (no Jacobians) is the cost the rows are made at, to the
    bit."""
    graph = S.DriveGraph(problem, SIM_CFG)
    start = graph.start_iterate(problem.fix_used)
    _, normal = graph.normal(start)
    trial = graph.retract(start, normal.step(1e-3)[0], start.fix_used)
    rows = graph.at(trial.point, trial.fix_used, jacobians=True)
    assert trial.cost == rows.cost
    assert trial.evaluation.costs == rows.evaluation.costs


def test_a_warm_start_begins_undamped(
    problem: Problem, solved: S.Solution, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A solve started from another's solution begins at lambda_min (and converges there
    in a step or two); a cold one at initial_lambda. Warm at other σ (the magnetometer's
    halved, as a --noise auto round) it tests its fixes for gross errors once, at
    convergence (the start's were tested at its own solution; a test one iteration in,
    where the cost fell 0.5 %, made two), and leaves out the same."""
    from gnss_ins.smoother.noise_auto import scaled_config, scaled_problem

    cfg = dataclasses.replace(SIM_CFG, solver=dataclasses.replace(SIM_CFG.solver, marginals=False))
    cold = solved  # S.solve(problem, cfg), the module's
    assert cold.history[0]["lambda"] == cfg.solver.initial_lambda
    warm = S.solve(problem, cfg, start=cold.point, start_fixes=cold.fix_used)
    assert warm.history[0]["lambda"] == cfg.solver.lambda_min
    assert warm.iterations <= 2
    tests = []
    test = S.gross_error_test
    monkeypatch.setattr(S, "gross_error_test", lambda *a: tests.append(1) or test(*a))
    half = {"mag": 0.5}
    warm = S.solve(
        scaled_problem(problem, half),
        scaled_config(cfg, half),
        start=cold.point,
        start_fixes=cold.fix_used,
    )
    assert warm.iterations == 3 and warm.history[1]["relative_decrease"] < 0.01
    assert len(tests) == 1 and np.array_equal(warm.fix_rejected, cold.fix_rejected)
