"""smoothik's own tasks resolved for the compiled core (:func:`smoothik._core.stack_rows`).

A :class:`smoothik._core.TaskSpec` holds what a task reads from the kinematics (its frame and
that frame's support, the centre of mass's axes, the joints' indices) and how its rows'
right-hand side is made (gain, step bounds, weights), so that one call builds the rows of a
whole stack (:func:`smoothik.stack.build_stack`).  It is made once per task object and robot:
tasks are frozen, and a moved target is a new task.

Only the exact classes below get one: a subclass may override ``compute_error``,
``compute_jacobian``, ``asked_step`` or ``effector``, so its rows come from its own methods
(the Python reference).  So do the cases the compiled rows do not cover: a posture on a robot
with a joint that is not a plain revolute or prismatic one (its ``difference`` is not
``q − q_ref``), and any task the reference would refuse (an unknown frame or joint, a
reference of the wrong size): the reference then raises its own error.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from smoothik.errors import SmoothIKError
from smoothik.tasks.com import _AXES, CoMTask
from smoothik.tasks.frame import _IDENTITY, _ORIGIN, FrameTask, OrientationTask, PositionTask
from smoothik.tasks.posture import JointTask, PostureTask

if TYPE_CHECKING:
    from smoothik.robot import Robot
    from smoothik.tasks.base import Task

__all__ = ["task_spec"]

_POSE, _POSITION, _ORIENTATION, _COM, _JOINTS = 0, 1, 2, 3, 4
_NONE_I = np.zeros(0, dtype=np.int64)
_NONE_F = np.zeros(0)
#: Joints whose ``difference(q0, q1)`` is ``q1 − q0`` and whose ``dDifference`` is 1.
_PLAIN_JOINTS = frozenset({
    "JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
    "JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned",
})


def task_spec(task: Task, robot: Robot) -> Any:
    """The task's :class:`smoothik._core.TaskSpec` for ``robot`` (made once per task object),
    or None when its rows must come from its own methods (see the module's docstring)."""
    cached = task.__dict__.get("_spec")
    if cached is not None and cached[0] is robot:
        return cached[1]
    maker = _MAKERS.get(type(task))
    spec = None
    if maker is not None:
        from smoothik import core as _core_switch

        try:
            spec = maker(_core_switch.extension().TaskSpec, task, robot)
        except SmoothIKError:  # an unknown frame or joint: the reference says so, each update
            spec = None
    object.__setattr__(task, "_spec", (robot, spec))  # frozen: a derived, constant field
    return spec


def _frame(make: Any, task: Any, robot: Robot, kind: int, rows: int, *, local: np.ndarray,
           rotation: np.ndarray, position: np.ndarray, max_rotation: float,
           effector: bool) -> Any:
    fid = robot.frame_id(task.frame)
    return make(kind, fid, robot.frame_support(fid), local, rotation, position, task.gain,
                getattr(task, "max_step", 0.0), max_rotation, task._row_weights(rows),
                _NONE_I, _NONE_I, _NONE_F, effector)


def _pose(make: Any, task: FrameTask, robot: Robot) -> Any:
    return _frame(make, task, robot, _POSE, 6, local=_ORIGIN, rotation=task.target.rotation,
                  position=task.target.translation, max_rotation=task.max_rotation_step,
                  effector=True)


def _position(make: Any, task: PositionTask, robot: Robot) -> Any:
    return _frame(make, task, robot, _POSITION, 3, local=task.local_point, rotation=_IDENTITY,
                  position=task.target, max_rotation=0.0, effector=True)


def _orientation(make: Any, task: OrientationTask, robot: Robot) -> Any:
    # Its step bound is max_step [rad]: the kernel clamps an orientation's 3 rows by
    # max_rotation_step.
    return make(_ORIENTATION, robot.frame_id(task.frame), robot.frame_support(
        robot.frame_id(task.frame)), _ORIGIN, task.target_rotation, _ORIGIN, task.gain, 0.0,
        task.max_step, task._row_weights(3), _NONE_I, _NONE_I, _NONE_F, False)


def _com(make: Any, task: CoMTask, robot: Robot) -> Any:
    axes = np.array(_AXES[task.axes], dtype=np.int64)
    return make(_COM, -1, _NONE_F, _ORIGIN, _IDENTITY, task.target, task.gain, task.max_step,
                0.0, task._row_weights(axes.size), axes, _NONE_I, _NONE_F, False)


def _posture(make: Any, task: PostureTask, robot: Robot) -> Any:
    model = robot.model
    if task.q_ref.shape != (robot.nq,):
        return None  # the reference raises InvalidInput
    start = 6 if robot.floating_base else 0
    iq, iv = [], []
    for jid in range(2 if robot.floating_base else 1, model.njoints):
        joint = model.joints[jid]
        if joint.shortname() not in _PLAIN_JOINTS:
            return None
        iq.append(joint.idx_q)
        iv.append(joint.idx_v)
    # The reference's rows are the velocity coordinates start..nv in order.
    order = np.argsort(iv)
    iq_arr = np.array(iq, dtype=np.int64)[order]
    iv_arr = np.array(iv, dtype=np.int64)[order]
    if not np.array_equal(iv_arr, np.arange(start, robot.nv)):
        return None
    return make(_JOINTS, -1, _NONE_F, _ORIGIN, _IDENTITY, _ORIGIN, task.gain, task.max_step,
                0.0, task._row_weights(iv_arr.size), iq_arr, iv_arr, task.q_ref[iq_arr],
                False)


def _joints(make: Any, task: JointTask, robot: Robot) -> Any:
    iq, iv = task._indices(robot)  # raises for an unknown joint or one of several dof
    return make(_JOINTS, -1, _NONE_F, _ORIGIN, _IDENTITY, _ORIGIN, task.gain, task.max_step,
                0.0, task._row_weights(len(iq)), np.array(iq, dtype=np.int64),
                np.array(iv, dtype=np.int64), task.values, False)


_MAKERS: dict[type, Any] = {FrameTask: _pose, PositionTask: _position,
                            OrientationTask: _orientation, CoMTask: _com, PostureTask: _posture,
                            JointTask: _joints}
