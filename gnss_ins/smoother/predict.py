r"""The smoother's prediction of the fixes it did not see, with its σ (what
:mod:`gnss_ins.eval.withheld` scores).

A withheld fix at state k is predicted as the antenna there plus the bridged correlated
GNSS error, ĝ_k = w_a e_a + w_b e_b from the error states of the nearest used fixes a < k < b
(:func:`gnss_ins.eval.withheld.bridge_weights`). Its σ per horizontal axis comes from the
joint marginal of the pose k and the two error states at the solution:

    y_k = R_k δt_k + w_a δe_a + w_b δe_b       (Pose3's δt is in the body frame)
    Var(y_k) = J Σ_{X_k, E_a, E_b} Jᵀ,   J = [0 R_k | w_a I | w_b I]

(the antenna's own arm and latency terms are left out: their σ are centimetres). The
marginal of the position alone overstates it: at the fixes the solve saw, the position
and the error states are strongly anti-correlated (only their sum is measured).

The marginals are GTSAM's, of the undamped linear system at the solution (as
:func:`gnss_ins.smoother.solve.marginal_sigmas`); one joint query per withheld fix.
"""

from __future__ import annotations

import gtsam
import numpy as np
from numpy.typing import NDArray

from gnss_ins.errors import SolverError
from gnss_ins.eval.withheld import GaussMarkov, Predictive, bridge_weights
from gnss_ins.graph.build import Problem
from gnss_ins.smoother.solve import DriveGraph, E, Solution, X, values_of

FloatArray = NDArray[np.float64]


def withheld_predictive(pb: Problem, sol: Solution) -> Predictive | None:
    """The solve's statement about its withheld fixes (module docstring): per state the σ
    of the antenna plus the bridged error (the joint marginal at withheld fix states, the
    position's marginal elsewhere), the fixes' white σ and the error states of the fixes
    used. None when the solve computed no marginals (``solver.marginals = false``).
    The σ are those the solve used (``sol.config``: with ``[noise] mode = "auto"`` the
    scaled ones)."""
    if sol.sigma_p is None or sol.config is None:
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
        withheld = np.flatnonzero(pb.fix_withheld)
        if withheld.size:
            graph = DriveGraph(pb, cfg)
            it = graph.at(values_of(sol.point, graph.gnss_states), sol.fix_used)
            try:
                marg = gtsam.Marginals(graph.linear_system(it), it.values)
            except RuntimeError as err:
                raise graph.indeterminate(err, "system of the withheld-fix prediction") from None
            bw = bridge_weights(pb.t_s[used], g.correlation_time_s, pb.t_s[withheld])
            for n, k in enumerate(withheld.tolist()):
                a, b = int(used[bw.ia[n]]), int(used[bw.ib[n]])
                keys = gtsam.KeyVector()
                for key in dict.fromkeys((X(k), E(a), E(b))):  # a == b at the ends
                    keys.append(key)
                try:
                    joint = marg.jointMarginalCovariance(keys)
                except RuntimeError as err:
                    raise SolverError(
                        f"the withheld fix at {pb.t_s[k]:.1f} s: its joint marginal is "
                        f"indeterminate ({err})"
                    ) from None
                J_x = np.zeros((3, 6))
                J_x[:, 3:6] = sol.R[k]
                blocks = {X(k): J_x, E(a): bw.w_a[n] * np.eye(3)}
                if b != a:
                    blocks[E(b)] = bw.w_b[n] * np.eye(3)
                else:
                    blocks[E(a)] = (bw.w_a[n] + bw.w_b[n]) * np.eye(3)
                cov = np.zeros((3, 3))
                for ki, Ji in blocks.items():
                    for kj, Jj in blocks.items():
                        cov += Ji @ joint.at(ki, kj) @ Jj.T
                sigma[k] = np.sqrt(np.clip(np.diag(cov)[:2], 0.0, None))
    return Predictive(sigma, g.sigma_h_m, gm)
