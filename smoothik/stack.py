"""The user's levels as rows, and the correction of their position effectors.

:func:`build_stack` turns ``Level`` objects into :class:`~smoothik.problem.LevelRows` for
:mod:`smoothik.hierarchy`; :func:`correct_effectors` is pass 1's correction (docs/design.md §4.2):
the asked displacement of every position effector is corrected against the obstacles.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from smoothik import core as _core_switch
from smoothik.correction import (
    STATES,
    Correction,
    OverlapRule,
    correct_checked,
    correct_on,
    law_code,
)
from smoothik.errors import EmptyStack, InvalidInput, ShapeMismatch
from smoothik.geometry import MovingObstacle, Obstacle, ObstacleBatch
from smoothik.geometry.checks import readonly
from smoothik.problem import LevelRows
from smoothik.records import frozen_record
from smoothik.robot import Kinematics, Robot
from smoothik.tasks.base import Level, Task
from smoothik.tasks.specs import task_spec
from smoothik.viscosity import ViscosityLaw


@dataclass(frozen=True)
class EffectorRef:
    """Where a position effector sits in the stack: level, first row, world point [m]."""

    task: Task
    level: int
    row: int
    point: np.ndarray


@dataclass(frozen=True)
class Stack:
    """The rows of the user's levels (highest first), the effectors they contain, and each
    level's task errors ``e(q)`` stacked (the rows' ``A`` is their Jacobian)."""

    levels: tuple[LevelRows, ...]
    effectors: tuple[EffectorRef, ...]
    errors: tuple[np.ndarray, ...] = ()


def validate_levels(levels: Sequence[Level]) -> tuple[Level, ...]:
    """The levels as a tuple; raises :class:`InvalidInput` / :class:`EmptyStack`."""
    if isinstance(levels, Level):
        levels = (levels,)
    items = tuple(levels)
    for lv in items:
        if not isinstance(lv, Level):
            raise InvalidInput("levels", lv, "smoothik.Level objects (Level([task, ...]))")
    if not items or all(not lv.tasks for lv in items):
        raise EmptyStack(items)
    return items


def validate_obstacles(obstacles: Sequence[Obstacle] | Obstacle) -> tuple[Obstacle, ...]:
    """The obstacles as a tuple; raises :class:`InvalidInput` on anything else.

    A :class:`~smoothik.MovingObstacle` must be resolved first with ``.at(t)``.
    """
    if isinstance(obstacles, Obstacle):
        return (obstacles,)
    items = tuple(obstacles)
    for o in items:
        if isinstance(o, MovingObstacle):
            raise InvalidInput("obstacles", o, "static obstacles: call .at(t) on a moving one")
        if not isinstance(o, Obstacle):
            raise InvalidInput("obstacles", o, "Sphere, Capsule, Cylinder or HalfSpace objects")
    return items


def build_stack(levels: Sequence[Level], kin: Kinematics) -> Stack:
    """Rows of every task at the configuration of ``kin``, stacked level by level.

    With ``kin.core == "compiled"`` smoothik's own tasks' rows come from one call into the
    compiled core (:func:`_compiled_stack`); the reference is :func:`reference_stack`.
    """
    if kin.core == "compiled":
        return _compiled_stack(levels, kin)
    return reference_stack(levels, kin)


def _compiled_stack(levels: Sequence[Level], kin: Kinematics) -> Stack:
    """:func:`reference_stack` by :func:`smoothik._core.stack_rows`: each own task as its
    :class:`~smoothik.tasks.specs.task_spec`, any other task's rows from its own methods (and
    copied in place); equal to the reference bit for bit on the same kinematics
    (tests/test_stack_rows.py)."""
    data = kin.data  # checks that kin is current
    # (task, level, row, point) of every effector in stack order.
    effectors: list[tuple[Task, int, int, Any]] = []
    items = [level_items(level, kin, k, effectors) for k, level in enumerate(levels)]
    rows_of_levels, points = _core_switch.extension().stack_rows(
        items, data.J, kin.placements, kin._com, kin._com_jacobian, kin.q)
    refs = []
    n = 0  # the core's points, one per spec effector
    for task, k, row, point in effectors:
        if isinstance(point, _SpecPoint):
            # A point off the frame's origin as the reference computes it (t + R p: NumPy's
            # order of the sums), so that pass 1's corrections see the same bits.
            point = (points[n] if point.local is None
                     else kin.point_position(point.frame, point.local))
            n += 1
        refs.append(frozen_record(EffectorRef, {"task": task, "level": k, "row": row,
                                                "point": point}))
    return frozen_record(Stack, {
        "levels": tuple([frozen_record(LevelRows, {"A": A, "b": b, "w": w})
                         for A, b, w, _ in rows_of_levels]),
        "effectors": tuple(refs), "errors": tuple([e for *_, e in rows_of_levels])})


@dataclass(frozen=True)
class _SpecPoint:
    """Where a TaskSpec's effector point comes from: the core (``local`` None: the frame's
    origin), or the frame's placement and ``local`` [m]."""

    frame: int
    local: np.ndarray | None


def level_items(level: Level, kin: Kinematics, k: int = 0,
                effectors: list[tuple[Task, int, int, Any]] | None = None) -> Sequence[Any]:
    """A level's tasks for :func:`smoothik._core.stack_rows`: each own task's
    :func:`~smoothik.tasks.specs.task_spec`, any other task's rows ``(A, b, w, e)`` from its
    own :meth:`~smoothik.tasks.base.Task.compute_rows`.  Appends ``(task, k, row, point)`` to
    ``effectors`` for every effector (``point`` a :class:`_SpecPoint` for a spec's).

    A level whose tasks all have specs gives the same items at every update: they are made
    once per level object and robot (:func:`_spec_plan`)."""
    robot = kin.robot
    plan = _spec_plan(level, robot)
    if plan is not None:
        items_of_specs, spec_effectors = plan
        if effectors is not None:
            effectors.extend([(task, k, row, point) for task, row, point in spec_effectors])
        return items_of_specs
    row = 0
    items: list[Any] = []
    for task in level.tasks:
        spec = task_spec(task, robot)
        if spec is None:
            rows = task.compute_rows(kin)
            error = (rows.error if rows.error is not None
                     else np.asarray(task.compute_error(kin), dtype=float))
            m = rows.b.size
            A = np.ascontiguousarray(rows.A, dtype=float)
            if A.shape != (m, robot.nv) or np.shape(error) != (m,):
                # A compute_rows of the task's own: named here, as the solver would name it.
                raise ShapeMismatch(f"rows of task {task.name!r}",
                                    {"A": A.shape, "b": rows.b.shape, "error": np.shape(error)},
                                    f"A (m, nv={robot.nv}), b and its error (m,)")
            items.append((A, np.ascontiguousarray(rows.b, dtype=float),
                          np.ascontiguousarray(np.broadcast_to(rows.w, (m,)), dtype=float),
                          np.ascontiguousarray(error, dtype=float)))
            if rows.effector is not None and effectors is not None:
                effectors.append((task, k, row + rows.effector.row, rows.effector.point))
        else:
            m = spec.rows
            items.append(spec)
            if spec.effector and effectors is not None:
                local = getattr(task, "local_point", None)
                effectors.append((task, k, row, _SpecPoint(
                    spec.frame, local if local is not None and local.any() else None)))
        row += m
    return items


_SpecPlan = tuple[tuple[Any, ...], tuple[tuple[Task, int, "_SpecPoint"], ...]]


def _spec_plan(level: Level, robot: Robot) -> _SpecPlan | None:
    """The specs of a level whose tasks all have one, and its effectors ``(task, row,
    point)``; None when a task gives its own rows.  Made once per level object and robot
    (kept on the level: frozen, its tasks fixed; a moved target is a new task, so a new
    level)."""
    cached = level.__dict__.get("_plan")
    if cached is not None and cached[0] is robot:
        return cached[1]
    specs = [task_spec(task, robot) for task in level.tasks]
    plan: _SpecPlan | None = None
    if all(spec is not None for spec in specs):
        row = 0
        spec_effectors: list[tuple[Task, int, _SpecPoint]] = []
        for task, spec in zip(level.tasks, specs, strict=True):
            if spec.effector:
                local = getattr(task, "local_point", None)
                spec_effectors.append((task, row, _SpecPoint(
                    spec.frame, local if local is not None and local.any() else None)))
            row += spec.rows
        plan = (tuple(specs), tuple(spec_effectors))
    object.__setattr__(level, "_plan", (robot, plan))  # frozen: a derived, constant field
    return plan


def reference_stack(levels: Sequence[Level], kin: Kinematics) -> Stack:
    """Rows of every task at the configuration of ``kin``, stacked level by level, each task's
    from its own :meth:`~smoothik.tasks.base.Task.compute_rows` (the Python reference)."""
    rows_of_levels = []
    errors = []
    effectors = []
    for k, level in enumerate(levels):
        A_parts, b_parts, w_parts, e_parts = [], [], [], []
        row = 0
        for task in level.tasks:
            rows = task.compute_rows(kin)
            if rows.effector is not None:
                effectors.append(EffectorRef(task, k, row + rows.effector.row, rows.effector.point))
            A_parts.append(rows.A)
            b_parts.append(rows.b)
            w_parts.append(rows.w)
            # A task overriding compute_rows may not say its error: asked for, then.
            e_parts.append(rows.error if rows.error is not None
                           else np.asarray(task.compute_error(kin), dtype=float))
            row += rows.b.size
        if len(A_parts) == 1:  # a level of one task: its rows as they are (C order for the core)
            rows_of_levels.append(LevelRows(np.ascontiguousarray(A_parts[0]), b_parts[0],
                                            w_parts[0]))
            errors.append(e_parts[0])
        elif A_parts:
            rows_of_levels.append(LevelRows(np.vstack(A_parts), np.concatenate(b_parts),
                                            np.concatenate(w_parts)))
            errors.append(np.concatenate(e_parts))
        else:
            rows_of_levels.append(LevelRows.empty(kin.robot.nv))
            errors.append(np.zeros(0))
    return Stack(tuple(rows_of_levels), tuple(effectors), tuple(errors))


def _outcome(result: Correction) -> tuple[str, np.ndarray]:
    return result.state, result.delta


@dataclass(frozen=True)
class EffectorCorrection:
    """What pass 1 did to one position effector: asked and corrected displacement [m]."""

    task: str
    state: str  # "free" | "zone" | "hard"
    asked: np.ndarray
    corrected: np.ndarray


def correct_effectors(
    stack: Stack, obstacles: ObstacleBatch, law: ViscosityLaw, hard_only: bool,
    overlap: OverlapRule = "bounded",
) -> tuple[Stack, tuple[EffectorCorrection, ...]]:
    """Pass 1: correct every effector's asked displacement against the obstacles
    (docs/design.md §3).

    Effectors are points (radius 0): a goal inside an obstacle is pushed onto its surface, a
    goal inside a smooth zone has its approach damped.  Returns the stack with corrected
    right-hand sides, and one record per effector that was changed.  ``overlap`` is the
    overlap rule of :func:`smoothik.correction.correct`.
    """
    if not stack.effectors or not len(obstacles):
        return stack, ()
    points = np.array([e.point for e in stack.effectors])
    asked = np.array([stack.levels[e.level].b[e.row : e.row + 3] for e in stack.effectors])
    zones = obstacles.zones
    code = law_code(law, hard_only)
    # (effector, state, corrected displacement) of the effectors that may have changed.
    outcomes: list[tuple[int, str, np.ndarray]]
    if obstacles.native_kernel is not None and code is not None:
        # Every effector in one call; a point needing the bounded rule's projection (state
        # -1) is corrected by the reference from the distances the call measured.
        states, deltas, d0, d1, n1 = _core_switch.extension().correct_points(
            obstacles.native_kernel, points, asked, zones, code, hard_only, overlap == "paper")
        outcomes = []
        for i, s in enumerate(states.tolist()):
            if s > 0:  # 0: free, left as asked
                outcomes.append((i, STATES[s], readonly(deltas[i])))
            elif s < 0:
                outcomes.append((i, *_outcome(correct_checked(
                    asked[i], d0[i], d1[i], n1[i], zones, law, hard_only=hard_only,
                    overlap=overlap))))
    else:
        d0, _ = obstacles.sphere_distances(points)
        d1, n1 = obstacles.sphere_distances(points + asked)
        outcomes = [(i, *_outcome(correct_on(obstacles.core, asked[i], d0[i], d1[i], n1[i],
                                             zones, law, hard_only=hard_only, overlap=overlap)))
                    for i in range(len(stack.effectors))]
    b_new: list[np.ndarray] = []  # the targets copied at the first correction (most have none)
    records = []
    for i, state, delta in outcomes:
        if state != "free":
            eff = stack.effectors[i]
            if not b_new:
                b_new = [level.b.copy() for level in stack.levels]
            b_new[eff.level][eff.row : eff.row + 3] = delta
            records.append(EffectorCorrection(eff.task.name, state, asked[i], delta))
    if not records:
        return stack, ()
    corrected = tuple(level.with_target(b) for level, b in zip(stack.levels, b_new, strict=True))
    return frozen_record(Stack, {"levels": corrected, "effectors": stack.effectors,
                                 "errors": stack.errors}), tuple(records)
