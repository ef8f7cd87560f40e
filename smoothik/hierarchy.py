"""Strict-priority (lexicographic) least squares with box bounds, solved in the null space.

Problem
-------
Variables :math:`x \\in \\mathbb{R}^n`; levels :math:`k = 0 .. K-1` in strict priority (0 is
the highest).  Level :math:`k` has rows :math:`A_k` (:math:`m_k \\times n`), targets :math:`b_k`
and positive weights :math:`w_k` (scalar or one per row, :math:`W_k = \\mathrm{diag}(w_k)`).
Level :math:`k` solves

.. math::

    x^*_k = \\arg\\min_x \\tfrac12 \\|A_k x - b_k\\|^2_{W_k} + \\tfrac12 \\lambda \\|x\\|^2
    \\quad \\text{s.t.} \\quad A_j x = A_j x^*_{k-1} \\;\\; (j < k), \\qquad l \\le x \\le u,

with :math:`\\lambda` the damping.  The start point :math:`x^*_{-1}` is :math:`0` clipped into
:math:`[l, u]` (so bounds need not contain 0; they only need :math:`l \\le u`).  With
:math:`\\lambda > 0` every level has a unique solution and the start point only fixes the
parametrisation; with :math:`\\lambda = 0` the solver returns the solution closest to the start
point among the optimal ones (pseudo-inverse semantics).

Method
------
An orthonormal basis :math:`Z` (:math:`n \\times r`) of the null space of all levels solved so far
is kept (:math:`Z = I` at the start) and level :math:`k` is a problem in :math:`z \\in
\\mathbb{R}^r` with :math:`x = x_{prev} + Z z`, so the higher levels are kept *exactly* by
construction instead of being stacked as equality constraints (which makes QP solvers report
spurious infeasibility on rank-deficient stacks).  With :math:`M = \\sqrt{W} A_k Z = U S V^T`
(SVD, truncated at the numerical rank :math:`\\rho`) and :math:`c = \\sqrt{W}(b_k - A_k x_{prev})`
the level reads, in the rotated coordinates :math:`y = V^T z`,

.. math::

    \\min_y \\tfrac12 y^T \\mathrm{diag}(h) y + g^T y,\\qquad
    h = s^2 + \\lambda,\\quad g = -S U^T c + \\lambda (Z V)^T x_{prev},\\qquad
    l - x_{prev} \\le Z V y \\le u - x_{prev},

which is the problem in :math:`z` (:math:`H = M^T M + \\lambda I`, :math:`g_z = -M^T c + \\lambda
Z^T x_{prev}`) after an orthogonal change of variables (singular values below the rank threshold
count as 0).  Without an active bound the solution is :math:`y = -g / h` (closed form, no QP).
Otherwise the level QP goes to the solvers of ``qp_solver``, in order, each answer accepted only
once checked (within the bounds, optimality conditions): by default proxsuite first, as the
product's design card asks (re-initialised on the same level's cached object, then cold, at
100 eps_abs: its answer only names the active set, on which it is finished exactly and checked),
then daqp — an exact dual
active-set method; ``qp_solver=("daqp", "proxsuite")`` puts daqp first (same answers, both
checked). Should both fail (proxsuite reports
spurious infeasibility or stalls on a few percent of degenerate level problems, where bounds are
active at :math:`x_{prev}` and the bound rows are dependent), exact fallbacks take over: daqp
and quadprog through qpsolvers, then a primal active-set method from the feasible :math:`y = 0`;
the level's status says which one did (``"solved"`` or ``"solved_fallback"``; see
:data:`LEVEL_STATUSES`), and a :class:`~smoothik.errors.SolverError` is raised when none
reaches a point within the bounds.  Finally :math:`Z \\leftarrow Z V_{:, \\rho:}`; once
:math:`r = 0` the remaining levels cannot move :math:`x`.

All quantities are in "whatever :math:`x` is" units.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import daqp
import numpy as np
from numpy.typing import NDArray
from proxsuite import proxqp

from smoothik import core as _core_switch
from smoothik.errors import EmptyStack, InvalidInput, ShapeMismatch, SolverError
from smoothik.problem import HierarchyProblem, LevelRows, LinearInequalities

try:  # scipy comes with qpsolvers; numpy's SVD (the same LAPACK routine) otherwise
    from scipy.linalg.lapack import dgesdd as _dgesdd
except ImportError:  # pragma: no cover
    _dgesdd = None

__all__ = [
    "LEVEL_STATUSES",
    "QP_SOLVERS",
    "HierarchyProblem",
    "HierarchySolution",
    "HierarchySolver",
    "LevelBlocks",
    "LevelRows",
    "LinearInequalities",
    "solve_hierarchy",
]

FloatArray = NDArray[np.float64]
LevelBlocks = (tuple[np.ndarray, np.ndarray] | tuple[np.ndarray, np.ndarray, float | np.ndarray]
               | LevelRows)

# Every intermediate x stays within [lower - _BOUND_TOL, upper + _BOUND_TOL]; well inside the
# 1e-9 promised to callers, so tolerances cannot accumulate over levels.
_BOUND_TOL = 1e-10
# A fallback answer off the bounds by rounding only (daqp at degenerate vertices: ~1e-9) is
# accepted; the final x is clipped into the bounds, which moves it by no more than this.
_FALLBACK_TOL = 5e-9
# Bounds narrower than this fix their coordinate at clip(0, lower, upper).
_FIXED_WIDTH = 1e-12
# Upper bound on cached proxsuite objects (one per level and shape); oldest dropped first.
_MAX_CACHED_QPS = 64
_SOLVED = proxqp.QPSolverOutput.PROXQP_SOLVED
_PROXSUITE_MAX_ITER_IN = 50
# proxsuite's tolerance relative to eps_abs: its answer is only the active set's guess, finished
# exactly by the polish (see HierarchySolver._proxsuite_level).
_PROXSUITE_EPS_FACTOR = 100.0
# Reused QP objects start from the equality-constrained guess, not from the previous result:
# warm starts from the previous result occasionally crawl for seconds on these problems.
_WARM_START = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
#: QP solvers a bounded level can be given to (``HierarchySolver(qp_solver=...)``).
QP_SOLVERS = ("daqp", "proxsuite")
# daqp's default primal tolerance (1e-6) is far looser than the bounds we promise.
_DAQP_OPTIONS = {"primal_tol": 1e-11, "dual_tol": 1e-11}
_DAQP_OPTIMAL = 1  # daqp's exit flag for an optimal solution
_DAQP_INFEASIBLE = -1  # daqp's exit flag for a (claimed) infeasible problem
# daqp's proximal regularisation, for the retry after a spurious infeasibility (see _daqp_level).
_DAQP_PROX_OPTIONS = {**_DAQP_OPTIONS, "eps_prox": 1e-6}
#: Every value a level's status can take (:attr:`HierarchySolution.status`).
LEVEL_STATUSES = ("closed_form", "solved", "solved_fallback", "unverified", "empty",
                  "no_freedom")
# Optimality check of an exact solver's answer: relative stationarity residual and the slack a
# row with a non-zero multiplier may keep (the bounds are already pulled in by 2 eps_abs).
_KKT_TOL = 1e-9


@dataclass(frozen=True)
class HierarchySolution:
    """Result of :meth:`HierarchySolver.solve`.

    Attributes
    ----------
    x : ndarray, shape (n,)
        The solution :math:`x^*_{K-1}` (read-only).
    residuals : ndarray, shape (K,)
        :math:`\\|A_k x - b_k\\|_2` (unweighted) of the final ``x`` for every level.
    status : tuple of str
        Per level, one of :data:`LEVEL_STATUSES`: ``"closed_form"`` (no bound active, no QP);
        ``"solved"`` (a bounded level solved by a solver of ``qp_solver``, its answer checked
        against the optimality conditions); ``"solved_fallback"`` (every solver of
        ``qp_solver`` failed; an exact fallback solved it, checked the same way);
        ``"unverified"`` (every checked method failed; proxsuite's unpolished answer, within
        the bounds, was kept without an optimality check — the only status whose answer is
        not verified); ``"no_freedom"`` (higher levels fixed x entirely) or ``"empty"`` (level
        without rows).
    iterations : tuple of int
        QP iterations per level (proxsuite iterations, daqp active-set changes), all attempts
        included (0 when no QP was solved).
    solve_time_s : tuple of float
        Wall time per level in seconds (``time.perf_counter``).
    ranks : tuple of int
        Number of degrees of freedom each level consumed (numerical rank of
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


@dataclass
class _Stack:
    """Validated, stacked problem data (rows of all levels concatenated)."""

    n: int
    a: FloatArray  # (sum m_k, n) unweighted rows, for the residuals
    b: FloatArray
    sqrt_w: list[FloatArray | float]  # per level: sqrt of the weights (float when scalar)
    starts: list[int]  # level k owns rows starts[k]:starts[k + 1]
    nonempty: list[int]  # indices of the levels with rows
    nonempty_starts: list[int]


class HierarchySolver:
    """Reusable solver: keeps one proxsuite QP per problem shape across calls (warm start).

    Parameters
    ----------
    eps_abs : float
        Accuracy of the level solutions: proxsuite runs at ``100 eps_abs`` (``eps_rel`` 0) and
        its answer is finished exactly on its active set; the bounds given to either QP solver
        are pulled in by ``2 eps_abs`` where there is room.
    max_iter : int
        Iteration limit per QP attempt: proxsuite iterations, daqp active-set changes (both
        converge in tens of iterations when they do at all; a stalled level then goes to the
        next solver quickly).
    fallback : bool
        When every solver of ``qp_solver`` fails on a level, solve it with the exact fallbacks
        (daqp and quadprog through qpsolvers, then a primal active-set method; the level's
        status is then ``"solved_fallback"``, and as the very last resort proxsuite's
        unpolished answer, status ``"unverified"``); with False the failure raises
        :class:`~smoothik.errors.SolverError`.
    rank_tol : float
        A singular value :math:`\\sigma` of :math:`\\sqrt{W_k} A_k Z` counts towards the rank of
        level :math:`k` when :math:`\\sigma > \\text{rank\\_tol} \\cdot \\max(1, \\sigma_{max})`.
    qp_solver : sequence of str
        The QP solvers tried, in order, on a bounded level, among :data:`QP_SOLVERS`; the
        first answer within the bounds that satisfies the optimality conditions is kept.
        Default ``("proxsuite", "daqp")``, the design card's proxsuite-first order.
        ``("daqp", "proxsuite")`` tries daqp first (exact dual active set, ~10–20 µs on these
        problems against ~400 µs for proxsuite's init + solve; measured 0.41–0.52 of the
        update time on pick-a-book) and proxsuite when daqp fails (it reports infeasibility on
        degenerate vertices).  Both solve the same strictly convex QP, so the order changes
        the time, not the answer (beyond solver tolerance).

    Notes
    -----
    proxsuite QP objects are keyed by ``(level, r, n_in)`` and re-initialised in place over
    successive calls (successive IK updates), so no QP is allocated once the shapes repeat; the
    returned solution does not depend on that reuse (it is finished exactly, see
    :func:`_polish`).  daqp keeps no state between calls.  A solver is not thread-safe: use
    one per thread.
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
        self._qps: OrderedDict[tuple[int, int, int], Any] = OrderedDict()
        self._n_qp_built = 0
        # "compiled" or "python" (smoothik.core); levels the compiled core handed back so far.
        self.core = _core_switch.resolve(core)
        self.n_core_fallbacks = 0

    @property
    def n_qp_built(self) -> int:
        """Number of proxsuite QP objects constructed so far (constant once shapes repeat)."""
        return self._n_qp_built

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

        Parameters
        ----------
        levels : sequence of (A, b) or (A, b, weights)
            Level :math:`k` minimises :math:`\\tfrac12\\|A_k x - b_k\\|^2_{W_k}` without changing
            :math:`A_j x` of any higher level :math:`j < k`.  ``A`` is (m, n), ``b`` is (m,),
            ``weights`` a scalar or (m,) array, all > 0 (default 1).  ``m = 0`` is allowed.
        lower, upper : ndarray, shape (n,), optional
            Box bounds (±inf allowed, NaN not); ``None`` means unbounded.
        damping : float
            :math:`\\lambda \\ge 0` of the :math:`\\tfrac12 \\lambda \\|x\\|^2` term added to every
            level (regularises towards 0, not towards the previous level's solution).
        inequalities : LinearInequalities, optional
            General rows ``lower ≤ G x ≤ upper`` every level keeps, like the box; ``x = 0``
            clipped into the box must satisfy them.

        Returns
        -------
        HierarchySolution

        Raises
        ------
        EmptyStack
            ``levels`` is not a sequence, is empty or has no row at all.
        ShapeMismatch, InvalidInput
            Malformed level, bounds or damping (the message names the offending value).
        SolverError
            No solver of ``qp_solver`` (nor, with ``fallback``, the exact fallbacks) reached a
            checked answer on some level.
        """
        if self.core == "compiled":  # inputs as the validation would make them: no copies
            fast = _core_switch.solve_fast(self, levels, lower, upper, damping, inequalities)
            if fast is not None:
                return fast
        stack = _validate_levels(levels)
        lo, hi, width = _validate_bounds(lower, upper, stack.n)
        lam = _validate_damping(damping)
        if inequalities is not None:
            if not isinstance(inequalities, LinearInequalities):
                raise InvalidInput("inequalities", inequalities, "a LinearInequalities")
            if inequalities.matrix.shape[1] != stack.n:
                raise ShapeMismatch("inequalities.matrix", inequalities.matrix.shape,
                                    f"{stack.n} columns like the levels' A")
            if not len(inequalities.lower):
                inequalities = None
            elif lo is None or hi is None:
                lo, hi = np.full(stack.n, -np.inf), np.full(stack.n, np.inf)
                width = hi - lo
        if self.core == "compiled":
            return _core_switch.solve_compiled(self, stack, lo, hi, width, lam, inequalities)
        return self._solve(stack, lo, hi, width, lam, inequalities)

    def solve_problem(self, problem: HierarchyProblem, *,
                      trusted: bool = False) -> HierarchySolution:
        """Solve a :class:`~smoothik.problem.HierarchyProblem` (see :meth:`solve`);
        ``trusted``: built by the pipeline from checked pieces (validation skipped)."""
        return self.solve(problem.levels, problem.lower, problem.upper, problem.damping,
                          problem.inequalities)

    # ------------------------------------------------------------------ internals

    def _solve(
        self,
        st: _Stack,
        lo: FloatArray | None,
        hi: FloatArray | None,
        width: FloatArray | None,
        lam: float,
        ineq: LinearInequalities | None = None,
    ) -> HierarchySolution:
        n = st.n
        n_levels = len(st.starts) - 1
        bounded = lo is not None and hi is not None
        x = np.zeros(n) if not bounded else np.minimum(np.maximum(lo, 0.0), hi)  # type: ignore[arg-type]
        rows_in = (
            np.flatnonzero((np.isfinite(lo) | np.isfinite(hi)) & (width > _FIXED_WIDTH))  # type: ignore[arg-type,operator]
            if bounded else np.zeros(0, dtype=int)
        )
        limits = _Limits(lo, hi, rows_in, ineq) if bounded else None  # type: ignore[arg-type]
        # Excursion of the current x beyond the box and the general rows, kept up to date so
        # that no level recomputes its start point's (the clipped start is inside the box).
        excess = 0.0 if ineq is None else ineq.violation(x)
        if excess > _BOUND_TOL:
            raise InvalidInput("inequalities", f"violated by {excess:.3g} at the "
                               "start point", "rows that x = 0 (clipped into the bounds) satisfies")
        z_basis: FloatArray | None = None  # None stands for the identity (nothing solved yet)
        r = n
        if width is not None and width.min() <= _FIXED_WIDTH:
            # Coordinates with lower == upper are fixed for every level: leave them out of Z.
            free = np.flatnonzero(width > _FIXED_WIDTH)
            z_basis = np.eye(n)[:, free]
            r = free.size
        status: list[str] = []
        iters: list[int] = []
        times: list[float] = []
        ranks: list[int] = []
        for k in range(n_levels):
            t0 = time.perf_counter()
            i0, i1 = st.starts[k], st.starts[k + 1]
            if i1 == i0 or r == 0:
                status.append("empty" if i1 == i0 else "no_freedom")
                iters.append(0)
                ranks.append(0)
                times.append(time.perf_counter() - t0)
                continue
            sw = st.sqrt_w[k]
            a_k = st.a[i0:i1]
            aw = a_k * (sw if isinstance(sw, float) else sw[:, None])
            m_mat = aw if z_basis is None else aw @ z_basis
            c = (st.b[i0:i1] - a_k @ x) * sw
            # Rotate z = V y with M = U S Vᵀ: the level's Hessian becomes diag(s² + λ).  The
            # whole of V is needed (its last columns span the next null space), U only up to the
            # rank: the thin SVD has both when there are at least as many rows as columns.
            u_mat, s, vt = _svd(m_mat, i1 - i0 < r)
            s_max = float(s[0]) if s.size else 0.0
            rank = int(np.count_nonzero(s > self.rank_tol * max(1.0, s_max)))
            zv = vt.T if z_basis is None else z_basis @ vt.T
            h = np.full(r, lam)
            s_r = s[:rank]
            h[:rank] += s_r * s_r
            g = lam * (x @ zv) if lam > 0.0 else np.zeros(r)
            g[:rank] -= s_r * (c @ u_mat[:, :rank])
            # Unconstrained optimum (directions without curvature, λ = 0, are left at 0).
            y = np.divide(-g, h, out=np.zeros(r), where=h > 0.0) if lam <= 0.0 else -g / h
            x_new = x + zv @ y
            n_it = 0
            if limits is not None:
                new_excess = limits.excess(x_new)
                if new_excess > _BOUND_TOL:
                    x_new, n_it, how, new_excess = self._solve_qp(k, x, excess, zv, h, g, limits)
                    status.append(how)
                else:
                    status.append("closed_form")
                excess = new_excess
            else:
                status.append("closed_form")
            x = x_new
            z_basis = zv[:, rank:]
            r -= rank
            iters.append(n_it)
            ranks.append(rank)
            times.append(time.perf_counter() - t0)

        if bounded:
            # Rounding only: every level kept x within _FALLBACK_TOL (np.clip's wrapper is slow).
            np.minimum(np.maximum(x, lo, out=x), hi, out=x)  # type: ignore[arg-type]
        res = st.a @ x - st.b
        residuals = np.zeros(n_levels)
        if st.nonempty:
            residuals[st.nonempty] = np.sqrt(np.add.reduceat(res * res, st.nonempty_starts))
        x.setflags(write=False)
        residuals.setflags(write=False)
        return HierarchySolution(
            x=x,
            residuals=residuals,
            status=tuple(status),
            iterations=tuple(iters),
            solve_time_s=tuple(times),
            ranks=tuple(ranks),
        )

    def _new_qp(self, r: int, n_in: int) -> Any:
        qp = proxqp.dense.QP(r, 0, n_in)
        settings = qp.settings
        settings.eps_abs = _PROXSUITE_EPS_FACTOR * self.eps_abs
        settings.eps_rel = 0.0
        settings.max_iter = self.max_iter
        # proxsuite's inner loop (default cap 1500 per outer iteration) was measured to crawl
        # through 267 588 inner iterations (4.4 s) on one degenerate level QP of a random chain
        # scene; capped at 50 the same QP solves in 4 106 (0.09 s).
        settings.max_iter_in = _PROXSUITE_MAX_ITER_IN
        # Every level QP is feasible (y = 0) and strictly convex by construction: infeasibility
        # certificates can only be spurious, and proxsuite does issue them on degenerate
        # problems (bounds active at x_prev, dependent bound rows). Keep the test, make it strict.
        settings.eps_primal_inf = 1e-14
        settings.eps_dual_inf = 1e-14
        settings.verbose = False
        self._n_qp_built += 1
        return qp

    def _solve_qp(
        self,
        k: int,
        x: FloatArray,
        base: float,
        zv: FloatArray,
        h: FloatArray,
        g: FloatArray,
        limits: _Limits,
    ) -> tuple[FloatArray, int, str, float]:
        """Bounded level in ``y``: the solvers of ``qp_solver`` in order, then the fallbacks.

        ``base`` is the excursion of ``x`` beyond the bounds (:meth:`_Limits.excess`).  Returns
        ``(x + Z V y, iterations, status, excess)`` with status ``"solved"`` (a solver of
        ``qp_solver``), ``"solved_fallback"`` (an exact dual active-set method, daqp or
        quadprog through qpsolvers, the primal active-set method, or daqp on slightly widened
        bounds, after they failed) or ``"unverified"`` (proxsuite's unpolished answer within
        the bounds, when every checked method failed and ``fallback`` is on), and ``excess``
        that of the new ``x``.  Raises :class:`SolverError` when nothing reaches a point within
        the bounds.
        """
        r = zv.shape[1]
        # A candidate may not leave the bounds by more than x_prev already does (a previous
        # fallback may have left it a rounding error outside; y = 0 must stay acceptable).
        tol_in = max(_BOUND_TOL, base)
        tol_fb = max(_FALLBACK_TOL, base)
        # y = 0 must stay feasible even when x_prev sits a rounding error outside a bound; the
        # bounds given to the solvers are pulled in by proxsuite's tolerance where there is
        # room, so that its answer (accurate to eps_abs) lands inside the true bounds.
        c_mat, l_vec, u_vec = limits.level_rows(x, zv, 2.0 * self.eps_abs)
        def candidate(y_try: FloatArray) -> tuple[FloatArray, float]:
            x_try = x + zv @ y_try
            return x_try, limits.excess(x_try)

        def excess_of(y_try: FloatArray) -> float:
            return candidate(y_try)[1]

        total_it = 0
        last_status, last_res = "NOT_RUN", math.inf
        raw: FloatArray | None = None  # proxsuite's unpolished answer, the last resort
        # Curvature-free directions (damping 0) get a negligible one for the exact methods.
        # h = [s² + λ, λ, ...] with s sorted down: its largest entry is the first.
        h_reg = np.maximum(h, 1e-12 * max(1.0, float(h[0])))
        for name in self.qp_solver:
            if name == "daqp":
                y_d, n_it, last_status, last_res = _daqp_level(
                    h_reg, g, c_mat, l_vec, u_vec, self.max_iter)
                total_it += n_it
                if y_d is not None:
                    x_d, ex = candidate(y_d)
                    if ex <= tol_in:
                        return x_d, total_it, "solved", ex
                continue
            y_p, n_it, last_status, last_res, raw_p = self._proxsuite_level(
                k, h, h_reg, g, c_mat, l_vec, u_vec, excess_of, tol_in)
            total_it += n_it
            if y_p is not None:
                x_p, ex = candidate(y_p)
                return x_p, total_it, "solved", ex
            raw = raw if raw_p is None else raw_p
        answers: list[tuple[FloatArray | None, float]] = []
        if self.fallback:
            y_fb = _exact_box_qp(h_reg, g, c_mat, l_vec, u_vec)
            if y_fb is not None:
                # The fallback is exact up to rounding (≈1e-9 on rows at a bound): finish on
                # its active set as for proxsuite's answer.
                y_pol = _polish(y_fb, np.zeros(len(l_vec)), h_reg, g, c_mat, l_vec, u_vec)
                answers += [(y_pol, tol_in), (y_fb, tol_fb)]
        for y_try, tol in answers:
            if y_try is not None:
                x_try, ex = candidate(y_try)
                if ex <= tol:
                    return x_try, total_it, "solved_fallback", ex
        if self.fallback:
            # Last resort, and the one that cannot be fooled by degeneracy: a primal active-set
            # method from y = 0, which is feasible by construction (x_prev).
            y_pas = _primal_active_set(h_reg, g, c_mat, l_vec, u_vec)
            if y_pas is not None:
                x_try, ex = candidate(y_pas)
                if ex <= tol_fb:
                    return x_try, total_it, "solved_fallback", ex
        if self.fallback:
            # The last checked method: daqp on bounds widened by half the fallback tolerance.
            # At degenerate vertices (many rows active at y = 0, some nearly dependent) the
            # exact problem made daqp report infeasibility and the primal active set cycle,
            # where the widened one solves: 7 levels in the 10 000-scene sweep, which raised
            # before.
            widen = 0.5 * _FALLBACK_TOL
            y_w, n_it, _, _ = _daqp_level(h_reg, g, c_mat, l_vec - widen, u_vec + widen,
                                          self.max_iter)
            total_it += n_it
            if y_w is not None:
                x_try, ex = candidate(y_w)
                if ex <= tol_fb:
                    return x_try, total_it, "solved_fallback", ex
        if raw is not None and self.fallback:
            # Nothing checked succeeded: proxsuite's answer (within the bounds) is all there
            # is; its status says that it was not verified.
            x_try, ex = candidate(raw)
            return x_try, total_it, "unverified", ex
        raise SolverError(
            k,
            last_status,
            last_res,
            f"r={r}, n_in={c_mat.shape[0]}, iterations={total_it}, max_iter={self.max_iter}, "
            f"eps_abs={self.eps_abs:g}, qp_solver={self.qp_solver}; "
            + ("the exact fallbacks failed too" if self.fallback else "no fallback"),
        )

    def _proxsuite_level(
        self,
        k: int,
        h: FloatArray,
        h_reg: FloatArray,
        g: FloatArray,
        c_mat: FloatArray,
        l_vec: FloatArray,
        u_vec: FloatArray,
        excess_of: Callable[[FloatArray], float],
        tol_in: float,
    ) -> tuple[FloatArray | None, int, str, float, FloatArray | None]:
        """proxsuite on a level QP: warm, then cold, each answer polished exactly.

        Returns ``(y, iterations, last status, last primal residual, raw)``: ``y`` is None when
        no attempt gave a polished answer within ``tol_in``; ``raw`` is proxsuite's unpolished
        answer when it solved and stayed within the bounds (a last resort), else None.
        """
        r = c_mat.shape[1]
        h_mat = np.diag(h)
        key = (k, r, c_mat.shape[0])
        total_it = 0
        qp = self._qps.get(key)
        # proxsuite only has to name the active set: every answer is finished exactly on it by
        # `_polish`, which checks the optimality conditions (bounds, multiplier signs).  So it
        # runs at the looser _PROXSUITE_EPS_FACTOR × eps_abs: at eps_abs itself it stalled on
        # degenerate vertices (damping-only curvature 1e-6, dependent bound rows) for
        # max_iter × max_iter_in inner iterations, about 150 ms per attempt, where the looser
        # solve takes tens of iterations; those stalls were 85 % of `smoothik check`'s time.
        # Warm start on the cached object, then cold; then the exact methods decide.
        attempts = ("warm", "cold") if qp is not None else ("cold",)
        last_status, last_res = "PROXQP_NOT_RUN", math.inf
        raw: FloatArray | None = None
        for attempt in attempts:
            if attempt == "cold":
                qp = self._new_qp(r, c_mat.shape[0])
                qp.init(h_mat, g, None, None, c_mat, l_vec, u_vec)
                self._qps[key] = qp
                self._qps.move_to_end(key)
                if len(self._qps) > _MAX_CACHED_QPS:
                    self._qps.popitem(last=False)
            else:
                assert qp is not None
                # Re-initialise the cached object (no new allocation): proxsuite's ``update``
                # path was measured to stall for seconds on some of these degenerate problems.
                qp.settings.initial_guess = _WARM_START
                qp.init(h_mat, g, None, None, c_mat, l_vec, u_vec)
            qp.solve()
            info = qp.results.info
            total_it += int(info.iter)
            last_status, last_res = info.status.name, float(info.pri_res)
            if info.status == _SOLVED:
                y_qp = np.array(qp.results.x)
                y = _polish(y_qp, np.array(qp.results.z), h_reg, g, c_mat, l_vec, u_vec)
                if y is not None and excess_of(y) <= tol_in:
                    return y, total_it, info.status.name, float(info.pri_res), raw
                if excess_of(y_qp) <= tol_in:
                    raw = y_qp
                break  # solved but not polishable: let the exact methods decide
            self._qps.pop(key, None)  # never warm start from a failed run
        return None, total_it, last_status, last_res, raw


class _Limits:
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

    def excess(self, x: FloatArray) -> float:
        """Largest excursion of ``x`` beyond the box and the general rows (0 inside)."""
        v = x if self.gen is None else np.concatenate((x, self.gen @ x))
        if not v.size:
            return 0.0
        return max(0.0, float(np.maximum(self.lower - v, v - self.upper).max()))

    def level_rows(self, x: FloatArray, zv: FloatArray,
                   margin: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``C = R_in Z V`` and the bounds ``l ≤ C y ≤ u`` of a level at ``x``, pulled in by
        ``margin`` where there is room (``y = 0`` stays feasible: ``l ≤ 0 ≤ u``)."""
        if self.mat_in is None:
            c_mat, v = zv[self.rows_in], x[self.rows_in]  # fancy indexing: C-contiguous
        else:
            c_mat, v = self.mat_in @ zv, self.mat_in @ x
        return (c_mat, np.minimum(self.lower_in - v + margin, 0.0),
                np.maximum(self.upper_in - v - margin, 0.0))


def _daqp_level(h: FloatArray, g: FloatArray, c_mat: FloatArray, l_vec: FloatArray,
                u_vec: FloatArray, max_iter: int,
                ) -> tuple[FloatArray | None, int, str, float]:
    """``min ½ yᵀdiag(h)y + gᵀy`` s.t. ``l ≤ C y ≤ u`` by daqp, called directly.

    Returns ``(y, iterations, status, residual)``; ``y`` is None unless daqp reports an
    optimum that passes :func:`_kkt_ok` (``h > 0`` is the caller's).  daqp is exact: its
    answer solves the KKT system of its final active set (no polish needed).
    """
    try:
        # Infinite bounds pass as they are: daqp reads anything beyond ±1e30 as absent.
        y, _, flag, info = daqp.solve(np.diag(h), g, c_mat, u_vec, l_vec,
                                      np.zeros(c_mat.shape[0], dtype=np.intc),
                                      iter_limit=max_iter, **_DAQP_OPTIONS)
    except Exception:  # noqa: BLE001 - a failing backend is what the next one is for
        return None, 0, "DAQP_ERROR", math.inf
    n_it = int(info["iterations"])
    if flag == _DAQP_INFEASIBLE:
        # Spurious: every level QP is feasible (y = 0).  Seen where the level's feasible set
        # is, to rounding, the single point y = 0 (more rows active there than variables)
        # and most directions carry only the damping's curvature: daqp's LDP form scales
        # those by 1/sqrt(λ), and whether it then calls the problem infeasible depends on
        # rounding at 1e-16 (it differs between BLAS kernels).  daqp's proximal
        # regularisation solves such problems; the answer is checked below like any other.
        try:
            y, _, flag, info = daqp.solve(np.diag(h), g, c_mat, u_vec, l_vec,
                                          np.zeros(c_mat.shape[0], dtype=np.intc),
                                          iter_limit=max_iter, **_DAQP_PROX_OPTIONS)
        except Exception:  # noqa: BLE001 - as above
            return None, n_it, "DAQP_ERROR", math.inf
        n_it += int(info["iterations"])
    if flag != _DAQP_OPTIMAL:
        return None, n_it, f"DAQP_EXITFLAG_{flag}", math.inf
    y = np.asarray(y, dtype=np.float64)
    lam = np.asarray(info["lam"], dtype=np.float64)
    if not _kkt_ok(y, lam, h, g, c_mat, l_vec, u_vec):
        return None, n_it, "DAQP_KKT_FAILED", math.inf
    return y, n_it, "DAQP_SOLVED", 0.0


def _kkt_ok(y: FloatArray, lam: FloatArray, h: FloatArray, g: FloatArray, c_mat: FloatArray,
            l_vec: FloatArray, u_vec: FloatArray) -> bool:
    """The optimality conditions of ``min ½ yᵀdiag(h)y + gᵀy, l ≤ C y ≤ u`` at ``(y, λ)``.

    Stationarity ``h y + g + Cᵀ λ = 0`` (relative to the gradients' size), and a non-zero
    multiplier only on a row at the bound its sign names (``λ > 0``: upper, ``λ < 0``: lower);
    feasibility is the caller's (on the true bounds).
    """
    # Norms by dot products (BLAS), not abs + max reductions: this runs on every daqp answer.
    act = lam != 0.0  # daqp's multipliers are exactly 0 off its active set
    lam_a, c_a = lam[act], c_mat[act]
    grad = h * y + g
    resid = grad + lam_a @ c_a
    # NaN or inf anywhere makes one of the comparisons False: the answer is rejected.
    if not float(resid @ resid) <= _KKT_TOL**2 * (1.0 + float(grad @ grad)) < math.inf:
        return False
    if lam_a.size:
        bound = np.where(lam_a > 0.0, u_vec[act], l_vec[act])
        # ‖(C_a y − bound) / (1 + |bound|)‖ ≤ tol; an infinite bound gives NaN and fails.
        gap = (c_a @ y - bound) / (1.0 + np.abs(bound))
        if not float(gap @ gap) <= _KKT_TOL**2:
            return False
    return True


def _svd(m_mat: FloatArray, full: bool) -> tuple[FloatArray, FloatArray, FloatArray]:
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


def _polish(y_qp: FloatArray, mult: FloatArray, h: FloatArray, g: FloatArray,
            c_mat: FloatArray, l_vec: FloatArray, u_vec: FloatArray) -> FloatArray | None:
    """Exact minimiser from proxsuite's active set, or None if the KKT conditions fail.

    Starts from the rows proxsuite leaves active (slack below 1e-7 and below their multiplier),
    solves ``min ½yᵀdiag(h)y + gᵀy, C_A y = t_A`` in closed form, and corrects the set a few
    times like an active-set method: rows the step violates join, rows whose multiplier has the
    wrong sign (``> 0`` on a lower bound, ``< 0`` on an upper one) leave.
    """
    cy = c_mat @ y_qp
    slack_lo = cy - l_vec
    slack_hi = u_vec - cy
    side = np.zeros(len(l_vec))  # -1: lower bound active, +1: upper bound active
    side[(slack_hi < 1e-7) & (slack_hi < mult + 1e-12)] = 1.0
    side[(slack_lo < 1e-7) & (slack_lo < -mult + 1e-12) & (slack_lo <= slack_hi)] = -1.0
    sqrt_h = np.sqrt(h)
    for _ in range(8):
        active = side != 0.0
        if active.any():
            c_a = c_mat[active]
            t_a = np.where(side > 0.0, u_vec, l_vec)[active]
            # y = y_p + N w with C_A y_p = t_A and N a basis of null(C_A); w minimises the
            # objective by least squares on √h-scaled rows (conditioning of √h, not of h).
            ua, sa, vta = np.linalg.svd(c_a, full_matrices=True)
            q = int(np.count_nonzero(sa > 1e-10 * max(1.0, float(sa[0]))))
            y = vta[:q].T @ ((ua[:, :q].T @ t_a) / sa[:q])
            if np.abs(c_a @ y - t_a).max() > 1e-9 * (1.0 + np.abs(t_a).max()):
                return None  # dependent active rows with inconsistent targets
            null = vta[q:].T
            if null.shape[1]:
                w = np.linalg.lstsq(sqrt_h[:, None] * null, -(sqrt_h * y + g / sqrt_h),
                                    rcond=None)[0]
                y = y + null @ w
            grad = h * y + g
            mu = ua[:, :q] @ ((vta[:q] @ -grad) / sa[:q])  # C_Aᵀ μ = −grad
            wrong = mu * side[active] < -1e-9 * (1.0 + np.abs(mu).max())
        else:
            y = -g / h
            wrong = np.zeros(0, dtype=bool)
        cy = c_mat @ y
        low = (cy < l_vec - 1e-10) & (side == 0.0)
        high = (cy > u_vec + 1e-10) & (side == 0.0)
        if not (low.any() or high.any() or wrong.any()):
            return y
        side[low] = -1.0
        side[high] = 1.0
        if wrong.any() and not (low.any() or high.any()):
            idx = np.flatnonzero(active)[wrong]
            side[idx[np.argmin(mu[wrong] * side[idx])]] = 0.0
    return None


def _exact_box_qp(h: FloatArray, g: FloatArray, c_mat: FloatArray, l_vec: FloatArray,
                  u_vec: FloatArray) -> FloatArray | None:
    """``min ½ yᵀdiag(h)y + gᵀy`` s.t. ``l ≤ C y ≤ u`` by an exact dual active-set method
    (daqp, then quadprog's Goldfarb–Idnani, through qpsolvers), or None when both fail.

    Both are exact for strictly convex problems; daqp copes with the degenerate vertices
    (many bounds active at y = 0, dependent rows) on which quadprog reports inconsistency.
    """
    if h.min(initial=np.inf) <= 0.0:
        return None
    try:
        import qpsolvers
    except ImportError:  # pragma: no cover - a dependency of the package
        return None
    G = np.vstack([c_mat, -c_mat])
    b = np.concatenate([u_vec, -l_vec])
    # daqp's default primal tolerance (1e-6) is far looser than the bounds we promise.
    options: dict[str, dict[str, float]] = {"daqp": {"primal_tol": 1e-11, "dual_tol": 1e-11},
                                            "quadprog": {}}
    for name, opts in options.items():
        if name not in qpsolvers.available_solvers:
            continue
        try:
            y = qpsolvers.solve_qp(np.diag(h), g, G, b, solver=name, **opts)  # type: ignore[arg-type]
        except Exception:  # noqa: BLE001 - a backend failing is what the next one is for
            continue
        if y is not None and np.all(np.isfinite(y)):
            return np.asarray(y, dtype=np.float64)
    return None


def _primal_active_set(h: FloatArray, g: FloatArray, c_mat: FloatArray, l_vec: FloatArray,
                       u_vec: FloatArray, max_iter: int = 500) -> FloatArray | None:
    """``min ½ yᵀdiag(h)y + gᵀy`` s.t. ``l ≤ C y ≤ u`` by a primal active-set method from
    ``y = 0`` (which the caller guarantees feasible), or None if it does not finish.

    Every iterate stays feasible (ratio test), the working set stays linearly independent (a
    row that blocks a step in the null space of the working set cannot depend on it), and
    Bland's rule (lowest index first) on both adding and dropping rows rules out cycling on
    degenerate vertices — where dual methods (daqp, quadprog) and proxsuite give up: a vertex
    with more active rows than free directions, some of them nearly dependent.
    """
    m, r = c_mat.shape
    y = np.zeros(r)
    side = np.zeros(m)  # working set: -1 lower bound, +1 upper bound, 0 not in it
    row_norm = np.linalg.norm(c_mat, axis=1)
    # Rows that vanish in these coordinates (a bound or guard row the higher levels already
    # fix) hold at y = 0 and can never block: letting rounding make them block would put a
    # dependent row in the working set.
    live = row_norm > 1e-12 * max(1.0, float(row_norm.max(initial=0.0)))
    dropped = -1  # the row the last iteration dropped, if it did
    for _ in range(max_iter):
        work = np.flatnonzero(side)
        grad = h * y + g
        if work.size:
            null = np.linalg.svd(c_mat[work], full_matrices=True)[2][work.size:].T
        else:
            null = np.eye(r)
        if null.shape[1]:
            # Newton step on the null space of the working set (reduced Hessian NᵀHN).
            w = np.linalg.solve(null.T @ (h[:, None] * null), -(null.T @ grad))
            p = null @ w
        else:
            p = np.zeros(r)
        if np.abs(p).max(initial=0.0) <= 1e-13 * (1.0 + np.abs(y).max(initial=0.0)):
            if not work.size:
                return y
            mu = np.linalg.lstsq(c_mat[work].T, -grad, rcond=None)[0]  # C_Wᵀ μ = −∇f
            wrong = np.flatnonzero(mu * side[work] < -1e-12 * (1.0 + np.abs(mu).max()))
            if not wrong.size:
                return y
            dropped = int(work[wrong[0]])  # Bland: the lowest-index row with a wrong sign
            side[dropped] = 0.0
            continue
        cp = c_mat @ p
        cy = c_mat @ y
        tol = 1e-13 * row_norm * np.abs(p).max()
        alpha = np.full(m, np.inf)
        free = live & (side == 0.0)
        up = free & (cp > tol) & np.isfinite(u_vec)
        down = free & (cp < -tol) & np.isfinite(l_vec)
        alpha[up] = np.maximum(u_vec[up] - cy[up], 0.0) / cp[up]
        alpha[down] = np.maximum(l_vec[down] - cy[down], 0.0) / cp[down]
        step = float(alpha.min(initial=np.inf))
        if step >= 1.0:
            y = y + p
            continue
        block = int(np.flatnonzero(alpha <= step)[0])  # Bland: lowest index among ties
        if block == dropped and step == 0.0:
            # The row just dropped blocks at once: its multiplier's sign was rounding (rows
            # dependent up to ~1e-8 make it inaccurate), y is a KKT point to that accuracy.
            # Going on would drop and re-add it forever.
            return y
        dropped = -1
        y = y + step * p
        side[block] = 1.0 if up[block] else -1.0
    return None


def _first_bad(mask: np.ndarray) -> tuple[int, ...]:
    """Index (as a tuple) of the first True of ``mask``."""
    return tuple(int(i) for i in np.argwhere(mask)[0])


def _validate_levels(levels: Any) -> _Stack:
    if isinstance(levels, str | bytes) or not isinstance(levels, Sequence) or len(levels) == 0:
        raise EmptyStack(levels)
    a_list: list[FloatArray] = []
    b_list: list[FloatArray] = []
    w_list: list[FloatArray | float] = []
    starts = [0]
    n = -1
    for k, level in enumerate(levels):
        if isinstance(level, LevelRows):
            level = (level.A, level.b, level.w)
        if not isinstance(level, tuple | list) or len(level) not in (2, 3):
            raise InvalidInput(f"levels[{k}]", level, "a tuple (A, b) or (A, b, weights)")
        try:
            a = np.asarray(level[0], dtype=np.float64)
            b = np.asarray(level[1], dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidInput(f"levels[{k}]", level, f"numeric arrays A and b ({exc})") from exc
        if a.ndim != 2:
            raise ShapeMismatch(f"levels[{k}].A", a.shape, "a 2-D array of shape (rows, n)")
        m = a.shape[0]
        if n < 0:
            n = a.shape[1]
        elif a.shape[1] != n:
            raise ShapeMismatch(f"levels[{k}].A", a.shape, f"{n} columns like levels[0].A")
        if b.shape != (m,):
            raise ShapeMismatch(f"levels[{k}].b", b.shape, f"shape ({m},) to match levels[{k}].A")
        w: FloatArray | float = 1.0
        if len(level) == 3 and level[2] is not None:
            w = _sqrt_weights(level[2], k, m)
        a_list.append(a)
        b_list.append(b)
        w_list.append(w)
        starts.append(starts[-1] + m)
    if starts[-1] == 0:
        raise EmptyStack(levels)
    a_all = np.concatenate(a_list, axis=0) if len(a_list) > 1 else a_list[0]
    b_all = np.concatenate(b_list) if len(b_list) > 1 else b_list[0]
    if not np.isfinite(a_all).all():
        _raise_non_finite(a_list, "A")
    if not np.isfinite(b_all).all():
        _raise_non_finite(b_list, "b")
    nonempty = [k for k in range(len(starts) - 1) if starts[k + 1] > starts[k]]
    return _Stack(
        n=n,
        a=a_all,
        b=b_all,
        sqrt_w=w_list,
        starts=starts,
        nonempty=nonempty,
        nonempty_starts=[starts[k] for k in nonempty],
    )


def _sqrt_weights(value: Any, k: int, m: int) -> FloatArray | float:
    """Square roots of the weights of level k (a float for a scalar weight)."""
    if isinstance(value, int | float | np.number) and not isinstance(value, bool):
        w = float(value)
        if not (math.isfinite(w) and w > 0.0):
            raise InvalidInput(f"levels[{k}].weights", value, "a finite number > 0")
        return math.sqrt(w)
    try:
        wa = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"levels[{k}].weights", value, "numbers > 0") from exc
    if wa.ndim == 0:
        return _sqrt_weights(float(wa), k, m)
    if wa.shape != (m,):
        raise ShapeMismatch(f"levels[{k}].weights", wa.shape, f"a scalar or shape ({m},)")
    if not m or (float(wa.min()) > 0.0 and float(wa.max()) < math.inf):  # NaN fails both
        return np.sqrt(wa)
    bad = ~(np.isfinite(wa) & (wa > 0.0))
    if bad.any():
        i = _first_bad(bad)[0]
        raise InvalidInput(f"levels[{k}].weights[{i}]", float(wa[i]), "a finite number > 0")
    return np.sqrt(wa)


def _raise_non_finite(blocks: list[FloatArray], what: str) -> None:
    for k, blk in enumerate(blocks):
        bad = ~np.isfinite(blk)
        if bad.any():
            idx = _first_bad(bad)
            where = ", ".join(map(str, idx))
            raise InvalidInput(f"levels[{k}].{what}[{where}]", float(blk[idx]), "a finite number")


def _validate_bounds(
    lower: Any, upper: Any, n: int
) -> tuple[FloatArray | None, FloatArray | None, FloatArray | None]:
    """Bounds as float arrays of shape (n,) and their widths, or Nones when there is none."""
    if lower is None and upper is None:
        return None, None, None
    lo = _bound_array("lower", lower, n, -np.inf)
    hi = _bound_array("upper", upper, n, np.inf)
    with np.errstate(invalid="ignore"):  # inf - inf: reported below, not warned about
        width = hi - lo
    # One vectorised test catches NaN (comparisons are False), crossed bounds and +-inf on the
    # wrong side (inf - inf is NaN) alike; the slow path only names the culprit.
    if not (width >= 0.0).all():
        for name, arr, forbidden in (("lower", lo, np.inf), ("upper", hi, -np.inf)):
            bad = np.isnan(arr) | (arr == forbidden)
            if bad.any():
                i = _first_bad(bad)[0]
                raise InvalidInput(f"{name}[{i}]", float(arr[i]), f"a number < {forbidden}")
        i = _first_bad(~(lo <= hi))[0]
        raise InvalidInput(f"lower[{i}]", float(lo[i]), f"<= upper[{i}] = {float(hi[i])!r}")
    return lo, hi, width


def _bound_array(name: str, value: Any, n: int, fill: float) -> FloatArray:
    if value is None:
        return np.full(n, fill)
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(name, value, f"a float array of shape ({n},)") from exc
    if arr.shape != (n,):
        raise InvalidInput(name, arr.shape, f"shape ({n},) like the columns of A")
    return arr


def _validate_damping(damping: Any) -> float:
    try:
        lam = float(damping)
    except (TypeError, ValueError) as exc:
        raise InvalidInput("damping", damping, "a finite number >= 0") from exc
    if not (math.isfinite(lam) and lam >= 0.0):
        raise InvalidInput("damping", damping, "a finite number >= 0")
    return lam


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
    """Convenience: uses `solver` if given, else a fresh HierarchySolver (no hidden global cache)
    running ``core`` (``"compiled"`` or ``"python"``, see :mod:`smoothik.core`).

    See :meth:`HierarchySolver.solve` for the parameters and the maths.
    """
    return (solver if solver is not None else HierarchySolver(core=core)).solve(
        levels, lower, upper, damping, inequalities
    )
