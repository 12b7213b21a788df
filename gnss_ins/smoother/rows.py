r"""The project's factors over a whole drive: robust cost and whitened rows, state by state.

Pure numpy (no gtsam): :mod:`gnss_ins.smoother.solve` turns the rows into one linear
factor per state. At a :class:`Point` (every variable of the drive as arrays) each factor
of :mod:`gnss_ins.graph.factors` is evaluated for all its instants at once:

* GNSS, one per used fix: r = antenna − z + e, whitened by σ = (σ_h, σ_h, σ_v), Huber
  on the whitened norm s: ρ(s) = ½s² (s ≤ k), k s − ½k² (s > k);
* non-holonomic, at the moving states and at the sub-samples between them: quadratic;
* magnetometer heading, at the states with a magnetometer sample: Cauchy,
  ρ(s) = ½k² log(1 + (s/k)²).

Robust factors enter the linear system as iteratively reweighted rows: √w·J, −√w·r with
w = ρ'(s)/s, so the rows' gradient Jᵀ w r is the robust cost's gradient exactly.

Rows carry one column layout (:data:`POSE` … :data:`GNSS_ERROR`): the state's pose (6),
velocity (3), bias (6), the calibration (12) and the state's GNSS error (3; zero unless
the row is a GNSS row).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gnss_ins.graph.build import Problem
from gnss_ins.graph.dense import increments
from gnss_ins.graph.factors import (
    ACCEL_BIAS,
    ARM,
    GYRO_BIAS,
    LATENCY,
    N_CALIB,
    antenna_enu,
    gnss_residual,
    imu_rate_and_acceleration,
    mag_heading_residual,
    nhc_between_residual,
    nhc_residual,
)
from gnss_ins.smoother.config import SmootherConfig

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]
BoolArray = NDArray[np.bool_]

# Column blocks of a row (tangent-space order of each variable, as GTSAM's).
POSE, VELOCITY, BIAS = slice(0, 6), slice(6, 9), slice(9, 15)
CALIBRATION = slice(15, 15 + N_CALIB)
GNSS_ERROR = slice(15 + N_CALIB, 18 + N_CALIB)
N_COLUMNS = 18 + N_CALIB


@dataclass(frozen=True)
class Point:
    """Every variable of the drive as arrays: a point of the optimisation."""

    R: FloatArray  # (N, 3, 3) enu_R_imu
    p: FloatArray  # (N, 3) IMU position, ENU (m)
    v: FloatArray  # (N, 3) IMU velocity, ENU (m/s)
    bias: FloatArray  # (N, 6) accelerometer (m/s²), gyro (rad/s)
    calib: FloatArray  # (N_CALIB,) see gnss_ins.graph.factors.CALIB
    gnss_error: FloatArray  # (N, 3) correlated GNSS error (m; zero where no state)


# The factor kind of each row (:attr:`StateRows.kind` indexes this).
ROW_KINDS = ("gnss", "nhc", "mag")


@dataclass(frozen=True)
class StateRows:
    """Whitened, weighted rows A·δ ≈ b of the project's factors, sorted by state (and, within
    a state, in the order the factors were added: a kind's rows of one component are then
    in time order)."""

    state: IntArray  # (K,) the state each row belongs to
    A: FloatArray  # (K, N_COLUMNS), columns as COLUMNS
    b: FloatArray  # (K,)
    kind: IntArray  # (K,) index into ROW_KINDS
    component: IntArray  # (K,) the row's component within its factor (e.g. 0 E, 1 N, 2 U)

    def spans(self) -> list[tuple[int, int, int]]:
        """(state, first row, end row) for each state that has rows."""
        if not len(self.state):
            return []
        cut = np.flatnonzero(np.diff(self.state)) + 1
        first = np.concatenate([[0], cut])
        end = np.concatenate([cut, [len(self.state)]])
        return list(zip(self.state[first].tolist(), first.tolist(), end.tolist(), strict=True))


@dataclass(frozen=True)
class Evaluation:
    """The project's factors at a point: robust cost (by factor kind), weights and rows."""

    cost: float
    costs: dict[str, float]
    gnss_weight: FloatArray  # (N,) robust weight of each state's fix (1: full; 1 where none)
    rows: StateRows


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
    """The white GNSS noise σ per ENU axis (m)."""
    g = cfg.gnss
    return np.array([g.sigma_h_m, g.sigma_h_m, g.sigma_v_m])


def antenna_at_states(pb: Problem, point: Point, idx: IntArray) -> FloatArray:
    """The predicted antenna (ENU) at the fix instants of states ``idx`` (the one prediction,
    :func:`gnss_ins.graph.factors.antenna_enu`, with the rate and acceleration at the state)."""
    R = point.R[idx]
    omega, accel = imu_rate_and_acceleration(
        R, pb.omega_radps[idx], pb.accel_mps2[idx], point.bias[idx], pb.gravity_mps2
    )
    c = point.calib
    return antenna_enu(R, point.p[idx], point.v[idx], omega, accel, c[ARM], float(c[LATENCY]))


class _RowCollector:
    """Rows of several factors, each on a subset of the column blocks, gathered by state."""

    def __init__(self) -> None:
        self.state: list[IntArray] = []
        self.A: list[FloatArray] = []
        self.b: list[FloatArray] = []
        self.kind: list[IntArray] = []
        self.component: list[IntArray] = []

    def add(
        self, kind: str, idx: IntArray, blocks: list[tuple[slice, FloatArray]], b: FloatArray
    ) -> None:
        """m rows of factor ``kind`` per state for the states ``idx``: (columns, J (n, m,
        width)), b (n, m)."""
        n, m = b.shape
        A = np.zeros((n, m, N_COLUMNS))
        for cols, J in blocks:
            A[:, :, cols] = J
        self.state.append(np.repeat(idx, m))
        self.A.append(A.reshape(n * m, N_COLUMNS))
        self.b.append(b.reshape(-1))
        self.kind.append(np.full(n * m, ROW_KINDS.index(kind), dtype=np.intp))
        self.component.append(np.tile(np.arange(m, dtype=np.intp), n))

    def rows(self) -> StateRows:
        if not self.state:
            none = np.zeros(0, np.intp)
            return StateRows(none, np.zeros((0, N_COLUMNS)), np.zeros(0), none, none)
        st = np.concatenate(self.state)
        order = np.argsort(st, kind="stable")
        return StateRows(
            st[order],
            np.concatenate(self.A)[order],
            np.concatenate(self.b)[order],
            np.concatenate(self.kind)[order],
            np.concatenate(self.component)[order],
        )


def evaluate(
    pb: Problem, cfg: SmootherConfig, point: Point, fix_used: BoolArray, *, correlated: bool
) -> Evaluation:
    """The project's factors at ``point`` with the fixes ``fix_used`` (see module docstring).

    ``correlated``: the GNSS rows include the GNSS error state e (its column block).
    """
    R, p, v, bias, c = point.R, point.p, point.v, point.bias, point.calib
    n = len(pb.t_s)
    costs: dict[str, float] = {}
    gnss_weight = np.ones(n)
    out = _RowCollector()

    gi = np.flatnonzero(fix_used)
    if gi.size:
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
        sigma = gnss_sigma(cfg)
        rw = r / sigma
        cost, w = huber(np.linalg.norm(rw, axis=1), cfg.gnss.huber_k)
        costs["gnss"] = float(np.sum(cost))
        gnss_weight[gi] = w
        scale = (np.sqrt(w)[:, None] / sigma)[:, :, None]  # √w / σ per row
        blocks = [(POSE, Jp), (VELOCITY, Jv), (BIAS, Jb), (CALIBRATION, Jc)]
        if correlated:
            blocks.append((GNSS_ERROR, np.broadcast_to(np.eye(3), Jv.shape)))
        blocks = [(cols, J * scale) for cols, J in blocks]
        out.add("gnss", gi, blocks, -rw * np.sqrt(w)[:, None])

    if cfg.nhc.enabled:
        sigma_nhc = np.array([cfg.nhc.sigma_lateral_mps, cfg.nhc.sigma_vertical_mps])
        parts = []
        ni = np.flatnonzero(pb.moving)
        if ni.size:
            parts.append((ni, *nhc_residual(R[ni], v[ni], bias[ni], pb.omega_radps[ni], c)))
        ss = pb.nhc_sub
        if ss is not None and ss.use.any():
            inc = increments(ss, bias[:, ACCEL_BIAS], bias[:, GYRO_BIAS])
            u = ss.use
            si = ss.state[u]
            gravity = np.array([0.0, 0.0, -pb.gravity_mps2])
            inc_u = type(inc)(inc.dR[u], inc.dV[u], inc.dR_dbg[u], inc.dV_dba[u], inc.dV_dbg[u])
            parts.append(
                (
                    si,
                    *nhc_between_residual(
                        R[si], v[si], bias[si], inc_u, ss.dt_s[u], gravity, ss.omega_radps[u], c
                    ),
                )
            )
        costs["nhc"] = 0.0
        scale_nhc = (1.0 / sigma_nhc)[None, :, None]
        for idx, r, Jp, Jv, Jb, Jc in parts:
            rw = r / sigma_nhc
            costs["nhc"] += float(0.5 * np.sum(rw**2))
            blocks = [(POSE, Jp), (VELOCITY, Jv), (BIAS, Jb), (CALIBRATION, Jc)]
            out.add("nhc", idx, [(cols, J * scale_nhc) for cols, J in blocks], -rw)

    if cfg.mag.enabled:
        mi = np.flatnonzero(np.all(np.isfinite(pb.mag_t), axis=1))
        if mi.size:
            A_inv: FloatArray = np.linalg.inv(pb.mag_model.soft_iron).astype(np.float64)
            r, Jp, Jc = mag_heading_residual(
                R[mi], pb.mag_t[mi], A_inv, pb.mag_model.hard_iron_t, pb.declination_rad, c
            )
            sigma_deg = pb.mag_model.sigma_deg
            sigma_mag = float(np.radians(sigma_deg if sigma_deg is not None else cfg.mag.sigma_deg))
            rw = r / sigma_mag
            cost, w = cauchy(rw, cfg.mag.cauchy_k)
            costs["mag"] = float(np.sum(cost))
            scale_mag = (np.sqrt(w) / sigma_mag)[:, None, None]
            out.add(
                "mag",
                mi,
                [(POSE, Jp * scale_mag), (CALIBRATION, Jc * scale_mag)],
                -(rw * np.sqrt(w))[:, None],
            )
    return Evaluation(float(sum(costs.values())), costs, gnss_weight, out.rows())


def gross_errors(pb: Problem, point: Point, fix_used: BoolArray, limit_m: float) -> IntArray:
    """Used fixes whose horizontal distance to the predicted antenna exceeds ``limit_m``."""
    used = np.flatnonzero(fix_used)
    d = np.hypot(*(antenna_at_states(pb, point, used)[:, :2] - pb.z_enu[used, :2]).T)
    out: IntArray = used[d > limit_m]
    return out
