"""The strict-priority loop: each level solved in the null space of the levels above it.

The maths is in :mod:`smoothik.hierarchy`.  Per level: rotate the level's rows into the
remaining null space by one SVD, take the closed-form step, and hand the level to the QP chain
(:mod:`smoothik.hierarchy.level_qp`) only when that step leaves the bounds; then shrink the
null space by the level's rank.  Inputs are trusted: the public entry points
(:class:`~smoothik.hierarchy.HierarchySolver`) validate a user's before they get here.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from smoothik.errors import InvalidInput
from smoothik.hierarchy.level_qp import BOUND_TOL, FIXED_WIDTH, Limits
from smoothik.problem import LevelRows, LinearInequalities

try:  # scipy comes with qpsolvers; numpy's SVD (the same LAPACK routine) otherwise
    from scipy.linalg.lapack import dgesdd as _dgesdd
except ImportError:  # pragma: no cover
    _dgesdd = None

__all__ = ["LEVEL_STATUSES", "HierarchySolution", "StackedRows", "box_of", "solve_levels"]

FloatArray = NDArray[np.float64]
#: Every value a level's status can take (:attr:`HierarchySolution.status`).
LEVEL_STATUSES = ("closed_form", "solved", "solved_fallback", "unverified", "empty",
                  "no_freedom")
#: The bounded-level solver the loop calls: ``(k, x, base, zv, h, g, limits)`` to
#: ``(x_new, iterations, status, excess)`` (:meth:`HierarchySolver._solve_qp`).
BoundedLevel = Callable[[int, FloatArray, float, FloatArray, FloatArray, FloatArray, Limits],
                        tuple[FloatArray, int, str, float]]


@dataclass(frozen=True)
class HierarchySolution:
    """Result of :meth:`~smoothik.hierarchy.HierarchySolver.solve`.

    Attributes:
        x: (n,) the solution :math:`x^*_{K-1}` (read-only).
        residuals: (K,) :math:`\\|A_k x - b_k\\|_2` (unweighted) of the final ``x`` for every
            level.
        status: per level, one of :data:`LEVEL_STATUSES`: ``"closed_form"`` (no bound active,
            no QP); ``"solved"`` (a bounded level solved by a solver of ``qp_solver``, its
            answer checked against the optimality conditions); ``"solved_fallback"`` (every
            solver of ``qp_solver`` failed; an exact fallback solved it, checked the same
            way); ``"unverified"`` (every checked method failed; proxsuite's unpolished
            answer, within the bounds, was kept without an optimality check — the only status
            whose answer is not verified); ``"no_freedom"`` (higher levels fixed x entirely)
            or ``"empty"`` (level without rows).
        iterations: QP iterations per level (proxsuite iterations, daqp active-set changes),
            all attempts included (0 when no QP was solved).
        solve_time_s: wall time per level, seconds (``time.perf_counter``).
        ranks: number of degrees of freedom each level consumed (numerical rank of
            :math:`\\sqrt{W_k} A_k Z`).
    """

    x: np.ndarray
    residuals: np.ndarray
    status: tuple[str, ...]
    iterations: tuple[int, ...]
    solve_time_s: tuple[float, ...]
    ranks: tuple[int, ...]

    @property
    def total_time_s(self) -> float:
        """Sum of the per-level wall times, seconds."""
        return float(sum(self.solve_time_s))


@dataclass(frozen=True)
class StackedRows:
    """The rows of all levels concatenated, as the loop reads them.

    Attributes:
        n: number of variables.
        a: (Σ m_k, n) unweighted rows (for the residuals).
        b: (Σ m_k,) targets.
        sqrt_w: per level, the square roots of its weights (a float when scalar).
        starts: level ``k`` owns rows ``starts[k]:starts[k + 1]``.
        nonempty: indices of the levels with rows.
        nonempty_starts: ``starts`` of those levels.
    """

    n: int
    a: FloatArray
    b: FloatArray
    sqrt_w: list[FloatArray | float]
    starts: list[int]
    nonempty: list[int]
    nonempty_starts: list[int]

    @classmethod
    def of(cls, a_list: Sequence[FloatArray], b_list: Sequence[FloatArray],
           sqrt_w: list[FloatArray | float]) -> StackedRows:
        """The stack of per-level rows ``a_list``, targets ``b_list`` and ``sqrt_w``."""
        starts = [0]
        for a in a_list:
            starts.append(starts[-1] + a.shape[0])
        a_all = np.concatenate(a_list, axis=0) if len(a_list) > 1 else a_list[0]
        b_all = np.concatenate(b_list) if len(b_list) > 1 else b_list[0]
        nonempty = [k for k in range(len(starts) - 1) if starts[k + 1] > starts[k]]
        return cls(n=a_list[0].shape[1], a=a_all, b=b_all, sqrt_w=sqrt_w, starts=starts,
                   nonempty=nonempty, nonempty_starts=[starts[k] for k in nonempty])

    @classmethod
    def from_rows(cls, levels: Sequence[LevelRows]) -> StackedRows:
        """The stack of levels the caller vouches for (float64 arrays of consistent shapes,
        finite, weights > 0): nothing is checked."""
        return cls.of([lv.A for lv in levels], [lv.b for lv in levels],
                      [_sqrt_weight(lv.w) for lv in levels])


def _sqrt_weight(w: float | np.ndarray | None) -> FloatArray | float:
    """Square roots of trusted weights: a float for a scalar, else an array."""
    if w is None:
        return 1.0
    if isinstance(w, int | float | np.number):
        return math.sqrt(float(w))
    wa = np.asarray(w, dtype=np.float64)
    return math.sqrt(float(wa)) if wa.ndim == 0 else np.sqrt(wa)


def box_of(lower: FloatArray | None, upper: FloatArray | None, n: int
           ) -> tuple[FloatArray | None, FloatArray | None, FloatArray | None]:
    """Trusted box bounds as the loop reads them: ``(lo, hi, hi - lo)``, or Nones for none.

    A missing side is ``∓inf``; the caller vouches for float64 (n,) arrays with ``lo ≤ hi``.
    """
    if lower is None and upper is None:
        return None, None, None
    lo = np.full(n, -np.inf) if lower is None else lower
    hi = np.full(n, np.inf) if upper is None else upper
    return lo, hi, hi - lo


def svd(m_mat: FloatArray, full: bool) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``U, s, Vᵀ`` of ``m_mat`` (full ``U`` and ``V`` when ``full``, else thin).

    LAPACK's ``dgesdd`` called directly (scipy, a dependency of qpsolvers): the same routine as
    ``np.linalg.svd`` without its wrapper, which is a third of the time at these sizes.
    """
    if _dgesdd is not None:
        u_mat, s, vt, info = _dgesdd(m_mat, compute_uv=1, full_matrices=int(full))
        if info == 0:
            return u_mat, s, vt
    u_mat, s, vt = np.linalg.svd(m_mat, full_matrices=full)
    return u_mat, s, vt


def solve_levels(st: StackedRows, lo: FloatArray | None, hi: FloatArray | None,
                 width: FloatArray | None, lam: float, ineq: LinearInequalities | None,
                 rank_tol: float, bounded_level: BoundedLevel) -> HierarchySolution:
    """The hierarchy ``st`` solved level by level in the null space of the levels above.

    Args:
        st: the levels' rows.
        lo: (n,) lower bounds, or None (then ``hi`` and ``width`` are None too).
        hi: (n,) upper bounds, or None.
        width: ``hi - lo``, or None.
        lam: the damping ``λ ≥ 0``.
        ineq: general rows every level keeps, or None (then given, ``lo`` and ``hi`` are).
        rank_tol: relative threshold of the singular values that count towards a level's
            rank.
        bounded_level: solves a level whose closed-form step leaves the bounds.

    Returns:
        The solution, clipped into the box (by rounding only).

    Raises:
        InvalidInput: ``x = 0`` clipped into the box violates ``ineq``.
        SolverError: from ``bounded_level``.
    """
    n = st.n
    box = (lo, hi, width) if lo is not None and hi is not None and width is not None else None
    limits = None if box is None else Limits.of(*box, ineq)
    x = np.zeros(n) if box is None else np.minimum(np.maximum(box[0], 0.0), box[1])
    # Excursion of the current x beyond the box and the general rows, kept up to date so
    # that no level recomputes its start point's (the clipped start is inside the box).
    excess = 0.0 if ineq is None else ineq.violation(x)
    if excess > BOUND_TOL:
        raise InvalidInput("inequalities", f"violated by {excess:.3g} at the "
                           "start point", "rows that x = 0 (clipped into the bounds) satisfies")
    z_basis: FloatArray | None = None  # None stands for the identity (nothing solved yet)
    r = n
    if width is not None and width.min() <= FIXED_WIDTH:
        # Coordinates with lower == upper are fixed for every level: leave them out of Z.
        free = np.flatnonzero(width > FIXED_WIDTH)
        z_basis = np.eye(n)[:, free]
        r = free.size
    status: list[str] = []
    iters: list[int] = []
    times: list[float] = []
    ranks: list[int] = []
    for k in range(len(st.starts) - 1):
        t0 = time.perf_counter()
        i0, i1 = st.starts[k], st.starts[k + 1]
        how, n_it, rank = ("empty" if i1 == i0 else "no_freedom"), 0, 0
        if i1 > i0 and r > 0:
            zv, h, g, rank = _rotated(st.a[i0:i1], st.b[i0:i1], st.sqrt_w[k], x, z_basis, r,
                                      lam, rank_tol)
            x_new = x + zv @ _unconstrained(h, g, lam)
            how = "closed_form"
            if limits is not None:
                new_excess = limits.excess(x_new)
                if new_excess > BOUND_TOL:
                    x_new, n_it, how, new_excess = bounded_level(k, x, excess, zv, h, g, limits)
                excess = new_excess
            # The next levels move only in the directions this one left free.
            x, z_basis, r = x_new, zv[:, rank:], r - rank
        status.append(how)
        iters.append(n_it)
        ranks.append(rank)
        times.append(time.perf_counter() - t0)
    if box is not None:
        # Rounding only: every level kept x within FALLBACK_TOL (np.clip's wrapper is slow).
        np.minimum(np.maximum(x, box[0], out=x), box[1], out=x)
    x.setflags(write=False)
    return HierarchySolution(x=x, residuals=_residuals(st, x), status=tuple(status),
                             iterations=tuple(iters), solve_time_s=tuple(times),
                             ranks=tuple(ranks))


def _rotated(a_k: FloatArray, b_k: FloatArray, sw: FloatArray | float, x: FloatArray,
             z_basis: FloatArray | None, r: int, lam: float, rank_tol: float,
             ) -> tuple[FloatArray, FloatArray, FloatArray, int]:
    """One level as the problem ``min_y ½ yᵀ diag(h) y + gᵀ y`` in ``x + Z V y``.

    Args:
        a_k: (m, n) the level's rows.
        b_k: (m,) its targets.
        sw: square roots of its weights (a float, or (m,)).
        x: (n,) the previous level's solution.
        z_basis: (n, r) the null space of the levels above, None for the identity.
        r: its dimension (≥ 1).
        lam: the damping.
        rank_tol: relative threshold of the singular values that count towards the rank.

    Returns:
        ``(Z V, h, g, rank)``: the free directions rotated so that the level's Hessian is
        ``diag(h)``, ``h = s² + λ`` (sorted with ``s`` down), ``g``, and the numerical rank
        (its first ``rank`` directions are the ones the level fixes).
    """
    aw = a_k * (sw if isinstance(sw, float) else sw[:, None])
    m_mat = aw if z_basis is None else aw @ z_basis
    c = (b_k - a_k @ x) * sw
    # Rotate z = V y with M = U S Vᵀ: the level's Hessian becomes diag(s² + λ).  The whole of
    # V is needed (its last columns span the next null space), U only up to the rank: the
    # thin SVD has both when there are at least as many rows as columns.
    u_mat, s, vt = svd(m_mat, a_k.shape[0] < r)
    s_max = float(s[0]) if s.size else 0.0
    rank = int(np.count_nonzero(s > rank_tol * max(1.0, s_max)))
    zv = vt.T if z_basis is None else z_basis @ vt.T
    h = np.full(r, lam)
    s_r = s[:rank]
    h[:rank] += s_r * s_r
    g = lam * (x @ zv) if lam > 0.0 else np.zeros(r)
    g[:rank] -= s_r * (c @ u_mat[:, :rank])
    return zv, h, g, rank


def _unconstrained(h: FloatArray, g: FloatArray, lam: float) -> FloatArray:
    """The minimiser ``y = -g / h`` (directions without curvature, λ = 0, are left at 0)."""
    if lam <= 0.0:
        return np.divide(-g, h, out=np.zeros(h.size), where=h > 0.0)
    return -g / h


def _residuals(st: StackedRows, x: FloatArray) -> FloatArray:
    """(K,) read-only ``‖A_k x − b_k‖₂`` of every level (0 for an empty one)."""
    res = st.a @ x - st.b
    residuals = np.zeros(len(st.starts) - 1)
    if st.nonempty:
        residuals[st.nonempty] = np.sqrt(np.add.reduceat(res * res, st.nonempty_starts))
    residuals.setflags(write=False)
    return residuals
