r"""The solve: Levenberg-Marquardt over the drive's factor graph, driven from Python.

Variables: per state i the IMU pose X_i (Pose3), velocity V_i and bias B_i (ConstantBias:
accelerometer, gyro) and, when the GNSS error is modelled, its correlated part E_i (a
3-vector at every state); one calibration vector C (:data:`gnss_ins.factors.residuals.CALIB`).

Factors:

* the preintegrated IMU factor between consecutive states (GTSAM's CombinedImuFactor,
  its measurements preintegrated by GTSAM, evaluated for all intervals at once in numpy with
  its exact Jacobians: :mod:`gnss_ins.factors.imu`) and GTSAM's weak prior on the first pose
  (:func:`pose_prior_graph`). The accelerometer's scale error s (in C) enters interval i's
  preintegration as the effective bias b_a,i − s ⊙ f̄_i (f̄_i the interval's mean measured
  specific force; exact for a constant f, first order like GTSAM's own bias correction),
  while the bias walk stays b_i − b_{i+1}. So factor i reads its own two biases,
  B(i) = b_i − s ⊙ f̄_i and C(i) = b_{i+1} − s ⊙ f̄_i (their difference is the walk's,
  the preintegration reads B(i) alone): the model is evaluated exactly, and with
  J_B, J_C its whitened Jacobians on B(i), C(i) the rows on s are −(J_B,a + J_C,a) diag(f̄_i)
  (:meth:`DriveGraph.builtin_rows`). No GTSAM values are kept: the poses retract as
  GTSAM's Pose3 does (:func:`pose_retract`);
* in numpy (:meth:`DriveGraph.numpy_rows`): priors on the first bias and the calibration,
  zero-velocity priors at rest, and the GNSS error's first-order Gauss-Markov chain over
  all states, E_{i+1} − φE_i ~ N(0, σ²(1 − φ²)), φ = exp(−Δt/τ), E_0 ~ N(0, σ²) (a state
  without a fix carries the bridged error: the chain's marginal at the fixes is the same
  as a chain over the fixes alone, and the withheld-fix prediction is local);
* the project's (GNSS with lever arm and latency, non-holonomic at and between states,
  magnetometer heading): evaluated for the whole drive at once in numpy
  (:mod:`gnss_ins.smoother.rows`).

Every factor touches one state or two consecutive ones and perhaps C, so the linear system
is block tridiagonal with a border: :mod:`gnss_ins.smoother.linear` holds it, scales it
(Jacobi), and factors it once per damping by a banded Cholesky. The loop is here
(:func:`levenberg_marquardt`; GTSAM's own optimizer would call Python factors with a copy
of all values per factor and iteration): each iteration linearises once (Jacobians at
accepted points only); each try factors Ñ + λI — Marquardt's λ·diag(JᵀJ), independent of
the units of every unknown — and evaluates the cost alone at the trial point; a step is
accepted when the cost drops (λ ÷ 10, not below ``lambda_min``), else λ × 10 until
``lambda_max``. The stop is explicit (:data:`STOP_REASONS`): the relative cost decrease,
the scaled step (max_j |δ_j|·√N_jj: the step's effect on the whitened residuals), a zero
gradient (the undamped Gauss-Newton step of the reweighted rows would lower the cost by
less than ``gradient_tolerance`` relative — tested only where the damped model predicts
little, so a large λ never passes for a zero gradient), the iteration limit, or a stall.
Near the minimum the magnetometer's rows carry the Cauchy loss's own curvature
(:data:`CURVATURE_FROM`, :mod:`gnss_ins.smoother.rows`): the steps are taken on that
model; the zero-gradient test, the gross-error tests, the marginals and the system kept
read the reweighted rows (one undamped factorisation for all of them, as without).

Gross GNSS errors (cold-start fixes, multipath jumps) are tested inside the loop, once the
relative decrease falls below ``reject_settle_tolerance`` (not in a warm start) and at each
convergence, by the normalised residual of every fix of the problem against its σ from the
marginals at that point (:func:`gross_error_test`): a fix beyond ``reject_sigma`` (and
``reject_min_m``) is left out; a fix left out earlier that is consistent now comes back.
The problem given is never changed: the fixes used, rejected and readmitted are in the
:class:`Solution`. The factorisation at the solution gives the marginals
(:func:`marginal_sigmas`), the withheld-fix prediction (:mod:`gnss_ins.smoother.predict`)
and the redundancy (:mod:`gnss_ins.smoother.redundancy`: its solves; the traces from the
covariance).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import gtsam
import numpy as np
from numpy.typing import NDArray

from gnss_ins.config.smoother import GnssFactorConfig, SmootherConfig
from gnss_ins.errors import SolverError
from gnss_ins.factors.dense import corrected, increments, so3_exp_and_right_jacobian
from gnss_ins.factors.imu import ImuRows, imu_residual
from gnss_ins.factors.problem import Problem
from gnss_ins.factors.residuals import (
    ACCEL_BIAS,
    ACCEL_SCALE,
    ARM,
    CALIB,
    GYRO_BIAS,
    Increments,
    gnss_residual,
    preintegration_bias,
)
from gnss_ins.smoother.groups import row_sigma
from gnss_ins.smoother.linear import (
    BIAS,
    GNSS_ERROR,
    MARGINAL_RIDGES,
    POSE,
    VELOCITY,
    Covariance,
    Factor,
    Layout,
    Normal,
    RowBlock,
    SingularError,
    ridged_covariance,
    sparse_rows,
)
from gnss_ins.smoother.redundancy import GROUPS, LabelledSystem
from gnss_ins.smoother.rows import (
    Evaluation,
    Point,
    antenna_at_states,
    evaluate,
    gnss_sigma,
)

if TYPE_CHECKING:
    from gnss_ins.smoother.noise_result import AutoNoise

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

X = gtsam.symbol_shorthand.X
V = gtsam.symbol_shorthand.V
B = gtsam.symbol_shorthand.B  # interval i's bias at its start, as its preintegration sees it
C = gtsam.symbol_shorthand.C  # interval i's bias at its end, on the same footing

CONVERGED_COST = "converged: relative cost decrease below relative_tolerance"
CONVERGED_STEP = "converged: scaled step below step_tolerance"
CONVERGED_GRADIENT = "converged: zero gradient (a Gauss-Newton step gains below gradient_tolerance)"
ITERATION_LIMIT = "iteration limit: max_iterations reached before convergence"
STALLED = "stalled: no step lowers the cost even at lambda_max"
STOP_REASONS = (CONVERGED_COST, CONVERGED_STEP, CONVERGED_GRADIENT, ITERATION_LIMIT, STALLED)

MAX_GROSS_CHECKS = 4  # gross-error tests per solve (the last one that changes nothing ends it)
# From an accepted step that lowers the cost by less than this (relative) on, the solve's
# magnetometer rows carry the Cauchy loss's own curvature (gnss_ins.smoother.rows); the
# marginals, the gross-error tests and the system kept are made from the reweighted rows.
CURVATURE_FROM = 0.1

# A mean acceleration between two states above this (m/s², ~20 g) names absurd IMU samples
# as the likely cause of a singular system.
ABSURD_ACCEL_MPS2 = 200.0


@dataclass(frozen=True)
class FinalSystem:
    """The solve's linear system at its solution, its one undamped factorisation and the
    covariance blocks that gives (``marginals``)."""

    layout: Layout
    rows: list[RowBlock]
    marginals: Marginals

    def group_traces(self) -> dict[str, float]:
        """tr H_gg of every factor group's rows from the covariance
        (:meth:`~gnss_ins.smoother.linear.Covariance.hat_trace`): exactly what the
        Hutchinson probes of :mod:`gnss_ins.smoother.redundancy` estimate."""
        cov = self.marginals.covariance
        names = dict.fromkeys(blk.group for blk in self.rows)
        return {g: cov.hat_trace([b for b in self.rows if b.group == g]) for g in names}


@dataclass
class Solution:
    """The optimised states and calibration, with their uncertainty. ``fix_used`` are the
    fixes of the final solve (the problem's, less ``fix_rejected``, the gross errors)."""

    R: FloatArray  # (N, 3, 3) enu_R_imu
    p: FloatArray  # (N, 3) IMU position, ENU
    v: FloatArray  # (N, 3)
    bias: FloatArray  # (N, 6) accel, gyro
    calib: FloatArray  # (N_CALIB,)
    gnss_error: FloatArray  # (N, 3) the correlated GNSS error state (0 when not modelled)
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
    sigma_bias: FloatArray | None = None  # (N, 6) σ of the accel, gyro bias
    # correlation of the antenna arm's z with the IMU's height at the middle fix: on level
    # roads only their sum is seen
    arm_z_p_z_correlation: float | None = None
    # the noise scales of `[noise] mode = "auto"` (gnss_ins.smoother.noise_auto), set by
    # smooth_recording; None when the config's σ were used as written
    noise: AutoNoise | None = None
    config: SmootherConfig | None = None  # the config solved with (its σ scaled, if auto)
    # unknowns whose σ the data and priors do not determine (named), and why
    undetermined: list[str] = field(default_factory=list)
    fixes_readmitted: int = 0  # fixes left out by a gross-error test, then used again
    # the marginals at the solution (None without); the withheld prediction reads them
    covariance: Covariance | None = None
    # the linear system at the solution and its undamped factorisation, kept when asked
    # (``solve(keep_system=True)``: the redundancy of --noise auto reuses them)
    system: FinalSystem | None = None

    @property
    def point(self) -> Point:
        return Point(self.R, self.p, self.v, self.bias, self.calib, self.gnss_error)


def antenna_enu(pb: Problem, sol: Solution, idx: IntArray) -> FloatArray:
    """The smoothed antenna (ENU) at the fix instants of states ``idx``: the factor's own
    prediction (:func:`gnss_ins.factors.residuals.antenna_enu`)."""
    return antenna_at_states(pb, sol.point, idx)


# ---------------------------------------------------------------------------------------
# The graph


def initial_point(pb: Problem) -> Point:
    """The problem's initial values: zero accelerometer bias and GNSS errors."""
    n = len(pb.t_s)
    bias = np.zeros((n, 6))
    bias[:, 3:] = pb.init_gyro_bias
    return Point(pb.init_R, pb.init_p, pb.init_v, bias, pb.calib_prior.copy(), np.zeros((n, 3)))


def pose_retract(R: FloatArray, p: FloatArray, d: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Poses (R (N, 3, 3), p (N, 3)) moved by tangent steps d (N, 6: rotation, translation)
    as GTSAM's Pose3 retracts them (its exponential map): R Exp(ω), p + R J_l(ω) u."""
    step, jr = so3_exp_and_right_jacobian(d[:, 0:3])
    u = (np.swapaxes(jr, 1, 2) @ d[:, 3:6, None])[..., 0]  # J_l(ω) = J_r(ω)ᵀ
    return R @ step, p + (R @ u[..., None])[..., 0]


def pose_prior_graph(pb: Problem, cfg: SmootherConfig) -> gtsam.NonlinearFactorGraph:
    """The weak prior on the first pose (GTSAM's factor: its Jacobian is Pose3's)."""
    g = gtsam.NonlinearFactorGraph()
    s = cfg.solver
    pose_sigma = np.array([*s.first_pose_prior_sigma_rad] + [s.first_pose_prior_sigma_m] * 3)
    g.add(
        gtsam.PriorFactorPose3(
            X(0),
            gtsam.Pose3(gtsam.Rot3(pb.init_R[0]), pb.init_p[0]),
            gtsam.noiseModel.Diagonal.Sigmas(pose_sigma),
        )
    )
    return g


def gauss_markov_chain(
    t_s: FloatArray, sigma_m: FloatArray, tau_s: float
) -> tuple[FloatArray, FloatArray]:
    """The chain E_{i+1} − φE_i ~ N(0, q²) over the times ``t_s`` (N,) for per-axis σ
    ``sigma_m`` (3,) and correlation time ``tau_s``: φ (N − 1,) and q (N − 1, 3)."""
    phi = np.exp(-np.diff(t_s) / tau_s)
    q = sigma_m[None, :] * np.sqrt(np.maximum(1.0 - phi[:, None] ** 2, 1e-300))
    return phi, q


def gauss_markov_terms(
    pb: Problem, cfg: SmootherConfig
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The GNSS error chain over the states at the config's σ and τ: φ (N − 1,), the
    per-axis innovation σ (N − 1, 3) and the first state's σ (3,)."""
    sig = row_sigma(cfg, "gnss_gm")
    phi, q = gauss_markov_chain(pb.t_s, sig, cfg.gnss.correlation_time_s)
    return phi, q, sig


def gauss_markov_rows(
    e_m: FloatArray, sigma_m: FloatArray, phi: FloatArray, q: FloatArray
) -> list[RowBlock]:
    """The GNSS error chain's whitened rows at the errors ``e_m`` (N, 3): E_0 ~ N(0, σ²) (per
    axis σ ``sigma_m``) and E_{i+1} − φE_i ~ N(0, q²) (:func:`gauss_markov_chain`)."""
    n = len(e_m)
    A = np.diag(1.0 / sigma_m)[None]
    out = [RowBlock("gnss_gm", np.zeros(1, np.intp), A, -(e_m[0] / sigma_m)[None], cols=GNSS_ERROR)]
    if n > 1:
        A = np.zeros((n - 1, 3, 3))
        An = np.zeros((n - 1, 3, 3))
        ii = np.arange(3)
        A[:, ii, ii] = -phi[:, None] / q
        An[:, ii, ii] = 1.0 / q
        r = (e_m[1:] - phi[:, None] * e_m[:-1]) / q
        out.append(RowBlock("gnss_gm", np.arange(n - 1), A, -r, A_next=An, cols=GNSS_ERROR))
    return out


def _unit_sqrt(info: FloatArray) -> FloatArray:
    """U with UᵀU = info (symmetric, positive semi-definite)."""
    w, vec = np.linalg.eigh(info)
    out: FloatArray = np.sqrt(np.clip(w, 0.0, None))[:, None] * vec.T
    return out


@dataclass(frozen=True)
class Iterate:
    """A point of the solve: every variable as arrays, the fixes used, the project's factors
    there (rows only where linearised) and the total cost."""

    point: Point
    fix_used: BoolArray
    evaluation: Evaluation
    cost: float


class DriveGraph:
    """The drive's factors (module docstring) and its linear system's layout."""

    def __init__(
        self,
        pb: Problem,
        cfg: SmootherConfig,
        start: Point | None = None,
    ) -> None:
        """The IMU factors' σ are the preintegration's times the problem's
        ``imu_sigma_scale`` (their rows ÷, their cost ÷ its square)."""
        self.problem = pb
        self.cfg = cfg
        self.n = len(pb.t_s)
        self.correlated = cfg.gnss.correlated
        self.layout = Layout(self.n, 18 if self.correlated else 15, pb.calib_prior.size)
        self.pose_prior = pose_prior_graph(pb, cfg)
        self.imu_scale = pb.imu_sigma_scale
        self.start = initial_point(pb) if start is None else start
        ss = pb.nhc_sub
        self._inc_ref: Increments | None = None
        self._inc_bias: FloatArray | None = None
        self._inc_scale = self.start.calib[ACCEL_SCALE].copy()
        if ss is not None and ss.use.any():  # integrated once, corrected per evaluation
            b0 = self.start.bias
            self._inc_ref = increments(ss, b0[:, ACCEL_BIAS], b0[:, GYRO_BIAS], self._inc_scale)
            self._inc_bias = b0[ss.state]
        self.phi, self.q, self.sigma0 = gauss_markov_terms(pb, cfg)
        nz = cfg.imu
        self.bias_prior_sigma = np.array(
            [nz.accel_bias_prior_mps2] * 3 + [nz.gyro_bias_prior_radps] * 3
        )
        self.bias_prior_mean = np.r_[np.zeros(3), pb.init_gyro_bias]
        self.calib_sqrt_info = _unit_sqrt(pb.calib_prior_information)
        self.zupt = np.flatnonzero(pb.stationary) if cfg.zupt.enabled else np.zeros(0, np.intp)
        self.curvature = False  # the magnetometer rows with the loss's curvature (rows.py)
        self._reweighted: tuple[Normal, Normal] | None = None  # (normal, reweighted)

    # -- evaluation -------------------------------------------------------------------
    def sub_increments(self, point: Point) -> Increments | None:
        ss = self.problem.nhc_sub
        if ss is None or self._inc_ref is None or self._inc_bias is None:
            return None
        return corrected(
            self._inc_ref,
            self._inc_bias,
            point.bias[ss.state],
            self._inc_scale,
            point.calib[ACCEL_SCALE],
        )

    def imu_rows(self, point: Point, *, jacobians: bool = False) -> ImuRows:
        """The IMU factors at a point (:mod:`gnss_ins.factors.imu`), whitened with the
        problem's ``imu_sigma_scale``: each interval reads its bias at both ends as its
        preintegration sees it (B(i), C(i) of the module docstring)."""
        scale = point.calib[ACCEL_SCALE]
        f_mean = self.problem.accel_mean_mps2
        rows = imu_residual(
            point.R,
            point.p,
            point.v,
            preintegration_bias(point.bias[:-1], scale, f_mean),
            preintegration_bias(point.bias[1:], scale, f_mean),
            self.problem.imu_deltas,
            jacobians=jacobians,
        )
        return ImuRows(rows.r / self.imu_scale, None if rows.J is None else rows.J / self.imu_scale)

    def first_pose(self, point: Point) -> gtsam.Values:
        """The first pose as GTSAM values (what its prior factor reads)."""
        vals = gtsam.Values()
        vals.insert(X(0), gtsam.Pose3(gtsam.Rot3(point.R[0]), point.p[0]))
        return vals

    def at(
        self,
        point: Point,
        fix_used: BoolArray,
        *,
        jacobians: bool = False,
    ) -> Iterate:
        """Evaluate everything at a point with the fixes ``fix_used``; the project's rows
        only with ``jacobians`` (:meth:`project`)."""
        ev = self.project(point, fix_used, jacobians=jacobians)
        imu = 0.5 * float(np.sum(self.imu_rows(point).r ** 2)) if self.n > 1 else 0.0
        prior = float(self.pose_prior.error(self.first_pose(point)))
        cost = imu + prior + ev.cost + self.numpy_cost(point)
        return Iterate(point, fix_used, ev, cost)

    def project(self, point: Point, fix_used: BoolArray, *, jacobians: bool) -> Evaluation:
        """The project's factors at a point (:func:`~gnss_ins.smoother.rows.evaluate`; the
        magnetometer's rows with the loss's curvature once the solve has switched
        :attr:`curvature` on)."""
        return evaluate(
            self.problem,
            self.cfg,
            point,
            fix_used,
            correlated=self.correlated,
            sub_increments=self.sub_increments(point),
            jacobians=jacobians,
            curvature=self.curvature,
        )

    def start_iterate(self, fix_used: BoolArray) -> Iterate:
        return self.at(self.start, fix_used)

    def numpy_rows(self, point: Point) -> list[RowBlock]:
        """The rows of the priors, the zero-velocity states and the GNSS error's chain."""
        L = self.layout
        c = L.c
        out = []
        # first bias
        A = np.diag(1.0 / self.bias_prior_sigma)[None]
        r = (point.bias[0] - self.bias_prior_mean) / self.bias_prior_sigma
        out.append(RowBlock("prior", np.zeros(1, np.intp), A, -r[None], cols=BIAS))
        # calibration
        U = self.calib_sqrt_info
        r = U @ (point.calib - self.problem.calib_prior)
        out.append(
            RowBlock(
                "prior",
                np.zeros(1, np.intp),
                np.zeros((1, c, 0)),
                -r[None],
                A_calib=U[None],
                cols=slice(0, 0),
            )
        )
        if self.zupt.size:
            k = self.zupt
            sz = self.cfg.zupt.sigma_mps
            A = np.broadcast_to(np.eye(3) / sz, (k.size, 3, 3))
            out.append(RowBlock("zupt", k, A, -point.v[k] / sz, cols=VELOCITY))
        if self.correlated:
            out += gauss_markov_rows(point.gnss_error, self.sigma0, self.phi, self.q)
        return out

    def numpy_cost(self, point: Point) -> float:
        """½ Σ r² of :meth:`numpy_rows` (without building them)."""
        cost = 0.5 * float(
            np.sum(((point.bias[0] - self.bias_prior_mean) / self.bias_prior_sigma) ** 2)
        )
        cost += 0.5 * float(
            np.sum((self.calib_sqrt_info @ (point.calib - self.problem.calib_prior)) ** 2)
        )
        if self.zupt.size:
            cost += 0.5 * float(np.sum((point.v[self.zupt] / self.cfg.zupt.sigma_mps) ** 2))
        if self.correlated:
            e = point.gnss_error
            cost += 0.5 * float(np.sum((e[0] / self.sigma0) ** 2))
            cost += 0.5 * float(np.sum(((e[1:] - self.phi[:, None] * e[:-1]) / self.q) ** 2))
        return cost

    def builtin_rows(self, point: Point) -> list[RowBlock]:
        """The IMU factors linearised at ``point`` (keys x_i, v_i, x_j, v_j, B(i), C(i)) as
        one block on states i and i + 1 and the accelerometer's scale (module docstring),
        and GTSAM's prior on the first pose."""
        n = self.n
        out = []
        if n > 1:
            imu = self.imu_rows(point, jacobians=True)
            assert imu.J is not None
            J, b = imu.J, -imu.r  # (n − 1, 15, 30), (n − 1, 15)
            # keys x_i, v_i, x_j, v_j, B(i), C(i) → [pose, velocity, bias] of i and of j
            A = np.concatenate([J[:, :, 0:9], J[:, :, 18:24]], axis=2)
            An = np.concatenate([J[:, :, 9:18], J[:, :, 24:30]], axis=2)
            # B(i), C(i) both move by −δs ⊙ f̄_i in their accelerometer part (the only
            # calibration columns these rows touch)
            f_mean = self.problem.accel_mean_mps2
            Ac = -(J[:, :, 18:21] + J[:, :, 24:27]) * f_mean[:, None, :]
            scale_cols = np.arange(ACCEL_SCALE.start, ACCEL_SCALE.stop)
            out.append(
                RowBlock(
                    "imu",
                    np.arange(n - 1),
                    A,
                    b,
                    A_next=An,
                    A_calib=Ac,
                    cols=slice(0, 15),
                    calib_cols=scale_cols,
                )
            )
        Ap, bp = self.pose_prior.linearize(self.first_pose(point)).at(0).jacobian()
        out.append(RowBlock("prior", np.zeros(1, np.intp), Ap[None], bp[None], cols=POSE))
        return out

    def linearize(self, it: Iterate) -> tuple[Iterate, list[RowBlock]]:
        """Every factor's whitened rows at ``it`` (the project's evaluated with Jacobians)."""
        if not it.evaluation.blocks:  # a trial point: its cost is known, its rows are made
            ev = self.project(it.point, it.fix_used, jacobians=True)
            it = Iterate(it.point, it.fix_used, ev, it.cost)
        rows = [*self.builtin_rows(it.point), *self.numpy_rows(it.point), *it.evaluation.blocks]
        return it, rows

    def normal(self, it: Iterate) -> tuple[Iterate, Normal]:
        self._reweighted = None  # (the last one's: not held while the new one is made)
        it, rows = self.linearize(it)
        return it, Normal.of(self.layout, rows)

    def reweighted(self, it: Iterate, normal: Normal) -> Normal:
        """``normal`` (at ``it``) as the reweighted rows make it: itself, or with the
        blocks that carried the loss's curvature swapped for their reweighted rows
        (:attr:`~gnss_ins.smoother.rows.Evaluation.swaps`); made once per linearisation
        (the zero-gradient test and the marginals share it and its undamped factor)."""
        if not it.evaluation.swaps:
            return normal
        if self._reweighted is None or self._reweighted[0] is not normal:
            out = normal
            for used, plain in it.evaluation.swaps:
                out = out.replaced(used, plain)
            self._reweighted = (normal, out)
        return self._reweighted[1]

    def retract(self, it: Iterate, delta: FloatArray, fix_used: BoolArray) -> Iterate:
        """The point ``it`` moved by the tangent step ``delta`` (layout order): GTSAM's
        retraction for the poses (:func:`pose_retract`), additive for the rest; the cost
        there (no rows)."""
        L = self.layout
        d = delta[: L.n_state].reshape(L.n, L.s)
        pt = it.point
        R, p = pose_retract(pt.R, pt.p, d[:, POSE])
        e = pt.gnss_error + d[:, GNSS_ERROR] if self.correlated else pt.gnss_error
        point = Point(
            R,
            p,
            pt.v + d[:, VELOCITY],
            pt.bias + d[:, BIAS],
            pt.calib + delta[L.n_state :],
            e,
        )
        return self.at(point, fix_used)

    # -- what a singular system means -------------------------------------------------
    def describe_column(self, column: int) -> str:
        """An unknown of the linear system in words: which variable of which state, when."""
        k, what = self.layout.describe(column)
        if k is None:
            j = column - self.layout.n_state
            return f"the calibration's {CALIB[j]}" if j < len(CALIB) else "the calibration"
        t = self.problem.t_s[k]
        return f"the {what} of state {k} ({t:.1f} s after the first IMU sample)"

    def indeterminate(self, column: int, where: str) -> SolverError:
        """A singular system as one line with the likely cause."""
        near = f" near {self.describe_column(column)}"
        pb = self.problem
        causes = []
        if pb.imu_gaps:
            at, length = max(pb.imu_gaps, key=lambda g: g[1])
            causes.append(f"an IMU gap of {length:.1f} s at {at:.1f} s")
        d = pb.imu_deltas
        dv = np.linalg.norm(d.delta[:, 6:9], axis=1) / np.maximum(d.dt, 1e-9)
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
# Marginals (one factorisation at the solution)


def undamped_factor(normal: Normal) -> tuple[Factor, float]:
    """The factor of the undamped scaled system; where it is singular, with the smallest
    ridge that factors (:data:`~gnss_ins.smoother.linear.MARGINAL_RIDGES`: the
    undetermined directions then show a huge VIF)."""
    err: SingularError | None = None
    for ridge in MARGINAL_RIDGES:
        try:
            return normal.factor(0.0, ridge), ridge
        except SingularError as e:
            err = e
    raise err if err is not None else SingularError(0)


@dataclass(frozen=True)
class Marginals:
    """The undamped factorisation at a point and the covariance blocks it gives."""

    factor: Factor
    covariance: Covariance
    ridge: float  # 0: the undamped system factored as it is


def factor_at_solution(graph: DriveGraph, normal: Normal) -> tuple[Factor, float]:
    """:func:`undamped_factor`, a failure even with the ridges as one line naming where."""
    try:
        return undamped_factor(normal)
    except SingularError as err:
        raise graph.indeterminate(err.column, "system at the solution (the uncertainty)") from None


def marginals_of(graph: DriveGraph, normal: Normal) -> Marginals:
    fac, ridge = factor_at_solution(graph, normal)
    return Marginals(fac, ridged_covariance(normal, fac, ridge), ridge)


def undetermined_names(graph: DriveGraph, cov: Covariance) -> list[str]:
    """The unknowns the data and priors do not determine, grouped: the calibration's by
    name, the states' by kind with the span of states."""
    bad = np.flatnonzero(cov.undetermined)
    out: list[str] = []
    by_kind: dict[str, list[int]] = {}
    for col in bad.tolist():
        k, what = graph.layout.describe(col)
        if k is None:
            out.append(graph.describe_column(col).removeprefix("the "))
        else:
            by_kind.setdefault(what, []).append(k)
    t = graph.problem.t_s
    for what, ks in by_kind.items():
        lo, hi = min(ks), max(ks)
        states = f"state {lo}" if lo == hi else f"{len(set(ks))} states between {lo} and {hi}"
        out.append(f"{what} of {states} ({t[lo]:.1f}–{t[hi]:.1f} s)")
    return out


@dataclass(frozen=True)
class Uncertainty:
    """σ from the marginals of the undamped system at the solution (NaN where undetermined)."""

    sigma_p: FloatArray  # (N, 3) ENU position σ (m)
    sigma_heading_rad: FloatArray  # (N,)
    sigma_calib: FloatArray  # (N_CALIB,)
    calib_covariance: FloatArray  # (N_CALIB, N_CALIB)
    sigma_bias: FloatArray  # (N, 6)
    arm_z_p_z_correlation: float | None
    undetermined: list[str]
    covariance: Covariance


def _masked_sqrt(var: FloatArray, bad: NDArray[np.bool_]) -> FloatArray:
    out: FloatArray = np.where(bad, np.nan, np.sqrt(np.clip(var, 0.0, None)))
    return out


def marginal_sigmas(graph: DriveGraph, final: Iterate, m: Marginals) -> Uncertainty:
    """Per-state ENU position σ, heading σ, the calibration's σ and covariance, the bias σ
    and corr(arm z, height) from the marginals at the solution."""
    cov = m.covariance
    L = graph.layout
    R = final.point.R
    bad = cov.undetermined
    bad_s = bad[: L.n_state].reshape(L.n, L.s)
    bad_c = bad[L.n_state :]
    S = cov.state
    Rt = np.swapaxes(R, -1, -2)
    cov_p = R @ S[:, 3:6, 3:6] @ Rt  # Pose3's δt is in the body frame
    cov_th = R @ S[:, 0:3, 0:3] @ Rt
    bad_p = np.repeat(bad_s[:, 3:6].any(axis=1, keepdims=True), 3, axis=1)
    bad_th: NDArray[np.bool_] = np.asarray(bad_s[:, 0:3].any(axis=1))
    corr = None
    used = np.flatnonzero(final.fix_used)
    if used.size:
        i = int(used[used.size // 2])
        g = R[i][2]  # the ENU height moves by (R δt)_z
        arm_z = ARM.start + 2
        var_p = float(g @ S[i, 3:6, 3:6] @ g)
        var_l = float(cov.calib[arm_z, arm_z])
        if var_p > 0 and var_l > 0 and not (bad_c[arm_z] or bad_s[i, 3:6].any()):
            corr = float((cov.state_calib[i, 3:6, arm_z] @ g) / np.sqrt(var_p * var_l))
    return Uncertainty(
        sigma_p=_masked_sqrt(np.diagonal(cov_p, axis1=1, axis2=2), bad_p),
        sigma_heading_rad=_masked_sqrt(cov_th[:, 2, 2], bad_th),
        sigma_calib=_masked_sqrt(np.diag(cov.calib), bad_c),
        calib_covariance=cov.calib,
        sigma_bias=_masked_sqrt(np.diagonal(S[:, 9:15, 9:15], axis1=1, axis2=2), bad_s[:, 9:15]),
        arm_z_p_z_correlation=corr,
        undetermined=undetermined_names(graph, cov),
        covariance=cov,
    )


# ---------------------------------------------------------------------------------------
# Gross GNSS errors


def gross_error_test(graph: DriveGraph, it: Iterate, cov: Covariance) -> BoolArray:
    """Every fix the problem offers, used or not, against its σ at ``it``:

        d_k = (z_k − antenna_k − e_k)_EN,   σ²_k = σ_w²/w_k ∓ Var(antenna_k + e_k)

    (− for a fix the fit used, with its robust weight w_k: the residual's own variance;
    + for one left out: the prediction's), Var from the marginals (the Jacobians of the
    GNSS factor through the state's block and the calibration). A fix is left out when
    ‖d_k/σ_k‖ > ``reject_sigma`` and |d_k| > ``reject_min_m``; returns those (N,)."""
    pb, cfg = graph.problem, graph.cfg
    cand = np.flatnonzero(pb.fix_used)
    reject = np.zeros(graph.n, dtype=bool)
    if not cand.size:
        return reject
    pt = it.point
    e = pt.gnss_error[cand] if graph.correlated else None
    r, Jp, Jv, Jb, Jc = gnss_residual(
        pt.R[cand],
        pt.p[cand],
        pt.v[cand],
        pt.bias[cand],
        pb.omega_radps[cand],
        pb.accel_mps2[cand],
        pb.gravity_mps2,
        pb.z_enu[cand],
        pt.calib,
        e,
    )
    s = graph.layout.s
    Js = np.zeros((cand.size, 3, s))
    Js[:, :, POSE], Js[:, :, VELOCITY], Js[:, :, BIAS] = Jp, Jv, Jb
    if graph.correlated:
        Js[:, :, GNSS_ERROR] = np.eye(3)
    Sk, Skc = cov.state[cand], cov.state_calib[cand]
    var = (
        Js @ Sk @ np.swapaxes(Js, 1, 2)
        + 2.0 * Js @ Skc @ np.swapaxes(Jc, 1, 2)
        + Jc @ cov.calib @ np.swapaxes(Jc, 1, 2)
    )
    var_h = np.diagonal(var, axis1=1, axis2=2)[:, :2]
    sigma_w = gnss_sigma(cfg)[:2]
    used = it.fix_used[cand]
    w = np.clip(it.evaluation.gnss_weight[cand], 1e-6, 1.0)
    white = sigma_w[None, :] ** 2 / w[:, None]
    v_res = np.where(used[:, None], white - var_h, white + var_h)
    testable = np.all(v_res > 1e-6 * white, axis=1)  # a fix that alone fixes its state: no test
    d = -r[:, :2]  # z − prediction
    stat = np.sqrt(np.sum(d**2 / np.where(testable[:, None], v_res, 1.0), axis=1))
    g = cfg.gnss
    reject[cand] = testable & (stat > g.reject_sigma) & (np.hypot(*d.T) > g.reject_min_m)
    return reject


# ---------------------------------------------------------------------------------------
# Levenberg-Marquardt


@dataclass
class LmResult:
    final: Iterate
    normal: Normal  # the linear system at ``final``
    iterations: int
    stop_reason: str
    fix_used: BoolArray
    fix_rejected: BoolArray
    history: list[dict[str, float]]
    marginals: Marginals | None = None  # at ``final``, when a gross-error test computed them
    readmitted: int = 0


def _gauss_newton_decrease(normal: Normal) -> float:
    """½ gᵀN⁻¹g: what an undamped step would gain on the linear model (inf if singular)."""
    try:
        return normal.step(0.0)[1]
    except SingularError:
        return float("inf")


def levenberg_marquardt(
    graph: DriveGraph,
    start: Iterate,
    say: Callable[[str], None],
    *,
    warm: bool = False,
) -> LmResult:
    """Minimise the total cost from ``start`` (module docstring). Every fix of the problem
    is a candidate; those ``start`` does not use count as left out (a warm start may carry
    a previous solve's) and are tested like the rest. ``warm``: ``start`` is the solution
    of a nearby problem (the same drive at other σ), so λ begins at ``lambda_min``, not at
    ``initial_lambda``: the linear model is good there, and from 1e-3 the damping took four
    or five accepted steps (÷ 100 each) just to come down to where the steps of the weakly
    determined directions are taken (``--noise auto``'s rounds: 5-7 iterations each); its
    first gross-error test is at convergence (none on the way: the start's fixes were
    tested at its own solution)."""
    s = graph.cfg.solver
    gcfg = graph.cfg.gnss
    candidates = graph.problem.fix_used.copy()
    used = candidates & start.fix_used
    rejected = candidates & ~used
    current, normal = graph.normal(start)
    lam = s.lambda_min if warm else s.initial_lambda
    history: list[dict[str, float]] = [{"iteration": 0, "cost": current.cost, "lambda": lam}]
    say(f"iteration 0: cost {current.cost:.6g}")
    checks_left = MAX_GROSS_CHECKS if gcfg.reject_sigma > 0 else 0
    # a warm start's fixes were tested at its own solution: the first test is at
    # convergence (measured: the same fixes, scales and σ in --noise auto's rounds)
    settle_pending = checks_left > 0 and not warm
    readmitted = 0
    marg: Marginals | None = None
    it = 0
    stop: str | None = ITERATION_LIMIT

    while True:
        if it >= s.max_iterations:
            stop = ITERATION_LIMIT
            break
        it += 1
        trial, lam, reason, delta, gain = _lm_try(graph, current, normal, lam, used)
        if trial is None:
            stop = reason  # a zero gradient, or stalled
        else:
            rel = (current.cost - trial.cost) / max(current.cost, 1e-300)
            step = float(np.max(np.abs(delta * normal.scale())))
            del current, normal  # the old rows and factors: not held while the new are made
            if rel < CURVATURE_FROM and graph.cfg.mag.enabled:
                graph.curvature = True  # near the minimum: the loss's own curvature
            current, normal = graph.normal(trial)
            marg = None
            # a model that predicted the decrease well (gain ratio > 0.75): λ falls faster
            down = s.lambda_factor ** (2 if gain > 0.75 else 1)
            lam = max(lam / down, s.lambda_min)
            history.append(
                {"iteration": it, "cost": current.cost, "lambda": lam,
                 "relative_decrease": rel, "step": step}
            )  # fmt: skip
            say(
                f"iteration {it}: cost {current.cost:.6g} (−{100 * rel:.3g} %), "
                f"λ {lam:.1e}, scaled step {step:.3g}"
            )
            if rel < s.relative_tolerance:
                stop = CONVERGED_COST
            elif step < s.step_tolerance:
                stop = CONVERGED_STEP
            elif settle_pending and rel < s.reject_settle_tolerance:
                stop = None  # settled enough for a first gross-error test
            else:
                continue
        if checks_left:
            checks_left -= 1
            settle_pending = False
            marg = marginals_of(graph, graph.reweighted(current, normal))
            new_rejected = candidates & gross_error_test(graph, current, marg.covariance)
            if not np.array_equal(new_rejected, rejected):
                back, out = rejected & ~new_rejected, new_rejected & ~rejected
                readmitted += int(back.sum())
                rejected = new_rejected
                used = candidates & ~rejected
                again = graph.at(current.point, used)
                del current, normal, marg
                current, normal = graph.normal(again)
                history[-1]["cost_after_rejection"] = current.cost
                say(
                    f"{_rejection_line(int(out.sum()), int(back.sum()), gcfg)}: the cost with "
                    f"the fixes used now {current.cost:.6g} (the next decrease is from it)"
                )
                lam, marg = max(lam, s.initial_lambda * 1e-3), None
                continue
        if stop is None:
            continue  # the settle test changed nothing: iterate on
        break
    assert stop is not None
    if stop not in (CONVERGED_COST, CONVERGED_STEP):
        say(f"iteration {it}: {stop}")
    # the system the marginals and the redundancy read: the reweighted rows' (made once:
    # the last gross-error test's when it was at this point)
    final = graph.reweighted(current, normal)
    return LmResult(current, final, it, stop, used, rejected, history, marg, readmitted)


def _rejection_line(out: int, back: int, g: GnssFactorConfig) -> str:
    words = []
    if out:
        words.append(
            f"{out} fixes left out (normalised residual over {g.reject_sigma:g}σ and "
            f"{g.reject_min_m:g} m from the predicted antenna)"
        )
    if back:
        words.append(f"{back} fixes left out before are consistent again and used")
    return "; ".join(words)


def _lm_try(
    graph: DriveGraph, current: Iterate, normal: Normal, lam: float, used: BoolArray
) -> tuple[Iterate | None, float, str, FloatArray, float]:
    """Damped tries from ``current`` until one lowers the cost: (trial or None, λ, the
    stop reason when none does, the step, the gain ratio actual / predicted decrease)."""
    try:
        return _damped_tries(graph, current, normal, lam, used)
    finally:
        normal.forget_scaled()  # the tries' scaled copy: not held past them


def _damped_tries(
    graph: DriveGraph, current: Iterate, normal: Normal, lam: float, used: BoolArray
) -> tuple[Iterate | None, float, str, FloatArray, float]:
    s = graph.cfg.solver
    gradient_checked = False
    delta = np.zeros(graph.layout.size)
    while lam <= s.lambda_max:
        try:
            delta, predicted = normal.step(lam)
        except SingularError as err:
            raise graph.indeterminate(err.column, "linear system of the solve") from None
        if not gradient_checked and predicted <= s.gradient_tolerance * current.cost:
            gradient_checked = True  # little to gain here: is the gradient zero?
            gn = _gauss_newton_decrease(graph.reweighted(current, normal))
            if gn <= s.gradient_tolerance * current.cost:
                return None, lam, CONVERGED_GRADIENT, delta, 0.0
        candidate = graph.retract(current, delta, used)
        if np.isfinite(candidate.cost) and candidate.cost < current.cost:
            gain = (current.cost - candidate.cost) / max(predicted, 1e-300)
            return candidate, lam, "", delta, gain
        lam *= s.lambda_factor
    return None, lam, STALLED, delta, 0.0


# ---------------------------------------------------------------------------------------
# The linear system for the redundancy (noise auto)


def labelled_system(rows: list[RowBlock], layout: Layout) -> LabelledSystem:
    """The rows as one sparse matrix with their labels: group per row, series = the rows of
    one component of one group in time order."""
    A, b = sparse_rows(layout, rows)
    m = A.shape[0]
    group = np.empty(m, dtype=np.intp)
    comp = np.empty(m, dtype=np.intp)
    t_key = np.empty(m)
    row = 0
    for blk in rows:
        P, k = blk.b.shape
        group[row : row + P * k] = GROUPS.index(blk.group)
        comp[row : row + P * k] = np.tile(np.arange(k), P)
        t_key[row : row + P * k] = np.repeat(blk.state.astype(float), k)
        row += P * k
    series = np.empty(m, dtype=np.intp)
    series_group: list[int] = []
    for g in np.unique(group).tolist():
        for c in np.unique(comp[group == g]).tolist():
            here = (group == g) & (comp == c)
            series[here] = len(series_group)
            series_group.append(g)
    # each series in time order: rows of one block are, blocks of one group follow in order
    order = np.lexsort((t_key, series))  # stable: ties keep the blocks' order
    A = A[order]
    return LabelledSystem(
        A.tocsr(), b[order], group[order], series[order], np.array(series_group, dtype=np.intp)
    )


def fitted_system(
    pb: Problem, cfg: SmootherConfig, sol: Solution
) -> tuple[LabelledSystem, FinalSystem]:
    """The whitened linear system at the solution, every row labelled by its factor group
    and series (:mod:`gnss_ins.smoother.redundancy`), and its rows with their undamped
    factorisation and covariance: the solve's own when it kept them (``keep_system``), else
    linearised and factored here."""
    final = sol.system
    if final is None:
        graph = DriveGraph(pb, cfg, sol.point)
        it = graph.at(sol.point, sol.fix_used, jacobians=True)
        _, normal = graph.normal(it)
        final = FinalSystem(graph.layout, normal.rows, marginals_of(graph, normal))
    return labelled_system(final.rows, final.layout), final


# ---------------------------------------------------------------------------------------
# The whole solve


def solve(
    pb: Problem,
    cfg: SmootherConfig,
    progress: Callable[[str], None] | None = None,
    start: Point | None = None,
    *,
    keep_system: bool = False,
    start_fixes: BoolArray | None = None,
) -> Solution:
    """Optimise the problem (module docstring); ``pb`` is not changed. ``progress`` receives
    one line per step; ``start``: a point of the same problem to start from (another
    solution's, e.g. at other σ) instead of the problem's initial values; ``keep_system``:
    the solution carries its linear system and factorisation (:class:`FinalSystem`);
    ``start_fixes``: the fixes to start with (a warm start's, its gross errors left out: each
    fix is tested again, one left out can come back), else every usable one."""
    say = progress or (lambda _line: None)
    timings: dict[str, float] = {}
    t = time.perf_counter()
    graph = DriveGraph(pb, cfg, start)
    first = graph.start_iterate(pb.fix_used if start_fixes is None else pb.fix_used & start_fixes)
    timings["build_s"] = time.perf_counter() - t
    t = time.perf_counter()
    lm = levenberg_marquardt(graph, first, say, warm=start is not None)
    timings["optimize_s"] = time.perf_counter() - t
    final = lm.final
    unc = None
    kept = None
    marg = lm.marginals  # the last gross-error test's, at the solution (or None)
    if cfg.solver.marginals:
        t = time.perf_counter()
        marg = marg or marginals_of(graph, lm.normal)
        unc = marginal_sigmas(graph, final, marg)
        timings["marginals_s"] = time.perf_counter() - t
    if keep_system:
        kept = FinalSystem(graph.layout, lm.normal.rows, marg or marginals_of(graph, lm.normal))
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
        undetermined=[] if unc is None else unc.undetermined,
        fixes_readmitted=lm.readmitted,
        covariance=None if unc is None else unc.covariance,
        system=kept,
    )
