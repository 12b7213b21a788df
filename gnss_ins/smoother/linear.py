r"""The drive's linear system in time order, and its one factorisation.

Unknowns (tangent space, GTSAM's perturbations) in time order: per state k one block of
``s`` columns ``[δθ, δt (pose, 6) | δv (3) | δb (6) | δe (3, the GNSS error, when modelled)]``,
then the calibration vector (``c`` = N_CALIB columns) last. Every factor of the drive touches
one state, or two consecutive ones (the IMU factor, the Gauss-Markov chain of the GNSS
error), and perhaps the calibration, so its rows are a :class:`RowBlock`: ``A·δ ≈ b``
(whitened) with one block on state k, an optional block on state k + 1 and an optional
block on the calibration. The cost of the linear model is ½‖A δ − b‖².

The normal equations ``N δ = g`` (N = AᵀA, g = Aᵀb) are then block tridiagonal in the
states with a dense border (the calibration):

    N = | T   B |     T: n×n blocks of s×s, tridiagonal; B: (n s)×c; D_c: c×c
        | Bᵀ  D_c |

**Scaling and damping.** Every unknown is scaled by d_j = √N_jj (Jacobi), so that the
scaled matrix Ñ = D^{-½} N D^{-½} has a unit diagonal. Levenberg-Marquardt damping λ·I on
Ñ is Marquardt's λ·diag(N) on N: the step does not depend on the units of any unknown
(tesla or gauss, seconds or milliseconds), and every unknown is damped.

**One factorisation.** T̃ + λI is factored by LAPACK's banded Cholesky (bandwidth 2s − 1,
``scipy.linalg.cholesky_banded``, O(n s²)); the calibration by its Schur complement
S = D̃_c + λI − B̃ᵀ (T̃ + λI)⁻¹ B̃ (c×c). The same :class:`Factor` solves the step, any
number of right-hand sides (the redundancy probes of :mod:`gnss_ins.smoother.redundancy`)
and, at λ = 0, gives the marginal covariances (:meth:`Factor.covariance`):

* the diagonal blocks Z_k of T̃⁻¹ by the block Takahashi recursion on the Cholesky factor
  L (blocks L_kk, L_{k+1,k}): with W_k = L_kk⁻¹, P_k = W_kᵀW_k, M_k = W_kᵀ L_{k+1,k}ᵀ,
  Z_{n−1} = P_{n−1}, Z_k = P_k + M_k Z_{k+1} M_kᵀ (Takahashi, Fagan & Chen 1973; the
  Rauch-Tung-Striebel smoother in information form), and those of consecutive states,
  (T̃⁻¹)_{k,k+1} = −M_k Z_{k+1} (from T̃⁻¹L = L⁻ᵀ, upper triangular);
* the border: with Y = T̃⁻¹B̃, Σ̃_kk = Z_k + Y_k S⁻¹ Y_kᵀ, Σ̃_{k,k+1} = (T̃⁻¹)_{k,k+1} +
  Y_k S⁻¹ Y_{k+1}ᵀ, Σ̃_kc = −Y_k S⁻¹, Σ̃_cc = S⁻¹.

These are the blocks of Σ that any row's aᵢᵀ Σ aᵢ meets, so tr H over any of the rows is
exact (:meth:`Covariance.hat_trace`; the redundancy of :mod:`gnss_ins.smoother.noise_auto`).

In the scaled system (Ñ⁻¹)_jj is the variance inflation factor of unknown j, 1/(1 − R_j²)
with R_j the multiple correlation of its column with all the others. A large VIF alone is
no sign of an undetermined unknown: tight relative constraints make it large (the
positions of states 0.15 s apart, each tied to the next by the IMU to a millimetre, have
VIF ~1e8-1e9 with σ of 2 m). An unknown is undetermined when its variance is the ridge's
(:data:`MARGINAL_RIDGES`, taken where the undamped system is singular): the marginals are
then also taken at ten times the ridge μ, and a variance v(μ) ∝ 1/(λ + μ) of a direction
of curvature λ moves by q = v(μ)/v(10μ) = (λ + 10μ)/(λ + μ), so the ridge's share of it is
μ/(λ + μ) = (q − 1)/9; above :data:`RIDGE_SHARE` its σ is reported as undetermined, not as
a number. Without a ridge, a VIF above :data:`UNDETERMINED_VIF` (where the factor's
rounding reaches the variance) is.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sl
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.linalg.lapack import dtbtrs

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

# Column blocks of a state (GTSAM's tangent order of each variable).
POSE, VELOCITY, BIAS, GNSS_ERROR = slice(0, 6), slice(6, 9), slice(9, 15), slice(15, 18)
STATE_NAMES = (
    ("rotation", 0, 3),
    ("position", 3, 6),
    ("velocity", 6, 9),
    ("accelerometer bias", 9, 12),
    ("gyro bias", 12, 15),
    ("GNSS error", 15, 18),
)
# When the undamped system is singular, the marginals are taken with the first of these
# ridges on the unit diagonal that factors: a direction nothing determines then shows a VIF
# of ~1/ridge, while a determined one is unchanged.
MARGINAL_RIDGES = (0.0, 1.0e-12, 1.0e-10)
RIDGE_SHARE = 0.5  # a variance more than this share the ridge's is undetermined
UNDETERMINED_VIF = 1.0e12  # without a ridge: (Ñ⁻¹)_jj above this is rounding's
BLOCK_RHS = 32  # from this many right-hand sides on, the triangular solves go block by block
TRACE_CHUNK = 2048  # row instances per product of Covariance.hat_trace (bounds its temporaries)


class SingularError(Exception):
    """The (scaled) system is not positive definite at unknown ``column``."""

    def __init__(self, column: int) -> None:
        super().__init__(f"not positive definite at unknown {column}")
        self.column = column


@dataclass(frozen=True)
class Layout:
    """n states of s columns each, then c calibration columns."""

    n: int
    s: int
    c: int

    @property
    def n_state(self) -> int:
        return self.n * self.s

    @property
    def size(self) -> int:
        return self.n * self.s + self.c

    def __post_init__(self) -> None:
        if self.n < 1 or self.s < 1 or self.c < 1:
            raise ValueError(f"a layout needs states, state columns and a border: {self}")

    def describe(self, column: int) -> tuple[int | None, str]:
        """(state or None for the calibration, what) of an unknown's column."""
        if column >= self.n_state:
            return None, f"calibration[{column - self.n_state}]"
        k, j = divmod(column, self.s)
        name = next(n for n, lo, hi in STATE_NAMES if lo <= j < hi)
        return k, name


@dataclass(frozen=True)
class RowBlock:
    """P instances of m whitened rows each, A·δ ≈ b: ``A`` (P, m, w) on the columns
    ``cols`` (w of them; None: all s) of state ``state[p]``, ``A_next`` (P, m, w) on the
    same columns of state ``state[p] + 1``, ``A_calib`` (P, m, k) on the calibration's
    columns ``calib_cols`` (k of them; None: all c — a factor that touches a few passes only
    those: the Gram's products on the calibration were three quarters of its cost).
    ``group`` names the factor group (for the redundancy labels)."""

    group: str
    state: IntArray  # (P,), non-decreasing
    A: FloatArray  # (P, m, w)
    b: FloatArray  # (P, m)
    A_next: FloatArray | None = None
    A_calib: FloatArray | None = None
    cols: slice | None = None  # the state columns A covers (None: all)
    calib_cols: IntArray | None = None  # the calibration columns A_calib covers (None: all)

    def columns(self, s: int) -> slice:
        return slice(0, s) if self.cols is None else self.cols

    def calib_columns(self, c: int) -> IntArray:
        out: IntArray = np.arange(c) if self.calib_cols is None else self.calib_cols
        return out


def narrowed(calib: FloatArray) -> tuple[FloatArray, IntArray]:
    """A calibration block (P, m, c) cut to its columns that are not zero in every row, and
    those columns (what :class:`RowBlock` takes as ``A_calib``, ``calib_cols``)."""
    cols = np.flatnonzero(np.any(calib != 0.0, axis=(0, 1)))
    return np.ascontiguousarray(calib[:, :, cols]), cols


def _unique_runs(idx: IntArray) -> list[NDArray[np.intp]] | list[slice]:
    """Positions of ``idx`` (non-decreasing) split into runs of distinct values: the r-th
    entry of each value in run r (so ``target[idx[run]] += …`` never repeats an index).
    Distinct values already: one slice over all (a view: no copy of the block's arrays)."""
    if not len(idx):
        return []
    first = np.r_[True, idx[1:] != idx[:-1]]
    starts = np.flatnonzero(first)
    rank = np.arange(len(idx)) - np.repeat(starts, np.diff(np.r_[starts, len(idx)]))
    if not rank.any():
        return [slice(0, len(idx))]
    return [np.flatnonzero(rank == r) for r in range(int(rank.max()) + 1)]


def merged(blk: RowBlock) -> RowBlock:
    """``blk`` with the instances of one state stacked into one (zero rows padding the
    states with fewer: they add nothing to AᵀA or Aᵀb), when that pads less than the rows
    it has: one batched product over the states instead of one per rank (the
    non-holonomic sub-samples, ~4 per state: 23 → 11 ms of the 60-minute drive's 74)."""
    st = blk.state
    first = np.r_[True, st[1:] != st[:-1]]
    if first.all():
        return blk
    starts = np.flatnonzero(first)
    counts = np.diff(np.r_[starts, len(st)])
    R, U = int(counts.max()), len(starts)
    padded = R * U
    if padded > 2 * len(st):  # a state with many more instances than most: as they are
        return blk
    which = np.repeat(np.arange(U), counts)
    rank = np.arange(len(st)) - np.repeat(starts, counts)

    def spread(X: FloatArray) -> FloatArray:
        out = np.zeros((U, R, *X.shape[1:]))
        out[which, rank] = X
        return out.reshape(U, R * X.shape[1], *X.shape[2:])

    return RowBlock(
        blk.group,
        st[starts],
        spread(blk.A),
        spread(blk.b),
        None if blk.A_next is None else spread(blk.A_next),
        None if blk.A_calib is None else spread(blk.A_calib),
        blk.cols,
        blk.calib_cols,
    )


def _add_border(
    B: FloatArray, st: IntArray | slice, cs: slice, cc: IntArray, Y: FloatArray
) -> None:
    """B[states st, state columns cs, calibration columns cc] += Y (cc increasing), a view
    per run of consecutive columns (fancy-indexed += copies the block out and back)."""
    breaks = np.flatnonzero(np.diff(cc) != 1) + 1
    for lo, hi in zip(np.r_[0, breaks].tolist(), np.r_[breaks, len(cc)].tolist(), strict=True):
        cols = slice(int(cc[lo]), int(cc[hi - 1]) + 1)
        if isinstance(st, slice):
            B[st, cs, cols] += Y[:, :, lo:hi]
        else:
            B[st, cs.start : cs.stop, cols] += Y[:, :, lo:hi]


@dataclass(frozen=True)
class _Sums:
    """The arrays of :class:`Normal` (g in its state and calibration parts, views) that
    row blocks are summed into."""

    T_diag: FloatArray
    T_next: FloatArray
    B: FloatArray
    Dc: FloatArray
    g_state: FloatArray  # (n, s)
    g_c: FloatArray  # (c,)

    def add(self, blk: RowBlock, sign: float = 1.0) -> float:
        """AᵀA and Aᵀb of ``blk`` added (``sign`` −1: taken off); returns its ±½‖b‖²."""
        s, c = self.T_diag.shape[1], self.Dc.shape[0]

        def signed(X: FloatArray) -> FloatArray:
            return X if sign > 0 else -X

        T_diag, T_next, g_state = self.T_diag, self.T_next, self.g_state
        blk = merged(blk)
        cs = blk.columns(s)
        for run in _unique_runs(blk.state):
            st_i, A, b = blk.state[run], blk.A[run], blk.b[run][..., None]
            st: IntArray | slice = st_i
            if len(st_i) and st_i[-1] - st_i[0] == len(st_i) - 1:  # contiguous: a view
                st = slice(int(st_i[0]), int(st_i[-1]) + 1)
            At = np.swapaxes(A, 1, 2)
            T_diag[st, cs, cs] += signed(At @ A)
            g_state[st, cs] += signed((At @ b)[..., 0])
            if blk.A_next is not None:
                An = blk.A_next[run]
                Ant = np.swapaxes(An, 1, 2)
                st1 = st_i + 1 if isinstance(st, np.ndarray) else slice(st.start + 1, st.stop + 1)
                T_diag[st1, cs, cs] += signed(Ant @ An)
                T_next[st, cs, cs] += signed(At @ An)
                g_state[st1, cs] += signed((Ant @ b)[..., 0])
            if blk.A_calib is not None:
                Ac = blk.A_calib[run]
                cc = blk.calib_columns(c)
                _add_border(self.B, st, cs, cc, signed(At @ Ac))
                if blk.A_next is not None:
                    _add_border(self.B, st1, cs, cc, signed(Ant @ Ac))
                Ac2 = Ac.reshape(-1, len(cc))
                self.Dc[np.ix_(cc, cc)] += signed(Ac2.T @ Ac2)
                self.g_c[cc] += signed(Ac2.T @ b.reshape(-1))
        return sign * 0.5 * float(np.sum(blk.b * blk.b))


@dataclass
class Normal:
    """The normal equations N δ = g in blocks (module docstring), and ½‖b‖²."""

    layout: Layout
    T_diag: FloatArray  # (n, s, s)
    T_next: FloatArray  # (n − 1, s, s): N[state k, state k + 1]
    B: FloatArray  # (n, s, c)
    Dc: FloatArray  # (c, c)
    g: FloatArray  # (n s + c,)
    half_bb: float
    rows: list[RowBlock] = field(default_factory=list, repr=False)  # what it was summed from
    _scaled: tuple[FloatArray, FloatArray] | None = field(default=None, repr=False)
    _scale: FloatArray | None = field(default=None, repr=False)
    _undamped: Factor | None = field(default=None, repr=False)

    @classmethod
    def of(cls, layout: Layout, blocks: list[RowBlock]) -> Normal:
        n, s, c = layout.n, layout.s, layout.c
        T_diag = np.zeros((n, s, s))
        T_next = np.zeros((max(n - 1, 0), s, s))
        B = np.zeros((n, s, c))
        Dc = np.zeros((c, c))
        g = np.zeros(n * s + c)
        sums = _Sums(T_diag, T_next, B, Dc, g[: n * s].reshape(n, s), g[n * s :])
        half_bb = 0.0
        for blk in blocks:
            half_bb += sums.add(blk)
        return cls(layout, T_diag, T_next, B, Dc, g, half_bb, list(blocks))

    def plus(self, other: Normal) -> Normal:
        """The normal equations of both sets of rows (same layout): their sums."""
        return Normal(
            self.layout,
            self.T_diag + other.T_diag,
            self.T_next + other.T_next,
            self.B + other.B,
            self.Dc + other.Dc,
            self.g + other.g,
            self.half_bb + other.half_bb,
            [*self.rows, *other.rows],
        )

    def replaced(self, old: RowBlock, new: RowBlock) -> Normal:
        """The normal equations with the rows ``new`` in place of ``old`` (one of
        :attr:`rows`): ``old``'s sums taken off a copy, ``new``'s added."""
        n, s = self.layout.n, self.layout.s
        T_diag, B, Dc, g = (x.copy() for x in (self.T_diag, self.B, self.Dc, self.g))
        # rows on one state each leave the coupling of consecutive states as it is: shared
        coupled = old.A_next is not None or new.A_next is not None
        T_next = self.T_next.copy() if coupled else self.T_next
        sums = _Sums(T_diag, T_next, B, Dc, g[: n * s].reshape(n, s), g[n * s :])
        half_bb = self.half_bb + sums.add(old, sign=-1.0) + sums.add(new)
        rows = [new if blk is old else blk for blk in self.rows]
        return Normal(self.layout, T_diag, T_next, B, Dc, g, half_bb, rows)

    def diagonal(self) -> FloatArray:
        out: FloatArray = np.r_[
            np.diagonal(self.T_diag, axis1=1, axis2=2).reshape(-1), np.diag(self.Dc)
        ]
        return out

    def scale(self) -> FloatArray:
        """d_j = √N_jj (1 for an unknown no row touches: it stays singular)."""
        if self._scale is None:
            dg = self.diagonal()
            self._scale = np.where(dg > 0, np.sqrt(np.where(dg > 0, dg, 1.0)), 1.0)
        return self._scale

    def band(self) -> FloatArray:
        """T (unscaled) in LAPACK's lower band storage, (2s, n s): ab[r, j] = T[j + r, j],
        filled one diagonal at a time (r < s: inside a state's block; r ≥ 1 also from the
        block coupling state k to k + 1, T[(k+1)s + a, ks + b] = T_next[k][b, a]); not kept
        (:meth:`scaled` keeps its scaled copy)."""
        n, s = self.layout.n, self.layout.s
        ab = np.zeros((2 * s, n, s))  # [r, k, b] = ab[r, ks + b]
        for r in range(s):
            ab[r, :, : s - r] = np.diagonal(self.T_diag, offset=-r, axis1=1, axis2=2)
        if n > 1:
            for r in range(1, 2 * s):
                o = r - s  # a = b + o
                dg = np.diagonal(self.T_next, offset=o, axis1=1, axis2=2)
                if o >= 0:
                    ab[r, :-1, : s - o] += dg
                else:
                    ab[r, :-1, -o:] += dg
        out: FloatArray = ab.reshape(2 * s, n * s)
        return out

    def scaled(self) -> tuple[FloatArray, FloatArray]:
        """The band of T̃ = D^{-½} T D^{-½} and the border B̃ (n s × c), computed once."""
        if self._scaled is None:
            L = self.layout
            d = self.scale()
            ds = d[: L.n_state]
            ab = self.band()
            w = ab.shape[0]
            dpad = np.r_[ds, np.ones(w)]
            for r in range(w):
                ab[r] /= ds * dpad[r : r + L.n_state]
            Bs = self.B.reshape(L.n_state, L.c) / ds[:, None] / d[L.n_state :][None, :]
            self._scaled = (ab, Bs)
        return self._scaled

    def forget_scaled(self) -> None:
        """Let the scaled copy go (made again if asked): it serves the damped tries of one
        iteration; held beside the factors at the solution it was the 4-hour drive's
        largest spare arrays."""
        self._scaled = None

    def error(self, delta: FloatArray) -> float:
        """½‖A δ − b‖² = ½ δᵀNδ − gᵀδ + ½‖b‖²."""
        return 0.5 * float(delta @ self.multiply(delta)) - float(self.g @ delta) + self.half_bb

    def multiply(self, x: FloatArray) -> FloatArray:
        """N·x for one vector x (n s + c,)."""
        L = self.layout
        xs = x[: L.n_state].reshape(L.n, L.s)
        xc = x[L.n_state :]
        ys = np.einsum("kij,kj->ki", self.T_diag, xs)
        if L.n > 1:
            ys[:-1] += np.einsum("kij,kj->ki", self.T_next, xs[1:])
            ys[1:] += np.einsum("kji,kj->ki", self.T_next, xs[:-1])
        ys += np.einsum("kij,j->ki", self.B, xc)
        yc = self.Dc @ xc + np.einsum("kij,ki->j", self.B, xs)
        out: FloatArray = np.r_[ys.reshape(-1), yc]
        return out

    def factor(self, lam: float = 0.0, ridge: float = 0.0) -> Factor:
        """The Cholesky factor of the scaled Ñ + (λ + ridge)·I (module docstring); the
        undamped one (λ = ridge = 0) is made once and kept: the gradient test and the
        marginals at the same point share it."""
        if lam + ridge != 0.0:
            return Factor(self, lam + ridge)
        if self._undamped is None:
            self._undamped = Factor(self, 0.0)
        return self._undamped

    def step(self, lam: float) -> tuple[FloatArray, float]:
        """The damped step δ = (N + λ diag N)⁻¹ g (one banded solve with the border's) and
        the decrease of the linear model it predicts, gᵀδ − ½δᵀNδ = ½(gᵀδ + λ δᵀ diag(N) δ)."""
        step = self.factor().solve(self.g) if lam == 0.0 else Factor(self, lam, self.g).x
        assert step is not None
        predicted = 0.5 * float(self.g @ step + lam * np.sum(self.diagonal() * step**2))
        return step, predicted


class Factor:
    """One factorisation of Ñ + μI (module docstring); solves in unscaled units."""

    def __init__(self, normal: Normal, mu: float, rhs: FloatArray | None = None) -> None:
        L = normal.layout
        self.layout = L
        self._recursion: tuple[FloatArray, FloatArray, FloatArray] | None = None
        d = normal.scale()
        self.d = d
        ab, Bs = normal.scaled()
        bad = ~np.isfinite(ab).all(axis=0)
        if bad.any():  # not finite (absurd samples): no factor, the first such unknown named
            raise SingularError(int(np.argmax(bad)))
        ab = ab.copy()
        ab[0] += mu
        try:
            self.cb = sl.cholesky_banded(ab, lower=True, overwrite_ab=True, check_finite=False)
        except np.linalg.LinAlgError as err:
            raise SingularError(_leading_minor(err)) from None
        r = None if rhs is None else rhs / d
        # Bordered Cholesky: F = L⁻¹B̃, S = D̃_c + μI − FᵀF (the right-hand side's state part
        # forward in the same triangular solve)
        if r is None:
            self.F = np.ascontiguousarray(self._forward(Bs))
        else:
            both = self._forward(np.column_stack([Bs, r[: L.n_state]]))
            self.F, z1 = np.ascontiguousarray(both[:, : L.c]), both[:, L.c]
        dc = d[L.n_state :]
        S = normal.Dc / np.outer(dc, dc) + mu * np.eye(L.c) - self.F.T @ self.F
        try:
            self.S_cho = sl.cho_factor(S, lower=True, check_finite=False)
        except np.linalg.LinAlgError as err:
            raise SingularError(L.n_state + _leading_minor(err)) from None
        if not np.all(np.diag(self.S_cho[0]) > 0):
            raise SingularError(L.n_state + int(np.argmin(np.diag(self.S_cho[0]))))
        self.x: FloatArray | None = None
        if r is not None:
            self.x = self._finish(z1, r[L.n_state :]) / d

    def blocks(self) -> tuple[FloatArray, FloatArray]:
        """The factor's blocks: W_k = L_kk⁻¹ (n, s, s) and L_{k+1,k} (n − 1, s, s); not
        kept (:meth:`recursion` keeps what it makes of them)."""
        n, s = self.layout.n, self.layout.s
        cb = self.cb.reshape(2 * s, n, s)  # [r, k, b] = L[ks + b + r, ks + b]
        Lkk = np.zeros((n, s, s))
        Lnext = np.zeros((max(n - 1, 0), s, s))
        for r in range(2 * s):  # one diagonal (a = b + r of the band) at a time
            if r < s:
                b = np.arange(s - r)
                Lkk[:, b + r, b] = cb[r, :, : s - r]
            # L_{k+1,k}[a, b] = L[(k+1)s + a, ks + b]: a = b + r − s
            lo, hi = max(s - r, 0), min(2 * s - r, s)
            if lo < hi:
                b = np.arange(lo, hi)
                Lnext[:, b + r - s, b] = cb[r, :-1, lo:hi]
        W: FloatArray = np.linalg.inv(Lkk).astype(np.float64, copy=False)
        return W, Lnext

    def recursion(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The block recursions' matrices, made once: W_k (n, s, s) and G_k = W_k L_{k,k−1}
        (n − 1, s, s: k = 1..n−1) of the forward solve y_k = W_k b_k − G_k y_{k−1}, and
        M_k = W_kᵀ L_{k+1,k}ᵀ (n − 1, s, s) of the backward x_k = W_kᵀ y_k − M_k x_{k+1}
        and of the covariance's Takahashi recursion."""
        if self._recursion is None:
            W, Lnext = self.blocks()
            G = W[1:] @ Lnext
            M = np.swapaxes(W[:-1], 1, 2) @ np.swapaxes(Lnext, 1, 2)
            self._recursion = (W, G, M)
        return self._recursion

    def _forward(self, rhs: FloatArray) -> FloatArray:
        """L⁻¹ rhs (the banded factor): LAPACK tbtrs for a few right-hand sides, block by
        block for many (:meth:`recursion`: every W_k b_k in one batched product, then one
        product per state for all of them; tbtrs solves them one at a time)."""
        if rhs.ndim == 2 and rhs.shape[1] >= BLOCK_RHS:
            n, s = self.layout.n, self.layout.s
            W, G, _ = self.recursion()
            y = W @ rhs.reshape(n, s, -1)
            for k in range(1, n):
                y[k] -= G[k - 1] @ y[k - 1]
            return y.reshape(rhs.shape)
        out, info = dtbtrs(self.cb, rhs, uplo="L", trans="N")
        if info:
            raise SingularError(int(info) - 1)
        return np.ascontiguousarray(out)

    def _backward(self, rhs: FloatArray) -> FloatArray:
        """L⁻ᵀ rhs (for many right-hand sides x_k = W_kᵀ y_k − M_k x_{k+1}, as :meth:`_forward`)."""
        if rhs.ndim == 2 and rhs.shape[1] >= BLOCK_RHS:
            n, s = self.layout.n, self.layout.s
            W, _, M = self.recursion()
            x = np.swapaxes(W, 1, 2) @ rhs.reshape(n, s, -1)
            for k in range(n - 2, -1, -1):
                x[k] -= M[k] @ x[k + 1]
            return x.reshape(rhs.shape)
        out, info = dtbtrs(self.cb, rhs, uplo="L", trans="T")
        if info:
            raise SingularError(int(info) - 1)
        return np.ascontiguousarray(out)

    def _finish(self, z1: FloatArray, r2: FloatArray) -> FloatArray:
        """The scaled solution from the forward-solved state part z1 (overwritten) and the
        border's r2."""
        x2 = sl.cho_solve(self.S_cho, r2 - self.F.T @ z1, check_finite=False)
        z1 -= self.F @ x2
        out: FloatArray = np.concatenate([self._backward(z1), x2])
        return out

    def log_det(self) -> float:
        """log det (N + μ diag N), unscaled: 2 Σ log L_jj of the banded factor and of the
        border's Schur complement, plus Σ log N_jj (the Jacobi scaling)."""
        return float(
            2.0 * np.sum(np.log(self.cb[0]))
            + 2.0 * np.sum(np.log(np.diag(self.S_cho[0])))
            + 2.0 * np.sum(np.log(self.d))
        )

    def solve(self, rhs: FloatArray) -> FloatArray:
        """(N + μ diag N)⁻¹ rhs for rhs (n s + c,) or (n s + c, k), unscaled."""
        L = self.layout
        dd = self.d if rhs.ndim == 1 else self.d[:, None]
        r = rhs / dd
        r_calib = r[L.n_state :].copy()
        z1 = self._forward(r[: L.n_state])
        del r  # (many right-hand sides: the largest arrays of the solve, not held longer)
        out: FloatArray = self._finish(z1, r_calib)
        out /= dd
        return out

    def covariance(self) -> Covariance:
        """The diagonal blocks of the inverse (module docstring), unscaled."""
        L = self.layout
        n, s, c = L.n, L.s, L.c
        W, _, M = self.recursion()
        Wt = np.swapaxes(W, 1, 2)
        P = Wt @ W
        Z = np.empty((n, s, s))
        Z[-1] = P[-1]
        if n > 1:
            for k in range(n - 2, -1, -1):
                Mk = M[k]
                Z[k] = P[k] + Mk @ Z[k + 1] @ Mk.T
        Z_next = -(M @ Z[1:])  # (T̃⁻¹)_{k,k+1} = −M_k Z_{k+1} (module docstring)
        S_inv = sl.cho_solve(self.S_cho, np.eye(c), check_finite=False)
        Yk = self._backward(self.F).reshape(n, s, c)  # Y = T̃⁻¹B̃
        YS = Yk @ S_inv
        Z += YS @ np.swapaxes(Yk, 1, 2)
        Z_next += YS[:-1] @ np.swapaxes(Yk[1:], 1, 2)
        ds = self.d[: L.n_state].reshape(n, s)
        dc = self.d[L.n_state :]
        vif = np.r_[np.diagonal(Z, axis1=1, axis2=2).reshape(-1), np.diag(S_inv)]
        return Covariance(
            layout=L,
            state=Z / (ds[:, :, None] * ds[:, None, :]),
            state_next=Z_next / (ds[:-1, :, None] * ds[1:, None, :]),
            state_calib=-YS / (ds[:, :, None] * dc[None, None, :]),
            calib=S_inv / np.outer(dc, dc),
            vif=vif,
        )


@dataclass(frozen=True)
class Covariance:
    """Marginal covariances: per state (n, s, s), of consecutive states (n − 1, s, s: state
    k against k + 1), state–calibration (n, s, c), calibration (c, c), and every unknown's
    variance inflation factor (module docstring)."""

    layout: Layout
    state: FloatArray
    state_next: FloatArray
    state_calib: FloatArray
    calib: FloatArray
    vif: FloatArray  # (n s + c,)
    # the ridge's share of each variance (module docstring; None: no ridge was needed)
    ridge_share: FloatArray | None = None

    def hat_trace(self, blocks: list[RowBlock]) -> float:
        """Σ aᵢᵀ Σ aᵢ over the rows aᵢ of ``blocks`` (rows of the system Σ is the inverse of:
        tr H over them, :mod:`gnss_ins.smoother.redundancy`, exactly). A row touches a
        state, the next and the border, whose blocks of Σ are all here; instances are taken
        :data:`TRACE_CHUNK` at a time (their blocks of Σ gathered)."""
        s, c = self.layout.s, self.layout.c
        total = 0.0
        for blk in blocks:
            cs = blk.columns(s)
            cc = blk.calib_columns(c)
            for lo in range(0, len(blk.state), TRACE_CHUNK):
                part = slice(lo, lo + TRACE_CHUNK)
                st = blk.state[part]
                A = blk.A[part]
                total += np.sum((A @ self.state[st][:, cs, cs]) * A)
                An = None if blk.A_next is None else blk.A_next[part]
                if An is not None:
                    total += 2.0 * np.sum((A @ self.state_next[st][:, cs, cs]) * An)
                    total += np.sum((An @ self.state[st + 1][:, cs, cs]) * An)
                if blk.A_calib is None:
                    continue
                Ac = blk.A_calib[part]
                total += 2.0 * np.sum((A @ self.state_calib[st][:, cs][:, :, cc]) * Ac)
                if An is not None:
                    total += 2.0 * np.sum((An @ self.state_calib[st + 1][:, cs][:, :, cc]) * Ac)
                total += np.sum((Ac @ self.calib[np.ix_(cc, cc)]) * Ac)
        return float(total)

    @property
    def undetermined(self) -> NDArray[np.bool_]:
        """Unknowns the data and priors do not determine (module docstring)."""
        if self.ridge_share is not None:
            out: NDArray[np.bool_] = ~(self.ridge_share <= RIDGE_SHARE)
        else:
            out = ~(self.vif < UNDETERMINED_VIF)
        return out


def ridged_covariance(normal: Normal, factor: Factor, ridge: float) -> Covariance:
    """The marginals from ``factor``, ``normal``'s with the ridge μ it needed (0: none),
    and, with one, the ridge's share of each variance from the marginals at 10μ (module
    docstring)."""
    cov = factor.covariance()
    if ridge == 0.0:
        return cov
    wider = Factor(normal, 10.0 * ridge).covariance()
    q = cov.vif / np.where(wider.vif > 0, wider.vif, np.inf)
    share = np.clip((q - 1.0) / 9.0, 0.0, 1.0)
    return dataclasses.replace(cov, ridge_share=share)


def _leading_minor(err: np.linalg.LinAlgError) -> int:
    """The 0-based column of LAPACK's "k-th leading minor not positive definite"."""
    text = str(err)
    digits = "".join(ch if ch.isdigit() else " " for ch in text).split()
    return max(int(digits[0]) - 1, 0) if digits else 0


def sparse_rows(layout: Layout, blocks: list[RowBlock]) -> tuple[sp.csr_matrix, FloatArray]:
    """The rows of ``blocks`` (in order, instance by instance) as one sparse matrix and b
    (made block by block and stacked: the whole drive's triplets are never held at once)."""
    mats = [_block_rows(layout, blk) for blk in blocks]
    A = sp.vstack(mats, format="csr")
    b = np.concatenate([blk.b.reshape(-1) for blk in blocks])
    return A, b


def _block_rows(layout: Layout, blk: RowBlock) -> sp.csr_matrix:
    """One block's rows of :func:`sparse_rows` (its explicit zeros left out)."""
    s, c = layout.s, layout.c
    rows_i, cols_i, vals = [], [], []
    P, m = blk.b.shape
    r = np.arange(P * m).reshape(P, m)
    cs = blk.columns(s)
    parts = [(blk.A, blk.state * s + cs.start)]
    if blk.A_next is not None:
        parts.append((blk.A_next, (blk.state + 1) * s + cs.start))
    for A, col0 in parts:
        cc = col0[:, None, None] + np.arange(A.shape[2])[None, None, :]
        rows_i.append(np.broadcast_to(r[:, :, None], A.shape).ravel())
        cols_i.append(np.broadcast_to(cc, A.shape).ravel())
        vals.append(A.ravel())
    if blk.A_calib is not None:
        cc = layout.n_state + blk.calib_columns(c)
        rows_i.append(np.broadcast_to(r[:, :, None], blk.A_calib.shape).ravel())
        cols_i.append(np.broadcast_to(cc, blk.A_calib.shape).ravel())
        vals.append(blk.A_calib.ravel())
    ri, ci, v = np.concatenate(rows_i), np.concatenate(cols_i), np.concatenate(vals)
    keep = v != 0.0
    return sp.csr_matrix((v[keep], (ri[keep], ci[keep])), shape=(P * m, layout.size))
