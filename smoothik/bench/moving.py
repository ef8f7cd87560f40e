"""Moving targets in a user's own loop, on Talos: the ``moving-targets`` case of the bench.

:class:`TalosTargets` is a whole-body control loop whose targets move at every update: the
feet fixed (level 1), the centre of mass swaying over the feet (2), the right hand on a
circle and the left hand's pose on another (3), the head turning (a joint task) and the
posture (4).  Each update asks for its levels in one of three ways:

* ``"moved"``: the tasks are kept and moved with ``with_target`` (what a user's loop does);
* ``"rebuilt"``: every task and level is built anew from its constructor, as before
  ``with_target`` existed;
* ``"fixed"``: the targets stay where they start (levels built once);
* ``"retargeted"``: as ``moved``, but every ``with_target`` is given the start's targets: the
  solver does exactly the work of ``fixed``, so ``retargeted / fixed`` is the whole cost of
  moving the targets.

``moved`` and ``rebuilt`` ask the same numbers, so they must give the same configurations
(tests/test_moving_targets.py checks it over 200 updates), as must ``retargeted`` and
``fixed``.  :func:`run_moving_targets` times the four, interleaved, and reports
``retargeted / fixed`` and ``moved / rebuilt``.  The time of an
update includes asking for its levels (moving the targets), not only ``IK.step``.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from smoothik.bench.measure import Progress, interleave, update_stats
from smoothik.robot import Robot, load_robot
from smoothik.tasks import CoMTask, FrameTask, JointTask, Level, PositionTask, PostureTask
from smoothik.two_pass import IK

#: Ways of asking for the levels of an update (see the module docstring).
WAYS = ("fixed", "retargeted", "moved", "rebuilt")
#: Period of the targets' motion [updates]; radii of the hands' circles [m]; sway of the CoM
#: [m]; amplitude of the head's turn [rad].
PERIOD = 100
HAND_RADIUS_M, COM_SWAY_M, HEAD_TURN_RAD = 0.06, 0.01, 0.3
RIGHT_HAND, LEFT_HAND = "gripper_right_base_link", "gripper_left_base_link"
FEET = ("left_sole_link", "right_sole_link")
HEAD = "head_1_joint"
MAX_JOINT_STEP_RAD = 0.1


@dataclass(frozen=True)
class Targets:
    """Where every moving target is at one update (world, metres and radians)."""

    right_hand: np.ndarray
    left_hand: pin.SE3
    com: np.ndarray
    head: float


@dataclass
class LoopTasks:
    """The loop's tasks (mutable holder: the ``moved`` way swaps in retargeted tasks)."""

    left_foot: FrameTask
    right_foot: FrameTask
    com: CoMTask
    right_hand: PositionTask
    left_hand: FrameTask
    head: JointTask
    posture: PostureTask

    def levels(self) -> list[Level]:
        """Feet fixed > balance > hands > head and posture."""
        return [Level([self.left_foot, self.right_foot], name="feet fixed"),
                Level([self.com], name="balance"),
                Level([self.right_hand, self.left_hand], name="hands"),
                Level([self.head, self.posture], name="posture")]


class TalosTargets:
    """Talos' loop with moving targets; :meth:`levels` gives an update's levels."""

    def __init__(self, robot: Robot | None = None) -> None:
        self.robot = load_robot("talos") if robot is None else robot
        r = self.robot
        self.q0 = r.q0.copy()
        kin = r.compute_kinematics(self.q0)
        self.feet = [kin.frame_placement(r.frame_id(f)).copy() for f in FEET]
        self.support = 0.5 * (self.feet[0].translation + self.feet[1].translation)
        self.right0 = kin.frame_placement(r.frame_id(RIGHT_HAND)).translation.copy()
        self.left0 = kin.frame_placement(r.frame_id(LEFT_HAND)).copy()
        t0 = self.targets(0)
        self.tasks = self._build(t0)
        self.fixed = self.tasks.levels()
        self._path: dict[int, Targets] = {0: t0}

    def target_at(self, i: int) -> Targets:
        """:meth:`targets` of update ``i``, computed once (the path's cost is the user's, not
        what the bench compares)."""
        t = self._path.get(i)
        if t is None:
            t = self._path[i] = self.targets(i)
        return t

    def targets(self, i: int) -> Targets:
        """The targets at update ``i``: circles in front of the hands, in opposite phase."""
        a = 2.0 * math.pi * i / PERIOD
        circle = np.array([0.10, HAND_RADIUS_M * math.cos(a), HAND_RADIUS_M * math.sin(a)])
        right = self.right0 + circle - [0.0, HAND_RADIUS_M, 0.0]
        left = self.left0.copy()
        left.translation = self.left0.translation + circle * [1.0, -1.0, -1.0] + [
            0.0, HAND_RADIUS_M, 0.0]
        com = self.support + [COM_SWAY_M * math.sin(a), 0.0, 0.0]
        return Targets(right, left, com, HEAD_TURN_RAD * math.sin(a))

    def _build(self, t: Targets) -> LoopTasks:
        return LoopTasks(
            FrameTask(FEET[0], self.feet[0], name="left foot"),
            FrameTask(FEET[1], self.feet[1], name="right foot"),
            CoMTask(t.com, axes="xy", name="centre of mass"),
            PositionTask(RIGHT_HAND, t.right_hand, name="right hand", gain=0.5, max_step=0.02),
            FrameTask(LEFT_HAND, t.left_hand, name="left hand", gain=0.5, max_step=0.02,
                      weight=[1, 1, 1, 0.1, 0.1, 0.1]),
            JointTask([HEAD], [t.head], name="head", gain=0.5),
            PostureTask(self.q0, gain=0.1, name="posture"),
        )

    def levels(self, i: int, way: str) -> list[Level]:
        """The levels of update ``i``, asked for in one of :data:`WAYS`."""
        if way == "fixed":
            return self.fixed
        t = self.target_at(0 if way == "retargeted" else i)
        if way == "rebuilt":
            return self._build(t).levels()
        k = self.tasks  # "moved", "retargeted": the same tasks, new targets
        k.com = k.com.with_target(t.com)
        k.right_hand = k.right_hand.with_target(t.right_hand)
        k.left_hand = k.left_hand.with_target(t.left_hand)
        k.head = k.head.with_target([t.head])
        return k.levels()

    def rebuild_tasks(self) -> None:
        """Back to the tasks of update 0 (before a new run of a way that moves them)."""
        self.tasks = self._build(self.target_at(0))

    def ik(self) -> IK:
        """The IK of the loop (mode ``none``: no obstacle, the cost of the targets alone)."""
        return IK(self.robot, mode="none", max_joint_step=MAX_JOINT_STEP_RAD)


class LoopRunner:
    """One run of the loop, ``steps`` updates from ``q0``; returns each update's time [s]
    (asking for the levels + ``IK.step``).  The IK object lives as long as the runner.

    Runners of several ways may share one :class:`TalosTargets` (its path is computed once);
    the ``moved`` and ``retargeted`` ones restart from the start's tasks on every run.
    """

    def __init__(self, loop: TalosTargets, way: str, steps: int) -> None:
        self.loop, self.way, self.steps = loop, way, steps
        self.ik = loop.ik()
        self.trajectory: list[np.ndarray] = []

    def __call__(self) -> np.ndarray:
        # The ways that swap tasks start from a fresh copy of the loop's tasks every run.
        loop = self.loop
        if self.way in ("moved", "retargeted"):
            loop.rebuild_tasks()
        q = loop.q0.copy()
        trajectory = [q]
        times = np.empty(self.steps)
        for i in range(self.steps):
            t0 = time.perf_counter()
            q = self.ik.step(q, loop.levels(i, self.way)).q
            times[i] = time.perf_counter() - t0
            trajectory.append(q)
        self.trajectory = trajectory
        return times


#: Updates of one run of the case (two periods of the targets' motion).
MOVING_STEPS = 2 * PERIOD


def run_moving_targets(steps: int, repeat: int, warmup: int,
                       progress: Progress | None = None) -> dict[str, Any]:
    """Time the four ways, interleaved; returns their :class:`Stats` and the two ratios.

    Returns:
        ``{"stats": {way: Stats}, "retargeted_over_fixed": float, "moved_over_rebuilt":
        float, "same_answers": bool}``; ``same_answers`` says that ``moved`` visited the
        configurations of ``rebuilt`` and ``retargeted`` those of ``fixed``, bit for bit.
    """
    loop = TalosTargets()
    runners = {way: LoopRunner(loop, way, steps) for way in WAYS}
    times = interleave(runners, repeat, warmup=warmup, progress=progress)
    stats = {way: update_stats(times[way]) for way in WAYS}

    def same(a: str, b: str) -> bool:
        return all(np.array_equal(x, y) for x, y in zip(runners[a].trajectory,
                                                        runners[b].trajectory, strict=True))

    return {
        "stats": stats,
        "retargeted_over_fixed": stats["retargeted"].median / stats["fixed"].median,
        "moved_over_rebuilt": stats["moved"].median / stats["rebuilt"].median,
        "same_answers": same("moved", "rebuilt") and same("retargeted", "fixed"),
        "robot": loop.robot,
    }
