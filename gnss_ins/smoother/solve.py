r"""The solve: Levenberg-Marquardt over the drive's factor graph, driven from Python.

Variables (GTSAM keys): per state i the IMU pose X_i (Pose3), velocity V_i and bias B_i
(ConstantBias: accelerometer, gyro); one calibration vector C
(:data:`gnss_ins.graph.factors.CALIB`); per fix a correlated GNSS error E_i (3-vector).

Factors, in two parts:

* GTSAM's own, in C++ (:func:`builtin_graph`): CombinedImuFactor between consecutive
  states, priors on the first bias, the calibration and (weakly) the first pose,
  zero-velocity priors at rest, and the GNSS error's first-order Gauss-Markov chain
  E_{j+1} − φE_j ~ N(0, σ²(1 − φ²)), φ = exp(−Δt/τ), E_first ~ N(0, σ²) — linear in E, so
  kept as linear factors;
* the project's (GNSS with lever arm and latency, non-holonomic at and between states,
  magnetometer heading): evaluated for the whole drive at once in numpy
  (:mod:`gnss_ins.smoother.rows`) and entered as **one linear factor per state** that holds
  all of that state's rows on every key they depend on (X_i, V_i, B_i, C and E_i). The
  Python ``JacobianFactor`` takes at most three keys, so the carrier is a GTSAM
  ``CustomFactor`` whose error function hands back the rows already computed; it is
  linearised once, at the point the rows were computed at (:func:`_state_factor`).

GTSAM's own ``LevenbergMarquardtOptimizer`` calls every Python factor with a copy of all
values and becomes quadratic in the number of states; ``graph.linearize`` from Python
stays linear. So the loop is here (:func:`levenberg_marquardt`): each iteration linearises
once; each try adds the damping √λ·I on X, V, B and C (E enters linearly and needs none)
to that system and solves it (multifrontal Cholesky, METIS ordering computed once);
a step is accepted when the total cost drops (λ ÷ 10, not below ``lambda_min``), else
λ × 10 until ``lambda_max``. The stop is explicit (:data:`STOP_REASONS`).

Gross GNSS errors (cold-start fixes, multipath jumps) are dropped inside the loop: once the
relative decrease falls below ``reject_settle_tolerance`` and again at convergence, every
used fix farther than ``reject_m`` from the predicted antenna is left out, λ is reset and
the iterations go on (the fix's Gauss-Markov error state stays in the chain). The
problem given is never changed: the fixes used and rejected are in the :class:`Solution`.
"""

from __future__ import annotations

import functools
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import gtsam
import numpy as np
from numpy.typing import NDArray

from gnss_ins.errors import SolverError
from gnss_ins.graph.build import Problem
from gnss_ins.graph.factors import ARM
from gnss_ins.smoother.config import SmootherConfig
from gnss_ins.smoother.redundancy import LabelledSystem, builtin_labels, label_system
from gnss_ins.smoother.rows import (
    BIAS,
    CALIBRATION,
    GNSS_ERROR,
    POSE,
    VELOCITY,
    Evaluation,
    Point,
    antenna_at_states,
    evaluate,
    gross_errors,
)

if TYPE_CHECKING:
    from gnss_ins.smoother.noise_auto import AutoNoise

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

X = gtsam.symbol_shorthand.X
V = gtsam.symbol_shorthand.V
B = gtsam.symbol_shorthand.B
C = gtsam.symbol("c", 0)
E = gtsam.symbol_shorthand.E

CONVERGED_COST = "converged: relative cost decrease below relative_tolerance"
CONVERGED_STEP = "converged: step below step_tolerance"
CONVERGED_GRADIENT = "converged: predicted decrease below gradient_tolerance (zero gradient)"
ITERATION_LIMIT = "iteration limit: max_iterations reached before convergence"
STALLED = "stalled: no step lowers the cost even at lambda_max"
STOP_REASONS = (CONVERGED_COST, CONVERGED_STEP, CONVERGED_GRADIENT, ITERATION_LIMIT, STALLED)

BIAS_SIGMA_STATES = 400  # the bias σ (a slow random walk) is drawn, not used: a sample suffices

# A mean acceleration between two states above this (m/s², ~20 g) names absurd IMU samples
# as the likely cause of a singular system.
ABSURD_ACCEL_MPS2 = 200.0


@dataclass
class Solution:
    """The optimised states and calibration, with their uncertainty. ``fix_used`` are the
    fixes of the final solve (the problem's, less ``fix_rejected``, the gross errors)."""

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
    # Set by solve() (defaults keep positional construction elsewhere working):
    stop_reason: str = ""  # one of STOP_REASONS
    fix_used: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))  # (N,)
    fix_rejected: BoolArray = field(default_factory=lambda: np.zeros(0, dtype=bool))  # (N,)
    history: list[dict[str, float]] = field(default_factory=list)
    timings_s: dict[str, float] = field(default_factory=dict)
    calib_covariance: FloatArray | None = None  # (N_CALIB, N_CALIB) from the marginals
    # (N, 6) σ of the accel, gyro bias: marginals at ≤ BIAS_SIGMA_STATES states, interpolated
    sigma_bias: FloatArray | None = None
    # correlation of the antenna arm's z with the IMU's height at the middle fix: on level
    # roads only their sum is seen
    arm_z_p_z_correlation: float | None = None
    # the noise scales of `[noise] mode = "auto"` (gnss_ins.smoother.noise_auto), set by
    # smooth_recording; None when the config's σ were used as written
    noise: AutoNoise | None = None
    config: SmootherConfig | None = None  # the config solved with (its σ scaled, if auto)

    @property
    def point(self) -> Point:
        return Point(self.R, self.p, self.v, self.bias, self.calib, self.gnss_error)


def antenna_enu(pb: Problem, sol: Solution, idx: IntArray) -> FloatArray:
    """The smoothed antenna (ENU) at the fix instants of states ``idx``: the factor's own
    prediction (:func:`gnss_ins.graph.factors.antenna_enu`)."""
    return antenna_at_states(pb, sol.point, idx)


# ---------------------------------------------------------------------------------------
# The graph


def initial_values(pb: Problem, cfg: SmootherConfig) -> gtsam.Values:
    """The problem's initial values (GTSAM): zero accelerometer bias and GNSS errors."""
    n = len(pb.t_s)
    bias = np.zeros((n, 6))
    bias[:, 3:] = pb.init_gyro_bias
    start = Point(pb.init_R, pb.init_p, pb.init_v, bias, pb.calib_prior.copy(), np.zeros((n, 3)))
    return values_of(start, gnss_error_states(pb, cfg))


def values_of(point: Point, gnss_states: IntArray) -> gtsam.Values:
    """A point of the solve as GTSAM values (the inverse of :func:`point_from_values`)."""
    vals = gtsam.Values()
    for i in range(len(point.p)):
        vals.insert(X(i), gtsam.Pose3(gtsam.Rot3(point.R[i]), point.p[i]))
        vals.insert(V(i), point.v[i])
        vals.insert(B(i), gtsam.imuBias.ConstantBias(point.bias[i, :3], point.bias[i, 3:]))
    vals.insert(C, point.calib.copy())
    for i in gnss_states.tolist():
        vals.insert(E(i), point.gnss_error[i])
    return vals


def gnss_error_states(pb: Problem, cfg: SmootherConfig) -> IntArray:
    """The states that carry a GNSS error variable E (every used fix, if modelled)."""
    if not cfg.gnss.correlated:
        return np.zeros(0, dtype=np.intp)
    return np.flatnonzero(pb.fix_used)


def gauss_markov_terms(pb: Problem, cfg: SmootherConfig) -> tuple[IntArray, FloatArray, FloatArray]:
    """Fix states of the chain, φ between consecutive ones, and the per-axis innovation σ."""
    gi = gnss_error_states(pb, cfg)
    g = cfg.gnss
    sig = np.array([g.correlated_sigma_h_m, g.correlated_sigma_h_m, g.correlated_sigma_v_m])
    phi = np.exp(-np.diff(pb.t_s[gi]) / g.correlation_time_s)
    q = sig[None, :] * np.sqrt(1.0 - phi[:, None] ** 2)
    return gi, phi, q


def builtin_graph(pb: Problem, cfg: SmootherConfig) -> gtsam.NonlinearFactorGraph:
    """GTSAM's own factors of the drive (module docstring)."""
    g = gtsam.NonlinearFactorGraph()
    n = len(pb.t_s)
    for i in range(n - 1):
        g.add(gtsam.CombinedImuFactor(X(i), V(i), X(i + 1), V(i + 1), B(i), B(i + 1), pb.pims[i]))
    nz = cfg.imu
    bias_sigma = np.array([nz.accel_bias_prior_mps2] * 3 + [nz.gyro_bias_prior_radps] * 3)
    g.add(
        gtsam.PriorFactorConstantBias(
            B(0),
            gtsam.imuBias.ConstantBias(np.zeros(3), pb.init_gyro_bias),
            gtsam.noiseModel.Diagonal.Sigmas(bias_sigma),
        )
    )
    g.add(
        gtsam.PriorFactorVector(
            C,
            pb.calib_prior,
            gtsam.noiseModel.Gaussian.Information(pb.calib_prior_information),
        )
    )
    s = cfg.solver
    pose_sigma = np.array([*s.first_pose_prior_sigma_rad] + [s.first_pose_prior_sigma_m] * 3)
    g.add(
        gtsam.PriorFactorPose3(
            X(0),
            gtsam.Pose3(gtsam.Rot3(pb.init_R[0]), pb.init_p[0]),
            gtsam.noiseModel.Diagonal.Sigmas(pose_sigma),
        )
    )
    gi, phi, q = gauss_markov_terms(pb, cfg)
    if gi.size:
        g0 = cfg.gnss
        sig0 = np.array([g0.correlated_sigma_h_m] * 2 + [g0.correlated_sigma_v_m])
        zero = gtsam.Values()
        for i in gi.tolist():
            zero.insert(E(i), np.zeros(3))
        first = gtsam.JacobianFactor(E(int(gi[0])), np.diag(1.0 / sig0), np.zeros(3), _unit(3))
        g.add(gtsam.LinearContainerFactor(first, zero))
        for j in range(len(gi) - 1):
            jf = gtsam.JacobianFactor(
                E(int(gi[j])),
                np.diag(-phi[j] / q[j]),
                E(int(gi[j + 1])),
                np.diag(1.0 / q[j]),
                np.zeros(3),
                _unit(3),
            )
            g.add(gtsam.LinearContainerFactor(jf, zero))
    if cfg.zupt.enabled:
        zn = gtsam.noiseModel.Isotropic.Sigma(3, cfg.zupt.sigma_mps)
        for i in np.flatnonzero(pb.stationary).tolist():
            g.add(gtsam.PriorFactorVector(V(i), np.zeros(3), zn))
    return g


_unit = functools.cache(gtsam.noiseModel.Unit.Create)  # one unit noise model per row count


def point_from_values(values: gtsam.Values, n: int, gnss_states: IntArray) -> Point:
    """The values as arrays (GTSAM's extract utilities; keys sort by symbol, then index)."""
    poses = gtsam.utilities.extractPose3(values)  # (n, 12): R row-major, then t
    R = poses[:, 0:9].reshape(n, 3, 3)
    bias = np.stack([values.atConstantBias(B(i)).vector() for i in range(n)])
    e = np.zeros((n, 3))
    if gnss_states.size:
        e[gnss_states] = gtsam.utilities.extractVectors(values, "e")
    v = gtsam.utilities.extractVectors(values, "v")
    return Point(R, poses[:, 9:12].copy(), v, bias, values.atVector(C), e)


def _state_factor(keys: list[int], blocks: list[FloatArray], b: FloatArray) -> gtsam.CustomFactor:
    """One state's rows A·δ ≈ b (whitened; A in one block per key) as a factor on any
    number of keys.

    The error function returns the rows computed in numpy for the point the factor is
    linearised at (it is built for one linearisation and never evaluated elsewhere).
    """
    error = -b

    def rows(
        _factor: gtsam.CustomFactor, _values: gtsam.Values, H: list[FloatArray] | None
    ) -> FloatArray:
        if H is not None:
            for k, block in enumerate(blocks):
                H[k] = block
        return error

    return gtsam.CustomFactor(_unit(len(b)), keys, rows)


@dataclass(frozen=True)
class Iterate:
    """A point of the solve: the values, their arrays, the project's factors there, and the
    total cost (GTSAM's factors + the project's robust cost)."""

    values: gtsam.Values
    point: Point
    fix_used: BoolArray
    evaluation: Evaluation
    cost: float


class DriveGraph:
    """The drive's factor graph: the built-in factors and the project's rows (module doc)."""

    def __init__(self, pb: Problem, cfg: SmootherConfig) -> None:
        self.problem = pb
        self.cfg = cfg
        self.n = len(pb.t_s)
        self.gnss_states = gnss_error_states(pb, cfg)
        self.builtin = builtin_graph(pb, cfg)

    def at(self, values: gtsam.Values, fix_used: BoolArray) -> Iterate:
        """Evaluate everything at ``values`` with the fixes ``fix_used``."""
        point = point_from_values(values, self.n, self.gnss_states)
        ev = evaluate(self.problem, self.cfg, point, fix_used, correlated=self.cfg.gnss.correlated)
        return Iterate(values, point, fix_used, ev, float(self.builtin.error(values)) + ev.cost)

    def linear_system(self, it: Iterate) -> gtsam.GaussianFactorGraph:
        """The undamped whitened linear system at ``it`` (built-in factors, then one factor
        per state for the project's rows)."""
        lin = self.builtin.linearize(it.values)
        rows = it.evaluation.rows
        # One contiguous array per key's columns; each state's rows are a slice of them.
        pose, vel, bias, calib, gnss_error = (
            np.ascontiguousarray(rows.A[:, cols])
            for cols in (POSE, VELOCITY, BIAS, CALIBRATION, GNSS_ERROR)
        )
        with_e = it.fix_used if self.cfg.gnss.correlated else np.zeros(self.n, dtype=bool)
        states = gtsam.NonlinearFactorGraph()
        for i, lo, hi in rows.spans():
            keys = [X(i), V(i), B(i), C]
            blocks = [pose[lo:hi], vel[lo:hi], bias[lo:hi], calib[lo:hi]]
            if with_e[i]:
                keys.append(E(i))
                blocks.append(gnss_error[lo:hi])
            states.add(_state_factor(keys, blocks, rows.b[lo:hi]))
        lin.push_back(states.linearize(it.values))
        return lin

    def damping(self, lam: float) -> gtsam.GaussianFactorGraph:
        """√λ·I on every X, V, B and on C (E enters the cost linearly: no damping)."""
        g = gtsam.GaussianFactorGraph()
        d = np.sqrt(lam) * np.eye(15)
        Dx, Dv, Db = d[:, 0:6], d[:, 6:9], d[:, 9:15]
        zero, unit = np.zeros(15), _unit(15)
        for i in range(self.n):
            g.add(X(i), Dx, V(i), Dv, B(i), Db, zero, unit)
        nc = self.problem.calib_prior.size
        g.add(C, np.sqrt(lam) * np.eye(nc), np.zeros(nc), _unit(nc))
        return g

    def describe_key(self, key: int) -> str:
        """A GTSAM key in words: which variable of which state, and when."""
        sym = gtsam.Symbol(key)
        kind, i = chr(sym.chr()), int(sym.index())
        what = {"x": "pose", "v": "velocity", "b": "IMU bias", "e": "GNSS error"}
        if kind == "c":
            return "the calibration vector"
        if kind in what and i < self.n:
            t = self.problem.t_s[i]
            return f"the {what[kind]} of state {i} ({t:.1f} s after the first IMU sample)"
        return f"GTSAM variable {sym.string()}"

    def indeterminate(self, err: RuntimeError, where: str) -> SolverError:
        """GTSAM's indeterminate-system error as one line with the likely cause."""
        m = re.search(r"near variable\s+(\d+)", str(err))
        near = f" near {self.describe_key(int(m.group(1)))}" if m else ""
        pb = self.problem
        causes = []
        if pb.imu_gaps:
            at, length = max(pb.imu_gaps, key=lambda g: g[1])
            causes.append(f"an IMU gap of {length:.1f} s at {at:.1f} s")
        dv = np.array([np.linalg.norm(p.deltaVij()) / max(p.deltaTij(), 1e-9) for p in pb.pims])
        bad = np.flatnonzero(~np.isfinite(dv) | (dv > ABSURD_ACCEL_MPS2))
        if bad.size:
            i = int(bad[0])
            size = "not finite" if not np.isfinite(dv[i]) else f"{dv[i]:.3g} m/s²"
            causes.append(
                f"absurd IMU samples (the mean acceleration between states {i} and {i + 1} "
                f"is {size})"
            )
        hint = " or ".join(causes) if causes else "an IMU gap, absurd IMU samples or no GNSS fixes"
        return SolverError(
            f"the {where} is singular{near}: nothing constrains it — likely {hint}; "
            "check the recording there (gnss-ins inspect) or cut it out"
        )


# ---------------------------------------------------------------------------------------
# Levenberg-Marquardt


@dataclass
class LmResult:
    final: Iterate
    iterations: int
    stop_reason: str
    fix_used: BoolArray
    fix_rejected: BoolArray
    history: list[dict[str, float]]


def drop_gross_errors(
    graph: DriveGraph,
    at: Iterate,
    used: BoolArray,
    rejected: BoolArray,
    pending: list[float],
    say: Callable[[str], None],
) -> bool:
    """One gross-error check (the first of ``pending`` is spent): the used fixes farther than
    ``reject_m`` from the predicted antenna move from ``used`` to ``rejected``. True if any."""
    pending.pop(0)
    limit = graph.cfg.gnss.reject_m
    bad = gross_errors(graph.problem, at.point, used, limit)
    used[bad] = False
    rejected[bad] = True
    if bad.size:
        say(f"{bad.size} fixes are more than {limit:g} m from the predicted antenna: left out")
    return bool(bad.size)


def levenberg_marquardt(
    graph: DriveGraph,
    values: gtsam.Values,
    fix_used: BoolArray,
    say: Callable[[str], None],
) -> LmResult:
    """Minimise the total cost from ``values`` (module docstring); ``fix_used`` is copied."""
    s = graph.cfg.solver
    used = fix_used.copy()
    rejected = np.zeros_like(used)
    current = graph.at(values, used)
    lam = s.initial_lambda
    history: list[dict[str, float]] = [{"iteration": 0, "cost": current.cost, "lambda": lam}]
    say(f"iteration 0: cost {current.cost:.6g}")
    # Gross-error checks still to come: when the relative decrease first falls below each.
    checks = [max(s.reject_settle_tolerance, s.relative_tolerance), s.relative_tolerance]
    pending = checks if graph.cfg.gnss.reject_m > 0 else []
    ordering: gtsam.Ordering | None = None
    stop = ITERATION_LIMIT
    it = 0

    for it in range(1, s.max_iterations + 1):
        linear = graph.linear_system(current)  # once per iteration
        if ordering is None:
            ordering = gtsam.Ordering.MetisGaussianFactorGraph(linear)
        model_at_zero: float | None = None  # ½‖b‖² of the undamped system
        trial: Iterate | None = None
        first_try = True
        while lam <= s.lambda_max:
            damped = gtsam.GaussianFactorGraph()
            damped.push_back(linear)
            damped.push_back(graph.damping(lam))
            try:
                delta = damped.optimize(ordering)
            except RuntimeError as err:
                raise graph.indeterminate(err, "linear system of the solve") from None
            if model_at_zero is None:
                model_at_zero = float(linear.error(gtsam.VectorValues.Zero(delta)))
            predicted = model_at_zero - float(linear.error(delta))
            if first_try and predicted <= s.gradient_tolerance * current.cost:
                stop = CONVERGED_GRADIENT
                break
            first_try = False
            candidate = graph.at(current.values.retract(delta), used)
            if np.isfinite(candidate.cost) and candidate.cost < current.cost:
                trial = candidate
                break
            lam *= s.lambda_factor
        if trial is None:
            if stop != CONVERGED_GRADIENT:
                stop = STALLED
            if pending and drop_gross_errors(graph, current, used, rejected, pending, say):
                current, lam = graph.at(current.values, used), s.initial_lambda
                stop = ITERATION_LIMIT
                continue
            say(f"iteration {it}: {stop}")
            break
        rel = (current.cost - trial.cost) / max(current.cost, 1e-300)
        step = float(np.max(np.abs(delta.vector())))
        current = trial
        lam = max(lam / s.lambda_factor, s.lambda_min)
        history.append(
            {
                "iteration": it,
                "cost": current.cost,
                "lambda": lam,
                "relative_decrease": rel,
                "step": step,
            }
        )
        say(
            f"iteration {it}: cost {current.cost:.6g} (−{100 * rel:.3g} %), λ {lam:.1e}, "
            f"step {step:.3g}"
        )
        if (
            pending
            and rel < pending[0]
            and drop_gross_errors(graph, current, used, rejected, pending, say)
        ):
            current, lam = graph.at(current.values, used), s.initial_lambda
            history[-1]["cost_after_rejection"] = current.cost
            continue
        if rel < s.relative_tolerance:
            stop = CONVERGED_COST
            break
        if step < s.step_tolerance:
            stop = CONVERGED_STEP
            break
    return LmResult(current, it, stop, used, rejected, history)


# ---------------------------------------------------------------------------------------
# Uncertainty and the whole solve


@dataclass(frozen=True)
class Uncertainty:
    """σ from the marginals of the undamped system at the solution."""

    sigma_p: FloatArray  # (N, 3) ENU position σ (m)
    sigma_heading_rad: FloatArray  # (N,)
    sigma_calib: FloatArray  # (N_CALIB,)
    calib_covariance: FloatArray  # (N_CALIB, N_CALIB)
    sigma_bias: FloatArray | None  # (N, 6), see _bias_sigma
    arm_z_p_z_correlation: float | None  # see _arm_z_p_z_correlation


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


def _arm_z_p_z_correlation(marg: gtsam.Marginals, R: FloatArray, pb: Problem) -> float | None:
    """corr(l_z, p_z) at the middle used fix, from the joint marginal of C and its pose."""
    used = np.flatnonzero(pb.fix_used)
    if used.size == 0:
        return None
    i = int(used[used.size // 2])
    keys = gtsam.KeyVector()
    keys.append(C)
    keys.append(X(i))
    joint = marg.jointMarginalCovariance(keys)
    # Pose3 tangent [δθ, δt] with p ← p + R·δt: the ENU height moves by (R δt)_z.
    g = np.zeros(6)
    g[3:6] = R[i][2]
    arm_z = ARM.start + 2
    var_p = float(g @ joint.at(X(i), X(i)) @ g)
    var_l = float(joint.at(C, C)[arm_z, arm_z])
    if var_p <= 0 or var_l <= 0:
        return None
    return float((joint.at(C, X(i))[arm_z] @ g) / np.sqrt(var_p * var_l))


def marginal_sigmas(graph: DriveGraph, final: Iterate) -> Uncertainty:
    """Per-state ENU position σ, heading σ, the calibration's σ and covariance and the bias σ
    from the marginals of the undamped system at the solution."""
    R = final.point.R
    n = graph.n
    try:
        marg = gtsam.Marginals(graph.linear_system(final), final.values)
        cov = np.stack([marg.marginalCovariance(X(i)) for i in range(n)])  # body frame
        cov_c = marg.marginalCovariance(C)
        arm_z_p_z = _arm_z_p_z_correlation(marg, R, graph.problem)
    except RuntimeError as err:
        raise graph.indeterminate(err, "system of the marginals (the uncertainty)") from None
    cov_p = R @ cov[:, 3:6, 3:6] @ np.swapaxes(R, -1, -2)  # ENU
    cov_th = R @ cov[:, 0:3, 0:3] @ np.swapaxes(R, -1, -2)
    return Uncertainty(
        sigma_p=np.sqrt(np.clip(np.diagonal(cov_p, axis1=1, axis2=2), 0, None)),
        sigma_heading_rad=np.sqrt(np.clip(cov_th[:, 2, 2], 0, None)),
        sigma_calib=np.sqrt(np.clip(np.diag(cov_c), 0, None)),
        calib_covariance=cov_c,
        sigma_bias=_bias_sigma(marg, n),
        arm_z_p_z_correlation=arm_z_p_z,
    )


def fitted_system(pb: Problem, cfg: SmootherConfig, sol: Solution) -> LabelledSystem:
    """The whitened linear system at the solution, every row labelled by its factor group
    and series (:mod:`gnss_ins.smoother.redundancy`)."""
    graph = DriveGraph(pb, cfg)
    values = values_of(sol.point, graph.gnss_states)
    at = graph.at(values, sol.fix_used)
    rows = at.evaluation.rows
    return label_system(
        graph.linear_system(at),
        int(values.dim()),
        builtin_labels(graph.builtin),
        rows.kind,
        rows.component,
    )


def solve(
    pb: Problem,
    cfg: SmootherConfig,
    progress: Callable[[str], None] | None = None,
    start: Point | None = None,
) -> Solution:
    """Optimise the problem (module docstring); ``pb`` is not changed. ``progress`` receives
    one line per step; ``start``: a point of the same problem to start from (another
    solution's, e.g. at other σ) instead of the problem's initial values."""
    say = progress or (lambda _line: None)
    timings: dict[str, float] = {}
    t = time.perf_counter()
    graph = DriveGraph(pb, cfg)
    values = initial_values(pb, cfg) if start is None else values_of(start, graph.gnss_states)
    timings["build_s"] = time.perf_counter() - t
    t = time.perf_counter()
    lm = levenberg_marquardt(graph, values, pb.fix_used, say)
    timings["optimize_s"] = time.perf_counter() - t
    final = lm.final
    unc = None
    if cfg.solver.marginals:
        t = time.perf_counter()
        unc = marginal_sigmas(graph, final)
        timings["marginals_s"] = time.perf_counter() - t
    pt = final.point
    return Solution(
        R=pt.R,
        p=pt.p,
        v=pt.v,
        bias=pt.bias,
        calib=pt.calib,
        gnss_error=pt.gnss_error,
        sigma_p=None if unc is None else unc.sigma_p,
        sigma_heading_rad=None if unc is None else unc.sigma_heading_rad,
        sigma_calib=None if unc is None else unc.sigma_calib,
        gnss_weight=final.evaluation.gnss_weight,
        iterations=lm.iterations,
        initial_cost=lm.history[0]["cost"],
        final_cost=final.cost,
        converged=lm.stop_reason.startswith("converged"),
        stop_reason=lm.stop_reason,
        fix_used=lm.fix_used,
        fix_rejected=lm.fix_rejected,
        history=lm.history,
        timings_s=timings,
        calib_covariance=None if unc is None else unc.calib_covariance,
        sigma_bias=None if unc is None else unc.sigma_bias,
        arm_z_p_z_correlation=None if unc is None else unc.arm_z_p_z_correlation,
        config=cfg,
    )
