r"""The solve: Levenberg-Marquardt driven from Python over GTSAM linearizations.

GTSAM's own optimizer copies all values into every Python ``CustomFactor`` callback, which
makes it quadratic in the number of states. Here the built-in factors (CombinedImuFactor,
priors, zero-velocity) stay in C++; the project's factors (:mod:`gnss_ins.graph.factors`)
are evaluated for all states at once in numpy and added to each linearization as whitened
``JacobianFactor`` rows with iteratively reweighted robust weights (Huber for GNSS, Cauchy for
the magnetometer); the non-holonomic rows of the sub-samples between states
(:mod:`gnss_ins.graph.dense`) join their state's block. The rows computed with an accepted
step's cost are those of the next linearization. Each iteration: linearize, add damping
λ·I on every variable, solve (multifrontal elimination in C++), retract, accept if the
robust cost drops (λ ÷ 10) or retry (λ × 10). Linear in the number of states.

Each used fix j also has a GNSS error state E_j (3-vector): the correlated part of the
receiver's error, a first-order Gauss-Markov process, E_{j+1} − φE_j ~ N(0, σ²(1 − φ²)),
φ = exp(−Δt/τ), E_first ~ N(0, σ²); the GNSS factor then carries only white noise. The
GNSS rows use the keys X, C, E (the Python JacobianFactor takes at most three keys), so
their small velocity term −δ·I (through the latency δ) is left out of the Jacobian; the
cost that decides each step is exact.

Gross GNSS errors (cold-start fixes, multipath jumps) are dropped inside the loop: once the
cost has nearly settled (relative decrease below 1 %) and again at convergence, every used
fix farther than ``reject_m`` from the smoothed antenna is left out and the iterations go
on from the current values (their Gauss-Markov error states stay in the chain). The
elimination ordering (COLAMD) is computed once and reused by every solve.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import gtsam
import numpy as np
from numpy.typing import NDArray

from gnss_ins.errors import SolverError
from gnss_ins.graph.build import Problem
from gnss_ins.graph.dense import increments
from gnss_ins.graph.factors import (
    N_CALIB,
    gnss_residual,
    mag_heading_residual,
    nhc_between_residual,
    nhc_residual,
)
from gnss_ins.smoother.config import SmootherConfig

FloatArray = NDArray[np.float64]
StateArrays = tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]
# R, p, v, bias, c, e (GNSS correlated error per state, zero where no fix)
BIAS_SIGMA_STATES = 400  # the bias σ (a slow random walk) is drawn, not used: a sample suffices
X = gtsam.symbol_shorthand.X
V = gtsam.symbol_shorthand.V
B = gtsam.symbol_shorthand.B
C = gtsam.symbol("c", 0)
E = gtsam.symbol_shorthand.E


@dataclass
class Solution:
    """The optimised states and calibration, with their uncertainty."""

    R: FloatArray  # (N, 3, 3) enu_R_imu
    p: FloatArray  # (N, 3) IMU position, ENU
    v: FloatArray  # (N, 3)
    bias: FloatArray  # (N, 6) accel, gyro
    calib: FloatArray  # (N_CALIB,)
    gnss_error: FloatArray  # (N, 3) the correlated GNSS error state (0 where no fix)
    sigma_p: FloatArray | None  # (N, 3) ENU position σ
    sigma_heading_rad: FloatArray | None  # (N,)
    sigma_calib: FloatArray | None  # (N_CALIB,)
    gnss_weight: FloatArray  # (N,) final robust weight of each state's fix (1 = full)
    iterations: int
    initial_cost: float
    final_cost: float
    converged: bool
    history: list[dict[str, float]] = field(default_factory=list)
    timings_s: dict[str, float] = field(default_factory=dict)
    calib_covariance: FloatArray | None = None  # (N_CALIB, N_CALIB) from the marginals
    # (N, 6) σ of the accel, gyro bias: marginals at ≤ BIAS_SIGMA_STATES states, interpolated
    sigma_bias: FloatArray | None = None


def antenna_enu(sol: Solution, idx: NDArray[np.intp]) -> FloatArray:
    """The smoothed antenna at the fix instants of states ``idx``: p + R·l − δ·v (ENU)."""
    return _antenna(sol.R, sol.p, sol.v, sol.calib, idx)


def _antenna(
    R: FloatArray, p: FloatArray, v: FloatArray, c: FloatArray, idx: NDArray[np.intp]
) -> FloatArray:
    out: FloatArray = p[idx] + np.einsum("nij,j->ni", R[idx], c[0:3]) - c[3] * v[idx]
    return out


def gross_errors(pb: Problem, arrs: StateArrays, limit_m: float) -> NDArray[np.intp]:
    """Used fixes whose horizontal distance to the antenna of ``arrs`` exceeds ``limit_m``."""
    R, p, v, _, c, _ = arrs
    used = np.flatnonzero(pb.fix_used)
    d = np.hypot(*(_antenna(R, p, v, c, used)[:, :2] - pb.z_enu[used, :2]).T)
    out: NDArray[np.intp] = used[d > limit_m]
    return out


def _initial_values(pb: Problem, cfg: SmootherConfig) -> gtsam.Values:
    """The problem's initial values."""
    vals = gtsam.Values()
    for i in range(len(pb.t_s)):
        vals.insert(X(i), gtsam.Pose3(gtsam.Rot3(pb.init_R[i]), pb.init_p[i]))
        vals.insert(V(i), pb.init_v[i])
        vals.insert(B(i), gtsam.imuBias.ConstantBias(np.zeros(3), pb.init_gyro_bias))
    vals.insert(C, pb.calib_prior.copy())
    if cfg.gnss.correlated:
        for i in np.flatnonzero(pb.fix_used).tolist():
            vals.insert(E(i), np.zeros(3))
    return vals


def _builtin_graph(pb: Problem, cfg: SmootherConfig) -> gtsam.NonlinearFactorGraph:
    g = gtsam.NonlinearFactorGraph()
    n = len(pb.t_s)
    for i in range(n - 1):
        g.add(gtsam.CombinedImuFactor(X(i), V(i), X(i + 1), V(i + 1), B(i), B(i + 1), pb.pims[i]))
    nz = cfg.imu
    g.add(
        gtsam.PriorFactorConstantBias(
            B(0),
            gtsam.imuBias.ConstantBias(np.zeros(3), pb.init_gyro_bias),
            gtsam.noiseModel.Diagonal.Sigmas(
                np.array([nz.accel_bias_prior_mps2] * 3 + [nz.gyro_bias_prior_radps] * 3)
            ),
        )
    )
    g.add(
        gtsam.PriorFactorVector(
            C, pb.calib_prior, gtsam.noiseModel.Diagonal.Sigmas(pb.calib_prior_sigma)
        )
    )
    # A weak prior on the first pose keeps the problem determinate before the first fix.
    g.add(
        gtsam.PriorFactorPose3(
            X(0),
            gtsam.Pose3(gtsam.Rot3(pb.init_R[0]), pb.init_p[0]),
            gtsam.noiseModel.Diagonal.Sigmas(np.array([0.5, 0.5, 3.0, 30.0, 30.0, 30.0])),
        )
    )
    if cfg.gnss.correlated and pb.fix_used.any():
        # The Gauss-Markov rows are linear in E: kept in C++ as linear factors (exact).
        gi, phi, q = _gm_terms(pb, cfg)
        g0 = cfg.gnss
        sig0 = np.array([g0.correlated_sigma_h_m] * 2 + [g0.correlated_sigma_v_m])
        zero = gtsam.Values()
        for i in gi.tolist():
            zero.insert(E(i), np.zeros(3))
        unit3 = gtsam.noiseModel.Unit.Create(3)
        first = gtsam.JacobianFactor(E(int(gi[0])), np.diag(1.0 / sig0), np.zeros(3), unit3)
        g.add(gtsam.LinearContainerFactor(first, zero))
        for j in range(len(gi) - 1):
            jf = gtsam.JacobianFactor(
                E(int(gi[j])),
                np.diag(-phi[j] / q[j]),
                E(int(gi[j + 1])),
                np.diag(1.0 / q[j]),
                np.zeros(3),
                unit3,
            )
            g.add(gtsam.LinearContainerFactor(jf, zero))
    if cfg.zupt.enabled:
        zn = gtsam.noiseModel.Isotropic.Sigma(3, cfg.zupt.sigma_mps)
        for i in np.flatnonzero(pb.stationary).tolist():
            g.add(gtsam.PriorFactorVector(V(i), np.zeros(3), zn))
    return g


def _arrays(vals: gtsam.Values, n: int, fix_idx: NDArray[np.intp]) -> StateArrays:
    R = np.empty((n, 3, 3))
    p = np.empty((n, 3))
    v = np.empty((n, 3))
    bias = np.empty((n, 6))
    for i in range(n):
        pose = vals.atPose3(X(i))
        R[i] = pose.rotation().matrix()
        p[i] = pose.translation()
        v[i] = vals.atVector(V(i))
        bias[i] = vals.atConstantBias(B(i)).vector()
    e = np.zeros((n, 3))
    for i in fix_idx.tolist():
        e[i] = vals.atVector(E(i))
    return R, p, v, bias, vals.atVector(C), e


@dataclass
class _Blocks:
    """Whitened, weighted rows of the project's factors."""

    # (state i, A_x, A_v, A_c, b): non-holonomic + magnetometer rows, keys X_i, V_i, C
    xvc: list[tuple[int, FloatArray, FloatArray, FloatArray, FloatArray]]
    # (state i, A_x, A_c, A_e, b): GNSS rows, keys X_i, C, E_i
    xce: list[tuple[int, FloatArray, FloatArray, FloatArray, FloatArray]]
    cost: float
    gnss_weight: FloatArray


class _Rows:
    """Rows on keys (X_i, V_i, C) from several factors, gathered into one block per state."""

    def __init__(self) -> None:
        self.parts: list[
            tuple[NDArray[np.intp], FloatArray, FloatArray, FloatArray, FloatArray]
        ] = []

    def add(
        self, idx: NDArray[np.intp], Ax: FloatArray, Av: FloatArray, Ac: FloatArray, b: FloatArray
    ) -> None:
        """m rows per state for the states ``idx``: A* of shape (n, m, k), b of (n, m)."""
        m = b.shape[1]
        self.parts.append(
            (
                np.repeat(idx, m),
                Ax.reshape(-1, Ax.shape[-1]),
                Av.reshape(-1, 3),
                Ac.reshape(-1, Ac.shape[-1]),
                b.reshape(-1),
            )
        )

    def by_state(self) -> list[tuple[int, FloatArray, FloatArray, FloatArray, FloatArray]]:
        if not self.parts:
            return []
        st, Ax, Av, Ac, b = (np.concatenate(k) for k in zip(*self.parts, strict=True))
        order = np.argsort(st, kind="stable")
        st, Ax, Av, Ac, b = st[order], Ax[order], Av[order], Ac[order], b[order]
        cut = np.flatnonzero(np.diff(st)) + 1
        first = np.concatenate([[0], cut])
        return list(
            zip(
                st[first].tolist(),
                np.split(Ax, cut),
                np.split(Av, cut),
                np.split(Ac, cut),
                np.split(b, cut),
                strict=True,
            )
        )


_unit = functools.cache(gtsam.noiseModel.Unit.Create)  # one unit noise model per row count


def _gm_terms(pb: Problem, cfg: SmootherConfig) -> tuple[NDArray[np.intp], FloatArray, FloatArray]:
    """Used-fix indices, φ between consecutive ones, and the per-axis innovation σ."""
    gi = np.flatnonzero(pb.fix_used)
    g = cfg.gnss
    sig = np.array([g.correlated_sigma_h_m, g.correlated_sigma_h_m, g.correlated_sigma_v_m])
    dt = np.diff(pb.t_s[gi])
    phi = np.exp(-dt / g.correlation_time_s)
    q = sig[None, :] * np.sqrt(1.0 - phi[:, None] ** 2)
    return gi, phi, q


def _custom(pb: Problem, cfg: SmootherConfig, arrs: StateArrays) -> _Blocks:
    """The project's factors at ``arrs``: their robust cost and whitened, weighted rows."""
    R, p, v, bias, c, e = arrs
    n = len(pb.t_s)
    omega = pb.omega_radps - bias[:, 3:6]
    cost = 0.0
    gw = np.ones(n)
    xce: list[tuple[int, FloatArray, FloatArray, FloatArray, FloatArray]] = []
    # GNSS (Huber on the whitened norm), with the correlated error state E added.
    gi = np.flatnonzero(pb.fix_used)
    if gi.size:
        f = pb.accel_mps2[gi] - bias[gi, 0:3]
        a_nav = np.einsum("nij,nj->ni", R[gi], f) - np.array([0.0, 0.0, pb.gravity_mps2])
        r, Jp, _, Jc = gnss_residual(R[gi], p[gi], v[gi], omega[gi], pb.z_enu[gi], c, a_nav)
        if cfg.gnss.correlated:
            r = r + e[gi]
        s = np.array([cfg.gnss.sigma_h_m, cfg.gnss.sigma_h_m, cfg.gnss.sigma_v_m])
        rw = r / s
        norm = np.linalg.norm(rw, axis=1)
        k = cfg.gnss.huber_k
        w = np.where(norm <= k, 1.0, k / np.maximum(norm, 1e-12))
        cost += float(np.sum(np.where(norm <= k, 0.5 * norm**2, k * norm - 0.5 * k**2)))
        gw[gi] = w
        sw = (np.sqrt(w)[:, None] / s)[:, :, None]
        Ax, Ac, Ae = Jp * sw, Jc * sw, np.eye(3)[None] * sw
        b = -(rw * np.sqrt(w)[:, None])
        xce = [(i, Ax[j], Ac[j], Ae[j], b[j]) for j, i in enumerate(gi.tolist())]
    rows = _Rows()
    # Non-holonomic (quadratic), at the moving states and between them.
    if cfg.nhc.enabled:
        s_nhc = np.array([cfg.nhc.sigma_lateral_mps, cfg.nhc.sigma_vertical_mps])
        ni = np.flatnonzero(pb.moving)
        parts = []
        if ni.size:
            parts.append((ni, *nhc_residual(R[ni], v[ni], omega[ni], c)))
        ss = pb.nhc_sub
        if ss is not None and ss.use.any():
            dR, dV = increments(ss, bias[:, 0:3], bias[:, 3:6])
            u = ss.use
            si = ss.state[u]
            gvec = np.array([0.0, 0.0, -pb.gravity_mps2])
            wi = ss.omega_radps[u] - bias[si, 3:6]
            parts.append(
                (si, *nhc_between_residual(R[si], v[si], dR[u], dV[u], ss.dt_s[u], gvec, wi, c))
            )
        for idx, r, Jp, Jv, Jc in parts:
            rw = r / s_nhc
            cost += float(0.5 * np.sum(rw**2))
            sw = (1.0 / s_nhc)[None, :, None]
            rows.add(idx, Jp * sw, Jv * sw, Jc * sw, -rw)
    # Magnetometer heading (Cauchy)
    if cfg.mag.enabled:
        mi = np.flatnonzero(np.all(np.isfinite(pb.mag_t), axis=1))
        if mi.size:
            A_inv: FloatArray = np.linalg.inv(pb.mag_model.soft_iron).astype(np.float64)
            r, Jp, Jc = mag_heading_residual(
                R[mi], pb.mag_t[mi], A_inv, pb.mag_model.hard_iron_t, pb.declination_rad, c
            )
            sig = (
                pb.mag_model.sigma_deg if pb.mag_model.sigma_deg is not None else cfg.mag.sigma_deg
            )
            s_m = float(np.radians(sig))
            rw = r / s_m
            kk = cfg.mag.cauchy_k
            w = 1.0 / (1.0 + (rw / kk) ** 2)
            cost += float(np.sum(0.5 * kk**2 * np.log1p((rw / kk) ** 2)))
            sw = (np.sqrt(w) / s_m)[:, None, None]
            b = -(rw * np.sqrt(w))
            rows.add(mi, Jp * sw, np.zeros((len(mi), 1, 3)), Jc * sw, b[:, None])
    return _Blocks(rows.by_state(), xce, cost, gw)


def _bias_sigma(marg: gtsam.Marginals, n: int) -> FloatArray | None:
    """σ of the IMU biases at up to BIAS_SIGMA_STATES states, interpolated between (for the
    report's bands); None when GTSAM finds a bias block indeterminate (e.g. across an IMU
    gap: the positions' σ are still given)."""
    at = np.unique(np.r_[np.arange(0, n, max(1, n // BIAS_SIGMA_STATES)), n - 1])
    try:
        sb = np.array([np.diag(marg.marginalCovariance(B(int(i)))) for i in at])
    except RuntimeError:  # gtsam.IndeterminateLinearSystemException
        return None
    sb = np.sqrt(np.clip(sb, 0, None))
    out: FloatArray = np.column_stack([np.interp(np.arange(n), at, sb[:, k]) for k in range(6)])
    return out


def _marginals(
    system: Callable[[float], gtsam.GaussianFactorGraph], vals: gtsam.Values
) -> gtsam.Marginals:
    """Marginals of the undamped system; a tiny damping if it is numerically singular."""
    for lam in (0.0, 1e-6, 1e-4):
        try:
            return gtsam.Marginals(system(lam), vals)
        except RuntimeError:
            continue
    raise SolverError("the marginals cannot be computed: the solved system is singular")


def solve(
    pb: Problem,
    cfg: SmootherConfig,
    progress: Callable[[str], None] | None = None,
) -> Solution:
    """Optimise the problem (see module docstring). ``progress`` receives one line per step."""
    say = progress or (lambda _line: None)
    timings: dict[str, float] = {}
    t_start = time.perf_counter()
    n = len(pb.t_s)
    fix_idx = np.flatnonzero(pb.fix_used) if cfg.gnss.correlated else np.zeros(0, dtype=np.intp)
    vals = _initial_values(pb, cfg)
    graph = _builtin_graph(pb, cfg)
    timings["build_s"] = time.perf_counter() - t_start
    # The rows of the last evaluated values: an accepted step's cost evaluation already has
    # the rows of the next linearization.
    last: tuple[StateArrays, _Blocks] | None = None

    def blocks_at(arrs: StateArrays) -> _Blocks:
        nonlocal last
        if last is None or last[0] is not arrs:
            last = (arrs, _custom(pb, cfg, arrs))
        return last[1]

    def total_cost(values: gtsam.Values) -> tuple[float, StateArrays]:
        arrs = _arrays(values, n, fix_idx)
        return graph.error(values) + blocks_at(arrs).cost, arrs

    def linear_system(
        values: gtsam.Values, arrs: StateArrays, lam: float
    ) -> gtsam.GaussianFactorGraph:
        gfg = graph.linearize(values)
        blk = blocks_at(arrs)
        for i, Ax, Av, Ac, b in blk.xvc:
            gfg.add(gtsam.JacobianFactor(X(i), Ax, V(i), Av, C, Ac, b, _unit(len(b))))
        for i, Ax, Ac, Ae, b in blk.xce:
            if cfg.gnss.correlated:
                gfg.add(gtsam.JacobianFactor(X(i), Ax, C, Ac, E(i), Ae, b, _unit(3)))
            else:
                gfg.add(gtsam.JacobianFactor(X(i), Ax, C, Ac, b, _unit(3)))
        if lam >= 1e-6:  # below this the damping changes nothing: skip building it
            sq = np.sqrt(lam)
            for i in range(n):
                gfg.add(gtsam.JacobianFactor(X(i), sq * np.eye(6), np.zeros(6), _unit(6)))
                gfg.add(gtsam.JacobianFactor(V(i), sq * np.eye(3), np.zeros(3), _unit(3)))
                gfg.add(gtsam.JacobianFactor(B(i), sq * np.eye(6), np.zeros(6), _unit(6)))
            gfg.add(
                gtsam.JacobianFactor(C, sq * np.eye(N_CALIB), np.zeros(N_CALIB), _unit(N_CALIB))
            )
            for i in fix_idx.tolist():
                gfg.add(gtsam.JacobianFactor(E(i), sq * np.eye(3), np.zeros(3), _unit(3)))
        return gfg

    t_opt = time.perf_counter()
    cost, arrs = total_cost(vals)
    initial_cost = cost
    lam = cfg.solver.initial_lambda
    history: list[dict[str, float]] = [{"iteration": 0, "cost": cost, "lambda": lam}]
    say(f"iteration 0: cost {cost:.6g}")
    converged = False
    # Gross-error checks still to come: when the relative decrease first falls below each.
    tol = cfg.solver.relative_tolerance
    pending = [max(1e-2, tol), tol] if cfg.gnss.reject_m > 0 else []

    def reject_gross(arrs: StateArrays) -> bool:
        """Leave out the fixes far from the smoothed antenna; True if any were."""
        pending.pop(0)
        bad = gross_errors(pb, arrs, cfg.gnss.reject_m)
        if bad.size:
            pb.fix_used[bad] = False
            pb.fix_rejected[bad] = True
            say(
                f"{bad.size} fixes are more than {cfg.gnss.reject_m:g} m from the smoothed "
                "antenna: left out, iterating on"
            )
        return bool(bad.size)

    ordering: gtsam.Ordering | None = None
    it = 0
    for it in range(1, cfg.solver.max_iterations + 1):
        accepted = False
        for _ in range(12):
            gfg = linear_system(vals, arrs, lam)
            if ordering is None:
                ordering = gtsam.Ordering.ColamdGaussianFactorGraph(gfg)
            try:
                delta = gfg.optimize(ordering)
            except RuntimeError as err:  # indeterminate: more damping, or give up
                if lam >= 1e2:
                    raise SolverError(
                        f"the linear system is indeterminate ({err}); the drive may "
                        "lack GNSS fixes or IMU data over a long stretch"
                    ) from None
                lam = max(lam * 10.0, 1e-6)
                continue
            new_vals = vals.retract(delta)
            new_cost, new_arrs = total_cost(new_vals)
            if np.isfinite(new_cost) and new_cost < cost:
                accepted = True
                break
            lam *= 10.0
        if not accepted:
            if pending and reject_gross(arrs):
                cost, arrs = total_cost(vals)
                continue
            say(f"iteration {it}: no decrease at λ={lam:.1e}; stopping")
            converged = True  # at a (local) minimum to numerical precision
            break
        rel = (cost - new_cost) / max(cost, 1e-12)
        step = float(
            np.sqrt(sum(np.sum(delta.at(X(i)) ** 2) for i in range(0, n, max(1, n // 50))))
        )
        vals, arrs, cost = new_vals, new_arrs, new_cost
        lam = max(lam / 10.0, 1e-9)
        history.append({"iteration": it, "cost": cost, "lambda": lam, "relative_decrease": rel})
        say(f"iteration {it}: cost {cost:.6g} (−{100 * rel:.3g} %), λ {lam:.1e}, step {step:.3g}")
        if pending and rel < pending[0] and reject_gross(arrs):
            cost, arrs = total_cost(vals)
            history[-1]["cost_after_rejection"] = cost
            continue
        if rel < tol:
            converged = True
            break
    timings["optimize_s"] = time.perf_counter() - t_opt
    R, p, v, bias, c, e = arrs
    blk = blocks_at(arrs)

    sigma_p = sigma_h = sigma_c = sigma_b = cov_c = None
    if cfg.solver.marginals:
        t_m = time.perf_counter()
        marg = _marginals(lambda lam: linear_system(vals, arrs, lam), vals)
        sigma_p = np.empty((n, 3))
        sigma_h = np.empty(n)
        for i in range(n):
            cov = marg.marginalCovariance(X(i))
            Ri = R[i]
            sigma_p[i] = np.sqrt(np.clip(np.diag(Ri @ cov[3:6, 3:6] @ Ri.T), 0, None))
            sigma_h[i] = float(np.sqrt(max((Ri @ cov[0:3, 0:3] @ Ri.T)[2, 2], 0.0)))
        cov_c = marg.marginalCovariance(C)
        sigma_b = _bias_sigma(marg, n)
        sigma_c = np.sqrt(np.clip(np.diag(cov_c), 0, None))
        timings["marginals_s"] = time.perf_counter() - t_m
    return Solution(
        R,
        p,
        v,
        bias,
        c,
        e,
        sigma_p,
        sigma_h,
        sigma_c,
        blk.gnss_weight,
        it,
        initial_cost,
        cost,
        converged,
        history,
        timings,
        calib_covariance=cov_c,
        sigma_bias=sigma_b,
    )
