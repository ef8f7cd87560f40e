"""One IK update with progressive Cartesian inequality constraints (docs/design.md §4).

:meth:`IK.step` is the method, one stage per line; each stage is a call into the module named
for it::

    context: kinematics and every pair measured at q       context.UpdateContext
    pass 1:  the user's rows, effectors corrected          stack.build_stack, correct_effectors
             the guard rows of the close pairs             guard.guard_rows
             solve the prioritized problem → Δθ₁           hierarchy.HierarchySolver
    observers: the displacement Δθ₁ induces, corrected;    promotion.promotions_after
               those entering a zone are promoted
    pass 2:  promoted levels above the user's → Δθ₂        promotion.second_pass + solver
    landing: q ⊕ Δθ₂, top level refined, clearances        guard.land, refine.Refiner
             checked (step retried or shortened)

The paper is pass 1, the observers and pass 2. The guard and the refinement are beyond it
(:class:`~smoothik.Safeguards`, both on by default; ``Safeguards.paper()`` turns them off).
"""

from __future__ import annotations

import math
import operator
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from smoothik.context import UpdateContext, validate_obstacle_motion
from smoothik.errors import InvalidInput, OutsideLimits, SolverError, UnknownName
from smoothik.geometry import Obstacle, ObstacleBatch
from smoothik.guard import GuardRows, Landing, guard_kernel, guard_rows, land
from smoothik.hierarchy import HierarchySolution, HierarchySolver
from smoothik.limits import JointLimits
from smoothik.observers import Observer, ObserverSet, observe_at
from smoothik.options import Avoidance, Safeguards, SolverOptions
from smoothik.problem import HierarchyProblem
from smoothik.promotion import Promotion, SecondPass, promotions_after, second_pass
from smoothik.records import frozen_record
from smoothik.refine import Refiner, TopLevel
from smoothik.robot import Kinematics, Robot
from smoothik.selfcollision import SelfCollision, SelfPromotion
from smoothik.stack import (
    EffectorCorrection,
    build_stack,
    correct_effectors,
    validate_levels,
    validate_obstacles,
)
from smoothik.tasks.base import Level

MODES = ("none", "hard", "progressive")
#: Excursion beyond a joint limit accepted as rounding in an input configuration [rad or m].
LIMIT_TOL = 1e-6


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
            and are being brought back (``Safeguards(outside_limits="recover")``); empty
            otherwise.
        self_distances: (P,) signed distance of every self-collision pair at the input ``q``
            [m] (empty without ``self_collision``), in the order of
            ``SelfCollision.pairs_for``.
        self_promoted: the self-collision pairs promoted to relative-position effectors.
        problems: the problem each pass solved (pass 1, then pass 2 when something was
            promoted), to inspect or solve again (:class:`~smoothik.problem.HierarchyProblem`).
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
    self_distances: np.ndarray = field(default_factory=lambda: np.zeros(0))
    self_promoted: tuple[SelfPromotion, ...] = ()
    problems: tuple[HierarchyProblem, ...] = ()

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
        max_joint_step: bound on every component of ``Δq`` per update [rad or m], or None.
        dt: update period [s]; with the URDF velocity limits it bounds ``Δq`` by ``v_max·dt``.
        damping: Tikhonov damping of every level [1/(unit of Δq)²], keeps steps bounded near
            singularities.
        avoidance: the paper's choices — viscosity law, overlap rule, observer motion,
            promotion policy, promoted rows (:class:`~smoothik.Avoidance`).
        safeguards: what is done beyond the paper — the guard, the top level's refinement,
            joints outside their limits, solver failures (:class:`~smoothik.Safeguards`).
        solver: how the levels are solved — QP solvers, accuracy, core
            (:class:`~smoothik.SolverOptions`).
    """

    def __init__(
        self,
        robot: Robot,
        *,
        mode: str = "progressive",
        max_joint_step: float | np.ndarray | None = None,
        dt: float | None = None,
        damping: float = 1e-6,
        avoidance: Avoidance | None = None,
        safeguards: Safeguards | None = None,
        solver: SolverOptions | None = None,
    ) -> None:
        if not isinstance(robot, Robot):
            raise InvalidInput("robot", robot, "a smoothik.Robot (see smoothik.load_robot)")
        if mode not in MODES:
            raise UnknownName("mode", mode, MODES)
        if isinstance(damping, bool) or not isinstance(damping, int | float) or not (
                math.isfinite(damping) and damping >= 0):
            raise InvalidInput("damping", damping, "a finite number ≥ 0")
        for name, value, kind in (("avoidance", avoidance, Avoidance),
                                  ("safeguards", safeguards, Safeguards),
                                  ("solver", solver, SolverOptions)):
            if value is not None and not isinstance(value, kind):
                raise InvalidInput(name, value, f"a smoothik.{kind.__name__} (or None)")
        self.robot = robot
        self.mode = mode
        self.damping = float(damping)
        self.avoidance = avoidance if avoidance is not None else Avoidance()
        self.safeguards = safeguards if safeguards is not None else Safeguards()
        options = solver if solver is not None else SolverOptions()
        self.limits = JointLimits.from_robot(robot, max_joint_step, dt)
        self.solver = HierarchySolver(eps_abs=options.eps_abs, qp_solver=options.qp_solver,
                                      core=options.core)
        self.refiner = Refiner(robot, self.limits, self.solver, self.damping)
        # The observers resolved and the obstacles packed, reused while the caller passes the
        # same (frozen) objects: a moved obstacle is a new object.
        self._observer_set: ObserverSet | None = None
        self._obstacle_batch: ObstacleBatch | None = None
        # The refinement's compiled guard of the two above (guard.guard_kernel), made with them.
        self._guard: tuple[ObserverSet, ObstacleBatch, Any] | None = None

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

        Args:
            q: (nq,) the configuration.
            levels: the user's levels, highest priority first.
            obstacles: where the obstacles will be when the update lands.
            observers: the observers on the robot.
            obstacle_motion: (K, 3) how far each obstacle moved over the update [m] (see
                :func:`smoothik.geometry.obstacle_displacement`): observers then react to the
                motion relative to the obstacles, so a moving obstacle pushes them through its
                zone instead of only once it is inside them.
            self_collision: pairs of body parts kept apart by the same zones on their relative
                motion (:class:`~smoothik.SelfCollision`).

        Returns:
            The :class:`StepResult`: the new configuration and what each stage did.
        """
        clock = _Clock()
        # Kinematics at q, every pair measured once.
        ctx = self._context(q, levels, obstacles, observers, obstacle_motion, self_collision)
        clock.lap("kinematics")
        # Pass 1: the user's levels, their effectors' displacements corrected.
        first_problem, corrected, rows, top = self._first_pass(ctx)
        problems = [first_problem]
        clock.lap("tasks")
        second = None
        pass2: SecondPass | None = None
        try:
            first = self.solver.solve_problem(first_problem, trusted=True)
            clock.lap("pass1")
            # Observers: those Δθ₁ would take into a zone or an obstacle are promoted.
            promoted, self_promoted = promotions_after(ctx, first.x, self.avoidance)
            clock.lap("observers")
            # Pass 2: the promoted observers as effectors above the user's levels.
            if promoted or self_promoted:
                below = self_collision.below_levels if self_collision is not None else 0
                pass2 = second_pass(first_problem, promoted, self_promoted, self.avoidance,
                                    below)
                problems.append(pass2.problem)
                second = self.solver.solve_problem(pass2.problem, trusted=True)
                clock.lap("pass2")
        except SolverError as failure:
            if self.safeguards.on_failure == "raise":
                raise
            return _failed(ctx, corrected, failure, clock.done())
        # Landing: q ⊕ Δθ, the top level refined, the real clearances checked.
        landing = self._land(ctx, problems[-1], second if second is not None else first, rows,
                             top)
        clock.lap("integrate")
        # take: the rows of the user's levels without a fancy index's conversion of a list.
        user_levels = pass2.user_levels if pass2 else tuple(range(len(ctx.levels)))
        return frozen_record(StepResult, {
            "q": landing.q, "dq": landing.dq, "solution": landing.solution, "first": first,
            "second": second, "promoted": pass2.promoted if pass2 else (),
            "corrected_effectors": corrected, "observer_distances": ctx.state.distances,
            "user_residuals": landing.solution.residuals.take(user_levels),
            "timings": clock.done(), "ok": True, "failure": None, "step_scale": landing.scale,
            "outside_limits": ctx.outside_limits, "self_distances": ctx.self_distances,
            "self_promoted": tuple(self_promoted), "problems": tuple(problems)})

    def build_problem(
        self,
        q: np.ndarray,
        levels: Sequence[Level],
        obstacles: Sequence[Obstacle] = (),
        observers: Sequence[Observer] = (),
        *,
        obstacle_motion: np.ndarray | None = None,
        self_collision: SelfCollision | None = None,
    ) -> HierarchyProblem:
        """The problem pass 1 of :meth:`step` would solve from ``q`` (same arguments): the
        user's rows with their effectors corrected, the joint bounds, the damping and the guard
        rows. ``ik.solver.solve_problem(problem)`` solves it; :attr:`StepResult.problems` has
        the problems an update actually solved."""
        ctx = self._context(q, levels, obstacles, observers, obstacle_motion, self_collision)
        return self._first_pass(ctx)[0]

    # -- stages ----------------------------------------------------------------------------------
    def _context(self, q: np.ndarray, levels: Sequence[Level], obstacles: Sequence[Obstacle],
                 observers: Sequence[Observer], obstacle_motion: np.ndarray | None,
                 self_collision: SelfCollision | None) -> UpdateContext:
        """Validate the update's inputs and measure everything at ``q`` once."""
        if self_collision is not None and not isinstance(self_collision, SelfCollision):
            raise InvalidInput("self_collision", self_collision, "a smoothik.SelfCollision")
        q = self.robot.validate_q(q)
        if self.solver.core == "compiled":  # the bounds, and the joints outside counted
            lower, upper, n_outside = self.limits.bounds_and_outside(q, LIMIT_TOL)
            outside = self.limits.outside(q, LIMIT_TOL) if n_outside else []
        else:
            lower, upper = self.limits.bounds(q)
            outside = self.limits.outside(q, LIMIT_TOL)
        if outside and self.safeguards.outside_limits == "raise":
            raise OutsideLimits(outside, LIMIT_TOL)
        levels = validate_levels(levels)
        batch = self._obstacles(obstacles)
        motion = validate_obstacle_motion(obstacle_motion, len(batch))
        oset = self._observers(observers)
        kin = self.robot.compute_kinematics(q, validate=False,
                                            with_com=any(lv.needs_com for lv in levels),
                                            core=self.solver.core)
        return UpdateContext.measure(kin, levels, (lower, upper), batch, oset, motion,
                                     self_collision, self.mode,
                                     tuple(name for name, *_ in outside), self.solver.core)

    def _first_pass(self, ctx: UpdateContext) -> tuple[
            HierarchyProblem, tuple[EffectorCorrection, ...], GuardRows, TopLevel | None]:
        """Pass 1's problem: the user's rows, effectors corrected, and the guard rows; and the
        top level (its error and Jacobian at q) the landing refines, when it does."""
        stack = build_stack(ctx.levels, ctx.kin)
        corrected: tuple[EffectorCorrection, ...] = ()
        if ctx.avoid:
            stack, corrected = correct_effectors(stack, ctx.obstacles, self.avoidance.law,
                                                 ctx.hard_only, self.avoidance.overlap)
        rows = guard_rows(ctx) if ctx.avoid and self.safeguards.guard else GuardRows()
        # Read from the rows now: the refinement recomputes the kinematics (on the same
        # data) at each trial configuration.
        top = TopLevel.highest(ctx.levels, stack) if self.safeguards.refine_top_level else None
        problem = frozen_record(HierarchyProblem, {
            "levels": stack.levels, "lower": ctx.lower, "upper": ctx.upper,
            "damping": self.damping, "inequalities": rows.inequalities})
        return problem, corrected, rows, top

    def _land(self, ctx: UpdateContext, problem: HierarchyProblem,
              solution: HierarchySolution, rows: GuardRows, top: TopLevel | None) -> Landing:
        """``q ⊕ Δq``, the top level refined and the clearances checked (:func:`guard.land`)."""
        guarded = ctx.avoid and self.safeguards.guard
        pairs = ((ctx.observers, ctx.obstacles)
                 if guarded and len(ctx.observers) and len(ctx.obstacles) else None)
        guard = self._guard_kernel(*pairs) if pairs is not None else None

        def integrate(dq: np.ndarray) -> np.ndarray:
            q_next = self.robot.integrate(ctx.q, dq)
            return self.refiner(top, q_next, dq, pairs, guard) if top is not None else q_next

        def solve(p: HierarchyProblem) -> HierarchySolution:
            return self.solver.solve_problem(p, trusted=True)

        return land(ctx, problem, solution, rows, integrate, solve,
                    obstacles=pairs is not None, self_pairs=guarded and ctx.avoids_itself)

    def _guard_kernel(self, oset: ObserverSet, batch: ObstacleBatch) -> Any:
        """:func:`smoothik.guard.guard_kernel` of these (cached) observers and obstacles, made
        once for them."""
        cached = self._guard
        if cached is None or cached[0] is not oset or cached[1] is not batch:
            cached = (oset, batch, guard_kernel(oset, batch))
            self._guard = cached
        return cached[2]

    def _observers(self, observers: Sequence[Observer]) -> ObserverSet:
        cached = self._observer_set
        if cached is None or not _same_objects(cached.observers, observers):
            cached = ObserverSet.from_observers(self.robot, tuple(observers))
            self._observer_set = cached
        return cached

    def _obstacles(self, obstacles: Sequence[Obstacle] | Obstacle) -> ObstacleBatch:
        cached = self._obstacle_batch
        if (cached is not None and isinstance(obstacles, tuple | list)
                and _same_objects(cached.obstacles, obstacles)):
            return cached  # the very objects validated when they were packed
        cached = ObstacleBatch(validate_obstacles(obstacles), core=self.solver.core)
        self._obstacle_batch = cached
        return cached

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
        every task error is below ``tol``; returns the trajectory and the final task errors.

        Args:
            q: (nq,) the start configuration.
            levels: the user's levels, highest priority first.
            obstacles: the obstacles (static over the run).
            observers: the observers on the robot.
            max_iterations: the most updates run.
            tol: step and error tolerance [rad or m].
            self_collision: pairs of body parts kept apart (:class:`~smoothik.SelfCollision`).

        Returns:
            The :class:`SolveResult`.
        """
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
        oset, batch = self._observers(observers), self._obstacles(obstacles)
        clearance.append(observe_at(oset, self.robot, q, batch).min_clearance()
                         if len(oset) and len(batch) else float("inf"))
        self_clearance.append(self_collision.distances(self.robot, q, core=self.solver.core)
                              .min_clearance
                              if self_collision is not None else float("inf"))
        return SolveResult(q, tuple(trajectory), errors, len(trajectory) - 1, converged, last,
                           tuple(clearance), tuple(self_clearance))


def _same_objects(cached: Sequence[object], given: Sequence[object]) -> bool:
    """Whether ``given`` holds the very objects of ``cached``, in order (identity, not value:
    frozen inputs, so the same objects mean the same data)."""
    # The same tuple passed again is the usual case; else map(operator.is_): the comparison
    # loop in C, about a fifth of a generator's time.
    return cached is given or (len(cached) == len(given)
                               and all(map(operator.is_, cached, given)))


def _failed(ctx: UpdateContext, corrected: tuple[EffectorCorrection, ...],
            failure: SolverError, timings: dict[str, float]) -> StepResult:
    """The result of an update whose solve failed (``Safeguards(on_failure="keep")``): the
    input configuration, flagged."""
    return StepResult(ctx.q.copy(), np.zeros(ctx.kin.robot.nv), None, None, None, (),
                      corrected, ctx.state.distances, np.full(len(ctx.levels), np.nan),
                      timings, ok=False, failure=failure, outside_limits=ctx.outside_limits,
                      self_distances=ctx.self_distances)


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
