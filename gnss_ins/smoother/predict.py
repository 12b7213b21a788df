r"""The smoother's prediction of the fixes it did not see, with its σ (what
:mod:`gnss_ins.eval.withheld` scores).

A withheld fix at state k is predicted as the antenna there plus the bridged correlated
GNSS error, ĝ_k = w_a e_a + w_b e_b from the error states of the nearest used fixes a < k < b
(:func:`gnss_ins.eval.withheld.bridge_weights`). Its σ per horizontal axis is that of

    y_k = R_k δt_k + w_a δe_a + w_b δe_b       (Pose3's δt is in the body frame)

from the joint marginal at the solution. The GNSS error is a state at every state of the
solve (:mod:`gnss_ins.smoother.solve`), and between two used fixes its chain is tied to
nothing else, so e_k = w_a e_a + w_b e_b + ν with ν independent of everything (the bridge's
own variance σ²·f_k, f_k = ``var_factor``): the joint marginal of (X_k, E_k), one diagonal
block of the solve's covariance, gives

    Var(y_k) = Var(R_k δt_k + δe_k) − σ² f_k,     J = [0 R_k | … | I]

(the antenna's own arm and latency terms are left out: their σ are centimetres). The
marginal of the position alone overstates it: at the fixes the solve saw, the position
and the error states are strongly anti-correlated (only their sum is measured).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gnss_ins.eval.withheld import (
    GaussMarkov,
    Predictive,
    WithheldScore,
    bridge_weights,
    score_trajectory,
    score_withheld,
)
from gnss_ins.factors.problem import Problem
from gnss_ins.series import Trajectory
from gnss_ins.smoother.linear import GNSS_ERROR
from gnss_ins.smoother.solve import Solution, antenna_enu

FloatArray = NDArray[np.float64]


def withheld_predictive(pb: Problem, sol: Solution) -> Predictive | None:
    """The solve's statement about its withheld fixes (module docstring): per state the σ
    of the antenna plus the bridged error (the joint marginal at withheld fix states, the
    position's marginal elsewhere), the fixes' white σ and the error states of the fixes
    used. None when the solve computed no marginals (``solver.marginals = false``).
    The σ are those the solve used (``sol.config``: with ``[noise] mode = "auto"`` the
    scaled ones)."""
    if sol.sigma_p is None or sol.config is None or sol.covariance is None:
        return None
    cfg = sol.config
    g = cfg.gnss
    sigma = sol.sigma_p[:, :2].copy()
    used = np.flatnonzero(sol.fix_used)
    gm = None
    if g.correlated and used.size:
        stamps = pb.t0_ns + np.round(pb.t_s[used] * 1e9).astype(np.int64)
        gm = GaussMarkov(
            stamps, sol.gnss_error[used, :2], g.correlated_sigma_h_m, g.correlation_time_s
        )
        k = np.flatnonzero(pb.fix_withheld)
        if k.size:
            S = sol.covariance.state[k]
            J = np.zeros((k.size, 3, S.shape[1]))
            J[:, :, 3:6] = sol.R[k]
            J[:, :, GNSS_ERROR] = np.eye(3)
            var = np.diagonal(J @ S @ np.swapaxes(J, 1, 2), axis1=1, axis2=2)[:, :2]
            bw = bridge_weights(pb.t_s[used], g.correlation_time_s, pb.t_s[k])
            var = var - g.correlated_sigma_h_m**2 * bw.var_factor[:, None]
            sigma[k] = np.sqrt(np.clip(var, 0.0, None))
    return Predictive(sigma, g.sigma_h_m, gm)


def antenna_track(pb: Problem, sol: Solution) -> tuple[NDArray[np.int64], FloatArray]:
    """The smoothed antenna at every state's fix instant (the one antenna prediction), ENU
    in the problem's frame, with the state stamps."""
    stamps = pb.stamps_ns
    return stamps, antenna_enu(pb, sol, np.arange(len(pb.t_s)))


def fixes_of(pb: Problem) -> tuple[NDArray[np.int64], FloatArray, NDArray[np.bool_]]:
    """The problem's fixes: stamps, ENU (problem frame), and which were withheld."""
    stamps = pb.stamps_ns
    has = np.isfinite(pb.z_enu[:, 0])
    return stamps[has], pb.z_enu[has], pb.fix_withheld[has]


def withheld_score(pb: Problem, sol: Solution) -> WithheldScore:
    """The smoother at its withheld fixes: :func:`gnss_ins.eval.withheld.score_withheld`."""
    stamps, ant = antenna_track(pb, sol)
    fs, fe, fw = fixes_of(pb)
    return score_withheld(stamps, ant, fs, fe, fw, track_vel_enu_mps=sol.v)


def trajectory_withheld_score(pb: Problem, traj: Trajectory) -> WithheldScore:
    """Another estimate (the baseline: no lever arm, its IMU position) at the problem's
    withheld fixes: :func:`gnss_ins.eval.withheld.score_trajectory`."""
    fs, fe, fw = fixes_of(pb)
    return score_trajectory(traj, pb.frame, fs, fe, fw)
