"""Scenes: a robot, its levels, obstacles and observers, run for a number of updates.

A :class:`Scene` is a named recipe; :func:`run_scene` runs it in one avoidance mode and
returns a :class:`SceneRun` with the measured outcomes (task errors, clearances, update times)
that the CLI prints and the tests check.

:func:`scene_updates` is the one scene loop: it steps a :class:`SceneSetup` with an
:class:`~smoothik.IK` and yields one :class:`SceneUpdate` per update.  :func:`run_scene`,
``smoothik check`` (:mod:`smoothik.check`) and ``smoothik bench``
(:class:`smoothik.bench.runs.SceneRunner`) all consume it, each measuring what it needs.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from smoothik.errors import InvalidInput, UnknownName
from smoothik.geometry import Obstacle, ObstacleBatch, obstacle_displacement
from smoothik.observers import Observer, ObserverSet, observe
from smoothik.options import Avoidance
from smoothik.robot import Robot
from smoothik.selfcollision import SelfCollision
from smoothik.tasks.base import Level
from smoothik.two_pass import IK, MODES, StepResult, task_errors


@dataclass
class SceneSetup:
    """Everything one run of a scene needs.

    Attributes:
        robot: the robot.
        q0: initial configuration.
        levels: ``levels(i, q)`` → the user's levels for update ``i`` (targets may move).
        obstacles: ``obstacles(i)`` → the obstacles at update ``i`` (they may move).
        observers: observers on the robot.
        ik_options: keyword arguments for :class:`~smoothik.IK` (step bounds, damping, ...).
        metrics: extra figures computed from the run (name → function of the run).
        goal_task: name of the task whose final error says whether the goal was reached.
        obstacle_names: a name per obstacle for the reports (default: its kind and index).
        unreached_note: printed when the goal is not reached with avoidance on: why (the
            expected outcome of the scene) and what to run to see the contrary.
        self_collision: self-collision pairs passed to every update (issue 15), or None.
    """

    robot: Robot
    q0: np.ndarray
    levels: Callable[[int, np.ndarray], Sequence[Level]]
    obstacles: Callable[[int], Sequence[Obstacle]] = lambda i: ()
    observers: Sequence[Observer] = ()
    ik_options: dict[str, Any] = field(default_factory=dict)
    metrics: dict[str, Callable[[SceneRun], float]] = field(default_factory=dict)
    goal_task: str = ""
    obstacle_names: Sequence[str] = ()
    unreached_note: str = ""
    self_collision: SelfCollision | None = None

    def obstacle_name(self, k: int) -> str:
        """The name of obstacle ``k`` in reports."""
        if k < len(self.obstacle_names):
            return self.obstacle_names[k]
        obstacles = self.obstacles(0)
        kind = type(obstacles[k]).__name__.lower() if k < len(obstacles) else "obstacle"
        return f"{kind} {k}"


#: A penetration deeper than this is reported, observer and obstacle named [m].
REPORTED_PENETRATION_M = 1e-3


@dataclass(frozen=True)
class Scene:
    """A named scene: ``build()`` makes its :class:`SceneSetup`."""

    name: str
    description: str
    robot: str
    default_steps: int
    build: Callable[[], SceneSetup]
    default_mode: str = "progressive"


@dataclass
class SceneRun:
    """Measured outcome of one scene run.

    Attributes:
        trajectory: configurations, the initial one first (steps + 1 of them).
        clearance: (steps + 1,) smallest observer–obstacle distance at each configuration [m].
        errors: per configuration, task name → error norm [m or rad].
        update_s: wall time of each update [s].
        promoted: number of promoted observers at each update.
        promoted_observers: per update, the indices (in ``setup.observers``) of the promoted
            observers.
        level_residuals: per update, the user levels' residuals.
        pair_clearance: (N, K) smallest distance of each observer to each obstacle over the
            run [m] (negative: it went that deep inside).
    """

    scene: str
    robot: str
    nv: int
    mode: str
    observer_motion: str
    steps: int
    trajectory: list[np.ndarray]
    clearance: np.ndarray
    errors: list[dict[str, float]]
    update_s: np.ndarray
    promoted: np.ndarray
    level_residuals: list[np.ndarray]
    setup: SceneSetup
    extra: dict[str, float] = field(default_factory=dict)
    promoted_observers: list[tuple[int, ...]] = field(default_factory=list)
    pair_clearance: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    #: (steps + 1,) smallest self-collision pair distance at each configuration [m] (empty
    #: without ``setup.self_collision``).
    self_clearance: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: Per update, the indices (in ``setup.self_collision.pairs_for(robot)``) of the
    #: self-collision pairs it promoted (empty tuples without ``setup.self_collision``).
    self_promoted_pairs: list[tuple[int, ...]] = field(default_factory=list)

    @property
    def min_self_clearance(self) -> float:
        """Smallest self-collision pair distance over the run [m] (inf without pairs)."""
        return float(np.min(self.self_clearance)) if self.self_clearance.size else float("inf")

    def penetrations(self, depth: float = REPORTED_PENETRATION_M) -> list[dict[str, Any]]:
        """Every observer–obstacle pair that went deeper than ``depth`` [m] inside, deepest
        first: ``{"observer", "obstacle", "depth_m"}`` (depth positive, metres)."""
        out = []
        for i, k in zip(*np.nonzero(self.pair_clearance < -depth), strict=True):
            out.append({"observer": self.setup.observers[i].name,
                        "obstacle": self.setup.obstacle_name(int(k)),
                        "depth_m": float(-self.pair_clearance[i, k])})
        return sorted(out, key=lambda p: -p["depth_m"])

    @property
    def final_errors(self) -> dict[str, float]:
        return self.errors[-1]

    @property
    def min_clearance(self) -> float:
        return float(np.min(self.clearance)) if self.clearance.size else float("inf")

    def error_units(self) -> dict[str, str]:
        """Task name → unit of its error norm (``"m"``, ``"rad"``, or ``"m, rad"`` for a pose:
        the norm of its metres and radians together)."""
        q = self.trajectory[-1]
        return {task.name: task.error_unit for level in self.setup.levels(self.steps, q)
                for task in level.tasks}

    def summary(self) -> dict[str, Any]:
        """The JSON object of ``smoothik run --json``."""
        ms = self.update_s * 1e3
        out: dict[str, Any] = {
            "scene": self.scene,
            "robot": self.robot,
            "nv": self.nv,
            "mode": self.mode,
            "observer_motion": self.observer_motion,
            "steps": self.steps,
            "final_errors": {k: float(v) for k, v in self.final_errors.items()},
            "update_ms": {"median": float(np.median(ms)), "p95": float(np.percentile(ms, 95))},
            "min_clearance_m": _finite_or_none(self.min_clearance),
            "min_self_clearance_m": _finite_or_none(self.min_self_clearance),
            "promoted_max": int(self.promoted.max(initial=0)),
            "goal_task": self.setup.goal_task,
            "final_error_units": {name: unit for name, unit in self.error_units().items()
                                  if name in self.final_errors},
            "penetrations": self.penetrations(),
        }
        out.update({k: float(v) for k, v in self.extra.items()})
        return out


def make_ik(robot: Robot, mode: str, observer_motion: str, options: dict[str, Any]) -> IK:
    """The IK of a scene run: its options, with ``observer_motion`` in their avoidance."""
    options = dict(options)
    avoidance = options.pop("avoidance", None) or Avoidance()
    return IK(robot, mode=mode, avoidance=replace(avoidance, observer_motion=observer_motion),
              **options)


def _motion(before: Sequence[Obstacle], after: Sequence[Obstacle]) -> np.ndarray | None:
    """(K, 3) displacement of each obstacle over one update [m], None when none moved."""
    if len(before) != len(after):
        raise InvalidInput("obstacles", f"{len(before)} then {len(after)} obstacles",
                           "the same obstacles at every update (they may move)")
    if all(a is b for a, b in zip(before, after, strict=True)):
        return None
    motion = np.array([obstacle_displacement(a, b) for a, b in zip(before, after, strict=True)])
    return motion if motion.any() else None


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


_REGISTRY: dict[str, Scene] = {}


def register(scene: Scene) -> Scene:
    """Add a scene to the registry used by :func:`get_scene` and the CLI."""
    _REGISTRY[scene.name] = scene
    return scene


def scene_names() -> list[str]:
    return list(_REGISTRY)


def get_scene(name: str) -> Scene:
    try:
        return _REGISTRY[name]
    except KeyError:
        raise UnknownName("scene", name, tuple(_REGISTRY)) from None


@dataclass(frozen=True)
class SceneUpdate:
    """One update of :func:`scene_updates`: what went into :meth:`IK.step <smoothik.IK.step>`
    and what came out.

    Attributes:
        index: the update's index (0 = the first).
        q: configuration before the update (size nq).
        levels: the user's levels the update was asked (``setup.levels(index, q)``).
        obstacles: the obstacles where they are when the update lands
            (``setup.obstacles(index + 1)``).
        obstacle_motion: (K, 3) displacement of each obstacle over the update [m], None when
            none moved.
        result: the update's :class:`~smoothik.StepResult` (``result.q`` is the next ``q``).
        step_s: wall time of the ``IK.step`` call alone [s].
    """

    index: int
    q: np.ndarray
    levels: Sequence[Level]
    obstacles: Sequence[Obstacle]
    obstacle_motion: np.ndarray | None
    result: StepResult
    step_s: float


def scene_updates(setup: SceneSetup, ik: IK, steps: int, *,
                  before_step: Callable[[], None] | None = None) -> Iterator[SceneUpdate]:
    """Step ``setup`` from ``setup.q0`` for ``steps`` updates; yield each as a
    :class:`SceneUpdate`.

    Update ``i`` asks ``setup.levels(i, q)`` and plans against the obstacles as they will be
    when it lands, ``setup.obstacles(i + 1)``, with their motion since ``setup.obstacles(i)``
    (a moving obstacle is known to the controller, as a tracked obstacle would be) and the
    setup's self-collision pairs.  Only the ``IK.step`` call is timed.  An exception of
    ``IK.step`` propagates to the consumer (and ends the loop); a consumer may stop early.

    Args:
        setup: the scene setup.
        ik: the IK that steps it (its mode and options are the caller's).
        steps: number of updates, ≥ 0.
        before_step: called right before each ``IK.step`` call (instruments that count what
            one update does reset themselves there).

    Yields:
        One :class:`SceneUpdate` per update, in order.
    """
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
        raise InvalidInput("steps", steps, "an integer ≥ 0")
    q = setup.q0.copy()
    for i in range(steps):
        levels = setup.levels(i, q)
        obstacles = setup.obstacles(i + 1)
        motion = _motion(setup.obstacles(i), obstacles)
        if before_step is not None:
            before_step()
        t0 = time.perf_counter()
        result = ik.step(q, levels, obstacles, setup.observers, obstacle_motion=motion,
                         self_collision=setup.self_collision)
        step_s = time.perf_counter() - t0
        yield SceneUpdate(i, q, levels, obstacles, motion, result, step_s)
        q = result.q


def run_scene(
    name: str | Scene,
    *,
    mode: str | None = None,
    steps: int | None = None,
    observer_motion: str = "jacobian",
    setup: SceneSetup | None = None,
    **ik_overrides: Any,
) -> SceneRun:
    """Run a scene for ``steps`` updates in one mode (default: the scene's own)."""
    scene = name if isinstance(name, Scene) else get_scene(name)
    mode = scene.default_mode if mode is None else mode
    if mode not in MODES:
        raise UnknownName("mode", mode, MODES)
    steps = scene.default_steps if steps is None else steps
    if not (isinstance(steps, int) and steps >= 1):
        raise InvalidInput("steps", steps, "an integer ≥ 1")
    setup = scene.build() if setup is None else setup
    robot = setup.robot
    ik = make_ik(robot, mode, observer_motion, {**setup.ik_options, **ik_overrides})
    oset = ObserverSet.from_observers(robot, setup.observers)
    q = setup.q0.copy()
    trajectory = [q]
    state = observe(oset, robot.compute_kinematics(q), ObstacleBatch(setup.obstacles(0)))
    clearance = [state.min_clearance()]
    pair_clearance = state.distances.copy()
    errors = []
    update_s = []
    promoted = []
    promoted_ids: list[tuple[int, ...]] = []
    index = {id(o): i for i, o in enumerate(setup.observers)}
    residuals = []
    sc = setup.self_collision
    # The pairs are resolved before the first distance: resolving "auto" pairs measures at
    # the robot's reference configuration on the look-ahead data that ``distances`` reads,
    # so a first ``distances`` call on a fresh SelfCollision measured there, not at ``q``.
    pair_index = ({pair: k for k, pair in enumerate(sc.pairs_for(robot))} if sc is not None
                  else {})
    self_clearance = [sc.distances(robot, q).min_clearance] if sc is not None else []
    self_promoted: list[tuple[int, ...]] = []
    for update in scene_updates(setup, ik, steps):
        result = update.result
        errors.append(task_errors(update.levels, robot.compute_kinematics(update.q)))
        update_s.append(update.step_s)
        promoted.append(len(result.promoted))
        promoted_ids.append(tuple(sorted(index[id(p.observer)] for p in result.promoted)))
        self_promoted.append(tuple(sorted(pair_index[p.pair] for p in result.self_promoted)))
        residuals.append(result.user_residuals)
        q = result.q
        trajectory.append(q)
        state = observe(oset, robot.compute_kinematics(q), ObstacleBatch(update.obstacles))
        clearance.append(state.min_clearance())
        pair_clearance = np.minimum(pair_clearance, state.distances)
        if sc is not None:
            self_clearance.append(sc.distances(robot, q).min_clearance)
    errors.append(task_errors(setup.levels(steps, q), robot.compute_kinematics(q)))
    run = SceneRun(
        scene.name,
        robot.name,
        robot.nv,
        mode,
        observer_motion,
        steps,
        trajectory,
        np.array(clearance),
        errors,
        np.array(update_s),
        np.array(promoted),
        residuals,
        setup,
        promoted_observers=promoted_ids,
        pair_clearance=pair_clearance,
        self_clearance=np.array(self_clearance),
        self_promoted_pairs=self_promoted,
    )
    run.extra = {k: fn(run) for k, fn in setup.metrics.items()}
    return run
