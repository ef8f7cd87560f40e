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
* the error of each user level (norm of its tasks' errors) [m or rad];
* for a scene with self-collision pairs (``setup.self_collision``), each pair's distance and
  state at each configuration — ``"free"`` (outside the pair's zone), ``"zone"``, ``"hard"``
  (deeper than :data:`HARD_TOLERANCE_M` into each other) or ``"promoted"`` (promoted to a
  relative-position effector by the update leaving the configuration) — and the state of
  each observer of the pairs, raised by its pairs as by obstacles (zone, then promoted, then
  hard wins).

Which observers and pairs each update promoted is recorded by the run itself
(``SceneRun.promoted_observers``, ``SceneRun.self_promoted_pairs``).  :func:`shown_observers`
gives the observers a page draws (the scene's and the pairs') with their combined states.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from smoothik.geometry import Obstacle, ObstacleBatch
from smoothik.observers import Observer, ObserverSet, observe
from smoothik.scenes.base import SceneRun

#: Observer states, in the order of the integer codes of :attr:`Timeline.states`.
OBSERVER_STATES = ("free", "zone", "hard", "promoted")
FREE, ZONE, HARD, PROMOTED = range(4)
#: Which state wins when two sources (obstacles, self-collision pairs) colour one observer:
#: the rank of each state code (free < zone < promoted < hard, the order states are raised).
STATE_RANK = np.array([0, 1, 3, 2], dtype=np.int8)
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
        self_pairs: the self-collision pairs ``(name_a, name_b)`` (P of them, in the order of
            ``SelfCollision.pairs_for``; empty without ``setup.self_collision``).
        self_zone: their zone thickness ``D`` [m] (None without pairs).
        self_clearance: (T + 1, P) signed distance of each pair at each configuration [m].
        self_states: (T + 1, P) pair state codes, indices into :data:`OBSERVER_STATES`.
        self_observer_names: the observers of the self-collision pairs (M of them).
        self_observer_states: (T + 1, M) their state codes, each raised by its pairs.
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
    self_pairs: tuple[tuple[str, str], ...] = ()
    self_zone: float | None = None
    self_clearance: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    self_states: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), dtype=np.int8))
    self_observer_names: tuple[str, ...] = ()
    self_observer_states: np.ndarray = field(
        default_factory=lambda: np.zeros((0, 0), dtype=np.int8))

    @property
    def updates(self) -> int:
        """Number of updates T."""
        return int(self.clearance.shape[0]) - 1

    def state_counts(self) -> dict[str, int]:
        """How many (configuration, observer) pairs were in each state."""
        return {name: int(np.sum(self.states == code)) for code, name in
                enumerate(OBSERVER_STATES)}

    def self_state_counts(self) -> dict[str, int]:
        """How many (configuration, self-collision pair) pairs were in each state."""
        return {name: int(np.sum(self.self_states == code)) for code, name in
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


def _states(clearance: np.ndarray, in_zone: np.ndarray, promoted: np.ndarray) -> np.ndarray:
    """State codes: zone, then promoted, then hard (deeper than the tolerance) wins."""
    states = np.full(clearance.shape, FREE, dtype=np.int8)
    states[in_zone] = ZONE
    states[promoted] = PROMOTED
    states[clearance < -HARD_TOLERANCE_M] = HARD
    return states


def _raised(states: np.ndarray, members: np.ndarray, m: int) -> np.ndarray:
    """(T + 1, m) state of each of ``m`` observers: the highest-ranked state of its pairs
    (free for an observer in no pair).

    ``states`` is (T + 1, P); ``members`` (P, 2) the observer index of each pair's two ends.
    """
    out = np.full((states.shape[0], m), FREE, dtype=np.int8)
    for end in (0, 1):
        for p, i in enumerate(members[:, end]):
            column = out[:, i]
            mask = STATE_RANK[states[:, p]] > STATE_RANK[column]
            column[mask] = states[mask, p]
    return out


def _self_part(run: SceneRun, promotions: bool) -> dict[str, Any]:
    """The timeline's self-collision fields (empty without ``setup.self_collision``)."""
    sc = run.setup.self_collision
    if sc is None:
        return {}
    robot = run.setup.robot
    pairs = sc.pairs_for(robot)
    clearance = np.array([sc.distances(robot, q).distances for q in run.trajectory]
                         ).reshape(len(run.trajectory), len(pairs))
    promoted = np.zeros(clearance.shape, dtype=bool)
    if promotions:
        for t, ids in enumerate(run.self_promoted_pairs):
            promoted[t, list(ids)] = True
    states = _states(clearance, clearance < sc.zone, promoted)
    names = tuple(o.name for o in sc.observers)
    index = {name: i for i, name in enumerate(names)}
    members = np.array([(index[a], index[b]) for a, b in pairs], dtype=int).reshape(-1, 2)
    return {"self_pairs": pairs, "self_zone": float(sc.zone), "self_clearance": clearance,
            "self_states": states, "self_observer_names": names,
            "self_observer_states": _raised(states, members, len(names))}


def shown_observers(run: SceneRun, tl: Timeline) -> tuple[tuple[Observer, ...], np.ndarray]:
    """The observers a page of ``run`` draws and their (T + 1, ·) state codes: the scene's
    observers, then those of its self-collision pairs not among them (by name); an observer in
    both takes the higher-ranked of its two states (:data:`STATE_RANK`)."""
    observers = tuple(run.setup.observers)
    states = tl.states
    sc = run.setup.self_collision
    if sc is None or not tl.self_observer_names:
        return observers, states
    names = {o.name: i for i, o in enumerate(observers)}
    states = states.copy()
    extra = []
    for j, o in enumerate(sc.observers):
        column = tl.self_observer_states[:, j]
        i = names.get(o.name)
        if i is None:
            extra.append(j)
            continue
        mask = STATE_RANK[column] > STATE_RANK[states[:, i]]
        states[mask, i] = column[mask]
    shown = observers + tuple(sc.observers[j] for j in extra)
    return shown, np.concatenate([states, tl.self_observer_states[:, extra]], axis=1)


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
    states = _states(clearance, in_zone, promoted)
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
        **_self_part(run, promotions),
    )


__all__ = [
    "HARD_TOLERANCE_M",
    "OBSERVER_STATES",
    "STATE_RANK",
    "Timeline",
    "promoted_mask",
    "shown_observers",
    "timeline",
]
