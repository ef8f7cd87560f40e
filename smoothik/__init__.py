"""smoothik — hierarchical inverse kinematics that keeps articulated bodies out of obstacles
smoothly (progressive Cartesian inequality constraints, two-pass prioritized IK).

Quick start::

    import smoothik as sik
    robot = sik.load_robot("chain15")
    ik = sik.IK(robot, mode="progressive")
    levels = [sik.Level([sik.PositionTask("tip", [0.3, 0.4, 0.0])])]
    result = ik.step(robot.q0, levels, obstacles=[sik.Sphere([0.8, 0.2, 0], 0.15, zone=0.1)])
"""

from smoothik import batch, errors, viscosity
from smoothik.collision import observers_from_collision
from smoothik.correction import correct_displacement
from smoothik.geometry import (
    Capsule,
    Cylinder,
    HalfSpace,
    MovingObstacle,
    Obstacle,
    Sphere,
    moving,
)
from smoothik.hierarchy import HierarchySolution, HierarchySolver, solve_hierarchy
from smoothik.observers import Observer
from smoothik.options import Avoidance, Safeguards, SolverOptions
from smoothik.problem import HierarchyProblem, LevelRows, LinearInequalities
from smoothik.promotion import Promotion
from smoothik.robot import Kinematics, Robot, load_robot
from smoothik.selfcollision import SelfCollision, SelfDistances
from smoothik.tasks import (
    CoMTask,
    FrameTask,
    JointTask,
    Level,
    OrientationTask,
    PositionTask,
    PostureTask,
    Task,
)
from smoothik.two_pass import IK, MODES, SolveResult, StepResult

__version__ = "0.1.0"


def __getattr__(name: str) -> object:
    # ``sik.viz`` on first use: the viewer's module (and meshcat, when it draws) is imported
    # only by those who ask for it.
    if name == "viz":
        import importlib

        return importlib.import_module("smoothik.viz")
    raise AttributeError(f"module 'smoothik' has no attribute {name!r}")


__all__ = [
    "IK",
    "MODES",
    "Avoidance",
    "Capsule",
    "CoMTask",
    "Cylinder",
    "FrameTask",
    "HalfSpace",
    "HierarchyProblem",
    "HierarchySolution",
    "HierarchySolver",
    "JointTask",
    "Kinematics",
    "Level",
    "LevelRows",
    "LinearInequalities",
    "MovingObstacle",
    "Observer",
    "Obstacle",
    "OrientationTask",
    "PositionTask",
    "PostureTask",
    "Promotion",
    "Robot",
    "Safeguards",
    "SelfCollision",
    "SelfDistances",
    "SolveResult",
    "SolverOptions",
    "Sphere",
    "StepResult",
    "Task",
    "batch",
    "correct_displacement",
    "errors",
    "load_robot",
    "moving",
    "observers_from_collision",
    "solve_hierarchy",
    "viscosity",
]
