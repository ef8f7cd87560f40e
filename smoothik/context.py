"""What one update knows about the robot and the obstacles at its start, measured once.

:class:`UpdateContext` is built at the start of :meth:`smoothik.IK.step`: the kinematics at
``q``, the joint bounds on ``Δq``, and every observer–obstacle pair (distances, normals,
witness points) and self-collision pair at ``q``. Every stage of the update reads it; none
measures again at ``q``. After landing, :mod:`smoothik.guard` measures once more, at the new
configuration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smoothik.errors import InvalidInput
from smoothik.geometry import ObstacleBatch
from smoothik.observers import ObserverSet, ObserverState, observe, placements
from smoothik.records import frozen_record
from smoothik.robot import Kinematics
from smoothik.selfcollision import SelfCollision, SelfPass
from smoothik.tasks.base import Level

__all__ = ["UpdateContext", "validate_obstacle_motion"]


@dataclass(frozen=True)
class UpdateContext:
    """One update's inputs and everything measured at its start configuration ``q``.

    Attributes:
        q: (nq,) the start configuration.
        kin: kinematics at ``q`` (joint Jacobians, frame placements, the centre of mass when a
            task needs it).
        levels: the user's levels, highest priority first.
        lower: (nv,) lower bounds on ``Δq`` at ``q`` (joint limits, step bounds) [rad or m].
        upper: (nv,) upper bounds on ``Δq``.
        obstacles: the obstacles where they will be when the update lands.
        observers: the observers, resolved against the robot.
        state: every observer–obstacle pair at ``q`` (distances [m], normals, anchors).
        obstacle_motion: (K, 3) displacement of each obstacle over the update [m], or None
            when none moved.
        start_distances: (N, K) observer distances to the obstacles where they were at the
            start of the update [m] (None when no obstacle moved).
        self_pass: the self-collision pairs measured at ``q``, or None.
        avoid: whether the mode avoids obstacles (``"hard"`` or ``"progressive"``).
        hard_only: whether only hard collisions are corrected (``"hard"`` mode).
        outside_limits: names of the joints outside their limits at ``q`` (being brought back).
    """

    q: np.ndarray
    kin: Kinematics
    levels: tuple[Level, ...]
    lower: np.ndarray
    upper: np.ndarray
    obstacles: ObstacleBatch
    observers: ObserverSet
    state: ObserverState
    obstacle_motion: np.ndarray | None
    start_distances: np.ndarray | None
    self_pass: SelfPass | None
    avoid: bool
    hard_only: bool
    outside_limits: tuple[str, ...]

    @classmethod
    def measure(cls, kin: Kinematics, levels: tuple[Level, ...], bounds: tuple[np.ndarray,
                np.ndarray], obstacles: ObstacleBatch, observers: ObserverSet,
                obstacle_motion: np.ndarray | None, self_collision: SelfCollision | None,
                mode: str, outside_limits: tuple[str, ...], core: str = "compiled"
                ) -> UpdateContext:
        """Measure every pair at the configuration of ``kin`` (inputs already validated);
        ``core`` (resolved) chooses the self-collision kernels' implementation."""
        avoid = mode != "none"
        # The compiled core reads the placements itself; the reference reads them once here.
        pairs = bool(len(observers)) and bool(len(obstacles))
        frames = (placements(observers, kin) if pairs and obstacles.native_kernel is None
                  else None)
        state = observe(observers, kin, obstacles, frames)
        start_distances = None
        if avoid and obstacle_motion is not None and len(observers):
            # The same placements, against the obstacles where they were.
            before = ObstacleBatch([o.translated(-dx) for o, dx in
                                    zip(obstacles.obstacles, obstacle_motion, strict=True)],
                                   core=obstacles.core)
            start_distances = observe(observers, kin, before, frames).distances
        self_pass = (SelfPass(self_collision, kin, core=core) if self_collision is not None
                     else None)
        return frozen_record(cls, {
            "q": kin.q, "kin": kin, "levels": levels, "lower": bounds[0], "upper": bounds[1],
            "obstacles": obstacles, "observers": observers, "state": state,
            "obstacle_motion": obstacle_motion, "start_distances": start_distances,
            "self_pass": self_pass, "avoid": avoid, "hard_only": mode == "hard",
            "outside_limits": outside_limits})

    @property
    def start(self) -> np.ndarray:
        """The solver's start point ``Δq₀``: 0 clipped into the bounds (non-zero only where
        the bounds force a move, a joint brought back within its limits)."""
        return np.minimum(np.maximum(0.0, self.lower), self.upper)

    @property
    def avoids_obstacles(self) -> bool:
        """Whether this update avoids obstacles: the mode says so and there are pairs."""
        return self.avoid and bool(len(self.observers)) and bool(len(self.obstacles))

    @property
    def avoids_itself(self) -> bool:
        """Whether this update keeps self-collision pairs apart."""
        return self.avoid and self.self_pass is not None and len(self.self_pass) > 0

    @property
    def self_distances(self) -> np.ndarray:
        """(P,) signed distance of every self-collision pair at ``q`` [m] (empty without)."""
        return self.self_pass.state.distances if self.self_pass is not None else np.zeros(0)


def validate_obstacle_motion(value: object, k: int) -> np.ndarray | None:
    """``value`` as a (K, 3) float array of obstacle displacements [m]; None when absent or
    all zero (nothing moved)."""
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
