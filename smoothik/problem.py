"""The problem one pass solves, as data: levels of rows, bounds, damping, inequalities.

One IK pass is one strict-priority least-squares problem in the tangent step ``Δq``
(docs/design.md §5). It is built from the tasks, the corrections and the promoted observers
(:mod:`smoothik.two_pass`), then handed whole to the solver (:mod:`smoothik.hierarchy`), so a
user can build it, inspect it and solve it on its own — as qpsolvers' ``Problem`` or pink's
``build_ik``.

Construction does not validate: the pipeline builds these from pieces already checked (the
task rows, the joint bounds of :class:`~smoothik.limits.JointLimits`, the IK's damping), and
re-checking them at every update is what the hot path must not do.
:meth:`smoothik.hierarchy.HierarchySolver.solve_problem` checks a problem a user built
(``trusted=False``, the default) before solving it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smoothik.errors import InvalidInput, ShapeMismatch

__all__ = ["HierarchyProblem", "LevelRows", "LinearInequalities"]


@dataclass(frozen=True)
class LevelRows:
    """The rows of one priority level: minimise ``½ ‖A x − b‖²_W``, ``W = diag(w)``.

    Attributes:
        A: (m, n) rows (``m = 0`` allowed: an empty level).
        b: (m,) targets, in the rows' units (metres, radians, or a mix for a pose).
        w: weights > 0, a scalar or one per row (m,); 1 by default.
    """

    A: np.ndarray
    b: np.ndarray
    w: float | np.ndarray = 1.0

    @classmethod
    def empty(cls, n: int) -> LevelRows:
        """A level without rows in ``n`` variables."""
        return cls(np.zeros((0, n)), np.zeros(0), np.zeros(0))

    def residual(self, x: np.ndarray) -> float:
        """``‖A x − b‖₂`` (unweighted) of the step ``x``."""
        return float(np.linalg.norm(self.A @ x - self.b))

    def with_target(self, b: np.ndarray) -> LevelRows:
        """The same rows asking ``b`` instead (a corrected displacement, say)."""
        return LevelRows(self.A, b, self.w)


@dataclass(frozen=True)
class LinearInequalities:
    """Rows ``lower ≤ G x ≤ upper`` that every level must respect, like the box bounds.

    They are constraints, not a level: they are never traded off.  ``x = 0`` (clipped into the
    box bounds) must satisfy them — as ``Δq = 0`` satisfies "do not approach an obstacle by more
    than its distance" — so that every level starts feasible.

    Attributes:
        matrix: (p, n) rows ``G``.
        lower: (p,) lower bounds (``-inf`` allowed).
        upper: (p,) upper bounds (``+inf`` allowed).
    """

    matrix: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    def __post_init__(self) -> None:
        G = np.asarray(self.matrix, dtype=np.float64)
        if G.ndim != 2:
            raise ShapeMismatch("inequalities.matrix", G.shape, "a 2-D array (p, n)")
        p = G.shape[0]
        lo = np.asarray(self.lower, dtype=np.float64)
        hi = np.asarray(self.upper, dtype=np.float64)
        for name, arr in (("lower", lo), ("upper", hi)):
            if arr.shape != (p,):
                raise ShapeMismatch(f"inequalities.{name}", arr.shape, f"shape ({p},)")
        if not np.isfinite(G).all():
            raise InvalidInput("inequalities.matrix", G, "finite numbers")
        if np.isnan(lo).any() or np.isnan(hi).any() or not (lo <= hi).all():
            i = int(np.flatnonzero(~(lo <= hi))[0])
            raise InvalidInput(f"inequalities.lower[{i}]", float(lo[i]),
                               f"<= inequalities.upper[{i}] = {float(hi[i])!r}, neither NaN")
        object.__setattr__(self, "matrix", G)
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    @classmethod
    def at_least(cls, matrix: np.ndarray, lower: np.ndarray) -> LinearInequalities:
        """Rows ``G x ≥ lower`` only."""
        lo = np.asarray(lower, dtype=np.float64)
        return cls(matrix, lo, np.full(lo.shape, np.inf))

    @classmethod
    def unchecked(cls, matrix: np.ndarray, lower: np.ndarray,
                  upper: np.ndarray | None = None) -> LinearInequalities:
        """Rows built from checked pieces (the guard's, every update), not checked again:
        float64 arrays, ``matrix`` (p, n) finite, ``lower`` ≤ ``upper`` (p,), ``upper`` +inf
        when None."""
        rows = object.__new__(cls)
        object.__setattr__(rows, "matrix", matrix)
        object.__setattr__(rows, "lower", lower)
        if upper is None:  # empty + fill: np.full costs several times more at these sizes
            upper = np.empty(lower.shape)
            upper.fill(np.inf)
        object.__setattr__(rows, "upper", upper)
        return rows

    def stacked(self, other: LinearInequalities | None) -> LinearInequalities:
        """These rows and ``other``'s as one set (``self`` when ``other`` is None)."""
        if other is None:
            return self
        return LinearInequalities.unchecked(np.vstack([self.matrix, other.matrix]),
                                            np.concatenate([self.lower, other.lower]),
                                            np.concatenate([self.upper, other.upper]))

    def held_at(self, start: np.ndarray) -> LinearInequalities:
        """The rows relaxed, where needed, so that ``start`` satisfies them: a row ``start``
        violates may not get worse than ``start`` makes it."""
        if not np.logical_or.reduce(start):  # start.any() without its Python wrapper
            return self
        at_start = self.matrix @ start
        if (at_start >= self.lower).all() and (at_start <= self.upper).all():
            return self
        return LinearInequalities.unchecked(self.matrix, np.minimum(self.lower, at_start),
                                            np.maximum(self.upper, at_start))

    def violation(self, x: np.ndarray) -> float:
        """Largest excursion of ``G x`` beyond its bounds (0 when all hold)."""
        gx = self.matrix @ x
        if not gx.size:
            return 0.0
        return max(0.0, float((self.lower - gx).max()), float((gx - self.upper).max()))


@dataclass(frozen=True)
class HierarchyProblem:
    """One strict-priority problem: the levels, highest first, within bounds and inequalities.

    Level ``k`` minimises ``½ ‖A_k x − b_k‖²_{W_k} + ½ λ ‖x‖²`` without changing ``A_j x`` of
    any level ``j < k``, within ``lower ≤ x ≤ upper`` and the inequalities.

    Attributes:
        levels: the levels' rows, highest priority first.
        lower: (n,) lower bounds on ``x`` (``-inf`` allowed), or None for unbounded.
        upper: (n,) upper bounds on ``x`` (``+inf`` allowed), or None for unbounded.
        damping: ``λ ≥ 0`` [1/(unit of x)²], keeps steps bounded near singularities.
        inequalities: rows every level keeps (never traded off), or None.
    """

    levels: tuple[LevelRows, ...]
    lower: np.ndarray | None = None
    upper: np.ndarray | None = None
    damping: float = 1e-8
    inequalities: LinearInequalities | None = None

    def residuals(self, x: np.ndarray) -> np.ndarray:
        """(K,) ``‖A_k x − b_k‖₂`` of every level for the step ``x``."""
        return np.array([level.residual(x) for level in self.levels])
