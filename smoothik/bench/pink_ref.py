"""The reference of ``talos-vs-pink``: the same tasks as ONE weighted problem in pink.

pink (``pin-pink``, the ``bench`` extra) solves one QP per update: the sum of every task's
weighted squared first-order error plus damping, under configuration and step limits.  The
smoothik levels of a scene are translated task by task, with one cost per level (higher levels
weigh more), and stepped exactly as smoothik steps them:

* ``dt = 1`` so that pink's velocity *is* the update ``Δq``; every task has smoothik's gain;
* a task with a maximum step (the hand's ``PositionTask``, the ``CoMTask``) is given, each
  update, an intermediate target at ``max_step / gain`` from the current point, so that pink
  asks the same clamped displacement ``clamp(−gain·e, max_step)`` as smoothik;
* limits: the joint limits (``ConfigurationLimit`` with gain 1, i.e. ``Δq ∈ [lo − q, hi − q]``
  as in smoothik) and the same bound ``|Δq_i| ≤ max_joint_step`` on every tangent component.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import pinocchio as pin

from smoothik.errors import InvalidInput
from smoothik.scenes.base import SceneSetup
from smoothik.tasks import CoMTask, FrameTask, Level, PositionTask, PostureTask
from smoothik.tasks.com import _AXES

#: pink solvers compared (names of qpsolvers backends).
PINK_SOLVERS = ("daqp", "proxqp")
#: Cost of each level's tasks in pink [cost]/[m] or [cost]/[rad], highest priority first.
DEFAULT_LEVEL_COSTS = (100.0, 10.0, 1.0, 1e-2)
#: Tikhonov damping of pink's QP (smoothik's default level damping).
PINK_DAMPING = 1e-6


def pink_available() -> bool:
    """True when ``pink`` (``pip install pin-pink``) can be imported."""
    try:
        import pink  # noqa: F401
    except ImportError:
        return False
    return True


def _step_limit_class() -> type:
    from pink.limits import Limit

    class StepLimit(Limit):
        """``−s ≤ Δq ≤ s`` on every tangent component (smoothik's ``max_joint_step``)."""

        def __init__(self, nv: int, max_step: float | np.ndarray) -> None:
            step = np.broadcast_to(np.asarray(max_step, dtype=float), (nv,))
            keep = np.isfinite(step)
            eye = np.eye(nv)[keep]
            self.G = np.vstack([eye, -eye])
            self.h = np.concatenate([step[keep], step[keep]])

        def compute_qp_inequalities(self, configuration: Any,
                                    dt: float) -> tuple[np.ndarray, np.ndarray]:
            return self.G, self.h

    return StepLimit


class PinkRunner:
    """Replays ``setup``'s levels as one weighted pink problem for ``steps`` updates.

    Calling the runner does one run from ``setup.q0`` and returns the wall time of each update
    [s]: intermediate targets, ``solve_ik`` (which builds the QP from the kinematics) and
    ``integrate_inplace`` (which integrates and recomputes the kinematics for the next update).
    """

    def __init__(self, setup: SceneSetup, solver: str, steps: int,
                 level_costs: Sequence[float] = DEFAULT_LEVEL_COSTS) -> None:
        import pink
        from pink.limits import ConfigurationLimit

        self._pink = pink
        self.setup = setup
        self.solver = solver
        self.steps = steps
        robot = setup.robot
        self.model = robot.model
        self.data = robot.model.createData()
        levels = setup.levels(0, setup.q0)
        if len(level_costs) < len(levels):
            raise InvalidInput("level_costs", level_costs, f"{len(levels)} costs, one per level")
        self.tasks: list[Any] = []
        self._carrots: list[tuple[Any, Any]] = []  # (smoothik task, pink task) with max_step
        for level, cost in zip(levels, level_costs, strict=False):
            for task in level.tasks:
                self.tasks.append(self._translate(task, float(cost)))
        max_step = setup.ik_options.get("max_joint_step")
        self.limits: list[Any] = [ConfigurationLimit(self.model, config_limit_gain=1.0)]
        if max_step is not None:
            self.limits.append(_step_limit_class()(robot.nv, max_step))
        self.trajectory: list[np.ndarray] = []

    def _translate(self, task: Any, cost: float) -> Any:
        tasks = self._pink.tasks
        if isinstance(task, FrameTask):
            pt = tasks.FrameTask(task.frame, position_cost=cost, orientation_cost=cost,
                                 gain=task.gain)
            pt.set_target(task.target)
            return pt
        if isinstance(task, PositionTask):
            if np.any(task.local_point != 0.0):
                raise InvalidInput("task.local_point", task.local_point,
                                   "the frame origin (pink tracks frames)")
            pt = tasks.FrameTask(task.frame, position_cost=cost, orientation_cost=0.0,
                                 gain=task.gain)
            self._carrots.append((task, pt))
            return pt
        if isinstance(task, CoMTask):
            axes_cost = np.zeros(3)
            axes_cost[list(_AXES[task.axes])] = cost
            pt = tasks.ComTask(cost=axes_cost, gain=task.gain)
            com = pin.centerOfMass(self.model, self.data, self.setup.q0)
            goal = self._goal_on_axes(task, com)
            if task.gain * float(np.linalg.norm(goal)) > task.max_step:
                self._carrots.append((task, pt))  # the clamp acts: a moving target
            else:
                pt.set_target(com + goal)  # never clamped: a fixed target, no extra CoM pass
            return pt
        if isinstance(task, PostureTask):
            pt = tasks.PostureTask(cost=cost, gain=task.gain)
            pt.set_target(np.asarray(task.q_ref, dtype=float))
            return pt
        raise InvalidInput("task", task, "FrameTask, PositionTask, CoMTask or PostureTask")

    @staticmethod
    def _goal_on_axes(task: CoMTask, com: np.ndarray) -> np.ndarray:
        goal = np.asarray(task.target, dtype=float) - com
        goal[[i for i in range(3) if i not in _AXES[task.axes]]] = 0.0
        return goal

    def _set_carrots(self, configuration: Any) -> None:
        """Intermediate targets at ``max_step / gain`` from the current points."""
        pin_data = configuration.data
        for task, pt in self._carrots:
            if isinstance(task, PositionTask):
                now = configuration.get_transform_frame_to_world(task.frame)
                goal = np.asarray(task.target, dtype=float) - now.translation
                reach = task.max_step / task.gain
                norm = float(np.linalg.norm(goal))
                target = now.copy()
                target.translation = now.translation + (goal * (reach / norm)
                                                        if norm > reach else goal)
                pt.set_target(target)
            else:  # CoMTask: one more CoM pass, only when the clamp acts
                com = pin.centerOfMass(self.model, pin_data, configuration.q)
                goal = self._goal_on_axes(task, com)
                reach = task.max_step / task.gain
                norm = float(np.linalg.norm(goal))
                pt.set_target(com + (goal * (reach / norm) if norm > reach else goal))

    def __call__(self) -> np.ndarray:
        # pink logs a warning per joint a rounding error outside its limits (daqp lands ~1e-5
        # past them); silenced while it runs, measured instead (``limit_violation``).
        previous = logging.root.manager.disable
        logging.disable(logging.WARNING)
        try:
            return self._run()
        finally:
            logging.disable(previous)

    def _run(self) -> np.ndarray:
        pink = self._pink
        configuration = pink.Configuration(self.model, self.data, self.setup.q0.copy())
        times = np.empty(self.steps)
        trajectory = [configuration.q.copy()]
        for i in range(self.steps):
            t0 = time.perf_counter()
            self._set_carrots(configuration)
            v = pink.solve_ik(configuration, self.tasks, 1.0, solver=self.solver,
                              damping=PINK_DAMPING, limits=self.limits, safety_break=False)
            configuration.integrate_inplace(v, 1.0)
            times[i] = time.perf_counter() - t0
            trajectory.append(configuration.q.copy())
        self.trajectory = trajectory
        return times


def level_costs_for(levels: Sequence[Level]) -> tuple[float, ...]:
    """:data:`DEFAULT_LEVEL_COSTS`, extended by factors of 10 downward for deeper stacks."""
    costs = list(DEFAULT_LEVEL_COSTS)
    while len(costs) < len(levels):
        costs.append(costs[-1] * 0.1)
    return tuple(costs)


__all__ = ["DEFAULT_LEVEL_COSTS", "PINK_SOLVERS", "PinkRunner", "level_costs_for",
           "pink_available"]
