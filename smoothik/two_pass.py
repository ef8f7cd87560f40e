"""One IK update with progressive Cartesian inequality constraints (docs/design.md §4).

This file is the method; each step is one call into the module named for it::

    kinematics at q                                    robot.compute_kinematics
    rows of the user's levels                          stack.build_stack
    pass 1: correct the effectors' displacements       stack.correct_effectors
            solve the prioritized stack      → Δθ₁     hierarchy.HierarchySolver
    observers: displacement induced by Δθ₁             observers.observer_motion
               correct it, promote the colliders       promotion.find_promotions
    pass 2: promoted levels above the user's → Δθ₂     promotion.promoted_levels + solver
    q ← integrate(q, Δθ₂)                              robot.integrate

``max_passes=2`` is the paper.  A larger value re-checks the observers after each pass and
promotes those the new solution would now push into a zone (a step beyond the paper).

Two safeguards beyond the paper, both on by default (``guard=True``) because without them about
40 % of random chain runs penetrated an obstacle by more than 1 mm (worst 10 cm; the promoted
equality rows conflict with the joint step bounds, and the least-squares trade-off then gives up
part of the normal correction):

* every pass keeps the linearised non-penetration rows ``nᵀ J Δq ≥ −max(d, 0)`` of the close
  observer–obstacle pairs as constraints (:func:`observers.approach_limits`), never traded off;
* after integrating, the real clearances are measured; if the step's second-order motion would
  still take an observer deeper than allowed, the stack is solved once more with those rows
  tightened by their measured second-order loss, and failing that the step is halved until it
  does not.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from smoothik.correction import check_overlap
from smoothik.errors import InvalidInput, OutsideLimits, SolverError, UnknownName
from smoothik.geometry import Obstacle, ObstacleBatch
from smoothik.hierarchy import (
    HierarchySolution,
    HierarchySolver,
    LevelBlocks,
    LinearInequalities,
)
from smoothik.limits import JointLimits
from smoothik.observers import (
    OBSERVER_MOTIONS,
    ApproachRows,
    Observer,
    ObserverSet,
    ObserverState,
    approach_limits,
    approach_rows,
    observe,
    observe_at,
    observer_motion,
)
from smoothik.promotion import (
    PROMOTED_ROWS,
    Promotion,
    PromotionPolicy,
    find_promotions,
    get_policy,
    promoted_levels,
)
from smoothik.robot import Kinematics, Robot
from smoothik.selfcollision import SelfCollision, SelfPass, SelfPromotion
from smoothik.stack import (
    EffectorCorrection,
    build_stack,
    correct_effectors,
    validate_levels,
    validate_obstacles,
)
from smoothik.tasks.base import Level
from smoothik.tasks.com import CoMTask
from smoothik.viscosity import ViscosityLaw, get_law

MODES = ("none", "hard", "progressive")
ON_FAILURE = ("raise", "keep")
OUTSIDE_LIMITS = ("raise", "recover")
#: Excursion beyond a joint limit accepted as rounding in an input configuration [rad or m].
LIMIT_TOL = 1e-6
#: Depth below an obstacle's surface an update may take an observer to before the step is
#: shortened [m] (an observer already deeper, e.g. pushed by a moving obstacle, may not go
#: deeper still).
PENETRATION_TOL_M = 1e-4
# Rounding of a distance through a step that leaves it unchanged at first order [m].
_ROUNDING_M = 1e-8
#: Halvings of a step tried before giving it up (the configuration is then kept).
MAX_STEP_HALVINGS = 10


@dataclass(frozen=True)
class StepResult:
    """The outcome of one update.

    Attributes:
        q: configuration after the update (``integrate(q_in, dq)``).
        dq: the applied tangent step ``Δθ`` (size nv).
        solution: the hierarchy solution applied (the last pass).
        first: pass-1 solution (user levels with corrected effectors).
        second: the last re-solve with promoted observers, ``None`` when nothing was promoted.
        promoted: the promoted observers with their level in the re-solved stack.
        corrected_effectors: pass-1 corrections of the user's position effectors.
        observer_distances: (N, K) observer–obstacle signed distances at the input ``q`` [m].
        user_residuals: ‖A_k Δθ − b_k‖ of each user level for the applied step ``dq``.
        timings: seconds spent per stage (``kinematics``, ``tasks``, ``pass1``, ``observers``,
            ``pass2``, ``integrate``, ``total``).
        ok: False when a solver failure was caught (``on_failure="keep"``): ``q`` is then the
            input configuration and ``failure`` holds the error.
        step_scale: fraction of the solved step applied (1 unless the clearance check after
            integration shortened it; 0 when no shortened step was safe).  ``solution`` and
            ``user_residuals`` then describe the applied (shortened) step.
        outside_limits: names of the joints that were outside their limits at the input ``q``
            and are being brought back (``IK(outside_limits="recover")``); empty otherwise.
    """

    q: np.ndarray
    dq: np.ndarray
    solution: HierarchySolution | None
    first: HierarchySolution | None
    second: HierarchySolution | None
    promoted: tuple[Promotion, ...]
    corrected_effectors: tuple[EffectorCorrection, ...]
    observer_distances: np.ndarray
    user_residuals: np.ndarray
    timings: dict[str, float] = field(default_factory=dict)
    ok: bool = True
    failure: SolverError | None = None
    step_scale: float = 1.0
    outside_limits: tuple[str, ...] = ()
    #: (P,) signed distance of every self-collision pair at the input ``q`` [m] (issue 15;
    #: empty without ``self_collision``), in the order of ``SelfCollision.pairs_for``.
    self_distances: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: The self-collision pairs promoted to relative-position effectors this update.
    self_promoted: tuple[SelfPromotion, ...] = ()

    @property
    def min_clearance(self) -> float:
        """Smallest observer–obstacle distance at the input ``q`` [m] (inf if none)."""
        d = self.observer_distances
        return float(d.min()) if d.size else float("inf")

    @property
    def min_self_clearance(self) -> float:
        """Smallest self-collision pair distance at the input ``q`` [m] (inf if none)."""
        d = self.self_distances
        return float(d.min()) if d.size else float("inf")


@dataclass(frozen=True)
class SolveResult:
    """The outcome of :meth:`IK.solve`: updates iterated until convergence.

    Attributes:
        q: final configuration.
        trajectory: every configuration visited, the initial one first.
        errors: task name → norm of its final error (metres or radians).
        iterations: number of updates done.
        converged: True when the step became smaller than ``tol`` (or every task error did).
        last: the last :class:`StepResult`.
        clearance: smallest observer–obstacle distance at each configuration of
            ``trajectory`` [m] (``inf`` without observers or obstacles): the clearance history
            of the run, without stepping it again.
    """

    q: np.ndarray
    trajectory: tuple[np.ndarray, ...]
    errors: dict[str, float]
    iterations: int
    converged: bool
    last: StepResult | None
    clearance: tuple[float, ...] = ()
    #: Smallest self-collision pair distance at each configuration of ``trajectory`` [m]
    #: (``inf`` without ``self_collision``).
    self_clearance: tuple[float, ...] = ()

    @property
    def min_clearance(self) -> float:
        """Smallest observer–obstacle distance over the whole run [m] (inf if none)."""
        return min(self.clearance, default=float("inf"))

    @property
    def min_self_clearance(self) -> float:
        """Smallest self-collision pair distance over the whole run [m] (inf if none)."""
        return min(self.self_clearance, default=float("inf"))

    def unmet(self, tol: float = 1e-4) -> tuple[str, ...]:
        """Names of the tasks whose final error norm exceeds ``tol`` [m or rad], in stack order.

        An unreachable ask (a target beyond reach, a goal inside an obstacle, levels in
        conflict) is not an error: :meth:`IK.solve` ends at the best the higher levels allow,
        and this says which tasks that left short.
        """
        tol = float(tol)
        if not (math.isfinite(tol) and tol >= 0.0):
            raise InvalidInput("tol", tol, "a finite tolerance >= 0 [m or rad]")
        # ``not error <= tol``: a NaN error is unmet too.
        return tuple(name for name, error in self.errors.items() if not error <= tol)


def _same_objects(cached: Sequence[object], given: Sequence[object]) -> bool:
    """Whether ``given`` holds the very objects of ``cached``, in order (identity, not value:
    frozen inputs, so the same objects mean the same data)."""
    return len(cached) == len(given) and all(a is b for a, b in zip(cached, given, strict=True))


def task_errors(levels: Sequence[Level], kin: Kinematics) -> dict[str, float]:
    """Task name → norm of its error at the configuration of ``kin`` [m or rad]."""
    return {
        task.name: float(np.linalg.norm(task.compute_error(kin)))
        for level in levels
        for task in level.tasks
    }


class IK:
    """Prioritized IK with smooth obstacle avoidance — one update per :meth:`step`.

    Args:
        robot: the robot.
        mode: ``"progressive"`` (the paper's full method), ``"hard"`` (hard collisions only:
            end points inside an obstacle are pushed onto its surface) or ``"none"``.
        observer_motion: ``"jacobian"`` (``J_obs Δθ₁``) or ``"exact"`` (kinematics of a copy at
            ``q ⊕ Δθ₁``), docs/design.md §4.3.
        promotion: ``"paper"`` (hard level, then one level per smooth collider sorted by
            distance), ``"single-level"``, or a policy function (see :mod:`smoothik.promotion`).
        viscosity: law ``η(d, D)`` by name (``"linear"``, ``"smoothstep"``) or a callable.
        damping: Tikhonov damping of every level [1/(unit of Δq)²], keeps steps bounded near
            singularities.
        max_joint_step: bound on every component of ``Δq`` per update [rad or m], or None.
        dt: update period [s]; with the URDF velocity limits it bounds ``Δq`` by ``v_max·dt``.
        max_passes: 2 as in the paper; more re-check the observers after each pass.
        promoted_rows: ``"position"`` (the paper: a promoted observer asks its whole corrected
            displacement) or ``"normal"`` (only its normal component), see
            :func:`smoothik.promotion.promoted_levels`.
        refine_top_level: after integrating, correct the second-order error of the highest user
            level (e.g. feet fixed) with one Newton step at the new configuration, within the
            joint bounds: without it a "fixed" foot drifts by O(|Δq|²) per update.
        on_failure: ``"raise"`` a :class:`SolverError`, or ``"keep"`` the input configuration
            and flag the :class:`StepResult`.
        eps_abs: absolute tolerance of every QP.
        guard: in ``hard`` and ``progressive`` modes, keep the linearised non-penetration rows
            as constraints of every pass and shorten a step whose real motion would still
            penetrate (see the module docstring).  ``False`` is the paper's method alone.
        qp_solver: QP solvers of a bounded level, in order (see
            :class:`~smoothik.hierarchy.HierarchySolver`): ``("daqp", "proxsuite")`` is about
            twice as fast per update as the default proxsuite-first order, same answers.
        overlap: how overlapping zones combine in the corrections (see
            :func:`smoothik.correction.correct`): ``"bounded"`` (default) or ``"paper"`` (the
            paper's viscosity-weighted average alone).
        outside_limits: an input ``q`` with joints beyond their limits (by more than
            :data:`LIMIT_TOL`): ``"raise"`` :class:`~smoothik.errors.OutsideLimits` (default),
            or ``"recover"``: bring them back as fast as the step bounds allow, named in
            :attr:`StepResult.outside_limits`.
        core: ``"compiled"`` (default) or ``"python"``: which implementation solves the levels
            (see :mod:`smoothik.core`; the compiled one falls back to ``qp_solver`` per level).
    """

    def __init__(
        self,
        robot: Robot,
        *,
        mode: str = "progressive",
        observer_motion: str = "jacobian",
        promotion: str | PromotionPolicy = "paper",
        viscosity: str | ViscosityLaw = "linear",
        damping: float = 1e-6,
        max_joint_step: float | np.ndarray | None = None,
        dt: float | None = None,
        max_passes: int = 2,
        on_failure: str = "raise",
        eps_abs: float = 1e-9,
        refine_top_level: bool = True,
        promoted_rows: str = "position",
        guard: bool = True,
        qp_solver: Sequence[str] = ("proxsuite", "daqp"),
        overlap: str = "bounded",
        outside_limits: str = "raise",
        core: str | None = None,
    ) -> None:
        if not isinstance(robot, Robot):
            raise InvalidInput("robot", robot, "a smoothik.Robot (see smoothik.load_robot)")
        if mode not in MODES:
            raise UnknownName("mode", mode, MODES)
        if observer_motion not in OBSERVER_MOTIONS:
            raise UnknownName("observer_motion", observer_motion, OBSERVER_MOTIONS)
        if on_failure not in ON_FAILURE:
            raise UnknownName("on_failure", on_failure, ON_FAILURE)
        if outside_limits not in OUTSIDE_LIMITS:
            raise UnknownName("outside_limits", outside_limits, OUTSIDE_LIMITS)
        self.overlap = check_overlap(overlap)
        self.outside_limits = outside_limits
        if not (np.isfinite(damping) and damping >= 0):
            raise InvalidInput("damping", damping, "a finite number ≥ 0")
        if not (isinstance(max_passes, int) and max_passes >= 1):
            raise InvalidInput("max_passes", max_passes, "an integer ≥ 1")
        self.robot = robot
        self.mode = mode
        self.observer_motion = observer_motion
        self.policy = get_policy(promotion)
        self.law = get_law(viscosity)
        self.damping = float(damping)
        self.max_passes = max_passes
        self.on_failure = on_failure
        self.refine_top_level = bool(refine_top_level)
        self.guard = bool(guard)
        if promoted_rows not in PROMOTED_ROWS:
            raise UnknownName("promoted_rows", promoted_rows, PROMOTED_ROWS)
        self.promoted_rows = promoted_rows
        self.limits = JointLimits.from_robot(robot, max_joint_step, dt)
        self.solver = HierarchySolver(eps_abs=eps_abs, qp_solver=qp_solver, core=core)
        self._observer_set: ObserverSet | None = None
        self._obstacle_batch: ObstacleBatch | None = None

    def _observers(self, observers: Sequence[Observer]) -> ObserverSet:
        # Resolved once and reused while the caller passes the same observer objects.
        cached = self._observer_set
        if cached is None or not _same_objects(cached.observers, observers):
            cached = ObserverSet.from_observers(self.robot, observers)
            self._observer_set = cached
        return cached

    def _obstacles(self, obstacles: Sequence[Obstacle] | Obstacle) -> ObstacleBatch:
        # Packed once and reused while the caller passes the same obstacle objects (they are
        # frozen, so the same objects are the same obstacles); a moved obstacle is a new one.
        items = validate_obstacles(obstacles)
        cached = self._obstacle_batch
        if cached is None or not _same_objects(cached.obstacles, items):
            cached = ObstacleBatch(items)
            self._obstacle_batch = cached
        return cached

    def step(
        self,
        q: np.ndarray,
        levels: Sequence[Level],
        obstacles: Sequence[Obstacle] = (),
        observers: Sequence[Observer] = (),
        *,
        obstacle_motion: np.ndarray | None = None,
        self_collision: SelfCollision | None = None,
    ) -> StepResult:
        """One update from ``q`` (docs/design.md §4); ``levels`` in priority order, highest first.

        ``obstacles`` are where they will be when the update lands.  ``obstacle_motion``
        ((K, 3) [m], optional) is how far each moved over the update (see
        :func:`smoothik.geometry.obstacle_displacement`): observers then react to the motion
        relative to the obstacles, so a moving obstacle pushes them through its zone instead of
        only once it is inside them.

        ``self_collision`` (a :class:`~smoothik.SelfCollision`) keeps the body out of itself
        with the same machinery on the relative motion of each pair (see
        :class:`smoothik.selfcollision.SelfPass`); its distances are in
        :attr:`StepResult.self_distances`.
        """
        if self_collision is not None and not isinstance(self_collision, SelfCollision):
            raise InvalidInput("self_collision", self_collision, "a smoothik.SelfCollision")
        clock = _Clock()
        q = self.robot.validate_q(q)
        outside = self.limits.outside(q, LIMIT_TOL)
        if outside and self.outside_limits == "raise":
            raise OutsideLimits(outside, LIMIT_TOL)
        levels = validate_levels(levels)
        batch = self._obstacles(obstacles)
        motion_o = _validate_obstacle_motion(obstacle_motion, len(batch))
        oset = self._observers(tuple(observers))
        avoid = self.mode != "none"
        hard_only = self.mode == "hard"

        kin = self.robot.compute_kinematics(q)
        lower, upper = self.limits.bounds(q)
        clock.lap("kinematics")

        stack = build_stack(levels, kin)
        corrected: tuple[EffectorCorrection, ...] = ()
        if avoid:
            stack, corrected = correct_effectors(stack, batch, self.law, hard_only,
                                                 self.overlap)
        clock.lap("tasks")

        state = observe(oset, kin, batch)
        start_distances = None
        if avoid and motion_o is not None and len(oset):
            before = ObstacleBatch([o.translated(-dx) for o, dx in zip(batch.obstacles, motion_o,
                                                                        strict=True)])
            start_distances = observe(oset, kin, before).distances
        guarded = avoid and self.guard
        rows = approach_rows(oset, kin, state, batch) if guarded else None
        if rows is not None:
            rows = replace(rows, limits=_held_at_start(rows.limits, lower, upper))
        limits = rows.limits if rows is not None else None
        selfp = SelfPass(self_collision, kin) if self_collision is not None else None
        self_avoid = avoid and selfp is not None and len(selfp) > 0
        self_rows = selfp.guard_rows() if self_avoid and self.guard and selfp else None
        if self_rows is not None:
            limits = _stacked(limits, _held_at_start(self_rows, lower, upper))
        self_promoted: list[SelfPromotion] = []
        self_slots = (0, 0)  # (first index, count) of the self-collision levels in the stack
        self_distances = selfp.state.distances if selfp is not None else np.zeros(0)
        try:
            first = self.solver.solve(stack.blocks, lower, upper, self.damping, limits)
            last_blocks: tuple[LevelBlocks, ...] = tuple(stack.blocks)
            clock.lap("pass1")
            solution, second = first, None
            promoted: list[Promotion] = []
            for _ in range(self.max_passes - 1):
                obstacle_pass = bool(avoid and len(oset) and len(batch))
                if not (obstacle_pass or self_avoid):
                    break
                fresh: list[Promotion] = []
                if obstacle_pass:
                    motion = observer_motion(
                        oset, kin, state, batch, solution.x, self.observer_motion
                    )
                    seen = {id(p.observer) for p in promoted}
                    fresh = [
                        p
                        for p in find_promotions(
                            oset, kin, state, motion, batch, self.law, hard_only,
                            motion_o, start_distances, self.overlap,
                        )
                        if id(p.observer) not in seen
                    ]
                fresh_self = selfp.promotions(
                    solution.x, self.law, hard_only, frozenset(p.pair for p in self_promoted)
                ) if self_avoid and selfp is not None else []
                clock.lap("observers")
                if not fresh and not fresh_self:
                    break
                blocks, promoted = promoted_levels(
                    self.policy(promoted + fresh), self.promoted_rows
                )
                self_promoted += fresh_self
                # Self-collision pairs: below the obstacles' promoted levels, above the user's
                # (or below the first ``below_levels`` of them, see SelfCollision).
                self_blocks = SelfPass.levels(self_promoted, self.promoted_rows)
                keep = self_collision.below_levels if self_collision is not None else 0
                user = tuple(stack.blocks)
                last_blocks = (tuple(blocks) + user[:keep] + tuple(self_blocks)
                               + user[keep:])
                self_slots = (len(blocks) + min(keep, len(user)), len(self_blocks))
                second = self.solver.solve(last_blocks, lower, upper,
                                           self.damping, limits)
                solution = second
                clock.lap("pass2")
        except SolverError as failure:
            if self.on_failure == "raise":
                raise
            return StepResult(
                q.copy(),
                np.zeros(self.robot.nv),
                None,
                None,
                None,
                (),
                corrected,
                state.distances,
                np.full(len(levels), np.nan),
                clock.done(),
                ok=False,
                failure=failure,
                outside_limits=tuple(name for name, *_ in outside),
                self_distances=self_distances,
            )

        dq = solution.x
        guard = (oset, batch) if guarded and len(oset) and len(batch) else None
        # The top level's error and Jacobian at q, taken now: landing recomputes the kinematics
        # (on the same data) at each trial configuration.
        top = _TopLevel.highest(levels, kin) if self.refine_top_level else None
        q_next = self._land(q, dq, top, guard)
        scale = 1.0
        check_self = self_avoid and self.guard and selfp is not None
        if guard is not None or check_self:
            # The rows above are first order; the real motion may still cut into an obstacle
            # (or a pair into itself). Allowed: down to PENETRATION_TOL_M below the surface,
            # and never deeper than now (no creeping in by a tolerance per update).
            allowed = np.minimum(state.distances, -PENETRATION_TOL_M) - _ROUNDING_M
            allowed_self = (np.minimum(selfp.state.distances, -PENETRATION_TOL_M) - _ROUNDING_M
                            if check_self and selfp is not None else None)

            def safe_at(q_try: np.ndarray, landed: np.ndarray | None = None) -> bool:
                """Whether ``q_try`` keeps every observer–obstacle pair (``landed``: their
                distances there, when already measured) and every self pair as allowed."""
                if guard is not None:
                    if landed is None:
                        landed = observe_at(oset, self.robot, q_try, batch).distances
                    if not (landed >= allowed).all():
                        return False
                return (allowed_self is None or selfp is None
                        or bool((selfp.distances_at(q_try) >= allowed_self).all()))

            landed = observe_at(oset, self.robot, q_next, batch).distances if guard else None
            if rows is not None and landed is not None and not (landed >= allowed).all():
                # Second-order correction first (one more solve): tighten each close pair's
                # row by what the real motion lost against its linear prediction, so that only
                # the pairs at fault give way — halving the whole step would also halve the
                # push of an observer a moving obstacle is driving out.
                tighter = _second_order_limits(rows, state, dq, landed)
                if tighter is not None and self_rows is not None:
                    tighter = _stacked(tighter, _held_at_start(self_rows, lower, upper))
                if tighter is not None:
                    try:
                        retry = self.solver.solve(last_blocks, lower, upper, self.damping,
                                                  tighter)
                    except SolverError:
                        retry = None
                    if retry is not None:
                        q_retry = self._land(q, retry.x, top, guard)
                        landed_retry = observe_at(oset, self.robot, q_retry, batch).distances
                        if (landed_retry >= allowed).all():
                            solution, dq, q_next = retry, retry.x, q_retry
                            landed = landed_retry
            # One halving loop for both checks, each landing measured once.
            safe = safe_at(q_next, landed)
            halvings = 0
            while not safe and halvings < MAX_STEP_HALVINGS:
                scale *= 0.5
                halvings += 1
                q_next = self._land(q, scale * dq, top, guard)
                safe = safe_at(q_next)
            if not safe:
                scale, q_next = 0.0, q.copy()
            if scale != 1.0:  # report what is applied, not what was solved
                dq = scale * dq
                solution = _applied(solution, last_blocks, dq)
        clock.lap("integrate")
        residuals = solution.residuals
        if self_slots[1]:  # the user's levels around the self-collision ones
            start, count = self_slots
            residuals = np.concatenate([residuals[:start], residuals[start + count:]])
        n_promoted = len(residuals) - len(levels)
        return StepResult(
            q_next,
            dq,
            solution,
            first,
            second,
            tuple(promoted),
            corrected,
            state.distances,
            residuals[n_promoted:],
            clock.done(),
            step_scale=scale,
            outside_limits=tuple(name for name, *_ in outside),
            self_distances=self_distances,
            self_promoted=tuple(self_promoted),
        )

    def _land(self, q: np.ndarray, dq: np.ndarray, top: _TopLevel | None,
              guard: tuple[ObserverSet, ObstacleBatch] | None) -> np.ndarray:
        """``q ⊕ Δq``, with the top level's second-order drift corrected if asked."""
        q_next = self.robot.integrate(q, dq)
        if top is not None:
            q_next = self._refine(top, q_next, dq, guard)
        return q_next

    def _refine(self, top: _TopLevel, q_next: np.ndarray, dq: np.ndarray,
                guard: tuple[ObserverSet, ObstacleBatch] | None = None) -> np.ndarray:
        """One Newton step on the highest user level at ``q_next`` (see ``refine_top_level``).

        The level's error was meant to become ``e(q) + J(q) Δq`` (its linearised outcome);
        integration misses that by O(|Δq|²). The correction ``δ`` solves ``J(q') δ = e_meant −
        e(q')`` (damped least squares, joint bounds at ``q'``) and ``q' ← q' ⊕ δ``.
        """
        tasks = top.level.tasks
        meant = top.error + top.jacobian @ dq
        kin_next = self.robot.compute_kinematics(q_next, with_com=any(
            isinstance(t, CoMTask) for t in tasks))
        miss = meant - np.concatenate([t.compute_error(kin_next) for t in tasks])
        if float(np.max(np.abs(miss), initial=0.0)) < 1e-12:
            return q_next
        A = np.vstack([t.compute_jacobian(kin_next) for t in tasks])
        lower, upper = self.limits.bounds(q_next)
        # A joint still outside its limits at q' is being brought back at the step bound
        # already (outside_limits="recover"): the correction may not move it by another step.
        outside = self.limits.outside_v(q_next)
        if outside.size:
            lower[outside] = upper[outside] = 0.0
        limits = None
        if guard is not None:  # the correction may not push an observer in either
            oset, batch = guard
            limits = approach_limits(oset, kin_next, observe(oset, kin_next, batch), batch)
            if limits is not None:
                limits = _held_at_start(limits, lower, upper)
        delta = self.solver.solve([(A, miss)], lower, upper, self.damping, limits).x
        return self.robot.integrate(q_next, delta)

    def solve(
        self,
        q: np.ndarray,
        levels: Sequence[Level],
        obstacles: Sequence[Obstacle] = (),
        observers: Sequence[Observer] = (),
        *,
        max_iterations: int = 200,
        tol: float = 1e-6,
        self_collision: SelfCollision | None = None,
    ) -> SolveResult:
        """Iterate :meth:`step` until the step is smaller than ``tol`` (∞-norm of ``Δq``) or
        every task error is below ``tol``; returns the trajectory and the final task errors."""
        if not (isinstance(max_iterations, int) and max_iterations >= 1):
            raise InvalidInput("max_iterations", max_iterations, "an integer ≥ 1")
        if not (np.isfinite(tol) and tol > 0):
            raise InvalidInput("tol", tol, "a positive number")
        levels = validate_levels(levels)
        q = self.robot.validate_q(q).copy()
        trajectory = [q]
        clearance: list[float] = []
        self_clearance: list[float] = []
        last = None
        converged = False
        for _ in range(max_iterations):
            last = self.step(q, levels, obstacles, observers, self_collision=self_collision)
            clearance.append(last.min_clearance)  # at the configuration it started from
            self_clearance.append(last.min_self_clearance)
            q = last.q
            trajectory.append(q)
            if not last.ok:
                break
            if float(np.max(np.abs(last.dq), initial=0.0)) < tol:
                converged = True
                break
        errors = task_errors(levels, self.robot.compute_kinematics(q))
        if errors and max(errors.values()) < tol:
            converged = True
        oset, batch = self._observers(tuple(observers)), self._obstacles(obstacles)
        clearance.append(observe_at(oset, self.robot, q, batch).min_clearance()
                         if len(oset) and len(batch) else float("inf"))
        if self_collision is not None:
            self_clearance.append(self_collision.distances(self.robot, q).min_clearance)
        else:
            self_clearance.append(float("inf"))
        return SolveResult(q, tuple(trajectory), errors, len(trajectory) - 1, converged, last,
                           tuple(clearance), tuple(self_clearance))


def _stacked(first: LinearInequalities | None,
             second: LinearInequalities) -> LinearInequalities:
    """Two sets of guard rows as one."""
    if first is None:
        return second
    return LinearInequalities(np.vstack([first.matrix, second.matrix]),
                              np.concatenate([first.lower, second.lower]),
                              np.concatenate([first.upper, second.upper]))


def _held_at_start(limits: LinearInequalities, lower: np.ndarray,
                   upper: np.ndarray) -> LinearInequalities:
    """The guard rows relaxed, where needed, to hold at the solver's start point ``Δq₀`` (0
    clipped into the bounds).  ``Δq₀ ≠ 0`` only where the bounds force a move (a joint brought
    back within its limits): a row it violates may not get worse than ``Δq₀`` makes it."""
    start = np.minimum(np.maximum(0.0, lower), upper)
    if not start.any():
        return limits
    at_start = limits.matrix @ start
    if (at_start >= limits.lower).all() and (at_start <= limits.upper).all():
        return limits
    return LinearInequalities(limits.matrix, np.minimum(limits.lower, at_start),
                              np.maximum(limits.upper, at_start))


def _applied(solution: HierarchySolution, blocks: Sequence[LevelBlocks],
             x: np.ndarray) -> HierarchySolution:
    """``solution`` with ``x`` in place of its own and the residuals ‖A_k x − b_k‖ of ``x``."""
    residuals = np.array([float(np.linalg.norm(blk[0] @ x - blk[1])) for blk in blocks])
    x = x.copy()
    x.setflags(write=False)
    residuals.setflags(write=False)
    return replace(solution, x=x, residuals=residuals)


def _second_order_limits(rows: ApproachRows, state: ObserverState, dq: np.ndarray,
                         landed: np.ndarray) -> LinearInequalities | None:
    """The guard rows tightened by each pair's second-order loss under ``dq``; ``Δq = 0``
    stays feasible.  None when no row can be tightened."""
    limits, i_obs, k_obs = rows.limits, rows.observer_index, rows.obstacle_index
    predicted = state.distances[i_obs, k_obs] + limits.matrix @ dq
    lost = np.maximum(predicted - landed[i_obs, k_obs], 0.0)
    lower = np.minimum(limits.lower + 1.5 * lost, 0.0)  # 1.5: the loss grows with the step
    if not (lower > limits.lower).any():
        return None
    return LinearInequalities(limits.matrix, lower, limits.upper)


def _validate_obstacle_motion(value: np.ndarray | None, k: int) -> np.ndarray | None:
    if value is None:
        return None
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput("obstacle_motion", value, f"a ({k}, 3) float array [m]") from exc
    if arr.shape != (k, 3):
        raise InvalidInput("obstacle_motion", arr.shape, f"shape ({k}, 3), one row per obstacle")
    if not np.isfinite(arr).all():
        raise InvalidInput("obstacle_motion", arr, "finite numbers [m]")
    return arr if arr.any() else None


@dataclass(frozen=True)
class _TopLevel:
    """The highest user level with its stacked error and Jacobian at the update's ``q``."""

    level: Level
    error: np.ndarray
    jacobian: np.ndarray

    @classmethod
    def highest(cls, levels: Sequence[Level], kin: Kinematics) -> _TopLevel:
        """The highest level with tasks (empty levels are skipped, as the solver does)."""
        level = next(lv for lv in levels if lv.tasks)  # validate_levels: one has tasks
        return cls(level, np.concatenate([t.compute_error(kin) for t in level.tasks]),
                   np.vstack([t.compute_jacobian(kin) for t in level.tasks]))


class _Clock:
    """Per-stage wall-clock timings of one update [s]."""

    __slots__ = ("start", "last", "laps")

    def __init__(self) -> None:
        self.start = self.last = time.perf_counter()
        self.laps: dict[str, float] = {}

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.laps[name] = self.laps.get(name, 0.0) + now - self.last
        self.last = now

    def done(self) -> dict[str, float]:
        self.laps["total"] = time.perf_counter() - self.start
        return self.laps
