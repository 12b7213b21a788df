r"""The project's factors over a whole drive: robust cost and whitened rows, state by state.

Pure numpy (no gtsam): the rows are :class:`~gnss_ins.smoother.linear.RowBlock` s of
the drive's linear system (:mod:`gnss_ins.smoother.solve` adds GTSAM's IMU factors). At
a :class:`Point` (every variable of the drive as arrays) each factor of
:mod:`gnss_ins.factors.residuals` is evaluated for all its instants at once:

* GNSS, one per used fix: r = antenna − z + e, whitened by σ = (σ_h, σ_h, σ_v), Huber
  on the whitened norm s: ρ(s) = ½s² (s ≤ k), k s − ½k² (s > k);
* non-holonomic, at the moving states (with the rate averaged over ±½ sub-step, as at the
  sub-samples: :attr:`Problem.nhc_omega_radps`) and at the sub-samples between them:
  quadratic;
* magnetometer heading, at the states with a magnetometer sample: Cauchy,
  ρ(s) = ½k² log(1 + (s/k)²).

Robust factors enter the linear system as iteratively reweighted rows: √w·J, −√w·r with
w = ρ'(s)/s, so the rows' gradient Jᵀ w r is the robust cost's gradient exactly. Near the
minimum the solve may ask for the magnetometer's rows with the Cauchy loss's own curvature
instead (``curvature``): c = max(ρ''(s), :data:`CURVATURE_FLOOR`·w) in place of w, the
residual scaled to w/√c so the gradient stays exact. Reweighted rows overstate the
curvature of every residual in the loss's tails (where ρ'' < w), and the solve then creeps
(measured: drive1's solve at the shipped σ took 12 iterations, 11 with its circles'
calibration; with this from the point the cost falls by less than
:data:`~gnss_ins.smoother.solve.CURVATURE_FROM` an iteration, 8 and 8, each to a lower
cost, the simulated drives unchanged); from the start it cost the simulated drives twice
the iterations (their large first residuals). The floor keeps the model convex.
The same rows reweighted are made beside them (:attr:`Evaluation.swaps`): the marginals,
the gross-error tests and the redundancy read the reweighted system, as without.

Rows carry the layout of :mod:`gnss_ins.smoother.linear`: the state's pose (6), velocity
(3), bias (6) and GNSS error (3, when modelled) in the state's block, the calibration (N_CALIB)
in its own.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gnss_ins.config.smoother import SmootherConfig
from gnss_ins.factors.dense import increments
from gnss_ins.factors.problem import Problem
from gnss_ins.factors.residuals import (
    ACCEL_BIAS,
    ACCEL_SCALE,
    ARM,
    GYRO_BIAS,
    LATENCY,
    Increments,
    antenna_enu,
    gnss_residual,
    imu_rate_and_acceleration,
    mag_heading_residual,
    nhc_between_residual,
    nhc_between_state,
    nhc_residual,
    nhc_value,
)
from gnss_ins.smoother.groups import row_sigma
from gnss_ins.smoother.linear import BIAS, GNSS_ERROR, POSE, VELOCITY, RowBlock, narrowed

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class Point:
    """Every variable of the drive as arrays: a point of the optimisation."""

    R: FloatArray  # (N, 3, 3) enu_R_imu
    p: FloatArray  # (N, 3) IMU position, ENU (m)
    v: FloatArray  # (N, 3) IMU velocity, ENU (m/s)
    bias: FloatArray  # (N, 6) accelerometer (m/s²), gyro (rad/s)
    calib: FloatArray  # (N_CALIB,) see gnss_ins.factors.residuals.CALIB
    gnss_error: FloatArray  # (N, 3) correlated GNSS error (m; zero when not modelled)


@dataclass(frozen=True)
class Evaluation:
    """The project's factors at a point: robust cost (by factor kind), weights and rows."""

    cost: float
    costs: dict[str, float]
    gnss_weight: FloatArray  # (N,) robust weight of each state's fix (1: full; 1 where none)
    # the whitened rows (:mod:`gnss_ins.smoother.linear`); empty when evaluated for the cost
    blocks: list[RowBlock]
    # (block of ``blocks`` with the loss's curvature, the same rows reweighted): ``curvature``
    swaps: list[tuple[RowBlock, RowBlock]] = field(default_factory=list)


CURVATURE_FLOOR = 0.25  # of the reweighted curvature w, where the loss's own is below it


def huber(s: FloatArray, k: float) -> tuple[FloatArray, FloatArray]:
    """Huber cost ρ(s) and IRLS weight ρ'(s)/s of whitened norms s ≥ 0."""
    inside = s <= k
    cost = np.where(inside, 0.5 * s**2, k * s - 0.5 * k**2)
    weight = np.where(inside, 1.0, k / np.maximum(s, k))
    return cost, weight


def cauchy(s: FloatArray, k: float) -> tuple[FloatArray, FloatArray]:
    """Cauchy cost ρ(s) and IRLS weight ρ'(s)/s of whitened residuals s."""
    q = (s / k) ** 2
    return 0.5 * k**2 * np.log1p(q), 1.0 / (1.0 + q)


def gnss_sigma(cfg: SmootherConfig) -> FloatArray:
    """The white GNSS noise σ per ENU axis (m): the gnss group's row σ."""
    return row_sigma(cfg, "gnss")


def antenna_at_states(pb: Problem, point: Point, idx: IntArray) -> FloatArray:
    """The predicted antenna (ENU) at the fix instants of states ``idx`` (the one prediction,
    :func:`gnss_ins.factors.residuals.antenna_enu`, with the rate and acceleration at the state)."""
    R = point.R[idx]
    c = point.calib
    omega, accel = imu_rate_and_acceleration(
        R, pb.omega_radps[idx], pb.accel_mps2[idx], point.bias[idx], pb.gravity_mps2, c[ACCEL_SCALE]
    )
    return antenna_enu(R, point.p[idx], point.v[idx], omega, accel, c[ARM], float(c[LATENCY]))


class _RowCollector:
    """Rows of several factors as :class:`~gnss_ins.smoother.linear.RowBlock` s, each factor
    on some column blocks of its state (:data:`~gnss_ins.smoother.linear.POSE` …) and
    perhaps the calibration; ``jacobians=False`` keeps none (a trial point's cost)."""

    def __init__(self, state_columns: int, jacobians: bool) -> None:
        self.s = state_columns
        self.jacobians = jacobians
        self.blocks: list[RowBlock] = []

    def add(self, blk: RowBlock | None) -> None:
        """Keep a block of :meth:`block` (None: none was made)."""
        if blk is not None:
            self.blocks.append(blk)

    def block(
        self,
        kind: str,
        idx: IntArray,
        blocks: list[tuple[slice, FloatArray]],
        b: FloatArray,
        calib: FloatArray | None = None,
    ) -> RowBlock | None:
        """m rows of factor ``kind`` per state for the states ``idx``: (state columns, J
        (n, m, width)), b (n, m); ``calib`` (n, m, N_CALIB) the calibration's block. None
        without Jacobians (a trial point's cost); :meth:`add` keeps it."""
        if not self.jacobians:
            return None
        n, m = b.shape
        lo = min(cols.start for cols, _ in blocks)
        hi = max(cols.stop for cols, _ in blocks)
        A = np.zeros((n, m, hi - lo))  # only the columns the factor touches
        for cols, J in blocks:
            A[:, :, cols.start - lo : cols.stop - lo] = J
        order = np.argsort(idx, kind="stable")
        A_calib, calib_cols = (None, None) if calib is None else narrowed(calib[order])
        return RowBlock(
            kind,
            idx[order],
            A[order],
            b[order],
            A_calib=A_calib,
            cols=slice(lo, hi),
            calib_cols=calib_cols,
        )


def evaluate(
    pb: Problem,
    cfg: SmootherConfig,
    point: Point,
    fix_used: BoolArray,
    *,
    correlated: bool,
    sub_increments: Increments | None = None,
    jacobians: bool = True,
    curvature: bool = False,
) -> Evaluation:
    """The project's factors at ``point`` with the fixes ``fix_used`` (see module docstring).

    ``correlated``: the GNSS rows include the GNSS error state e (its column block).
    ``sub_increments``: the IMU increments to the non-holonomic sub-samples at the point's
    biases (:func:`gnss_ins.factors.dense.corrected`); None integrates them here.
    ``jacobians``: False gives the cost alone (no rows), for a trial point.
    ``curvature``: the magnetometer's rows with the loss's curvature (module docstring).
    """
    R, p, v, bias, c = point.R, point.p, point.v, point.bias, point.calib
    n = len(pb.t_s)
    costs: dict[str, float] = {}
    gnss_weight = np.ones(n)
    out = _RowCollector(18 if correlated else 15, jacobians)
    swaps: list[tuple[RowBlock, RowBlock]] = []

    gi = np.flatnonzero(fix_used)
    if gi.size:
        sigma = gnss_sigma(cfg)
        if not jacobians:  # the cost alone: the prediction, as gnss_residual makes it
            r = antenna_at_states(pb, point, gi) - pb.z_enu[gi]
            if correlated:
                r = r + point.gnss_error[gi]
            cost, w = huber(np.linalg.norm(r / sigma, axis=1), cfg.gnss.huber_k)
            costs["gnss"] = float(np.sum(cost))
            gnss_weight[gi] = w
        else:
            e = point.gnss_error[gi] if correlated else None
            r, Jp, Jv, Jb, Jc = gnss_residual(
                R[gi],
                p[gi],
                v[gi],
                bias[gi],
                pb.omega_radps[gi],
                pb.accel_mps2[gi],
                pb.gravity_mps2,
                pb.z_enu[gi],
                c,
                e,
            )
            rw = r / sigma
            cost, w = huber(np.linalg.norm(rw, axis=1), cfg.gnss.huber_k)
            costs["gnss"] = float(np.sum(cost))
            gnss_weight[gi] = w
            scale = (np.sqrt(w)[:, None] / sigma)[:, :, None]  # √w / σ per row
            blocks = [(POSE, Jp), (VELOCITY, Jv), (BIAS, Jb)]
            if correlated:
                blocks.append((GNSS_ERROR, np.broadcast_to(np.eye(3), Jv.shape)))
            blocks = [(cols, J * scale) for cols, J in blocks]
            out.add(out.block("gnss", gi, blocks, -rw * np.sqrt(w)[:, None], Jc * scale))

    if cfg.nhc.enabled:
        sigma_nhc = row_sigma(cfg, "nhc")  # lateral, vertical
        # (states, r, the Jacobians J_pose, J_vel, J_bias, J_calib or None for the cost)
        parts: list[tuple[IntArray, FloatArray, list[FloatArray] | None]] = []
        ni = np.flatnonzero(pb.moving)
        if ni.size:
            args = (R[ni], v[ni], bias[ni], pb.nhc_omega_radps[ni], c)
            if jacobians:
                r, *J = nhc_residual(*args)
                parts.append((ni, r, J))
            else:
                parts.append((ni, nhc_value(*args), None))
        ss = pb.nhc_sub
        if ss is not None and ss.use.any():
            inc = sub_increments
            if inc is None:
                inc = increments(ss, bias[:, ACCEL_BIAS], bias[:, GYRO_BIAS], c[ACCEL_SCALE])
            u = ss.use
            si = ss.state[u]
            gravity = np.array([0.0, 0.0, -pb.gravity_mps2])
            inc_u = inc.select(u)
            if jacobians:
                r, *J = nhc_between_residual(
                    R[si], v[si], bias[si], inc_u, ss.dt_s[u], gravity, ss.omega_radps[u], c
                )
                parts.append((si, r, J))
            else:
                R_tau, v_tau = nhc_between_state(R[si], v[si], inc_u, ss.dt_s[u], gravity)
                parts.append((si, nhc_value(R_tau, v_tau, bias[si], ss.omega_radps[u], c), None))
        costs["nhc"] = 0.0
        scale_nhc = (1.0 / sigma_nhc)[None, :, None]
        for idx, r, Js in parts:
            rw = r / sigma_nhc
            costs["nhc"] += float(0.5 * np.sum(rw**2))
            if Js is not None:
                Jp, Jv, Jb, Jc = Js
                blocks = [
                    (POSE, Jp * scale_nhc),
                    (VELOCITY, Jv * scale_nhc),
                    (BIAS, Jb * scale_nhc),
                ]
                out.add(out.block("nhc", idx, blocks, -rw, Jc * scale_nhc))

    if cfg.mag.enabled:
        costs["mag"] = _mag_rows(pb, cfg, R, c, out, swaps, curvature=curvature)
    return Evaluation(float(sum(costs.values())), costs, gnss_weight, out.blocks, swaps)


def _mag_rows(
    pb: Problem,
    cfg: SmootherConfig,
    R: FloatArray,
    c: FloatArray,
    out: _RowCollector,
    swaps: list[tuple[RowBlock, RowBlock]],
    *,
    curvature: bool,
) -> float:
    """The magnetometer heading factors' Cauchy cost, their rows added to ``out`` (with
    ``curvature`` the loss's, their reweighted form in ``swaps``: module docstring)."""
    mi = np.flatnonzero(np.all(np.isfinite(pb.mag_t), axis=1))
    if not mi.size:
        return 0.0
    A_inv: FloatArray = np.linalg.inv(pb.mag_model.soft_iron).astype(np.float64)
    r, Jp, Jc = mag_heading_residual(
        R[mi], pb.mag_t[mi], A_inv, pb.mag_model.hard_iron_t, pb.declination_rad, c
    )
    sigma_deg = pb.mag_model.sigma_deg
    sigma_mag = float(np.radians(sigma_deg if sigma_deg is not None else cfg.mag.sigma_deg))
    rw = r / sigma_mag
    cost, w = cauchy(rw, cfg.mag.cauchy_k)

    def rows(curv: FloatArray | None) -> RowBlock | None:
        """The rows reweighted (None), or with curvature ``curv`` instead of w."""
        root = np.sqrt(w if curv is None else curv)
        scale = (root / sigma_mag)[:, None, None]
        b = -(rw * root if curv is None else rw * w / root)[:, None]
        return out.block("mag", mi, [(POSE, Jp * scale)], b, Jc * scale)

    plain = rows(None)  # None: the cost alone
    if plain is not None and curvature:  # ρ'' of ½k² log(1 + q), q = (r/k)²: (1 − q)/(1 + q)²
        q = (rw / cfg.mag.cauchy_k) ** 2
        used = rows(np.maximum((1.0 - q) / (1.0 + q) ** 2, CURVATURE_FLOOR * w))
        assert used is not None
        out.add(used)
        swaps.append((used, plain))
    else:
        out.add(plain)
    return float(np.sum(cost))
