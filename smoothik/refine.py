"""Refinement of the highest user level after integrating (beyond the paper).

A step ``Δq`` is solved at first order: the highest level's error was meant to become
``e(q) + J(q) Δq``, and integration misses that by ``O(|Δq|²)`` — a "fixed" foot drifts a
little at every update. :class:`Refiner` corrects it with one Newton step at the new
configuration ``q'``: ``δ`` solves ``J(q') δ = e_meant − e(q')`` (damped least squares within
the joint bounds at ``q'``, and within the guard rows there) and ``q' ← q' ⊕ δ``.
Switched by :attr:`smoothik.Safeguards.refine_top_level`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from smoothik import core as _core_switch
from smoothik.geometry import ObstacleBatch
from smoothik.guard import approach_limits
from smoothik.hierarchy import HierarchySolver
from smoothik.limits import JointLimits
from smoothik.observers import ObserverSet, observe
from smoothik.problem import HierarchyProblem, LevelRows, LinearInequalities
from smoothik.records import frozen_record
from smoothik.robot import Kinematics, Robot
from smoothik.stack import Stack, level_items
from smoothik.tasks.base import Level

__all__ = ["Refiner", "TopLevel"]

# A miss below this [m or rad] is rounding: no correction is solved.
_MISS_TOL = 1e-12


@dataclass(frozen=True)
class TopLevel:
    """The highest user level with its stacked error and Jacobian at the update's ``q``.

    Attributes:
        level: the level.
        error: its tasks' errors, stacked [m or rad].
        jacobian: their Jacobians, stacked (m, nv).
    """

    level: Level
    error: np.ndarray
    jacobian: np.ndarray

    @classmethod
    def highest(cls, levels: Sequence[Level], stack: Stack) -> TopLevel:
        """The highest level with tasks (empty levels are skipped, as the solver does), its
        error and Jacobian read from the rows pass 1 was built from (``A = J``)."""
        k = next(k for k, lv in enumerate(levels) if lv.tasks)  # validate_levels: one has
        return frozen_record(cls, {"level": levels[k], "error": stack.errors[k],
                                   "jacobian": stack.levels[k].A})


@dataclass(frozen=True)
class Refiner:
    """One Newton step on the highest user level after integrating.

    Attributes:
        robot: the robot.
        limits: its joint limits and step bounds.
        solver: the level solver.
        damping: Tikhonov damping of the correction [1/(unit of Δq)²].
    """

    robot: Robot
    limits: JointLimits
    solver: HierarchySolver
    damping: float

    def __call__(self, top: TopLevel, q_next: np.ndarray, dq: np.ndarray,
                 pairs: tuple[ObserverSet, ObstacleBatch] | None = None,
                 guard: Any = None) -> np.ndarray:
        """``q_next`` corrected so that ``top`` ends where ``dq`` meant it to.

        Args:
            top: the highest level at the update's ``q``.
            q_next: ``q ⊕ dq``.
            dq: the step applied [rad or m].
            pairs: the observers and obstacles whose guard rows the correction keeps too
                (None: no guard).
            guard: :func:`smoothik.guard.guard_kernel` of ``pairs`` (the compiled core then
                makes their rows in C++, where it can; None: through :meth:`_guard`).

        Returns:
            The corrected configuration (``q_next`` itself when the miss is rounding).
        """
        meant = top.error + top.jacobian @ dq
        core = self.solver.core
        kin_next = self.robot.compute_kinematics(q_next, with_com=top.level.needs_com,
                                               validate=False, core=core)
        if core == "compiled":
            delta = self._compiled(top, kin_next, meant, pairs, guard)
            if delta is None:
                return q_next
            if isinstance(delta, np.ndarray):
                return self.robot.integrate(q_next, delta)
            # False: the solve needs the Python path (below), which decides it the same way.
        return self._step_by_step(top, kin_next, meant, pairs)

    def _compiled(self, top: TopLevel, kin_next: Kinematics, meant: np.ndarray,
                  pairs: tuple[ObserverSet, ObstacleBatch] | None,
                  guard: Any = None) -> np.ndarray | bool | None:
        """The correction by :func:`smoothik._core.refine_step`: the level's rows and miss, the
        bounds at ``q'``, the guard rows (by ``guard`` in C++ where it can, else by
        :meth:`_guard`) and the one-level solve in one call, on the very arrays
        :meth:`_step_by_step` would build (the same bits).  None when the miss is rounding,
        False when the solve needs the Python path (its validation or the Python chain)."""
        limits, solver, q_next = self.limits, self.solver, kin_next.q
        inequalities_of = None
        if pairs is not None:
            def inequalities_of(lower: np.ndarray, upper: np.ndarray
                                ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
                rows = self._guard(kin_next, pairs, lower, upper)
                return None if rows is None else (rows.matrix, rows.lower, rows.upper)

        data = kin_next.data
        return _core_switch.extension().refine_step(
            level_items(top.level, kin_next), data.J, kin_next.placements, kin_next._com,
            kin_next._com_jacobian, q_next, meant, _MISS_TOL, limits.idx_q, limits.idx_v,
            limits.lower_q, limits.upper_q, limits.max_step, self.damping, inequalities_of,
            solver.rank_tol, solver.eps_abs, solver.max_iter,
            guard if inequalities_of is not None else None)

    def _step_by_step(self, top: TopLevel, kin_next: Kinematics, meant: np.ndarray,
                      pairs: tuple[ObserverSet, ObstacleBatch] | None) -> np.ndarray:
        """The correction piece by piece: the reference (``core="python"``), and the compiled
        core's path for a solve :meth:`_compiled` hands back."""
        q_next = kin_next.q
        # Errors and Jacobians together (a pose task shares its rotation error between them);
        # only a miss below rounding leaves the Jacobians unused.
        if self.solver.core == "compiled":  # the level's rows and the miss in one call
            data = kin_next.data
            rows = _core_switch.extension().refine_rows(
                level_items(top.level, kin_next), data.J, kin_next.placements, kin_next._com,
                kin_next._com_jacobian, q_next, meant, _MISS_TOL)
            if rows is None:
                return q_next
            A, miss = rows
            lower, upper, n_outside = self.limits.bounds_and_outside(q_next, 0.0)
        else:
            pairs_of_rows = [t.error_and_jacobian(kin_next) for t in top.level.tasks]
            miss = meant - np.concatenate([e for e, _ in pairs_of_rows])
            if float(np.max(np.abs(miss), initial=0.0)) < _MISS_TOL:
                return q_next
            A = np.vstack([J for _, J in pairs_of_rows])
            lower, upper = self.limits.bounds(q_next)
            n_outside = 1  # found below
        # A joint still outside its limits at q' is being brought back at the step bound
        # already (Safeguards.outside_limits="recover"): the correction may not move it by
        # another step.
        if n_outside:
            outside = self.limits.outside_v(q_next)
            lower[outside] = upper[outside] = 0.0
        inequalities = None if pairs is None else self._guard(kin_next, pairs, lower, upper)
        problem = HierarchyProblem((LevelRows(A, miss),), lower, upper, self.damping,
                                   inequalities)
        # Trusted: rows of checked tasks, the joint bounds, the IK's damping and guard rows.
        delta = self.solver.solve_problem(problem, trusted=True).x
        return self.robot.integrate(q_next, delta)

    @staticmethod
    def _guard(kin_next: Kinematics, pairs: tuple[ObserverSet, ObstacleBatch],
               lower: np.ndarray, upper: np.ndarray) -> LinearInequalities | None:
        """The guard rows at ``q'``: the correction may not push an observer in either; held
        at the correction's start point (``0`` clipped into the bounds)."""
        oset, batch = pairs
        inequalities = approach_limits(oset, kin_next, observe(oset, kin_next, batch), batch)
        if inequalities is not None:
            inequalities = inequalities.held_at(np.minimum(np.maximum(0.0, lower), upper))
        return inequalities
