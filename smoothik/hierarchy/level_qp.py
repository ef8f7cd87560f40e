"""One bounded level's QP in the rotated coordinates ``y``, and the chain of solvers it goes to.

A level whose closed-form step leaves the bounds (:mod:`smoothik.hierarchy.nullspace`) becomes

    min_y ½ yᵀ diag(h) y + gᵀ y   s.t.   lower ≤ C y ≤ upper,

a :class:`LevelQP`: ``C = R_in Z V`` are the rows of the box and of the general inequalities
that can bind, seen in the level's free directions (:class:`Limits`), and ``y = 0`` (the
previous level's ``x``) is feasible by construction.  :func:`run_chain` hands it to an ordered
list of named solvers (:mod:`smoothik.hierarchy.qp_solvers`) and keeps the first answer that
lands within the true bounds.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from smoothik.problem import LinearInequalities

__all__ = ["Attempt", "LevelAnswer", "LevelQP", "Limits", "NamedSolver", "QPSettings", "run_chain"]

FloatArray = NDArray[np.float64]

# Every intermediate x stays within [lower - BOUND_TOL, upper + BOUND_TOL]; well inside the
# 1e-9 promised to callers, so tolerances cannot accumulate over levels.
BOUND_TOL = 1e-10
# A fallback answer off the bounds by rounding only (daqp at degenerate vertices: ~1e-9) is
# accepted; the final x is clipped into the bounds, which moves it by no more than this.
FALLBACK_TOL = 5e-9
# Bounds narrower than this fix their coordinate at clip(0, lower, upper).
FIXED_WIDTH = 1e-12
#: Which tolerance a candidate answer must keep the bounds within (:class:`Attempt`):
#: ``"in"``: :data:`BOUND_TOL` (an answer that solves the exact level QP); ``"fallback"``:
#: :data:`FALLBACK_TOL` (an exact fallback's answer, off by rounding at degenerate vertices).
TOLERANCES = ("in", "fallback")


@dataclass(frozen=True)
class LevelQP:
    """``min ½ yᵀ diag(h) y + gᵀ y`` s.t. ``lower ≤ rows y ≤ upper``: one bounded level.

    ``y = 0`` satisfies the rows (``lower ≤ 0 ≤ upper``); ``h > 0`` except, with no damping,
    in directions without curvature.

    Attributes:
        level: the level's index in the hierarchy (0 is the highest priority).
        h: (r,) diagonal of the Hessian, ``s² + λ`` sorted with ``s`` down (largest first).
        g: (r,) linear term.
        rows: (p, r) rows ``C``.
        lower: (p,) lower bounds on ``C y`` (``-inf`` allowed).
        upper: (p,) upper bounds on ``C y`` (``+inf`` allowed).
        h_reg: ``h`` with a negligible curvature (1e-12 of the largest) added where it has
            none, for the exact methods that need a strictly convex problem.
    """

    level: int
    h: FloatArray
    g: FloatArray
    rows: FloatArray
    lower: FloatArray
    upper: FloatArray
    h_reg: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # h = [s² + λ, λ, ...] with s sorted down: its largest entry is the first.
        object.__setattr__(self, "h_reg", np.maximum(self.h, 1e-12 * max(1.0, float(self.h[0]))))


@dataclass(frozen=True)
class QPSettings:
    """What every solver of the chain is given besides the level QP.

    Attributes:
        eps_abs: accuracy of the level solutions (proxsuite runs at a multiple of it).
        max_iter: iteration limit per QP attempt (proxsuite iterations, daqp active-set changes).
    """

    eps_abs: float
    max_iter: int


@dataclass(frozen=True)
class Attempt:
    """What one named solver made of a level QP.

    Attributes:
        candidates: answers ``y``, best first, each with the tolerance of :data:`TOLERANCES`
            within which it must keep the true bounds to be accepted.
        iterations: iterations spent (0 for the methods that do not count them).
        status: the solver's own status (reported by :class:`~smoothik.errors.SolverError`
            when the whole chain fails), or None to leave the previous one.
        residual: the solver's last primal residual, with ``status``.
        spare: an answer the solver could not check (proxsuite's, unpolished), kept as the
            last resort of the chain when it stays within the bounds, else None.
    """

    candidates: tuple[tuple[FloatArray, str], ...] = ()
    iterations: int = 0
    status: str | None = None
    residual: float = math.inf
    spare: FloatArray | None = None


@dataclass(frozen=True)
class NamedSolver:
    """One link of the fallback chain.

    Attributes:
        name: what the solver is (``"daqp"``, ``"proxsuite"``, ``"qpsolvers"``, ...).
        solve: the solver on a level QP.
        status: the level's status when this solver's answer is kept (``"solved"`` for the
            solvers of ``qp_solver``, ``"solved_fallback"`` for the fallbacks).
    """

    name: str
    solve: Callable[[LevelQP, QPSettings], Attempt]
    status: str


@dataclass(frozen=True)
class LevelAnswer:
    """The chain's answer to one level.

    Attributes:
        x: (n,) the level's solution ``x_prev + Z V y``.
        excess: largest excursion of ``x`` beyond the box and the general rows (0 inside).
        status: ``"solved"``, ``"solved_fallback"`` or ``"unverified"``
            (:data:`smoothik.hierarchy.LEVEL_STATUSES`).
    """

    x: FloatArray
    excess: float
    status: str


class Limits:
    """The box and the general rows of one solve as one stack ``lower ≤ R x ≤ upper``.

    ``R = [I; G]``; the level QPs only see the box rows that can bind (``rows_in``: finite and
    not fixed), ``R_in = [I_rows_in; G]``, built once per solve so that each bounded level
    costs one product ``R_in Z V`` instead of a gather, a product and a stacking.
    """

    __slots__ = ("gen", "lower", "upper", "rows_in", "mat_in", "lower_in", "upper_in")

    def __init__(self, lo: FloatArray, hi: FloatArray, rows_in: np.ndarray,
                 ineq: LinearInequalities | None) -> None:
        self.rows_in = rows_in
        if ineq is None:
            self.gen: FloatArray | None = None
            self.lower, self.upper = lo, hi
            self.mat_in: FloatArray | None = None
            self.lower_in, self.upper_in = lo[rows_in], hi[rows_in]
            return
        self.gen = ineq.matrix
        self.lower = np.concatenate((lo, ineq.lower))
        self.upper = np.concatenate((hi, ineq.upper))
        self.mat_in = np.concatenate((np.eye(lo.size)[rows_in], ineq.matrix))
        self.lower_in = np.concatenate((lo[rows_in], ineq.lower))
        self.upper_in = np.concatenate((hi[rows_in], ineq.upper))

    @classmethod
    def of(cls, lo: FloatArray, hi: FloatArray, width: FloatArray,
           ineq: LinearInequalities | None) -> Limits:
        """The limits of box bounds ``lo ≤ x ≤ hi`` (``width = hi - lo``) and ``ineq``."""
        rows_in = np.flatnonzero((np.isfinite(lo) | np.isfinite(hi)) & (width > FIXED_WIDTH))
        return cls(lo, hi, rows_in, ineq)

    def excess(self, x: FloatArray) -> float:
        """Largest excursion of ``x`` beyond the box and the general rows (0 inside)."""
        v = x if self.gen is None else np.concatenate((x, self.gen @ x))
        if not v.size:
            return 0.0
        return max(0.0, float(np.maximum(self.lower - v, v - self.upper).max()))

    def level_rows(self, x: FloatArray, zv: FloatArray,
                   margin: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The rows of a level at ``x`` in the coordinates ``y`` of ``x + Z V y``.

        Args:
            x: (n,) the previous level's solution.
            zv: (n, r) the level's free directions ``Z V``.
            margin: how far the bounds are pulled in where there is room (``y = 0`` stays
                feasible: ``l ≤ 0 ≤ u``).

        Returns:
            ``C = R_in Z V`` and the bounds ``l``, ``u`` of ``l ≤ C y ≤ u``.
        """
        if self.mat_in is None:
            c_mat, v = zv[self.rows_in], x[self.rows_in]  # fancy indexing: C-contiguous
        else:
            c_mat, v = self.mat_in @ zv, self.mat_in @ x
        return (c_mat, np.minimum(self.lower_in - v + margin, 0.0),
                np.maximum(self.upper_in - v - margin, 0.0))


def run_chain(chain: Sequence[NamedSolver], qp: LevelQP, settings: QPSettings, x: FloatArray,
              zv: FloatArray, base: float, limits: Limits, *, keep_unverified: bool,
              ) -> tuple[LevelAnswer | None, int, str, float]:
    """The solvers of ``chain`` in order on ``qp``; the first answer within the bounds is kept.

    Args:
        chain: the named solvers, in the order they are tried.
        qp: the level QP (its rows from ``limits.level_rows(x, zv, ...)``).
        settings: tolerances and iteration limits of the solvers.
        x: (n,) the previous level's solution (``y = 0``).
        zv: (n, r) the level's free directions.
        base: excursion of ``x`` beyond the bounds (:meth:`Limits.excess`); a candidate may
            not leave them by more (a previous fallback may have left ``x`` a rounding error
            outside; ``y = 0`` must stay acceptable).
        limits: the true bounds every answer is checked against.
        keep_unverified: when no answer passes, keep a solver's unchecked spare answer that
            stays within the bounds (status ``"unverified"``).

    Returns:
        ``(answer or None, iterations, last status, last residual)``: the iterations of every
        attempt, and the status and primal residual of the last solver that reported one.
    """
    tols = {"in": max(BOUND_TOL, base), "fallback": max(FALLBACK_TOL, base)}
    total_it = 0
    last_status, last_res = "NOT_RUN", math.inf
    spare: LevelAnswer | None = None
    for link in chain:
        attempt = link.solve(qp, settings)
        total_it += attempt.iterations
        if attempt.status is not None:
            last_status, last_res = attempt.status, attempt.residual
        for y, tol in attempt.candidates:
            x_try = x + zv @ y
            ex = limits.excess(x_try)
            if ex <= tols[tol]:
                return LevelAnswer(x_try, ex, link.status), total_it, last_status, last_res
        if attempt.spare is not None:
            x_try = x + zv @ attempt.spare
            ex = limits.excess(x_try)
            if ex <= tols["in"]:
                spare = LevelAnswer(x_try, ex, "unverified")
    if spare is not None and keep_unverified:
        return spare, total_it, last_status, last_res
    return None, total_it, last_status, last_res
