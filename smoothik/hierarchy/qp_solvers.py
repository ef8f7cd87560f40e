"""The named solvers of a bounded level QP and the fallback chain they form.

Each solver takes a :class:`~smoothik.hierarchy.level_qp.LevelQP` and returns an
:class:`~smoothik.hierarchy.level_qp.Attempt` (candidate answers, iterations, its status).
:func:`build_chain` orders them: first the solvers of ``qp_solver`` (``"daqp"``,
``"proxsuite"``; their answers make the status ``"solved"``), then, with ``fallback``, the
exact fallbacks (status ``"solved_fallback"``):

1. ``"qpsolvers"``: daqp, then quadprog's Goldfarb–Idnani, through qpsolvers
   (:func:`exact_box_qp`), its answer finished on its active set (:func:`polish`);
2. ``"primal_active_set"``: a primal active-set method from the feasible ``y = 0``
   (:func:`primal_active_set`), which degeneracy cannot fool;
3. ``"daqp_widened"``: daqp on bounds widened by half the fallback tolerance, for the
   degenerate vertices where the exact problem defeats both of the above.

Every answer is checked against the true bounds by
:func:`~smoothik.hierarchy.level_qp.run_chain` (and daqp's and the polish's against the
optimality conditions, :func:`kkt_ok`).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from typing import Any

import daqp
import numpy as np
from numpy.typing import NDArray
from proxsuite import proxqp

from smoothik.hierarchy.level_qp import FALLBACK_TOL, Attempt, LevelQP, NamedSolver, QPSettings

__all__ = ["QP_SOLVERS", "Proxsuite", "build_chain", "daqp_level", "exact_box_qp", "kkt_ok",
           "polish", "primal_active_set"]

FloatArray = NDArray[np.float64]

#: QP solvers a bounded level can be given to (``HierarchySolver(qp_solver=...)``).
QP_SOLVERS = ("daqp", "proxsuite")
# Upper bound on cached proxsuite objects (one per level and shape); oldest dropped first.
MAX_CACHED_QPS = 64
_SOLVED = proxqp.QPSolverOutput.PROXQP_SOLVED
PROXSUITE_MAX_ITER_IN = 50
# proxsuite's tolerance relative to eps_abs: its answer is only the active set's guess, finished
# exactly by the polish (see Proxsuite.solve).
PROXSUITE_EPS_FACTOR = 100.0
# Reused QP objects start from the equality-constrained guess, not from the previous result:
# warm starts from the previous result occasionally crawl for seconds on these problems.
_WARM_START = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
# daqp's default primal tolerance (1e-6) is far looser than the bounds we promise.
DAQP_OPTIONS = {"primal_tol": 1e-11, "dual_tol": 1e-11}
_DAQP_OPTIMAL = 1  # daqp's exit flag for an optimal solution
_DAQP_INFEASIBLE = -1  # daqp's exit flag for a (claimed) infeasible problem
# daqp's proximal regularisation, for the retry after a spurious infeasibility (see daqp_level).
_DAQP_PROX_OPTIONS = {**DAQP_OPTIONS, "eps_prox": 1e-6}
# Optimality check of an exact solver's answer: relative stationarity residual and the slack a
# row with a non-zero multiplier may keep (the bounds are already pulled in by 2 eps_abs).
_KKT_TOL = 1e-9


# ------------------------------------------------------------------ the links of the chain


def _daqp(qp: LevelQP, settings: QPSettings) -> Attempt:
    """daqp called directly (:func:`daqp_level`)."""
    y, n_it, status, res = daqp_level(qp.h_reg, qp.g, qp.rows, qp.lower, qp.upper,
                                      settings.max_iter)
    return Attempt(((y, "in"),) if y is not None else (), n_it, status, res)


def _qpsolvers(qp: LevelQP, settings: QPSettings) -> Attempt:
    """daqp or quadprog through qpsolvers (:func:`exact_box_qp`); exact up to rounding (≈1e-9
    on rows at a bound), so its answer is first finished on its active set, as proxsuite's."""
    y_fb = exact_box_qp(qp.h_reg, qp.g, qp.rows, qp.lower, qp.upper)
    if y_fb is None:
        return Attempt()
    y_pol = polish(y_fb, np.zeros(len(qp.lower)), qp.h_reg, qp.g, qp.rows, qp.lower, qp.upper)
    pairs = ((y_pol, "in"), (y_fb, "fallback"))
    return Attempt(tuple((y, tol) for y, tol in pairs if y is not None))


def _primal_active_set(qp: LevelQP, settings: QPSettings) -> Attempt:
    """The primal active-set method from ``y = 0`` (:func:`primal_active_set`)."""
    y = primal_active_set(qp.h_reg, qp.g, qp.rows, qp.lower, qp.upper)
    return Attempt(((y, "fallback"),) if y is not None else ())


def _daqp_widened(qp: LevelQP, settings: QPSettings) -> Attempt:
    """daqp on bounds widened by half the fallback tolerance.

    At degenerate vertices (many rows active at y = 0, some nearly dependent) the exact
    problem made daqp report infeasibility and the primal active set cycle, where the widened
    one solves: 7 levels in the 10 000-scene sweep, which raised before.
    """
    widen = 0.5 * FALLBACK_TOL
    y, n_it, _, _ = daqp_level(qp.h_reg, qp.g, qp.rows, qp.lower - widen, qp.upper + widen,
                               settings.max_iter)
    return Attempt(((y, "fallback"),) if y is not None else (), n_it)


def build_chain(qp_solver: tuple[str, ...], fallback: bool,
                proxsuite: Proxsuite) -> tuple[NamedSolver, ...]:
    """The solvers a bounded level goes to, in order.

    Args:
        qp_solver: names among :data:`QP_SOLVERS`, in the order they are tried (status
            ``"solved"``).
        fallback: append the exact fallbacks (status ``"solved_fallback"``).
        proxsuite: the proxsuite link, which keeps its QP objects between solves.

    Returns:
        The chain, for :func:`~smoothik.hierarchy.level_qp.run_chain`.
    """
    first = {"daqp": _daqp, "proxsuite": proxsuite.solve}
    chain = [NamedSolver(name, first[name], "solved") for name in qp_solver]
    if fallback:
        chain += [NamedSolver("qpsolvers", _qpsolvers, "solved_fallback"),
                  NamedSolver("primal_active_set", _primal_active_set, "solved_fallback"),
                  NamedSolver("daqp_widened", _daqp_widened, "solved_fallback")]
    return tuple(chain)


class Proxsuite:
    """proxsuite on level QPs, keeping one QP object per ``(level, r, n_in)`` between solves.

    The objects are re-initialised in place over successive solves (successive IK updates),
    so none is allocated once the shapes repeat; an answer does not depend on that reuse (it
    is finished exactly, see :func:`polish`).
    """

    def __init__(self) -> None:
        self.qps: OrderedDict[tuple[int, int, int], Any] = OrderedDict()
        self.n_built = 0  # QP objects constructed so far

    def _new_qp(self, r: int, n_in: int, settings: QPSettings) -> Any:
        qp = proxqp.dense.QP(r, 0, n_in)
        opts = qp.settings
        opts.eps_abs = PROXSUITE_EPS_FACTOR * settings.eps_abs
        opts.eps_rel = 0.0
        opts.max_iter = settings.max_iter
        # proxsuite's inner loop (default cap 1500 per outer iteration) was measured to crawl
        # through 267 588 inner iterations (4.4 s) on one degenerate level QP of a random chain
        # scene; capped at 50 the same QP solves in 4 106 (0.09 s).
        opts.max_iter_in = PROXSUITE_MAX_ITER_IN
        # Every level QP is feasible (y = 0) and strictly convex by construction: infeasibility
        # certificates can only be spurious, and proxsuite does issue them on degenerate
        # problems (bounds active at x_prev, dependent bound rows). Keep the test, make it strict.
        opts.eps_primal_inf = 1e-14
        opts.eps_dual_inf = 1e-14
        opts.verbose = False
        self.n_built += 1
        return qp

    def solve(self, qp: LevelQP, settings: QPSettings) -> Attempt:
        """proxsuite on ``qp``: warm on the level's cached object, then cold.

        proxsuite only has to name the active set: its answer is finished exactly on it by
        :func:`polish`, which checks the optimality conditions (bounds, multiplier signs).  So
        it runs at the looser ``PROXSUITE_EPS_FACTOR × eps_abs``: at eps_abs itself it stalled
        on degenerate vertices (damping-only curvature 1e-6, dependent bound rows) for
        max_iter × max_iter_in inner iterations, about 150 ms per attempt, where the looser
        solve takes tens of iterations; those stalls were 85 % of `smoothik check`'s time.

        Args:
            qp: the level QP.
            settings: eps_abs and the iteration limit.

        Returns:
            The polished answer as the candidate (none when proxsuite did not solve or its
            answer could not be polished) and proxsuite's raw answer as the spare.
        """
        r, n_in = qp.rows.shape[1], qp.rows.shape[0]
        h_mat = np.diag(qp.h)
        key = (qp.level, r, n_in)
        total_it = 0
        prox: Any = self.qps.get(key)
        attempts = ("warm", "cold") if prox is not None else ("cold",)
        last_status, last_res = "PROXQP_NOT_RUN", math.inf
        for attempt in attempts:
            if attempt == "cold":
                prox = self._new_qp(r, n_in, settings)
                prox.init(h_mat, qp.g, None, None, qp.rows, qp.lower, qp.upper)
                self.qps[key] = prox
                self.qps.move_to_end(key)
                if len(self.qps) > MAX_CACHED_QPS:
                    self.qps.popitem(last=False)
            else:
                # Re-initialise the cached object (no new allocation): proxsuite's ``update``
                # path was measured to stall for seconds on some of these degenerate problems.
                prox.settings.initial_guess = _WARM_START
                prox.init(h_mat, qp.g, None, None, qp.rows, qp.lower, qp.upper)
            prox.solve()
            info = prox.results.info
            total_it += int(info.iter)
            last_status, last_res = info.status.name, float(info.pri_res)
            if info.status == _SOLVED:
                y_qp = np.array(prox.results.x)
                y = polish(y_qp, np.array(prox.results.z), qp.h_reg, qp.g, qp.rows, qp.lower,
                           qp.upper)
                # Solved but not polishable: the exact methods decide, the raw answer is kept.
                return Attempt(((y, "in"),) if y is not None else (), total_it, last_status,
                               last_res, spare=y_qp)
            self.qps.pop(key, None)  # never warm start from a failed run
        return Attempt((), total_it, last_status, last_res)


# ------------------------------------------------------------------ the methods


def daqp_level(h: FloatArray, g: FloatArray, c_mat: FloatArray, l_vec: FloatArray,
                u_vec: FloatArray, max_iter: int,
                ) -> tuple[FloatArray | None, int, str, float]:
    """``min ½ yᵀdiag(h)y + gᵀy`` s.t. ``l ≤ C y ≤ u`` by daqp, called directly.

    daqp is exact: its answer solves the KKT system of its final active set (no polish
    needed).  A spurious "infeasible" is retried once with daqp's proximal regularisation.

    Args:
        h: (r,) Hessian diagonal, > 0 (the caller's).
        g: (r,) linear term.
        c_mat: (p, r) rows ``C``.
        l_vec: (p,) lower bounds (``-inf`` allowed).
        u_vec: (p,) upper bounds (``+inf`` allowed).
        max_iter: daqp's iteration limit (active-set changes) per call.

    Returns:
        ``(y, iterations, status, residual)``; ``y`` is None unless daqp reports an optimum
        that passes :func:`kkt_ok`.
    """
    try:
        # Infinite bounds pass as they are: daqp reads anything beyond ±1e30 as absent.
        y, _, flag, info = daqp.solve(np.diag(h), g, c_mat, u_vec, l_vec,
                                      np.zeros(c_mat.shape[0], dtype=np.intc),
                                      iter_limit=max_iter, **DAQP_OPTIONS)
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
    if not kkt_ok(y, lam, h, g, c_mat, l_vec, u_vec):
        return None, n_it, "DAQP_KKT_FAILED", math.inf
    return y, n_it, "DAQP_SOLVED", 0.0


def kkt_ok(y: FloatArray, lam: FloatArray, h: FloatArray, g: FloatArray, c_mat: FloatArray,
            l_vec: FloatArray, u_vec: FloatArray) -> bool:
    """The optimality conditions of ``min ½ yᵀdiag(h)y + gᵀy, l ≤ C y ≤ u`` at ``(y, λ)``.

    Stationarity ``h y + g + Cᵀ λ = 0`` (relative to the gradients' size), and a non-zero
    multiplier only on a row at the bound its sign names (``λ > 0``: upper, ``λ < 0``: lower);
    feasibility is the caller's (on the true bounds).

    Args:
        y: (r,) the answer.
        lam: (p,) its multipliers, exactly 0 off the active rows (as daqp gives them).
        h, g, c_mat, l_vec, u_vec: the QP, as for :func:`daqp_level`.

    Returns:
        Whether both conditions hold (False on NaN or inf anywhere).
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



def polish(y_qp: FloatArray, mult: FloatArray, h: FloatArray, g: FloatArray,
            c_mat: FloatArray, l_vec: FloatArray, u_vec: FloatArray) -> FloatArray | None:
    """Exact minimiser on the active set an approximate answer names.

    Starts from the rows ``y_qp`` leaves active (slack below 1e-7 and below their multiplier),
    solves ``min ½yᵀdiag(h)y + gᵀy, C_A y = t_A`` in closed form, and corrects the set a few
    times like an active-set method: rows the step violates join, rows whose multiplier has the
    wrong sign (``> 0`` on a lower bound, ``< 0`` on an upper one) leave.

    Args:
        y_qp: (r,) the approximate answer (proxsuite's, or a fallback's).
        mult: (p,) its multipliers (zeros when the solver gives none).
        h, g, c_mat, l_vec, u_vec: the QP, as for :func:`daqp_level`.

    Returns:
        The exact minimiser, or None when the KKT conditions fail within 8 corrections.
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


def exact_box_qp(h: FloatArray, g: FloatArray, c_mat: FloatArray, l_vec: FloatArray,
                  u_vec: FloatArray) -> FloatArray | None:
    """``min ½ yᵀdiag(h)y + gᵀy`` s.t. ``l ≤ C y ≤ u`` by an exact dual active-set method.

    daqp, then quadprog's Goldfarb–Idnani, through qpsolvers.  Both are exact for strictly
    convex problems; daqp copes with the degenerate vertices (many bounds active at y = 0,
    dependent rows) on which quadprog reports inconsistency.

    Args:
        h, g, c_mat, l_vec, u_vec: the QP, as for :func:`daqp_level`.

    Returns:
        The first finite answer, or None when both fail (or ``h`` is not positive).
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


def primal_active_set(h: FloatArray, g: FloatArray, c_mat: FloatArray, l_vec: FloatArray,
                       u_vec: FloatArray, max_iter: int = 500) -> FloatArray | None:
    """``min ½ yᵀdiag(h)y + gᵀy`` s.t. ``l ≤ C y ≤ u`` by a primal active-set method.

    It starts from ``y = 0``, which the caller guarantees feasible.  Every iterate stays
    feasible (ratio test), the working set stays linearly independent (a row that blocks a
    step in the null space of the working set cannot depend on it), and
    Bland's rule (lowest index first) on both adding and dropping rows rules out cycling on
    degenerate vertices — where dual methods (daqp, quadprog) and proxsuite give up: a vertex
    with more active rows than free directions, some of them nearly dependent.

    Args:
        h, g, c_mat, l_vec, u_vec: the QP, as for :func:`daqp_level`.
        max_iter: iteration limit.

    Returns:
        The minimiser, or None if the method does not finish within ``max_iter``.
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
        # Distances to the bounds clamped at 0 on the feasible side (a row a rounding error
        # outside blocks at once); both ratios are then >= 0.
        alpha[up] = np.maximum(u_vec[up] - cy[up], 0.0) / cp[up]
        alpha[down] = np.minimum(l_vec[down] - cy[down], 0.0) / cp[down]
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

