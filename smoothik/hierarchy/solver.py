"""The public entry points of the hierarchy: :class:`HierarchySolver` and :func:`solve_hierarchy`.

They validate a user's levels, bounds, damping and inequalities
(:mod:`smoothik.hierarchy.validate`) once, then run the chosen core: the compiled one
(:mod:`smoothik.core`) or the Python loop (:mod:`smoothik.hierarchy.nullspace`), whose bounded
levels go to the fallback chain (:mod:`smoothik.hierarchy.level_qp`,
:mod:`smoothik.hierarchy.qp_solvers`).  :meth:`HierarchySolver.solve_problem` with
``trusted=True`` skips the validation, for problems built from checked pieces.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from smoothik import core as _core_switch
from smoothik.errors import InvalidInput, SolverError
from smoothik.hierarchy.level_qp import (
    FloatArray,
    LevelQP,
    Limits,
    NamedSolver,
    QPSettings,
    run_chain,
)
from smoothik.hierarchy.nullspace import (
    HierarchySolution,
    StackedRows,
    box_of,
    solve_levels,
)
from smoothik.hierarchy.qp_solvers import QP_SOLVERS, Proxsuite, build_chain
from smoothik.hierarchy.validate import (
    validate_bounds,
    validate_damping,
    validate_inequalities,
    validate_levels,
)
from smoothik.problem import HierarchyProblem, LevelRows, LinearInequalities

__all__ = ["HierarchySolver", "LevelBlocks", "solve_hierarchy"]

#: One level as :meth:`HierarchySolver.solve` accepts it.
LevelBlocks = (tuple[np.ndarray, np.ndarray] | tuple[np.ndarray, np.ndarray, float | np.ndarray]
               | LevelRows)


class HierarchySolver:
    """Reusable solver: keeps one proxsuite QP per problem shape across calls (warm start).

    proxsuite QP objects are keyed by ``(level, r, n_in)`` and re-initialised in place over
    successive calls (successive IK updates), so no QP is allocated once the shapes repeat; the
    returned solution does not depend on that reuse (it is finished exactly).  daqp keeps no
    state between calls.  A solver is not thread-safe: use one per thread.

    Args:
        eps_abs: accuracy of the level solutions: proxsuite runs at ``100 eps_abs``
            (``eps_rel`` 0) and its answer is finished exactly on its active set; the bounds
            given to either QP solver are pulled in by ``2 eps_abs`` where there is room.
        max_iter: iteration limit per QP attempt: proxsuite iterations, daqp active-set
            changes (both converge in tens of iterations when they do at all; a stalled level
            then goes to the next solver quickly).
        rank_tol: a singular value :math:`\\sigma` of :math:`\\sqrt{W_k} A_k Z` counts towards
            the rank of level :math:`k` when
            :math:`\\sigma > \\text{rank\\_tol} \\cdot \\max(1, \\sigma_{max})`.
        fallback: when every solver of ``qp_solver`` fails on a level, solve it with the
            exact fallbacks (daqp and quadprog through qpsolvers, then a primal active-set
            method, then daqp on slightly widened bounds; the level's status is then
            ``"solved_fallback"``, and as the very last resort proxsuite's unpolished answer,
            status ``"unverified"``); with False the failure raises
            :class:`~smoothik.errors.SolverError`.
        qp_solver: the QP solvers tried, in order, on a bounded level, among
            :data:`~smoothik.hierarchy.QP_SOLVERS`; the first answer within the bounds that
            satisfies the optimality conditions is kept.  Default ``("proxsuite", "daqp")``,
            the design card's proxsuite-first order.  ``("daqp", "proxsuite")`` tries daqp
            first (exact dual active set, ~10–20 µs on these problems against ~400 µs for
            proxsuite's init + solve; measured 0.41–0.52 of the update time on pick-a-book)
            and proxsuite when daqp fails (it reports infeasibility on degenerate vertices).
            Both solve the same strictly convex QP, so the order changes the time, not the
            answer (beyond solver tolerance).
        core: ``"compiled"`` or ``"python"`` (:mod:`smoothik.core`); None for the default.

    Raises:
        InvalidInput: a setting out of its range, or ``qp_solver`` not distinct names among
            :data:`~smoothik.hierarchy.QP_SOLVERS`.
        UnknownName: ``core`` is not a core's name.
    """

    def __init__(
        self, *, eps_abs: float = 1e-9, max_iter: int = 300, rank_tol: float = 1e-9,
        fallback: bool = True, qp_solver: Sequence[str] = ("proxsuite", "daqp"),
        core: str | None = None,
    ) -> None:
        for name, value in (("eps_abs", eps_abs), ("rank_tol", rank_tol)):
            ok = isinstance(value, int | float) and not isinstance(value, bool)
            if not (ok and math.isfinite(value) and value > 0):
                raise InvalidInput(name, value, "a finite number > 0")
        if isinstance(max_iter, bool) or not isinstance(max_iter, int | np.integer) or max_iter < 1:
            raise InvalidInput("max_iter", max_iter, "an integer >= 1")
        self.eps_abs = float(eps_abs)
        self.max_iter = int(max_iter)
        self.rank_tol = float(rank_tol)
        self.fallback = bool(fallback)
        order = (qp_solver,) if isinstance(qp_solver, str) else tuple(qp_solver)
        if (not order or len(set(order)) != len(order)
                or any(name not in QP_SOLVERS for name in order)):
            raise InvalidInput("qp_solver", qp_solver,
                               f"distinct names among {', '.join(map(repr, QP_SOLVERS))}")
        self.qp_solver: tuple[str, ...] = order
        self._proxsuite = Proxsuite()
        # The chain of the settings it was built for: `fallback` and `qp_solver` are plain
        # attributes a caller may change between solves.
        self._chain: tuple[tuple[tuple[str, ...], bool], tuple[NamedSolver, ...]] | None = None
        # "compiled" or "python" (smoothik.core); levels the compiled core handed back so far.
        self.core = _core_switch.resolve(core)
        self.n_core_fallbacks = 0

    @property
    def n_qp_built(self) -> int:
        """Number of proxsuite QP objects constructed so far (constant once shapes repeat)."""
        return self._proxsuite.n_built

    # ------------------------------------------------------------------ public API

    def solve(
        self,
        levels: Sequence[LevelBlocks],
        lower: np.ndarray | None = None,
        upper: np.ndarray | None = None,
        damping: float = 1e-8,
        inequalities: LinearInequalities | None = None,
    ) -> HierarchySolution:
        """Solve the strict-priority hierarchy ``levels`` within ``lower <= x <= upper``.

        Every argument is validated (the compiled core checks what it reads in C++ and only
        hands arguments it cannot take to the Python validation).

        Args:
            levels: ``(A, b)``, ``(A, b, weights)`` or :class:`~smoothik.problem.LevelRows`,
                highest priority first.  Level :math:`k` minimises
                :math:`\\tfrac12\\|A_k x - b_k\\|^2_{W_k}` without changing :math:`A_j x` of
                any higher level :math:`j < k`.  ``A`` is (m, n), ``b`` is (m,), ``weights``
                a scalar or (m,) array, all > 0 (default 1).  ``m = 0`` is allowed.
            lower: (n,) lower bounds (``-inf`` allowed, NaN not); None means unbounded.
            upper: (n,) upper bounds (``+inf`` allowed, NaN not); None means unbounded.
            damping: :math:`\\lambda \\ge 0` of the :math:`\\tfrac12 \\lambda \\|x\\|^2` term
                added to every level (regularises towards 0, not towards the previous
                level's solution).
            inequalities: general rows ``lower ≤ G x ≤ upper`` every level keeps, like the
                box; ``x = 0`` clipped into the box must satisfy them.

        Returns:
            The solution, its residuals and per-level statuses.

        Raises:
            EmptyStack: ``levels`` is not a sequence, is empty or has no row at all.
            ShapeMismatch: malformed level or inequalities (the message names the value).
            InvalidInput: malformed level, bounds, damping or inequalities, or inequalities
                that the start point violates.
            SolverError: no solver of ``qp_solver`` (nor, with ``fallback``, the exact
                fallbacks) reached a checked answer on some level.
        """
        if self.core == "compiled":  # inputs as the validation would make them: no copies
            fast = _core_switch.solve_fast(self, levels, lower, upper, damping, inequalities)
            if fast is not None:
                return fast
        st = validate_levels(levels)
        lo, hi, width = validate_bounds(lower, upper, st.n)
        lam = validate_damping(damping)
        ineq = validate_inequalities(inequalities, st.n)
        return self._solve_rows(st, lo, hi, width, lam, ineq)

    def solve_problem(self, problem: HierarchyProblem, *,
                      trusted: bool = False) -> HierarchySolution:
        """Solve a :class:`~smoothik.problem.HierarchyProblem` (see :meth:`solve`).

        Args:
            problem: the levels, bounds, damping and inequalities.
            trusted: the caller vouches for ``problem``, built from checked pieces (what the
                IK pipeline does at every update): float64 arrays of consistent shapes,
                finite rows, weights > 0 (a scalar or one per row), ``lower ≤ upper``, a
                finite damping ≥ 0.  Nothing is then validated in Python; the compiled core
                reads the arrays without copies (and, its checks being cheap, hands anything
                it cannot take to :meth:`solve`, which names what is wrong).

        Returns:
            As :meth:`solve`, the same answer bit for bit whether trusted or not.

        Raises:
            SmoothIKError: as :meth:`solve` (with ``trusted``, what a malformed problem raises
                is not defined on the Python core).
        """
        if not trusted:
            return self.solve(problem.levels, problem.lower, problem.upper, problem.damping,
                              problem.inequalities)
        lam = float(problem.damping)
        if self.core == "compiled":
            fast = _core_switch.solve_fast(self, problem.levels, problem.lower, problem.upper,
                                           lam, problem.inequalities)
            if fast is not None:
                return fast
            return self.solve(problem.levels, problem.lower, problem.upper, lam,
                              problem.inequalities)
        st = StackedRows.from_rows(problem.levels)
        lo, hi, width = box_of(problem.lower, problem.upper, st.n)
        return self._solve_rows(st, lo, hi, width, lam, problem.inequalities)

    # ------------------------------------------------------------------ internals

    def _solve_rows(self, st: StackedRows, lo: FloatArray | None, hi: FloatArray | None,
                    width: FloatArray | None, lam: float,
                    ineq: LinearInequalities | None) -> HierarchySolution:
        """The checked (or trusted) problem by the chosen core."""
        if ineq is not None:
            if not len(ineq.lower):
                ineq = None
            elif lo is None or hi is None:
                lo, hi = np.full(st.n, -np.inf), np.full(st.n, np.inf)
                width = hi - lo
        if self.core == "compiled":
            return _core_switch.solve_compiled(self, st, lo, hi, width, lam, ineq)
        return solve_levels(st, lo, hi, width, lam, ineq, self.rank_tol, self._solve_qp)

    def _level_chain(self) -> tuple[NamedSolver, ...]:
        """The fallback chain for the current ``qp_solver`` and ``fallback``."""
        key = (self.qp_solver, self.fallback)
        if self._chain is None or self._chain[0] != key:
            self._chain = (key, build_chain(self.qp_solver, self.fallback, self._proxsuite))
        return self._chain[1]

    def _solve_qp(
        self,
        k: int,
        x: FloatArray,
        base: float,
        zv: FloatArray,
        h: FloatArray,
        g: FloatArray,
        limits: Limits,
    ) -> tuple[FloatArray, int, str, float]:
        """A bounded level in ``y``: the solvers of ``qp_solver`` in order, then the fallbacks.

        Args:
            k: the level's index.
            x: (n,) the previous level's solution (``y = 0``).
            base: excursion of ``x`` beyond the bounds (:meth:`Limits.excess`).
            zv: (n, r) the level's free directions ``Z V``.
            h: (r,) the level's Hessian diagonal ``s² + λ``.
            g: (r,) its linear term.
            limits: the box and the general rows.

        Returns:
            ``(x + Z V y, iterations, status, excess)``: status ``"solved"`` (a solver of
            ``qp_solver``), ``"solved_fallback"`` (an exact fallback, after they failed) or
            ``"unverified"`` (proxsuite's unpolished answer within the bounds, when every
            checked method failed and ``fallback`` is on), ``excess`` that of the new ``x``.

        Raises:
            SolverError: nothing reached a point within the bounds.
        """
        # y = 0 must stay feasible even when x_prev sits a rounding error outside a bound; the
        # bounds given to the solvers are pulled in by proxsuite's tolerance where there is
        # room, so that its answer (accurate to eps_abs) lands inside the true bounds.
        c_mat, l_vec, u_vec = limits.level_rows(x, zv, 2.0 * self.eps_abs)
        qp = LevelQP(k, h, g, c_mat, l_vec, u_vec)
        answer, total_it, last_status, last_res = run_chain(
            self._level_chain(), qp, QPSettings(self.eps_abs, self.max_iter), x, zv, base,
            limits, keep_unverified=self.fallback)
        if answer is not None:
            return answer.x, total_it, answer.status, answer.excess
        raise SolverError(
            k,
            last_status,
            last_res,
            f"r={zv.shape[1]}, n_in={c_mat.shape[0]}, iterations={total_it}, "
            f"max_iter={self.max_iter}, eps_abs={self.eps_abs:g}, qp_solver={self.qp_solver}; "
            + ("the exact fallbacks failed too" if self.fallback else "no fallback"),
        )


def solve_hierarchy(
    levels: Sequence[LevelBlocks],
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
    damping: float = 1e-8,
    *,
    solver: HierarchySolver | None = None,
    inequalities: LinearInequalities | None = None,
    core: str | None = None,
) -> HierarchySolution:
    """Solve a hierarchy with ``solver``, else a fresh :class:`HierarchySolver` (no hidden
    global cache) running ``core``.

    Args:
        levels: the levels, as :meth:`HierarchySolver.solve` takes them.
        lower: lower bounds on ``x``, or None.
        upper: upper bounds on ``x``, or None.
        damping: ``λ ≥ 0``.
        solver: the solver to use (its proxsuite objects are reused), or None.
        inequalities: rows every level keeps, or None.
        core: ``"compiled"`` or ``"python"`` (:mod:`smoothik.core`) for a fresh solver.

    Returns:
        The :class:`HierarchySolution`, as :meth:`HierarchySolver.solve` returns it.

    Raises:
        SmoothIKError: as :meth:`HierarchySolver.solve` raises it.
    """
    return (solver if solver is not None else HierarchySolver(core=core)).solve(
        levels, lower, upper, damping, inequalities
    )
