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
Z^T x_{prev}`) after an orthogonal change of variables.  Without an active bound the solution is
:math:`y = -g / h` (closed form, no QP).  Otherwise the QP is solved by proxsuite and then
*polished*: the active set read from proxsuite's multipliers is solved exactly as an
equality-constrained least-squares problem, so bounds hold to rounding and the result does not
depend on the warm start.  If polishing cannot be verified (degenerate active set) proxsuite's
point is kept, shortened towards the feasible :math:`x_{prev}` if needed to respect the bounds.
Finally :math:`Z \\leftarrow Z V_{:, \\rho:}`; once :math:`r = 0` the remaining levels cannot move
:math:`x`.

All quantities are in "whatever :math:`x` is" units.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray
from proxsuite import proxqp

from smoothik.errors import EmptyStack, InvalidInput, ShapeMismatch, SolverError

__all__ = ["HierarchySolution", "HierarchySolver", "LevelBlocks", "solve_hierarchy"]

FloatArray = NDArray[np.float64]
LevelBlocks = tuple[np.ndarray, np.ndarray] | tuple[np.ndarray, np.ndarray, float | np.ndarray]

# Every intermediate x stays within [lower - _BOUND_TOL, upper + _BOUND_TOL]; well inside the
# 1e-9 promised to callers, so tolerances cannot accumulate over levels.
_BOUND_TOL = 1e-10
# Relative tolerances of the polishing step (rank of the active rows, consistency, dual sign).
_POLISH_RANK_TOL = 1e-10
_POLISH_TOL = 1e-9
_POLISH_MIN_CURV = 1e-12
# Upper bound on cached proxsuite objects (one per level and shape); oldest dropped first.
_MAX_CACHED_QPS = 64
# Gram-matrix shortcut for tall levels only when sigma_min^2 >= this * sigma_max^2.
_EIG_MIN_RATIO = 1e-6
# proxsuite's infeasibility-detection thresholds (see HierarchySolver._qp).
_INFEASIBILITY_EPS = 1e-14
_SOLVED = proxqp.QPSolverOutput.PROXQP_SOLVED
_WARM_START = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT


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
        Per level: ``"closed_form"`` (no bound active, no QP), ``"solved"`` (QP solved),
        ``"no_freedom"`` (higher levels fixed x entirely) or ``"empty"`` (level without rows).
    iterations : tuple of int
        proxsuite iterations per level (0 when no QP was solved).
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
    aw: FloatArray  # sqrt(W) A, sqrt(W) b: what the levels actually minimise
    bw: FloatArray
    starts: list[int]  # level k owns rows starts[k]:starts[k + 1]
    nonempty: list[int]  # indices of the levels with rows
    nonempty_starts: list[int]


class HierarchySolver:
    """Reusable solver: keeps one proxsuite QP per problem shape across calls (warm start).

    Parameters
    ----------
    eps_abs : float
        Absolute tolerance given to proxsuite (``eps_rel`` is 0).
    max_iter : int
        proxsuite iteration limit per QP.
    rank_tol : float
        A singular value :math:`\\sigma` of :math:`\\sqrt{W_k} A_k Z` counts towards the rank of
        level :math:`k` when :math:`\\sigma > \\text{rank\\_tol} \\cdot \\max(1, \\sigma_{max})`.

    Notes
    -----
    QP objects are keyed by ``(level, r, n_in)`` so that, over successive calls (successive IK
    updates), each level warm-starts from its own previous result.
    """

    def __init__(
        self, *, eps_abs: float = 1e-9, max_iter: int = 10_000, rank_tol: float = 1e-9
    ) -> None:
        for name, value in (("eps_abs", eps_abs), ("rank_tol", rank_tol)):
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                raise InvalidInput(name, value, "a finite number > 0")
        if isinstance(max_iter, bool) or not isinstance(max_iter, int | np.integer) or max_iter < 1:
            raise InvalidInput("max_iter", max_iter, "an integer >= 1")
        self.eps_abs = float(eps_abs)
        self.max_iter = int(max_iter)
        self.rank_tol = float(rank_tol)
        self._qps: OrderedDict[tuple[int, int, int], Any] = OrderedDict()
        self._n_qp_built = 0
        self._eye: dict[int, FloatArray] = {}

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
            proxsuite did not reach ``PROXQP_SOLVED`` on some level.
        """
        stack = _validate_levels(levels)
        lo, hi = _validate_bounds(lower, upper, stack.n)
        lam = _validate_damping(damping)
        return self._solve(stack, lo, hi, lam)

    # ------------------------------------------------------------------ internals

    def _solve(
        self, st: _Stack, lo: FloatArray | None, hi: FloatArray | None, lam: float
    ) -> HierarchySolution:
        n = st.n
        n_levels = len(st.starts) - 1
        bounded = lo is not None and hi is not None
        if lo is not None and hi is not None:
            x = np.minimum(np.maximum(lo, 0.0), hi)
            x_zero = not x.any()
            lo_tol = lo - _BOUND_TOL
            hi_tol = hi + _BOUND_TOL
        else:
            x = np.zeros(n)
            x_zero = True
            lo_tol = hi_tol = x  # unused
        # "clean": x has no component in span(Z).  Then the damping term needs no projection of
        # x (it stays clean after every closed-form level when lam > 0, and lam = 0 never needs it).
        clean = x_zero
        z_basis: FloatArray | None = None  # None stands for the identity (nothing solved yet)
        r = n
        status: list[str] = []
        iters: list[int] = []
        times: list[float] = []
        ranks: list[int] = []
        last = st.nonempty[-1]
        rank_tol = self.rank_tol
        perf = time.perf_counter

        for k in range(n_levels):
            t0 = perf()
            i0, i1 = st.starts[k], st.starts[k + 1]
            if i1 == i0 or r == 0:
                status.append("empty" if i1 == i0 else "no_freedom")
                iters.append(0)
                ranks.append(0)
                times.append(perf() - t0)
                continue
            aw = st.aw[i0:i1]
            m_mat = aw if z_basis is None else aw @ z_basis
            c = st.bw[i0:i1] if x_zero else st.bw[i0:i1] - aw @ x
            fact = _eig_tall(m_mat, c, rank_tol) if i1 - i0 >= r else None
            if fact is None:
                # Vt must be r x r to span the null space; U is only needed up to the rank.
                u_mat, s, vt = np.linalg.svd(m_mat, full_matrices=i1 - i0 < r)
                thr = rank_tol * max(1.0, float(s[0]))
                rank = s.size if s[-1] > thr else int(np.count_nonzero(s > thr))
                sr = s[:rank]
                p_r = sr * (u_mat[:, :rank].T @ c)  # = V_r' M' c, truncated at the rank
                h_r = sr * sr + lam
            else:
                vt, p_r, h_r = fact
                h_r += lam
                rank = r
            zv = vt.T if z_basis is None else z_basis @ vt.T
            # Rotated problem (module docstring): h = s^2 + lam, g = -[p_r, 0] + lam (ZV)' x.
            if clean or lam == 0.0:
                q = None
                x_new = x + zv[:, :rank] @ (p_r / h_r)
            else:
                q = zv.T @ x
                x_new = x + zv[:, :rank] @ ((p_r - lam * q[:rank]) / h_r)
                if rank < r:
                    x_new -= zv[:, rank:] @ q[rank:]
            n_it = 0
            if bounded and ((x_new < lo_tol).any() or (x_new > hi_tol).any()):
                assert lo is not None and hi is not None
                if q is None:
                    q = np.zeros(r)  # clean (Z'x = 0) or lam = 0: the term vanishes
                g = lam * q
                g[:rank] -= p_r
                h = np.full(r, lam)
                h[:rank] = h_r
                y, n_it = self._solve_qp(k, x, zv, h, g, lo, hi, lo_tol, hi_tol)
                x_new = x + zv @ y
                status.append("solved")
                clean = False
            else:
                status.append("closed_form")
                clean = clean or lam > 0.0
            x = x_new
            x_zero = False
            if k != last:
                z_basis = zv[:, rank:]
            r -= rank
            iters.append(n_it)
            ranks.append(rank)
            times.append(perf() - t0)

        res = st.a @ x - st.b
        residuals = np.zeros(n_levels)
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

    def _qp(self, key: tuple[int, int, int]) -> tuple[Any, bool]:
        """The cached proxsuite QP for ``key = (level, r, n_in)``; True when freshly built."""
        qp = self._qps.get(key)
        if qp is not None:
            self._qps.move_to_end(key)
            return qp, False
        _, r, n_in = key
        qp = proxqp.dense.QP(r, 0, n_in)
        settings = qp.settings
        settings.eps_abs = self.eps_abs
        settings.eps_rel = 0.0
        settings.max_iter = self.max_iter
        settings.initial_guess = _WARM_START
        settings.verbose = False
        # x = x_prev (z = 0) is feasible by construction and the objective is bounded below, so
        # an infeasibility "certificate" can only be spurious; proxsuite's default 1e-4 test
        # fires on degenerate cones (several bounds active at x_prev with few free directions).
        settings.eps_primal_inf = _INFEASIBILITY_EPS
        settings.eps_dual_inf = _INFEASIBILITY_EPS
        self._qps[key] = qp
        self._n_qp_built += 1
        if len(self._qps) > _MAX_CACHED_QPS:
            self._qps.popitem(last=False)
        return qp, True

    def _solve_qp(
        self,
        k: int,
        x: FloatArray,
        zv: FloatArray,
        h: FloatArray,
        g: FloatArray,
        lo: FloatArray,
        hi: FloatArray,
        lo_tol: FloatArray,
        hi_tol: FloatArray,
    ) -> tuple[FloatArray, int]:
        """Bounded level in y: proxsuite, then exact polishing of its active set."""
        r = zv.shape[1]
        rows_in = np.flatnonzero(np.isfinite(lo) | np.isfinite(hi))  # infinite rows never bind
        c_mat = np.ascontiguousarray(zv[rows_in])
        x_in = x[rows_in]
        # z = 0 (x = x_prev) is kept feasible even when x_prev sits a rounding error outside a
        # bound, so the QP is always feasible.
        l_vec = np.minimum(lo[rows_in] - x_in, 0.0)
        u_vec = np.maximum(hi[rows_in] - x_in, 0.0)
        h_mat = np.diag(h)
        key = (k, r, c_mat.shape[0])
        qp, fresh = self._qp(key)
        if fresh:
            qp.init(h_mat, g, None, None, c_mat, l_vec, u_vec)
        else:
            # The equilibration of the first init is kept (recomputing it costs ~3x the update).
            qp.update(H=h_mat, g=g, C=c_mat, l=l_vec, u=u_vec, update_preconditioner=False)
        qp.solve()
        info = qp.results.info
        if info.status != _SOLVED:
            del self._qps[key]  # do not warm start from a failed run
            raise SolverError(
                k,
                info.status.name,
                float(info.pri_res),
                f"r={r}, n_in={c_mat.shape[0]}, iterations={info.iter}, "
                f"max_iter={self.max_iter}, eps_abs={self.eps_abs:g}",
            )
        y_qp = np.array(qp.results.x)
        mult = np.array(qp.results.z)
        y = _polish(y_qp, mult, h, g, c_mat, l_vec, u_vec)
        if y is not None:
            dx = zv @ y
            if not ((x + dx < lo_tol).any() or (x + dx > hi_tol).any()):
                return y, int(info.iter)
        return _shorten(y_qp, x, zv, lo_tol, hi_tol), int(info.iter)


def _eig_tall(
    m_mat: FloatArray, c: FloatArray, rank_tol: float
) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """Factor a tall, well-conditioned M through its Gram matrix: (V', V'M'c, s^2) or None.

    For m >= r this is about twice as fast as the SVD with LAPACK's small-matrix overheads.  It is
    only accepted when sigma_min >= 1e-3 sigma_max (and far above the rank threshold): then the
    rank is certainly r, the null space is empty, and squaring the condition number costs at most
    ~1e6 * eps in the solution.  Otherwise the caller falls back to the SVD.
    """
    w, v = np.linalg.eigh(m_mat.T @ m_mat)  # ascending
    w_max = float(w[-1])
    thr = rank_tol * max(1.0, np.sqrt(w_max))
    if not (w[0] > _EIG_MIN_RATIO * w_max and w[0] > 4.0 * thr * thr):
        return None
    vt = v.T
    return vt, vt @ (m_mat.T @ c), w


def _polish(
    y_qp: FloatArray,
    mult: FloatArray,
    h: FloatArray,
    g: FloatArray,
    c_mat: FloatArray,
    l_vec: FloatArray,
    u_vec: FloatArray,
) -> FloatArray | None:
    """Exact minimiser of 1/2 y'diag(h)y + g'y on proxsuite's active set, or None if unverified.

    A row is taken as active when its slack is smaller than its multiplier (as OSQP does): this
    keeps the strongly active rows and drops the clearly inactive ones.  With the active rows
    C_a y = t_a and the scaling y^ = sqrt(h) y, g^ = g / sqrt(h), B = C_a / sqrt(h), the problem is
    min 1/2 |y^|^2 + g^'y^ s.t. B y^ = t_a, i.e. y^ = -g^ + pinv(B) (t_a + B g^): one SVD of the
    small (active rows x r) matrix B, and no squared condition number.  The result is returned
    only if the active rows are consistent and their multipliers have the right sign (KKT).
    """
    cy = c_mat @ y_qp
    act_lo = (cy - l_vec) < -mult
    act_hi = (u_vec - cy) < mult
    active = act_lo | act_hi
    if not active.any():
        return None  # the unconstrained optimum was infeasible: some row must be active
    # Zero curvature (damping 0) gets a tiny one: among equally good points, the closest to y = 0.
    h_max = float(h.max())
    sqh = np.sqrt(np.maximum(h, _POLISH_MIN_CURV * max(1.0, h_max)) if h.min() <= 0.0 else h)
    g_s = g / sqh
    b_mat = c_mat[active] / sqh
    t_a = np.where(act_hi, u_vec, l_vec)[active]
    ub, sb, vtb = np.linalg.svd(b_mat, full_matrices=False)
    q = int(np.count_nonzero(sb > _POLISH_RANK_TOL * float(sb[0]))) if sb[0] > 0.0 else 0
    if q == 0:
        return None
    ub, sb, vtb = ub[:, :q], sb[:q], vtb[:q]
    nu = ub @ ((ub.T @ (t_a + b_mat @ g_s)) / (sb * sb))  # B B' nu = t_a + B g^ (min-norm)
    y_s = vtb.T @ (sb * (ub.T @ nu)) - g_s  # -g^ + B' nu
    if np.abs(b_mat @ y_s - t_a).max() > _POLISH_TOL * (1.0 + np.abs(t_a).max()):
        return None  # dependent active rows with inconsistent targets
    mu = -nu  # H y + g + C_a' mu = 0, proxsuite's sign convention (> 0 on upper bounds)
    tol = _POLISH_TOL * (1.0 + np.abs(mu).max())
    a_lo, a_hi = act_lo[active], act_hi[active]
    if (mu[a_lo & ~a_hi] > tol).any() or (mu[a_hi & ~a_lo] < -tol).any():
        return None
    return cast(FloatArray, y_s / sqh)


def _shorten(
    y: FloatArray, x: FloatArray, zv: FloatArray, lo_tol: FloatArray, hi_tol: FloatArray
) -> FloatArray:
    """Scale ``y`` by the largest t in [0, 1] keeping x + t Z V y within the bounds.

    x itself is within the (tolerance-widened) bounds, so t = 0 always qualifies; shortening
    along Z V keeps every higher level's A_j x unchanged.
    """
    dx = zv @ y
    x_new = x + dx
    over = x_new > hi_tol
    under = x_new < lo_tol
    if not (over.any() or under.any()):
        return y
    t = 1.0
    if over.any():
        t = min(t, float(((hi_tol[over] - x[over]) / dx[over]).min()))
    if under.any():
        t = min(t, float(((lo_tol[under] - x[under]) / dx[under]).min()))
    return cast(FloatArray, max(t, 0.0) * y)


# ---------------------------------------------------------------------- validation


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
            try:
                wa = np.asarray(level[2], dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise InvalidInput(f"levels[{k}].weights", level[2], "numbers > 0") from exc
            if wa.ndim == 0:
                if not (np.isfinite(wa) and wa > 0.0):
                    raise InvalidInput(f"levels[{k}].weights", float(wa), "a finite number > 0")
                w = float(np.sqrt(wa))
            else:
                if wa.shape != (m,):
                    raise ShapeMismatch(
                        f"levels[{k}].weights", wa.shape, f"a scalar or shape ({m},)"
                    )
                bad = ~(np.isfinite(wa) & (wa > 0.0))
                if bad.any():
                    i = _first_bad(bad)[0]
                    raise InvalidInput(f"levels[{k}].weights[{i}]", wa[i], "a finite number > 0")
                w = np.sqrt(wa)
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
    if any(not isinstance(w, float) or w != 1.0 for w in w_list):
        counts = np.diff(starts)
        if all(isinstance(w, float) for w in w_list):
            sw = np.repeat(np.array(w_list), counts)
        else:
            sw = np.concatenate(
                [
                    np.full(m, w) if isinstance(w, float) else w
                    for w, m in zip(w_list, counts, strict=True)
                ]
            )
        aw = a_all * sw[:, None]
        bw = b_all * sw
    else:
        aw, bw = a_all, b_all
    nonempty = [k for k in range(len(starts) - 1) if starts[k + 1] > starts[k]]
    return _Stack(
        n=n,
        a=a_all,
        b=b_all,
        aw=aw,
        bw=bw,
        starts=starts,
        nonempty=nonempty,
        nonempty_starts=[starts[k] for k in nonempty],
    )


def _raise_non_finite(blocks: list[FloatArray], what: str) -> None:
    for k, blk in enumerate(blocks):
        bad = ~np.isfinite(blk)
        if bad.any():
            idx = _first_bad(bad)
            where = ", ".join(map(str, idx))
            raise InvalidInput(f"levels[{k}].{what}[{where}]", float(blk[idx]), "a finite number")


def _validate_bounds(lower: Any, upper: Any, n: int) -> tuple[FloatArray | None, FloatArray | None]:
    """Bounds as float arrays of shape (n,), or (None, None) when there is none."""
    if lower is None and upper is None:
        return None, None
    lo = _bound_array("lower", lower, n, -np.inf)
    hi = _bound_array("upper", upper, n, np.inf)
    # One vectorised test catches NaN (comparisons are False) and crossed bounds alike.
    if not (lo <= hi).all() or lo.max() == np.inf or hi.min() == -np.inf:
        for name, arr, forbidden in (("lower", lo, np.inf), ("upper", hi, -np.inf)):
            bad = np.isnan(arr) | (arr == forbidden)
            if bad.any():
                i = _first_bad(bad)[0]
                raise InvalidInput(f"{name}[{i}]", float(arr[i]), f"a number < {forbidden}")
        i = _first_bad(~(lo <= hi))[0]
        raise InvalidInput(f"lower[{i}]", float(lo[i]), f"<= upper[{i}] = {hi[i]!r}")
    return lo, hi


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
    if not (np.isfinite(lam) and lam >= 0.0):
        raise InvalidInput("damping", damping, "a finite number >= 0")
    return lam


def solve_hierarchy(
    levels: Sequence[LevelBlocks],
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
    damping: float = 1e-8,
    *,
    solver: HierarchySolver | None = None,
) -> HierarchySolution:
    """Convenience: uses `solver` if given, else a fresh HierarchySolver (no hidden global cache).

    See :meth:`HierarchySolver.solve` for the parameters and the maths.
    """
    return (solver if solver is not None else HierarchySolver()).solve(
        levels, lower, upper, damping
    )
