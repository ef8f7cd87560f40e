"""Tasks: each yields rows ``A Δq ≈ b`` (weighted) for its priority level."""

from smoothik.tasks.base import Effector, Level, Task, TaskRows
from smoothik.tasks.com import CoMTask
from smoothik.tasks.frame import FrameTask, OrientationTask, PositionTask
from smoothik.tasks.posture import JointTask, PostureTask

__all__ = [
    "CoMTask",
    "Effector",
    "FrameTask",
    "JointTask",
    "Level",
    "OrientationTask",
    "PositionTask",
    "PostureTask",
    "Task",
    "TaskRows",
]
