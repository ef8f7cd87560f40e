"""What every observer and every level did at each update of a scene run (for plots and viewer).

A :class:`~smoothik.scenes.SceneRun` keeps the trajectory, the smallest clearance per
configuration and the task errors.  :func:`timeline` derives from it, without touching the
solver, what the plots and the 3-D viewer show:

* the clearance of each observer (smallest signed distance to any obstacle) at each
  configuration, measured with :func:`smoothik.observers.observe` [m];
* each observer's state: ``"free"`` (outside every smooth zone), ``"zone"`` (inside the zone
  of thickness ``D`` of some obstacle), ``"hard"`` (inside an obstacle, by more than
  :data:`HARD_TOLERANCE_M`) or ``"promoted"`` (promoted to a position effector by the update
  that leaves this configuration, docs/design.md §4.4);
* the error of each user level (norm of its tasks' errors) [m or rad].

Which observers each update promoted is recorded by the run itself
(``SceneRun.promoted_observers``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from smoothik.geometry import Obstacle, ObstacleBatch
from smoothik.observers import ObserverSet, observe
from smoothik.scenes.base import SceneRun

#: Observer states, in the order of the integer codes of :attr:`Timeline.states`.
OBSERVER_STATES = ("free", "zone", "hard", "promoted")
FREE, ZONE, HARD, PROMOTED = range(4)
#: A penetration shallower than this [m] is not shown as hard-colliding (solver tolerance).
HARD_TOLERANCE_M = 1e-4


@dataclass(frozen=True)
class Timeline:
    """Per-update figures of one scene run.

    Attributes:
        scene: scene name.
        mode: avoidance mode of the run.
        observer_names: the observers' names, in the scene's order (N of them).
        clearance: (T + 1, N) smallest signed observer–obstacle distance at each configuration
            [m]; ``inf`` when the scene has no obstacle.
        states: (T + 1, N) state codes, indices into :data:`OBSERVER_STATES`.
        promoted: (T + 1, N) True when the update leaving the configuration promoted the
            observer (the last row, after the last update, is False).
        zones: the distinct zone thicknesses ``D`` of the scene's obstacles [m], sorted.
        level_names: the user levels' names (L of them), highest priority first.
        level_errors: (T + 1, L) error of each level at each configuration: the norm of its
            tasks' error norms [m or rad, as the tasks'].
        obstacles: the obstacles at each configuration (T + 1 tuples).
    """

    scene: str
    mode: str
    observer_names: tuple[str, ...]
    clearance: np.ndarray
    states: np.ndarray
    promoted: np.ndarray
    zones: tuple[float, ...]
    level_names: tuple[str, ...]
    level_errors: np.ndarray
    obstacles: tuple[tuple[Obstacle, ...], ...]

    @property
    def updates(self) -> int:
        """Number of updates T."""
        return int(self.clearance.shape[0]) - 1

    def state_counts(self) -> dict[str, int]:
        """How many (configuration, observer) pairs were in each state."""
        return {name: int(np.sum(self.states == code)) for code, name in
                enumerate(OBSERVER_STATES)}


def promoted_mask(run: SceneRun) -> np.ndarray:
    """(T, N) booleans: observer ``i`` was promoted by update ``t`` of ``run``."""
    out = np.zeros((run.steps, len(run.setup.observers)), dtype=bool)
    for t, ids in enumerate(run.promoted_observers):
        out[t, list(ids)] = True
    return out


def _level_errors(run: SceneRun) -> tuple[tuple[str, ...], np.ndarray]:
    setup = run.setup
    first = setup.levels(0, run.trajectory[0])
    names = tuple(level.name or f"level {k + 1}" for k, level in enumerate(first))
    errors = np.full((len(run.errors), len(first)), np.nan)
    for t, (q, errs) in enumerate(zip(run.trajectory, run.errors, strict=False)):
        levels = setup.levels(t, q)
        for k, level in enumerate(levels[: len(first)]):
            values = [errs[task.name] for task in level.tasks if task.name in errs]
            if values:
                errors[t, k] = float(np.linalg.norm(values))
    return names, errors


def _clearances(run: SceneRun, obstacles: Sequence[tuple[Obstacle, ...]]
                ) -> tuple[np.ndarray, np.ndarray]:
    """(T + 1, N) smallest distance and (T + 1, N) inside-some-zone flags."""
    robot = run.setup.robot
    oset = ObserverSet.from_observers(robot, run.setup.observers)
    n = len(oset)
    clearance = np.full((len(run.trajectory), n), np.inf)
    in_zone = np.zeros((len(run.trajectory), n), dtype=bool)
    for t, q in enumerate(run.trajectory):
        if not (n and obstacles[t]):
            continue
        state = observe(oset, robot.compute_kinematics(q), ObstacleBatch(obstacles[t]))
        zones = np.array([o.zone for o in obstacles[t]])
        clearance[t] = state.distances.min(axis=1)
        in_zone[t] = np.any(state.distances < zones[None, :], axis=1)
    return clearance, in_zone


def timeline(run: SceneRun, *, promotions: bool = True) -> Timeline:
    """The :class:`Timeline` of ``run``.

    Args:
        run: a finished scene run.
        promotions: show the observers each update promoted (recorded in the run); when False
            no observer is shown as promoted.
    """
    setup = run.setup
    obstacles = tuple(tuple(setup.obstacles(t)) for t in range(len(run.trajectory)))
    clearance, in_zone = _clearances(run, obstacles)
    promoted = np.zeros_like(in_zone)
    if promotions:
        promoted[:-1] = promoted_mask(run)
    states = np.full(clearance.shape, FREE, dtype=np.int8)
    states[in_zone] = ZONE
    states[promoted] = PROMOTED
    states[clearance < -HARD_TOLERANCE_M] = HARD
    level_names, level_errors = _level_errors(run)
    zones = tuple(sorted({float(o.zone) for frame in obstacles for o in frame}))
    return Timeline(
        scene=run.scene,
        mode=run.mode,
        observer_names=tuple(o.name for o in setup.observers),
        clearance=clearance,
        states=states,
        promoted=promoted,
        zones=zones,
        level_names=level_names,
        level_errors=level_errors,
        obstacles=obstacles,
    )


__all__ = [
    "HARD_TOLERANCE_M",
    "OBSERVER_STATES",
    "Timeline",
    "promoted_mask",
    "timeline",
]
