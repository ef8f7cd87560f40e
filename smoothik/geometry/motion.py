"""Moving obstacles (docs/design.md §2: obstacles can move).

An obstacle moves by translation: :class:`MovingObstacle` pairs a shape with a trajectory
``t [s] -> translation [m]``; :func:`obstacle_displacement` reads the translation back from two
placements of the same obstacle.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from numpy.typing import ArrayLike

from smoothik.errors import InvalidInput
from smoothik.geometry.base import OBSTACLE_EXPECTED, FloatArray, Obstacle
from smoothik.geometry.checks import finite_scalar, vector3


@dataclass(frozen=True)
class MovingObstacle:
    """An obstacle translated along a trajectory.

    Args:
        shape: the obstacle at translation zero (world frame).
        trajectory: ``trajectory(t)`` is the translation [m] of ``shape`` at time ``t`` [s].

    Raises:
        InvalidInput: ``shape`` is not an obstacle or ``trajectory`` not callable.
    """

    shape: Obstacle
    trajectory: Callable[[float], ArrayLike]

    def __post_init__(self) -> None:
        if not isinstance(self.shape, Obstacle):
            raise InvalidInput("shape", self.shape, OBSTACLE_EXPECTED)
        if not callable(self.trajectory):
            raise InvalidInput("trajectory", self.trajectory, "a callable t [s] -> offset [m]")

    def at(self, t: float) -> Obstacle:
        """The obstacle at time ``t`` [s]: ``shape.translated(trajectory(t))``."""
        t = finite_scalar(t, "t", minimum=None, unit="s")
        offset = self.trajectory(t)
        return self.shape.translated(vector3(offset, "trajectory(t)"))


def moving(shape: Obstacle, trajectory: Callable[[float], ArrayLike]) -> MovingObstacle:
    """Attach a trajectory ``t [s] -> translation [m]`` to an obstacle."""
    return MovingObstacle(shape, trajectory)


def obstacle_displacement(before: Obstacle, after: Obstacle) -> FloatArray:
    """Translation [m] from ``before`` to ``after``, the same obstacle moved.

    See :meth:`~smoothik.geometry.base.Obstacle.displacement_to`: read off a reference point
    (centre, capsule end ``a``); for a half-space only the part along its normal is defined,
    and returned.

    Raises:
        InvalidInput: the two are not the same kind of obstacle.
    """
    if type(before) is not type(after):
        raise InvalidInput("after", after, f"the same kind of obstacle as {before!r}")
    return before.displacement_to(after)


__all__ = ["MovingObstacle", "moving", "obstacle_displacement"]
