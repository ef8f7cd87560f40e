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
and quadprog through qpsolvers, then a primal active-set method from the feasible :math:`y = 0`,
then daqp on bounds widened by 2.5e-9 (in that order: :func:`.qp_solvers.build_chain`);
the level's status says which one did (``"solved"`` or ``"solved_fallback"``; see
:data:`LEVEL_STATUSES`), and a :class:`~smoothik.errors.SolverError` is raised when none
reaches a point within the bounds.  Finally :math:`Z \\leftarrow Z V_{:, \\rho:}`; once
:math:`r = 0` the remaining levels cannot move :math:`x`.

All quantities are in "whatever :math:`x` is" units.

Where the pieces live:

* :mod:`~smoothik.hierarchy.solver`: the public entry points, :class:`HierarchySolver` and
  :func:`solve_hierarchy`, which validate their arguments once
  (:mod:`~smoothik.hierarchy.validate`); ``solve_problem(problem, trusted=True)`` does not;
* :mod:`~smoothik.hierarchy.nullspace`: the loop over the levels (SVD, closed form, null space);
* :mod:`~smoothik.hierarchy.level_qp`: one bounded level's QP in ``y`` and the chain runner;
* :mod:`~smoothik.hierarchy.qp_solvers`: the named solvers of that chain, in order.
"""

from __future__ import annotations

from smoothik.hierarchy.nullspace import LEVEL_STATUSES, HierarchySolution
from smoothik.hierarchy.qp_solvers import QP_SOLVERS
from smoothik.hierarchy.solver import HierarchySolver, LevelBlocks, solve_hierarchy
from smoothik.problem import HierarchyProblem, LevelRows, LinearInequalities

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
