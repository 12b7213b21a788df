r"""What the fit does to each factor group's residuals: the hat matrix, probed.

At a solution the whitened linear system of the drive is A·δ ≈ b (every factor's rows,
:func:`gnss_ins.smoother.solve.fitted_system`), with ``r = −b`` the whitened
(and robustly weighted) residuals. For errors e with unit covariance the residuals are
``r = (I − H)·e`` with the hat matrix

    H = A (AᵀA)⁻¹ Aᵀ        (m × m, a projection: 0 ≤ H_ii ≤ 1, tr H = number of unknowns)

so the fit both absorbs error (E‖r_g‖² = n_g − tr H_gg: group g's *redundancy*) and
correlates residuals that were independent (E[r_i r_j] = −H_ij). Both are what
:mod:`gnss_ins.smoother.noise_auto` needs to read the residuals honestly.

H is never formed: :class:`HatSolver` applies it to any vectors (one sparse solve of
AᵀA per vector), which is all the estimates need — Hutchinson's trace estimator with
Rademacher probes z (±1 per row of a group), ``E[zᵀ H z] = tr H_gg``, whose standard
deviation per probe is at most √(2·tr H_gg) (H is a projection), and the Monte-Carlo
moments of :mod:`gnss_ins.smoother.noise_auto`. (With the solve's covariance at hand the
trace is exact instead, Σ aᵢᵀΣaᵢ over the rows,
:meth:`gnss_ins.smoother.linear.Covariance.hat_trace`; the probes serve systems given
without it.)

The system is solved with the solve's own factorisation at the solution (the banded
Cholesky of :mod:`gnss_ins.smoother.linear`, which also gave the step and the marginals);
a system given without it (tests, toy systems) is factored here with SciPy's sparse LU
(SuperLU in symmetric mode, minimum-degree ordering on AᵀA, no pivoting) after scaling
every column to unit norm.

Rows are labelled by factor group (:data:`GROUPS`) and by *series*: the rows of one
component of one kind of factor, in time order (e.g. the non-holonomic lateral residual at
every state and sub-sample), for the time correlation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.linalg import splu

from gnss_ins.errors import SolverError
from gnss_ins.smoother.groups import OTHER_ROWS
from gnss_ins.smoother.linear import BLOCK_RHS

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

PROBES = 16
# Right-hand sides solved together: at most this many entries (unknowns × columns, 8 bytes
# each: 32 MB arrays, which the allocator reuses instead of mapping fresh pages; the
# 60-minute drive's moments took a third more CPU at 124 MB), but at least BLOCK_RHS
# columns (the banded solves' block path).
SOLVE_ENTRIES = 4_000_000
SEED = 20261215  # probes are drawn from a fixed seed: a run is repeatable
# The labels of the solve's rows (gnss_ins.smoother.solve): the noise groups (their names
# from gnss_ins.smoother.groups) and the other rows. The order is the labelled system's row
# order, and so fixes which random probes and draws meet which rows: kept as it was measured
# (tests/smoother/test_groups.py checks that it names every group).
GROUPS = ("imu", "gnss_gm", *OTHER_ROWS, "gnss", "nhc", "mag")


@dataclass(frozen=True)
class LabelledSystem:
    """A (m × p, sparse), b (m,), and per row its group (index into :data:`GROUPS`) and
    series (rows of a series are in time order; ``series_group[s]`` is the series' group)."""

    A: sp.csr_matrix
    b: FloatArray
    group: IntArray
    series: IntArray
    series_group: IntArray

    @property
    def residuals(self) -> FloatArray:
        out: FloatArray = -self.b
        return out

    def rows_of(self, group: str) -> IntArray:
        out: IntArray = np.flatnonzero(self.group == GROUPS.index(group))
        return out

    def series_of(self, group: str) -> list[IntArray]:
        """The row indices of each series of ``group``, each in time order."""
        g = GROUPS.index(group)
        return [np.flatnonzero(self.series == s) for s in np.flatnonzero(self.series_group == g)]


class HatSolver:
    """H·E for any vectors E (m × k), from one factorisation of AᵀA (module docstring):
    ``solve`` applies (AᵀA)⁻¹ (the solve's own factorisation at the solution,
    :class:`gnss_ins.smoother.linear.Factor`); without it AᵀA is factored here."""

    def __init__(
        self, system: LabelledSystem, solve: Callable[[FloatArray], FloatArray] | None = None
    ) -> None:
        self.A = system.A.tocsr()
        self.solve = solve
        if solve is not None:
            return
        A = system.A.tocsc()
        norms = np.sqrt(np.asarray(A.multiply(A).sum(axis=0)).ravel())
        if np.any(norms == 0.0):
            raise SolverError("a variable of the drive has no factor: its redundancy is undefined")
        self.As = (A @ sp.diags(1.0 / norms)).tocsr()
        N = (self.As.T @ self.As).tocsc()
        try:
            # AᵀA is symmetric positive definite: no pivoting, a symmetric ordering (100×
            # less fill than SuperLU's default partial pivoting on drive1)
            self.lu = splu(
                N,
                permc_spec="MMD_AT_PLUS_A",
                diag_pivot_thresh=0.0,
                options={"SymmetricMode": True},
            )
        except RuntimeError as err:  # exactly singular
            raise SolverError(f"the solve's normal matrix is singular ({err})") from None

    def apply(self, E: FloatArray) -> FloatArray:
        """H·E for E (m × k)."""
        return self.apply_parts([(None, E, None)])[0]

    def apply_parts(
        self, parts: list[tuple[IntArray | None, FloatArray, IntArray | None]]
    ) -> list[FloatArray]:
        """(H·E)[rows_out] for each (rows_in, E, rows_out), E the vectors' entries on
        rows_in (None: every row; the vectors are zero elsewhere): the products with A
        restricted to those rows, and one solve for as many columns as fit in
        :data:`SOLVE_ENTRIES`."""
        A = self.A if self.solve is not None else self.As
        width = max(BLOCK_RHS, SOLVE_ENTRIES // A.shape[1])  # columns per solve
        # each part's result filled in place, batch by batch (not stacked from its pieces)
        out = [np.empty((A.shape[0] if ro is None else len(ro), E.shape[1])) for _, E, ro in parts]
        batch: list[tuple[int, int, tuple[IntArray | None, FloatArray, IntArray | None]]] = []
        columns = 0

        def flush() -> None:
            solved = self._apply_batch(A, [p for _, _, p in batch])
            for (i, lo, _), Y in zip(batch, solved, strict=True):
                out[i][:, lo : lo + Y.shape[1]] = Y

        for j, (rows_in, E, rows_out) in enumerate(parts):
            for lo in range(0, E.shape[1], width):
                piece = E[:, lo : lo + width]
                if batch and columns + piece.shape[1] > width:
                    flush()
                    batch, columns = [], 0
                batch.append((j, lo, (rows_in, piece, rows_out)))
                columns += piece.shape[1]
        if batch:
            flush()
        return out

    def _apply_batch(
        self, A: sp.csr_matrix, parts: list[tuple[IntArray | None, FloatArray, IntArray | None]]
    ) -> list[FloatArray]:
        """:meth:`apply_parts` for parts solved together."""
        sub = [A if r is None else A[r] for r, _, _ in parts]
        X = np.column_stack(
            [np.asarray(Ai.T @ E) for Ai, (_, E, _) in zip(sub, parts, strict=True)]
        )
        del sub  # (the rows' matrices and the right-hand sides: not held longer than used)
        Y = self.solve(X) if self.solve is not None else self.lu.solve(X)
        del X
        out, col = [], 0
        for _, E, rows_out in parts:
            k = E.shape[1]
            Ao = A if rows_out is None else A[rows_out]
            out.append(np.asarray(Ao @ Y[:, col : col + k]))
            col += k
        return out

    def trace(self, rows: IntArray, probes: int = PROBES, seed: int = SEED) -> tuple[float, float]:
        """tr H over ``rows`` and its standard error (Hutchinson, Rademacher probes on
        ``rows`` only)."""
        Z = self.probes(rows, probes, seed)
        return self.trace_of(rows, Z, self.apply(Z))

    def probes(self, rows: IntArray, probes: int = PROBES, seed: int = SEED) -> FloatArray:
        """Rademacher probes on ``rows`` (m, probes), from a fixed seed."""
        rng = np.random.default_rng(seed)
        Z = np.zeros((self.A.shape[0], probes))
        Z[rows] = rng.choice(np.array([-1.0, 1.0]), size=(len(rows), probes))
        return Z

    @staticmethod
    def trace_of(rows: IntArray, Z: FloatArray, HZ: FloatArray) -> tuple[float, float]:
        """Hutchinson's estimate from probes Z and H·Z (so they can share a solve)."""
        per_probe = np.sum(Z[rows] * HZ[rows], axis=0)
        k = Z.shape[1]
        se = float(per_probe.std(ddof=1) / np.sqrt(k)) if k > 1 else 0.0
        return float(per_probe.mean()), se


__all__ = ["GROUPS", "HatSolver", "LabelledSystem"]
