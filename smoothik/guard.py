"""The guard: what keeps an update out of the obstacles beyond the paper (docs/design.md §9).

The paper's promoted equality rows can conflict with the joint step bounds; the least-squares
trade-off then gives up part of the normal correction (measured: about 40 % of random chain
runs went more than 1 mm into an obstacle, worst 10 cm). Two safeguards, on by default
(:class:`~smoothik.Safeguards`):

* :func:`guard_rows`: both passes keep the linearised non-penetration rows
  ``nᵀ J Δq ≥ −max(d, 0)`` of the close observer–obstacle (and self-collision) pairs as
  constraints, never traded off;
* :func:`land`: after integrating, the real clearances are measured; if the step's
  second-order motion would still take an observer deeper than allowed, the last pass is
  solved once more with those rows tightened by their measured second-order loss, and failing
  that the step is halved until it does not.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from smoothik import core as _core_switch
from smoothik.context import UpdateContext
from smoothik.errors import SolverError
from smoothik.geometry import ObstacleBatch
from smoothik.hierarchy import HierarchySolution
from smoothik.observers import ObserverSet, ObserverState, cross, observe_at
from smoothik.problem import HierarchyProblem, LinearInequalities
from smoothik.records import frozen_record
from smoothik.robot import Kinematics

__all__ = [
    "MAX_STEP_HALVINGS",
    "PENETRATION_TOL_M",
    "ApproachRows",
    "GuardRows",
    "Landing",
    "approach_limits",
    "approach_rows",
    "close_pairs",
    "guard_kernel",
    "guard_rows",
    "land",
]

#: Depth below an obstacle's surface an update may take an observer to before the step is
#: shortened [m] (an observer already deeper, e.g. pushed by a moving obstacle, may not go
#: deeper still).
PENETRATION_TOL_M = 1e-4
# Rounding of a distance through a step that leaves it unchanged at first order [m]; no more:
# a larger allowance (1e-8) let a pair held at the tolerance creep deeper by its second-order
# motion, update after update, each within the allowance (docs/design.md §8).
_ROUNDING_M = 1e-12
#: Halvings of a step tried before giving it up (the configuration is then kept).
MAX_STEP_HALVINGS = 10
#: Pairs closer than this many zone thicknesses get a guard row (farther ones cannot be
#: reached in one update).
REACH = 2.0


def close_pairs(state: ObserverState, obstacles: ObstacleBatch,
                reach: float = REACH) -> tuple[np.ndarray, np.ndarray]:
    """Indices ``(observer, obstacle)`` of the pairs closer than ``reach`` times the obstacle's
    zone: the pairs :func:`approach_rows` gives a row, in its order."""
    i_obs, k_obs = np.nonzero(state.distances < reach * obstacles.zones[None, :])
    return i_obs, k_obs


@dataclass(frozen=True)
class ApproachRows:
    """The guard's linearised non-penetration rows and the pair each row belongs to.

    Attributes:
        limits: the rows ``nᵀ J Δq ≥ −max(d, 0)`` (one per close pair).
        observer_index: (R,) observer of each row.
        obstacle_index: (R,) obstacle of each row.
    """

    limits: LinearInequalities
    observer_index: np.ndarray
    obstacle_index: np.ndarray


def approach_rows(oset: ObserverSet, kin: Kinematics, state: ObserverState,
                  obstacles: ObstacleBatch, reach: float = REACH) -> ApproachRows | None:
    """Linearised non-penetration rows ``nᵀ J Δq ≥ −max(d, 0)`` for every close pair.

    ``n`` is the pair's unit normal (obstacle → observer), ``J`` its anchor's Jacobian and ``d``
    its signed distance [m]: at first order the anchor may come up to the surface but not cross
    it, and an observer already inside may not go deeper. ``Δq = 0`` always satisfies them.
    Pairs farther than ``reach`` times the obstacle's zone get no row. None when no pair is
    close.
    """
    if not len(oset) or not len(obstacles):
        return None
    if kin.core == "compiled":  # the same rows in one call (to rounding: BLAS sums them here)
        found = _core_switch.extension().approach_rows(
            kin.data.J, oset.support, state.distances, state.normals, state.anchors,
            obstacles.zones, reach)
        if found is None:
            return None
        i_obs, k_obs, rows, lower = found
        return frozen_record(ApproachRows, {
            "limits": LinearInequalities.unchecked(rows, lower), "observer_index": i_obs,
            "obstacle_index": k_obs})
    i_obs, k_obs = close_pairs(state, obstacles, reach)
    if not i_obs.size:
        return None
    # Anchor a of observer i moves by v₀ + ω × a (world twist of i's frame, data.J masked by
    # its support), so nᵀ Δa = [nᵀ, −(n × a)ᵀ] J_w Δq on the support's columns.
    normals = state.normals[i_obs, k_obs]
    arms = cross(normals, state.anchors[i_obs, k_obs])
    rows = (np.concatenate([normals, -arms], axis=1) @ kin.data.J) * oset.support[i_obs]
    limits = LinearInequalities.unchecked(rows, -np.maximum(state.distances[i_obs, k_obs], 0.0))
    return ApproachRows(limits, i_obs, k_obs)


def approach_limits(oset: ObserverSet, kin: Kinematics, state: ObserverState,
                    obstacles: ObstacleBatch, reach: float = REACH) -> LinearInequalities | None:
    """The rows of :func:`approach_rows` alone (None when no pair is close)."""
    rows = approach_rows(oset, kin, state, obstacles, reach)
    return None if rows is None else rows.limits


def guard_kernel(oset: ObserverSet, obstacles: ObstacleBatch, reach: float = REACH) -> Any:
    """The compiled core's :class:`smoothik._core.GuardAt` of ``oset`` against ``obstacles``:
    :func:`approach_limits` of the observers measured at a configuration, in one C++ call on
    the same kernels (the refinement's guard rows at ``q'``).  None on the Python core.  Made
    once per observer set and obstacle batch (:class:`smoothik.IK` keeps the last one)."""
    native = obstacles.native_kernel
    if native is None or not len(oset) or not len(obstacles):
        return None
    s, others = oset.sphere_index, oset.other_index
    coal_obstacles = obstacles.native_coal if others.size and oset.coal_shapes else None
    if others.size and coal_obstacles is None:
        return None  # coal from Python for these observers: the Python path
    shapes = oset.coal_shapes if others.size else (
        np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros((0, 2)),
        np.zeros((0, 3, 3)), np.zeros((0, 3)))
    query = oset.query
    return _core_switch.extension().GuardAt(
        native, coal_obstacles, np.ascontiguousarray(oset.frame_ids[s], dtype=np.int64),
        oset.sphere_centres_local, np.ascontiguousarray(oset.radii[s]),
        np.ascontiguousarray(s, dtype=np.int64), len(oset), *shapes,
        np.ascontiguousarray(others, dtype=np.int64), query.request.gjk_tolerance,
        list(query.epa_tolerances), oset.support, obstacles.zones, reach)


@dataclass(frozen=True)
class GuardRows:
    """The guard rows of one update.

    Attributes:
        obstacles: the observer–obstacle rows, held at the start point (None when none).
        self_pairs: the self-collision rows as measured (None when none).
        inequalities: both, held at the start point: what every pass keeps (None when none).
    """

    obstacles: ApproachRows | None = None
    self_pairs: LinearInequalities | None = None
    inequalities: LinearInequalities | None = None


def guard_rows(ctx: UpdateContext) -> GuardRows:
    """The guard rows of the close pairs at the update's start (docs/design.md §9).

    Every row holds at the solver's start point (``Δq₀ = 0`` clipped into the bounds): a row
    ``Δq₀`` violates, where the bounds force a joint back within its limits, is relaxed to
    what ``Δq₀`` makes it, so that it may not get worse.
    """
    rows = approach_rows(ctx.observers, ctx.kin, ctx.state, ctx.obstacles)
    self_rows = ctx.self_pass.guard_rows() if ctx.avoids_itself and ctx.self_pass else None
    if rows is None and self_rows is None:
        return GuardRows()
    start = ctx.start
    if rows is not None:
        held = rows.limits.held_at(start)
        if held is not rows.limits:  # usually the start is 0: the rows hold as they are
            rows = replace(rows, limits=held)
    inequalities = rows.limits if rows is not None else None
    if self_rows is not None:
        held = self_rows.held_at(start)
        inequalities = held if inequalities is None else inequalities.stacked(held)
    return frozen_record(GuardRows, {"obstacles": rows, "self_pairs": self_rows,
                                     "inequalities": inequalities})


@dataclass(frozen=True)
class Landing:
    """Where an update lands.

    Attributes:
        q: the configuration after the update.
        dq: the applied tangent step (``scale`` times the solved one, or the retry's).
        solution: the solution of the applied step (residuals of what is applied).
        scale: fraction of the solved step applied (1 unless shortened; 0 when no shortened
            step was safe).
    """

    q: np.ndarray
    dq: np.ndarray
    solution: HierarchySolution
    scale: float = 1.0


#: ``integrate(q, Δq)`` with the top level's drift refined: ``(dq) -> q_next``.
Integrator = Callable[[np.ndarray], np.ndarray]


def land(ctx: UpdateContext, problem: HierarchyProblem, solution: HierarchySolution,
         rows: GuardRows, integrate: Integrator,
         solve: Callable[[HierarchyProblem], HierarchySolution], *,
         obstacles: bool, self_pairs: bool) -> Landing:
    """``q ⊕ Δq`` of the last pass's ``solution``, checked against the real clearances.

    Args:
        ctx: the update's context (the pairs' distances at ``q``).
        problem: the problem the last pass solved (re-solved with tightened rows if needed).
        solution: its solution.
        rows: the guard rows both passes kept.
        integrate: ``Δq ↦ q ⊕ Δq`` (with the top level's refinement).
        solve: the solver of a problem.
        obstacles: check the observer–obstacle pairs at the landing.
        self_pairs: check the self-collision pairs at the landing.

    Returns:
        The landing. Allowed at the landing: down to :data:`PENETRATION_TOL_M` below a
        surface, and never deeper than at ``q`` (no creeping in by a tolerance per update).
    """
    dq = solution.x
    q_next = integrate(dq)
    if not (obstacles or self_pairs):
        return _whole_step(q_next, dq, solution)
    allowed = np.minimum(ctx.state.distances, -PENETRATION_TOL_M) - _ROUNDING_M
    self_pass = ctx.self_pass if self_pairs else None
    allowed_self = (np.minimum(self_pass.state.distances, -PENETRATION_TOL_M) - _ROUNDING_M
                    if self_pass is not None else None)

    def measured(q_try: np.ndarray) -> np.ndarray:
        return observe_at(ctx.observers, ctx.kin.robot, q_try, ctx.obstacles).distances

    def clear_of_obstacles(landed: np.ndarray) -> bool:
        # The ufunc's reduce over every pair: ndarray.all goes through a Python wrapper.
        return bool(np.logical_and.reduce(landed >= allowed, axis=None))

    def self_safe_at(q_try: np.ndarray) -> bool:
        """Whether ``q_try`` keeps every self-collision pair as allowed."""
        return (self_pass is None or allowed_self is None
                or bool((self_pass.distances_at(q_try) >= allowed_self).all()))

    def safe_at(q_try: np.ndarray) -> bool:
        """Whether ``q_try`` keeps every pair as allowed."""
        if obstacles and not clear_of_obstacles(measured(q_try)):
            return False
        return self_safe_at(q_try)

    landed = measured(q_next) if obstacles else None
    # The landing's observer–obstacle check, made once: the retry's test and the halving's.
    clear = landed is None or clear_of_obstacles(landed)
    if rows.obstacles is not None and landed is not None and not clear:
        # Second-order correction first (one more solve): tighten each close pair's row by
        # what the real motion lost against its linear prediction, so that only the pairs at
        # fault give way — halving the whole step would also halve the push of an observer a
        # moving obstacle is driving out.
        tighter = _second_order_limits(rows.obstacles, ctx.state, dq, landed)
        if tighter is not None and rows.self_pairs is not None:
            tighter = tighter.stacked(rows.self_pairs.held_at(ctx.start))
        if tighter is not None:
            try:
                retry: HierarchySolution | None = solve(replace(problem, inequalities=tighter))
            except SolverError:
                retry = None
            if retry is not None:
                q_retry = integrate(retry.x)
                if clear_of_obstacles(measured(q_retry)):
                    solution, dq, q_next, clear = retry, retry.x, q_retry, True
    # One halving loop for both checks, each landing measured once.
    safe = clear and self_safe_at(q_next)
    scale, halvings = 1.0, 0
    while not safe and halvings < MAX_STEP_HALVINGS:
        scale *= 0.5
        halvings += 1
        q_next = integrate(scale * dq)
        safe = safe_at(q_next)
    if not safe:
        scale, q_next = 0.0, ctx.q.copy()
    if scale == 1.0:
        return _whole_step(q_next, dq, solution)
    dq = scale * dq  # report what is applied, not what was solved
    return Landing(q_next, dq, _applied(solution, problem, dq), scale)


def _whole_step(q_next: np.ndarray, dq: np.ndarray, solution: HierarchySolution) -> Landing:
    """The landing of the solved step applied whole (the usual one, made every update)."""
    return frozen_record(Landing, {"q": q_next, "dq": dq, "solution": solution, "scale": 1.0})


def _applied(solution: HierarchySolution, problem: HierarchyProblem,
             x: np.ndarray) -> HierarchySolution:
    """``solution`` with ``x`` in place of its own and the residuals ‖A_k x − b_k‖ of ``x``."""
    residuals = problem.residuals(x)
    x = x.copy()
    x.setflags(write=False)
    residuals.setflags(write=False)
    return replace(solution, x=x, residuals=residuals)


def _second_order_limits(rows: ApproachRows, state: ObserverState, dq: np.ndarray,
                         landed: np.ndarray) -> LinearInequalities | None:
    """The guard rows tightened by each pair's second-order loss under ``dq``; ``Δq = 0``
    stays feasible. None when no row can be tightened."""
    limits, i_obs, k_obs = rows.limits, rows.observer_index, rows.obstacle_index
    predicted = state.distances[i_obs, k_obs] + limits.matrix @ dq
    lost = np.maximum(predicted - landed[i_obs, k_obs], 0.0)
    lower = np.minimum(limits.lower + 1.5 * lost, 0.0)  # 1.5: the loss grows with the step
    if not (lower > limits.lower).any():
        return None
    return LinearInequalities.unchecked(limits.matrix, lower, limits.upper)
