"""Randomized safety sweep: ``smoothik check`` (the trust issue's "randomized sweep").

:func:`run_check` draws N random scenes — a robot among chain15, Talos and human22, a random
configuration within the joint limits, random levels (reach goals that may be out of reach or
inside an obstacle, the feet fixed and the centre of mass over them for the humanoids, a
posture lowest) and 1–10 random obstacles placed outside every observer at the start — and runs
each for a number of updates in every avoidance mode.  After every update it checks:

* the configuration and the step are finite;
* the configuration is within the joint limits (to :data:`LIMIT_TOL`);
* no observer is deeper than :data:`PENETRATION_LIMIT_M` inside an obstacle (a failure in
  ``hard`` and ``progressive``; counted but expected in ``none``, which ignores obstacles);
* every measured distance is finite and plausible (not below :data:`ABSURD_DEPTH_M`: coal has
  been seen to return −DBL_MAX for a deep capsule–cylinder pair);
* the solver did not fail (``Safeguards(on_failure="keep")`` flags it) and nothing raised.

Scene ``i`` of seed ``S`` is drawn from ``numpy.random.default_rng([S, i])`` alone, so any
scene can be replayed with :func:`random_scene` and a run can be split in chunks (``first``).

:func:`run_self_check` (``smoothik check --self-collision``) is the self-collision sweep
(issue 15): random Talos and G1 two-hand scenes (:func:`random_self_scene`: feet fixed, both
hands driven across the body, near or into the torso, or anywhere near), observers from the
collision model and every auto pair checked; after every update it makes the same checks, with
the pairs' distances in place of the obstacles', and counts the runs whose hands end short of
their targets.  Both sweeps step their scenes with the one scene loop,
:func:`smoothik.scenes.base.scene_updates`, and both run on many workers through
:mod:`smoothik.sweep` (:data:`SWEEPS` names what each is made of).

Lengths are in metres, angles in radians, times in seconds.
"""

from __future__ import annotations

import functools
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Generic, Protocol, TypeVar, cast

import numpy as np

from smoothik.errors import InvalidInput, UnknownName
from smoothik.geometry import Capsule, Cylinder, HalfSpace, Obstacle, ObstacleBatch, Sphere
from smoothik.limits import JointLimits
from smoothik.observers import Observer, ObserverSet, observe_at
from smoothik.options import Avoidance, Safeguards, SolverOptions
from smoothik.robot import Robot, load_robot
from smoothik.scenes.base import SceneSetup, scene_updates
from smoothik.selfcollision import SelfCollision
from smoothik.tasks import CoMTask, FrameTask, Level, PositionTask, PostureTask
from smoothik.two_pass import IK, MODES, StepResult, task_errors

#: Robots the sweep draws from.
ROBOTS = ("chain15", "talos", "human22")
#: Depth [m] beyond which an observer inside an obstacle counts as a penetration.
PENETRATION_LIMIT_M = 1e-3
#: Excursion beyond a joint limit [rad or m] that counts as a violation.
LIMIT_TOL = 1e-8
#: A measured distance below this [m] is a broken measurement, not a penetration.
ABSURD_DEPTH_M = -10.0
#: Updates per scene and mode by default.
DEFAULT_UPDATES = 50
#: Incidents kept in a report (the counts are always complete).
MAX_INCIDENTS = 100
#: Modes in which a penetration is a failure (``none`` ignores the obstacles by design).
AVOIDING_MODES = ("hard", "progressive")

_PLACEMENT_ATTEMPTS = 40


@functools.cache
def _robot(name: str) -> Robot:
    return load_robot(name)


@functools.cache
def _observers(robot: str) -> tuple[Observer, ...]:
    from smoothik.scenes.chain import chain_observers
    from smoothik.scenes.humanoids import human22_observers, talos_observers

    makers: dict[str, Callable[[], list[Observer]]] = {
        "chain15": chain_observers, "talos": talos_observers, "human22": human22_observers}
    return tuple(makers[robot]())


# -- scenes ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class RandomScene:
    """One random scene of the sweep.

    Attributes:
        seed, index: the scene is ``default_rng([seed, index])``'s draw.
        robot: robot name (:func:`smoothik.load_robot`).
        q0: initial configuration, within the joint limits (size nq).
        levels: the user's levels, highest priority first.
        obstacles: 1–10 static obstacles, none touching an observer at ``q0``.
        observers: observers on the robot.
        ik_options: keyword arguments of :class:`~smoothik.IK` (besides ``mode``).
        self_collision: the self-collision pairs of a self-collision scene
            (:func:`random_self_scene`), None otherwise.
    """

    seed: int
    index: int
    robot: str
    q0: np.ndarray
    levels: tuple[Level, ...]
    obstacles: tuple[Obstacle, ...]
    observers: tuple[Observer, ...]
    ik_options: dict[str, Any] = field(default_factory=dict)
    self_collision: SelfCollision | None = None

    def setup(self) -> SceneSetup:
        """The scene as a :class:`~smoothik.scenes.SceneSetup` (static levels and obstacles),
        for the scene loop :func:`~smoothik.scenes.base.scene_updates`."""
        levels, obstacles = self.levels, self.obstacles
        return SceneSetup(robot=_robot(self.robot), q0=self.q0, levels=lambda i, q: levels,
                          obstacles=lambda i: obstacles, observers=self.observers,
                          self_collision=self.self_collision)

    def describe(self) -> str:
        """A short line: robot, obstacles, goals."""
        kinds = ", ".join(type(o).__name__ for o in self.obstacles)
        return (f"scene {self.index} (seed {self.seed}): {self.robot}, {len(self.levels)} levels, "
                f"{len(self.obstacles)} obstacles ({kinds}), options {self.ik_options}")


def _unit(rng: np.random.Generator, planar: bool = False) -> np.ndarray:
    v = rng.normal(size=3)
    if planar:
        v[2] *= 0.2
    return v / np.linalg.norm(v)


def _random_q(robot: Robot, rng: np.random.Generator) -> np.ndarray:
    if not robot.floating_base:
        return robot.random_configuration(rng, margin=0.02)
    # Humanoids: between the reference posture and a random one, so the scene stays a stance.
    blend = rng.uniform(0.0, 0.6)
    q_rand = robot.random_configuration(rng, margin=0.02)
    q = robot.q0.copy()
    q[7:] = robot.q0[7:] + blend * (q_rand[7:] - robot.q0[7:])
    return q


def _levels(robot: Robot, q0: np.ndarray, rng: np.random.Generator) -> tuple[Level, ...]:
    kin = robot.compute_kinematics(q0)

    def where(frame: str) -> np.ndarray:
        return np.array(kin.frame_placement(robot.frame_id(frame)).translation)

    levels: list[Level] = []
    if robot.name == "chain15":
        # Goals up to 1.7 m from the base (the chain reaches 1.5 m), now and then off its plane.
        goal = np.append(rng.uniform(0, 1.7) * _unit(rng, planar=True)[:2], 0.0)
        if rng.random() < 0.2:
            goal[2] = rng.uniform(-0.3, 0.3)
        levels.append(Level([PositionTask("tip", goal, name="tip", gain=rng.uniform(0.2, 1.0),
                                          max_step=rng.uniform(0.01, 0.05))], name="reach"))
        if rng.random() < 0.5:
            k = int(rng.integers(3, 12))
            mid = where(f"link_{k}") + rng.uniform(-0.3, 0.3, 3) * (1, 1, 0)
            levels.append(Level([PositionTask(f"link_{k}", mid, name=f"link {k}", gain=0.5,
                                              max_step=0.02)], name="middle"))
    else:
        feet = {"talos": ("left_sole_link", "right_sole_link"),
                "human22": ("left_sole", "right_sole")}[robot.name]
        hands = {"talos": ("gripper_left_base_link", "gripper_right_base_link"),
                 "human22": ("left_hand", "right_hand")}[robot.name]
        placements = [kin.frame_placement(robot.frame_id(f)).copy() for f in feet]
        levels.append(Level([FrameTask(f, p, name=f) for f, p in zip(feet, placements,
                                                                        strict=True)],
                            name="feet fixed"))
        if rng.random() < 0.7:
            centre = 0.5 * (placements[0].translation + placements[1].translation)
            levels.append(Level([CoMTask(centre, axes="xy", name="centre of mass")],
                                name="balance"))
        reach = [PositionTask(h, where(h) + rng.uniform(-0.6, 0.6, 3), name=h,
                              gain=rng.uniform(0.2, 1.0), max_step=0.02)
                 for h in hands if rng.random() < 0.7] or [
            PositionTask(hands[1], where(hands[1]) + rng.uniform(-0.6, 0.6, 3), name=hands[1],
                         gain=0.5, max_step=0.02)]
        if rng.random() < 0.5:
            levels.append(Level(reach, name="reach"))
        else:
            levels.extend(Level([t], name=t.name) for t in reach)
    levels.append(Level([PostureTask(robot.q0 if robot.floating_base else np.zeros(robot.nq),
                                     gain=0.05, name="posture")], name="posture"))
    return tuple(levels)


def _candidate(rng: np.random.Generator, anchor: np.ndarray, reach: float,
               planar: bool) -> Obstacle:
    """An obstacle whose surface is ``gap`` metres beyond ``reach`` from ``anchor``."""
    zone = rng.uniform(0.02, 0.2)
    gap = rng.uniform(0.002, 0.25)
    direction = _unit(rng, planar)
    kind = rng.choice(4, p=(0.35, 0.25, 0.25, 0.15))
    radius = rng.uniform(0.03, 0.25)
    if kind == 0:
        return Sphere(anchor + direction * (reach + gap + radius), radius, zone=zone)
    if kind == 1:
        centre = anchor + direction * (reach + gap + radius)
        half = rng.uniform(0.02, 0.4) * _unit(rng)
        return Capsule(centre - half, centre + half, radius, zone=zone)
    if kind == 2:
        axis = _unit(rng)
        length = rng.uniform(0.05, 0.5)
        # The nearest point of a cylinder is at most hypot(R, L/2) from its centre.
        centre = anchor + direction * (reach + gap + float(np.hypot(radius, length / 2)))
        return Cylinder(centre, axis, radius, length, zone=zone)
    normal = -direction  # the half-space lies beyond the anchor, its normal toward it
    return HalfSpace(normal, float(normal @ anchor) - reach - gap, zone=zone)


def _obstacles(robot: Robot, q0: np.ndarray, levels: Sequence[Level], oset: ObserverSet,
               rng: np.random.Generator) -> tuple[Obstacle, ...]:
    """1–10 obstacles near observers or near the way to a goal, none touching an observer."""
    kin = robot.compute_kinematics(q0)
    anchors = [kin.point_position(int(fid), np.array(o.shape.center))
        for fid, o in zip(oset.frame_ids, oset.observers, strict=True)]
    goals = [(kin.point_position(robot.frame_id(t.frame), t.local_point), t.target)
             for lv in levels for t in lv.tasks if isinstance(t, PositionTask)]
    planar = robot.name == "chain15"
    wanted = int(rng.integers(1, 11))
    out: list[Obstacle] = []
    for _ in range(wanted):
        for _ in range(_PLACEMENT_ATTEMPTS):
            if goals and rng.random() < 0.5:
                start, goal = goals[int(rng.integers(len(goals)))]
                anchor, reach = start + rng.uniform(0.2, 1.0) * (goal - start), 0.0
            else:
                i = int(rng.integers(len(anchors)))
                anchor, reach = anchors[i], 0.15
            candidate = _candidate(rng, anchor, reach, planar)
            state = observe_at(oset, robot, q0, ObstacleBatch([candidate]))
            if state.min_clearance() > 0.0:  # outside every observer at q0: keep it
                out.append(candidate)
                break
    if not out:  # never happens in practice; a far ball keeps the scene valid
        out.append(Sphere(anchors[0] + np.array([0.0, 0.0, 5.0]), 0.1, zone=0.05))
    return tuple(out)


def random_scene(seed: int, index: int, robot_name: str | None = None) -> RandomScene:
    """Scene ``index`` of the sweep with ``seed`` (deterministic); ``robot_name`` forces the
    robot (the other draws are unchanged)."""
    if robot_name is not None and robot_name not in ROBOTS:
        raise UnknownName("robot", robot_name, ROBOTS)
    rng = np.random.default_rng([int(seed), int(index)])
    drawn = ROBOTS[int(rng.integers(len(ROBOTS)))]
    name = drawn if robot_name is None else robot_name
    robot = _robot(name)
    observers = _observers(name)
    oset = ObserverSet.from_observers(robot, observers)
    q0 = _random_q(robot, rng)
    levels = _levels(robot, q0, rng)
    obstacles = _obstacles(robot, q0, levels, oset, rng)
    options: dict[str, Any] = {
        "max_joint_step": float(rng.uniform(0.03, 0.1)),
        "avoidance": Avoidance(
            observer_motion=str(rng.choice(("jacobian", "exact"))),
            promoted_rows="normal" if robot.floating_base and rng.random() < 0.7 else "position"),
    }
    return RandomScene(int(seed), int(index), name, q0, levels, obstacles, observers, options)


# -- the sweep --------------------------------------------------------------------------------


@dataclass(frozen=True)
class Incident:
    """One failed check: where it happened and what it was.

    Attributes:
        seed, scene: replay with ``random_scene(seed, scene)``.
        robot: robot name.
        mode: avoidance mode.
        update: index of the update (0 = the first) after which the check failed.
        kind: ``"penetration"``, ``"limit"``, ``"non_finite"``, ``"distance"``, ``"solver"`` or
            ``"exception"``.
        detail: the measured value or the error message.
        value: the measured number (depth [m], excursion [rad or m]; NaN otherwise).
    """

    seed: int
    scene: int
    robot: str
    mode: str
    update: int
    kind: str
    detail: str
    value: float = float("nan")


class _Counted(Protocol):
    """One mode's counts, as a sweep's report reads them."""

    @property
    def mode(self) -> str: ...

    @property
    def failures(self) -> int: ...

    def as_dict(self) -> dict[str, Any]: ...


_Counts = TypeVar("_Counts", bound=_Counted)


@dataclass(frozen=True)
class _UpdateCounts:
    """The counts every sweep keeps per mode.

    Attributes:
        mode: avoidance mode.
        runs: scenes run.
        updates: updates done (a run stops at a solver failure, an exception or a non-finite
            value).
        limit_violations: updates ending beyond a joint limit by more than ``LIMIT_TOL``.
        non_finite: updates with a NaN or inf in ``q`` or ``Δq``.
        bad_distances: updates after which a measured distance was non-finite or below
            ``ABSURD_DEPTH_M`` (a broken distance query).
        solver_failures: updates the solver could not solve (``StepResult.ok`` False).
        exceptions: updates that raised.
        shortened_steps: updates whose step the guard shortened (``step_scale < 1``).
        seconds: wall time of the mode's updates [s].
    """

    mode: str
    runs: int = 0
    updates: int = 0
    limit_violations: int = 0
    non_finite: int = 0
    bad_distances: int = 0
    solver_failures: int = 0
    exceptions: int = 0
    shortened_steps: int = 0
    seconds: float = 0.0

    def _failures(self, penetrations: int) -> int:
        """Failed checks; ``penetrations`` count only in ``hard`` and ``progressive``."""
        pen = penetrations if self.mode in AVOIDING_MODES else 0
        return pen + self.limit_violations + self.non_finite + self.bad_distances + \
            self.solver_failures + self.exceptions


@dataclass(frozen=True)
class ModeCounts(_UpdateCounts):
    """What the obstacle sweep counted in one mode: the counts of every sweep (``mode``,
    ``runs``, ``updates``, ``limit_violations``, ``non_finite``, ``bad_distances``,
    ``solver_failures``, ``exceptions``, ``shortened_steps``, ``seconds``), and its own.

    Attributes:
        penetrations: updates after which an observer was more than ``PENETRATION_LIMIT_M``
            inside an obstacle (expected in ``none``).
        penetrating_runs: runs with at least one such update.
        worst_clearance_m: smallest observer–obstacle distance after any update [m].
    """

    penetrations: int = 0
    penetrating_runs: int = 0
    worst_clearance_m: float = float("inf")

    @property
    def failures(self) -> int:
        """Failed checks; penetrations count only in ``hard`` and ``progressive``."""
        return self._failures(self.penetrations)

    def as_dict(self) -> dict[str, Any]:
        return {
            "mode": self.mode, "runs": self.runs, "updates": self.updates,
            "penetrations": self.penetrations, "penetrating_runs": self.penetrating_runs,
            "penetration_is_failure": self.mode in AVOIDING_MODES,
            "worst_clearance_m": (self.worst_clearance_m if np.isfinite(self.worst_clearance_m)
                                  else None),
            "limit_violations": self.limit_violations, "non_finite": self.non_finite,
            "bad_distances": self.bad_distances,
            "solver_failures": self.solver_failures, "exceptions": self.exceptions,
            "shortened_steps": self.shortened_steps, "failures": self.failures,
            "seconds": self.seconds,
        }


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _incident_dicts(incidents: Sequence[Incident]) -> list[dict[str, Any]]:
    """The incidents as JSON objects (a NaN value as null)."""
    return [vars(i) | {"value": _finite_or_none(i.value)} for i in incidents]


@dataclass(frozen=True)
class _SweepReport(Generic[_Counts]):
    """What both sweeps report: the fields and checks :class:`CheckReport` and
    :class:`SelfCheckReport` share.

    Attributes:
        seed: the sweep's seed.
        first: index of the first scene.
        scenes: number of scenes.
        updates_per_scene: updates asked per scene and mode.
        robots: robot name → scenes drawn with it.
        modes: the counts of each mode.
        incidents: the first ``MAX_INCIDENTS`` failed checks (penetrations in ``none``
            excluded).
        seconds: wall time of the whole sweep [s].
    """

    seed: int
    first: int
    scenes: int
    updates_per_scene: int
    robots: dict[str, int]
    modes: tuple[_Counts, ...]
    incidents: tuple[Incident, ...]
    seconds: float

    @property
    def failures(self) -> int:
        """Failed checks in every mode (see each mode's ``failures``)."""
        return sum(m.failures for m in self.modes)

    @property
    def ok(self) -> bool:
        return self.failures == 0

    def mode(self, name: str) -> _Counts:
        for m in self.modes:
            if m.mode == name:
                return m
        raise UnknownName("mode", name, tuple(m.mode for m in self.modes))

    def _dict(self, head: dict[str, Any], limits: dict[str, Any]) -> dict[str, Any]:
        """The JSON object: ``head``, the sweep's size, its ``limits``, then the counts."""
        return {
            **head, "seed": self.seed, "first": self.first, "scenes": self.scenes,
            "updates_per_scene": self.updates_per_scene, "robots": dict(self.robots),
            **limits, "modes": {m.mode: m.as_dict() for m in self.modes},
            "failures": self.failures, "ok": self.ok, "seconds": self.seconds,
            "seconds_per_scene": self.seconds / max(self.scenes, 1),
            "incidents": _incident_dicts(self.incidents),
        }

    def _footer(self) -> list[str]:
        """The table's last lines: the first incidents and the verdict."""
        lines = [f"  {inc.kind} in scene {inc.scene} ({inc.robot}, {inc.mode}, update "
                 f"{inc.update}): {inc.detail}" for inc in self.incidents[:10]]
        verdict = "no failure" if self.ok else f"{self.failures} FAILED CHECKS"
        lines.append(f"  {verdict}; {self.seconds:.1f} s ({self.seconds / max(self.scenes, 1):.2f}"
                     " s per scene)")
        return lines


@dataclass(frozen=True)
class CheckReport(_SweepReport[ModeCounts]):
    """The outcome of :func:`run_check`: one :class:`ModeCounts` per mode (the fields are
    those of every sweep's report, above)."""

    def as_dict(self) -> dict[str, Any]:
        """The JSON object of ``smoothik check --json``."""
        return self._dict({}, {"penetration_limit_m": PENETRATION_LIMIT_M,
                               "limit_tol": LIMIT_TOL})

    def text(self) -> str:
        """A human-readable table."""
        lines = [f"smoothik check: {self.scenes} random scenes (seed {self.seed}, first "
                 f"{self.first}), {self.updates_per_scene} updates each, robots "
                 + ", ".join(f"{k} {v}" for k, v in self.robots.items())]
        header = (f"  {'mode':<12s}{'updates':>9s}{'penetr.>1mm':>13s}{'worst mm':>10s}"
                  f"{'limits':>8s}{'non-fin':>9s}{'bad-dist':>10s}{'solver':>8s}{'raised':>8s}"
                  f"{'shortened':>11s}")
        lines.append(header)
        for m in self.modes:
            pen = f"{m.penetrations}" + ("" if m.mode in AVOIDING_MODES else "*")
            worst = (f"{m.worst_clearance_m * 1e3:+.2f}" if np.isfinite(m.worst_clearance_m)
                     else "-")
            lines.append(f"  {m.mode:<12s}{m.updates:>9d}{pen:>13s}{worst:>10s}"
                         f"{m.limit_violations:>8d}{m.non_finite:>9d}{m.bad_distances:>10d}"
                         f"{m.solver_failures:>8d}"
                         f"{m.exceptions:>8d}{m.shortened_steps:>11d}")
        lines.append("  * mode none ignores obstacles: its penetrations are expected, not failures")
        return "\n".join(lines + self._footer())


#: What the obstacle sweep counts per mode (besides the worst clearance).
_CHECK_KEYS = ("runs", "updates", "penetrations", "penetrating_runs", "limit_violations",
               "non_finite", "bad_distances", "solver_failures", "exceptions",
               "shortened_steps", "seconds")
#: What the self-collision sweep counts per mode (besides the worst clearance).
_SELF_KEYS = ("runs", "updates", "self_penetrations", "self_penetrating_runs", "unreached",
              "limit_violations", "non_finite", "bad_distances", "solver_failures",
              "exceptions", "shortened_steps", "seconds", "worst_feet_error_m")
#: Counts that are seconds or metres, not integers.
_REAL_KEYS = ("seconds", "worst_feet_error_m")
#: Counts kept as the largest value seen, not summed (scene by scene as update by update).
_MAX_KEYS = ("worst_feet_error_m",)


class _Tally:
    """Mutable counts of one mode while a sweep runs."""

    def __init__(self, mode: str, keys: Sequence[str] = _CHECK_KEYS) -> None:
        self.mode = mode
        self.counts: dict[str, float] = {k: 0 for k in keys}
        self.worst = float("inf")

    def add(self, key: str, amount: float = 1) -> None:
        self.counts[key] += amount

    def most(self, key: str, value: float) -> None:
        """Keep the largest value seen under ``key``."""
        self.counts[key] = max(self.counts[key], value)

    def as_row(self) -> dict[str, Any]:
        """The counts as one JSON-ready row (a scene's mode in a sweep's results file)."""
        row: dict[str, Any] = {k: (float(v) if k in _REAL_KEYS else int(v))
                               for k, v in self.counts.items()}
        row["worst_clearance_m"] = self.worst if np.isfinite(self.worst) else None
        return row

    def add_row(self, row: dict[str, Any]) -> None:
        """Add a row of :meth:`as_row` as the sweep would have counted it: integers summed,
        the worst clearance a minimum, the largest feet error a maximum."""
        for key in self.counts:
            if key in _MAX_KEYS:
                self.most(key, float(row[key]))
            else:
                self.add(key, float(row[key]) if key in _REAL_KEYS else int(row[key]))
        if row["worst_clearance_m"] is not None:
            self.worst = min(self.worst, float(row["worst_clearance_m"]))

    def _split(self) -> tuple[dict[str, int], dict[str, float]]:
        c = self.counts
        return ({k: int(v) for k, v in c.items() if k not in _REAL_KEYS},
                {k: float(v) for k, v in c.items() if k in _REAL_KEYS})

    def freeze(self) -> ModeCounts:
        ints, reals = self._split()
        return ModeCounts(self.mode, worst_clearance_m=self.worst, seconds=reals["seconds"],
                          **ints)

    def freeze_self(self) -> SelfModeCounts:
        ints, reals = self._split()
        return SelfModeCounts(self.mode, worst_self_clearance_m=self.worst,
                              worst_feet_error_m=reals["worst_feet_error_m"],
                              seconds=reals["seconds"], **ints)


def _checked_updates(scene: RandomScene, mode: str, updates: int, tally: _Tally,
                     incident: Callable[..., None]) -> Iterator[tuple[int, np.ndarray]]:
    """The checks every sweep makes after every update, on the scene loop
    (:func:`~smoothik.scenes.base.scene_updates`): what raised, solver failures, non-finite
    values (each ends the run), shortened steps and joint-limit excursions (counted).  Yields
    ``(update index, q after it)`` for the caller's own distance checks."""
    robot = _robot(scene.robot)
    ik = IK(robot, mode=mode, safeguards=Safeguards(on_failure="keep"), **scene.ik_options)
    limits = JointLimits.from_robot(robot)
    loop = scene_updates(scene.setup(), ik, updates)
    for i in range(updates):
        try:
            result: StepResult = next(loop).result
        except Exception as exc:  # noqa: BLE001 - the sweep reports every escape
            tally.add("updates")
            tally.add("exceptions")
            incident(i, "exception", f"{type(exc).__name__}: {exc}")
            return
        tally.add("updates")
        if not result.ok:
            tally.add("solver_failures")
            incident(i, "solver", str(result.failure))
            return
        if not (np.isfinite(result.q).all() and np.isfinite(result.dq).all()):
            tally.add("non_finite")
            incident(i, "non_finite", "NaN or inf in q or dq")
            return
        if result.step_scale < 1.0:
            tally.add("shortened_steps")
        excursion = limits.violation(result.q)
        if excursion > LIMIT_TOL:
            tally.add("limit_violations")
            incident(i, "limit", f"{excursion:.3g} beyond a joint limit", excursion)
        yield i, result.q


def _incidents(scene: RandomScene, mode: str) -> tuple[list[Incident], Callable[..., None]]:
    """An empty incident list and the function that adds one of this scene and mode."""
    found: list[Incident] = []

    def incident(update: int, kind: str, detail: str, value: float = float("nan")) -> None:
        found.append(Incident(scene.seed, scene.index, scene.robot, mode, update, kind, detail,
                              value))

    return found, incident


def _clearance(clearance: float, update: int, mode: str, tally: _Tally,
               incident: Callable[..., None], kind: str, what: str) -> bool:
    """Count the smallest distance measured after an update [m]: a broken measure, the worst,
    a penetration beyond ``PENETRATION_LIMIT_M`` (an incident where the mode avoids; the
    tally's ``kind + "s"``). True when it penetrated."""
    if not clearance >= ABSURD_DEPTH_M:  # NaN too
        tally.add("bad_distances")
        incident(update, "distance", f"measured {what} distance {clearance!r} m", clearance)
        return False
    tally.worst = min(tally.worst, clearance)
    if not clearance < -PENETRATION_LIMIT_M:
        return False
    tally.add(kind + "s")
    if mode in AVOIDING_MODES:
        incident(update, kind, f"{what} {-clearance * 1e3:.2f} mm inside", clearance)
    return True


def run_scene_checks(scene: RandomScene, mode: str, updates: int,
                     tally: _Tally | None = None) -> list[Incident]:
    """Run one scene in one mode for ``updates`` updates; returns the failed checks (and adds
    the counts to ``tally``)."""
    tally = _Tally(mode) if tally is None else tally
    robot = _robot(scene.robot)
    oset = ObserverSet.from_observers(robot, scene.observers)
    batch = ObstacleBatch(scene.obstacles)
    incidents, incident = _incidents(scene, mode)
    tally.add("runs")
    penetrated = False
    t0 = time.perf_counter()
    for i, q in _checked_updates(scene, mode, updates, tally, incident):
        clearance = observe_at(oset, robot, q, batch).min_clearance()
        penetrated |= _clearance(clearance, i, mode, tally, incident, "penetration",
                                 "observer–obstacle")
    tally.add("penetrating_runs", int(penetrated))
    tally.add("seconds", time.perf_counter() - t0)
    return incidents


def scene_counts(scene: RandomScene, mode: str, updates: int) -> tuple[ModeCounts, list[Incident]]:
    """One scene in one mode: its counts alone and its failed checks (what the parallel sweep,
    :mod:`smoothik.sweep`, computes per scene and adds up as :func:`run_check` does)."""
    tally = _Tally(mode)
    found = run_scene_checks(scene, mode, updates, tally)
    return tally.freeze(), found


def _validate_sweep(scenes: int, seed: int, updates: int, first: int,
                    modes: Sequence[str]) -> None:
    """The arguments every sweep validates: typed errors that name the bad one."""
    for name, value, low in (("scenes", scenes, 1), ("updates", updates, 1), ("first", first, 0)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise InvalidInput(name, value, f"an integer >= {low}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidInput("seed", seed, "an integer >= 0")
    for mode in modes:
        if mode not in MODES:
            raise UnknownName("mode", mode, MODES)


def run_check(scenes: int, seed: int = 0, *, updates: int = DEFAULT_UPDATES, first: int = 0,
              modes: Sequence[str] = MODES,
              progress: Callable[[int, float], None] | None = None) -> CheckReport:
    """Run ``scenes`` random scenes (indices ``first .. first + scenes − 1``) in every mode.

    Args:
        scenes: number of scenes, ≥ 1.
        seed: the sweep's seed (scene ``i`` depends only on ``seed`` and ``i``).
        updates: updates per scene and mode, ≥ 1.
        first: index of the first scene (to split a long sweep in chunks).
        modes: avoidance modes to run.
        progress: called as ``progress(done, elapsed_s)`` after each scene.

    Returns:
        The :class:`CheckReport` with the counts of every mode.
    """
    return cast(CheckReport,
                _sweep(SWEEPS["obstacles"], scenes, seed, updates, first, modes, progress))


@dataclass(frozen=True)
class SweepKind:
    """What a sweep is made of: how its scenes are drawn and checked, what it counts and how
    it reports (:data:`SWEEPS`; the serial sweeps here and the parallel one of
    :mod:`smoothik.sweep` run the same kinds).

    Attributes:
        name: ``"obstacles"`` (``smoothik check``) or ``"self-collision"``.
        draw: scene ``(seed, index)``.
        checks: one scene in one mode, its counts added to a tally; the failed checks.
        keys: what a tally counts per mode (besides the worst clearance).
        robots: the robots scenes are drawn from.
        freeze: a tally's frozen counts (:class:`ModeCounts` or :class:`SelfModeCounts`).
        report_type: the report (:class:`CheckReport` or :class:`SelfCheckReport`).
    """

    name: str
    draw: Callable[[int, int], RandomScene]
    checks: Callable[[RandomScene, str, int, _Tally], list[Incident]]
    keys: tuple[str, ...]
    robots: tuple[str, ...]
    freeze: Callable[[_Tally], Any]
    report_type: type[CheckReport] | type[SelfCheckReport]

    def tally(self, mode: str) -> _Tally:
        """The empty counts of one mode."""
        return _Tally(mode, self.keys)

    def report(self, seed: int, first: int, scenes: int, updates: int, robots: dict[str, int],
               tallies: Sequence[_Tally], incidents: Sequence[Incident],
               seconds: float) -> CheckReport | SelfCheckReport:
        """The sweep's report of its per-mode tallies."""
        return self.report_type(int(seed), int(first), int(scenes), int(updates), robots,
                                tuple(self.freeze(t) for t in tallies), tuple(incidents),
                                float(seconds))


def _sweep(kind: SweepKind, scenes: int, seed: int, updates: int, first: int,
           modes: Sequence[str], progress: Callable[[int, float], None] | None,
           ) -> CheckReport | SelfCheckReport:
    """Scenes ``kind.draw(seed, first + k)`` run by ``kind.checks`` in every mode, serially."""
    _validate_sweep(scenes, seed, updates, first, modes)
    tallies = [kind.tally(m) for m in modes]
    robots = {name: 0 for name in kind.robots}
    incidents: list[Incident] = []
    t0 = time.perf_counter()
    for k in range(scenes):
        scene = kind.draw(seed, first + k)
        robots[scene.robot] += 1
        for tally in tallies:
            found = kind.checks(scene, tally.mode, updates, tally)
            incidents.extend(found[: max(0, MAX_INCIDENTS - len(incidents))])
        if progress is not None:
            progress(k + 1, time.perf_counter() - t0)
    return kind.report(seed, first, scenes, updates, robots, tallies, incidents,
                       time.perf_counter() - t0)


# -- self-collision sweep (issue 15) -----------------------------------------------------------

#: Robots the self-collision sweep draws from.
SELF_ROBOTS = ("talos", "g1")
#: Zone thicknesses [m] the self-collision sweep draws from (one SelfCollision per robot and
#: zone, so its pairs are resolved once).
SELF_ZONES_M = (0.02, 0.04, 0.06)
#: A hand farther than this from its target at the end of a run is unreached [m].
UNREACHED_TOL_M = 0.01
#: Third word of a self-collision scene's seed, so its draws differ from the obstacle sweep's
#: scene of the same seed and index.
SELF_STREAM = 15
#: Feet, hands and torso frames of each robot of the self-collision sweep.
_SELF_FRAMES = {
    "talos": (("left_sole_link", "right_sole_link"),
              ("gripper_left_base_link", "gripper_right_base_link"), "torso_2_link"),
    "g1": (("left_ankle_roll_link", "right_ankle_roll_link"),
           ("left_rubber_hand", "right_rubber_hand"), "torso_link"),
}
_HAND_TASKS = ("left hand", "right hand")
_FOOT_TASKS = ("left foot", "right foot")
_STANCE_ATTEMPTS = 20


@functools.cache
def _stance(name: str) -> np.ndarray:
    """The robot's standing configuration of the self-collision scenes."""
    if name == "g1":
        from smoothik.scenes.humanoids import g1_stance

        return g1_stance()
    return _robot(name).q0.copy()


@functools.cache
def _collision_observers(name: str) -> tuple[Observer, ...]:
    from smoothik.collision import observers_from_collision

    with warnings.catch_warnings():
        # Pinocchio's notes on mesh loading are not the sweep's concern.
        warnings.simplefilter("ignore", UserWarning)
        return tuple(observers_from_collision(_robot(name)))


@functools.cache
def _self_collision(name: str, zone: float) -> SelfCollision:
    # Below the feet (below_levels=1), as the self-collision scenes: pairs of the two legs
    # would otherwise pull the fixed feet.
    sc = SelfCollision(_collision_observers(name), zone=zone, below_levels=1)
    # Resolve the pairs now: resolving "auto" pairs measures at the robot's reference
    # configuration on the look-ahead data that ``distances`` reads, so the first
    # ``distances`` call of a fresh SelfCollision would measure there, not at its ``q``.
    sc.pairs_for(_robot(name))
    return sc


def _self_q0(robot: Robot, stance: np.ndarray, sc: SelfCollision,
             rng: np.random.Generator) -> np.ndarray:
    """Between the stance and a random configuration, with no pair touching (else the
    stance): a start inside the body is no update's doing."""
    for _ in range(_STANCE_ATTEMPTS):
        blend = rng.uniform(0.0, 0.4)
        q_rand = robot.random_configuration(rng, margin=0.02)
        q = stance.copy()
        q[7:] = stance[7:] + blend * (q_rand[7:] - stance[7:])
        if sc.distances(robot, q).min_clearance > 0.0:
            return q
    return stance.copy()


def _hand_target(rng: np.random.Generator, hand: np.ndarray, torso: np.ndarray,
                 side: float) -> np.ndarray:
    """A target for the hand on ``side`` (+1 left, −1 right; world y points left): across
    the body (40 %), near the torso, possibly inside it (30 %), or anywhere within 0.5 m of
    the hand (30 %)."""
    kind = rng.choice(3, p=(0.4, 0.3, 0.3))
    if kind == 0:
        return torso + np.array([rng.uniform(0.0, 0.3), -side * rng.uniform(0.0, 0.3),
                                 rng.uniform(-0.35, 0.25)])
    if kind == 1:
        return torso + rng.uniform(-0.2, 0.2, 3) + np.array([0.1, 0.0, 0.0])
    return hand + rng.uniform(-0.5, 0.5, 3)


def random_self_scene(seed: int, index: int, robot_name: str | None = None) -> RandomScene:
    """Scene ``index`` of the self-collision sweep with ``seed`` (deterministic: drawn from
    ``default_rng([seed, index, SELF_STREAM])`` alone); ``robot_name`` forces the robot.

    Talos or G1 near its stance, feet fixed (1), the centre of mass over the feet (2, in 70 %
    of the scenes), both hands driven to random targets — across the body, near or inside the
    torso, or anywhere near — in one level or one each, posture lowest; observers from the
    collision model, every auto pair checked with a zone of :data:`SELF_ZONES_M`; no obstacle.
    """
    if robot_name is not None and robot_name not in SELF_ROBOTS:
        raise UnknownName("robot", robot_name, SELF_ROBOTS)
    rng = np.random.default_rng([int(seed), int(index), SELF_STREAM])
    drawn = SELF_ROBOTS[int(rng.integers(len(SELF_ROBOTS)))]
    name = drawn if robot_name is None else robot_name
    robot = _robot(name)
    sc = _self_collision(name, float(SELF_ZONES_M[int(rng.integers(len(SELF_ZONES_M)))]))
    q0 = _self_q0(robot, _stance(name), sc, rng)
    feet, hands, torso = _SELF_FRAMES[name]
    kin = robot.compute_kinematics(q0)
    placements = [kin.frame_placement(robot.frame_id(f)).copy() for f in feet]
    body = np.array(kin.frame_placement(robot.frame_id(torso)).translation)
    levels: list[Level] = [Level([FrameTask(f, p, name=n) for f, p, n in zip(
        feet, placements, _FOOT_TASKS, strict=True)], name="feet fixed")]
    if rng.random() < 0.7:
        centre = 0.5 * (placements[0].translation + placements[1].translation)
        levels.append(Level([CoMTask(centre, axes="xy", name="centre of mass")],
                            name="balance"))
    reach = []
    for frame, task, side in zip(hands, _HAND_TASKS, (1.0, -1.0), strict=True):
        hand = np.array(kin.frame_placement(robot.frame_id(frame)).translation)
        reach.append(PositionTask(frame, _hand_target(rng, hand, body, side), name=task,
                                  gain=rng.uniform(0.3, 1.0), max_step=rng.uniform(0.01, 0.03)))
    if rng.random() < 0.5:
        levels.append(Level(reach, name="hands"))
    else:
        levels.extend(Level([t], name=t.name) for t in reach)
    levels.append(Level([PostureTask(_stance(name), gain=0.05, name="posture")],
                        name="posture"))
    options: dict[str, Any] = {
        "max_joint_step": float(rng.uniform(0.03, 0.08)),
        "avoidance": Avoidance(
            observer_motion=str(rng.choice(("jacobian", "exact"))),
            promoted_rows="normal" if rng.random() < 0.7 else "position"),
        "solver": SolverOptions(qp_solver=("daqp", "proxsuite")),
    }
    return RandomScene(int(seed), int(index), name, q0, tuple(levels), (), (), options, sc)


@dataclass(frozen=True)
class SelfModeCounts(_UpdateCounts):
    """What the self-collision sweep counted in one mode: the counts of every sweep (see
    :class:`ModeCounts`), and its own.

    Attributes:
        self_penetrations: updates after which a pair was more than ``PENETRATION_LIMIT_M``
            inside (expected in ``none``).
        self_penetrating_runs: runs with at least one such update.
        worst_self_clearance_m: smallest pair distance after any update [m].
        unreached: runs that ended with a hand more than :data:`UNREACHED_TOL_M` from its
            target (expected where the target is inside the body).
        worst_feet_error_m: largest error of the fixed feet after any update [m, rad].
    """

    self_penetrations: int = 0
    self_penetrating_runs: int = 0
    worst_self_clearance_m: float = float("inf")
    unreached: int = 0
    worst_feet_error_m: float = 0.0

    @property
    def failures(self) -> int:
        """Failed checks; self penetrations count only in ``hard`` and ``progressive``."""
        return self._failures(self.self_penetrations)

    def as_dict(self) -> dict[str, Any]:
        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        out["worst_self_clearance_m"] = _finite_or_none(self.worst_self_clearance_m)
        out["self_penetration_is_failure"] = self.mode in AVOIDING_MODES
        out["failures"] = self.failures
        return out


@dataclass(frozen=True)
class SelfCheckReport(_SweepReport[SelfModeCounts]):
    """The outcome of :func:`run_self_check`: one :class:`SelfModeCounts` per mode (the fields
    are those of every sweep's report, see :class:`CheckReport`)."""

    def as_dict(self) -> dict[str, Any]:
        """The JSON object of ``smoothik check --self-collision --json``."""
        return self._dict({"sweep": "self-collision"}, {
            "penetration_limit_m": PENETRATION_LIMIT_M, "unreached_tol_m": UNREACHED_TOL_M,
            "limit_tol": LIMIT_TOL})

    def text(self) -> str:
        """A human-readable table."""
        lines = [f"smoothik check --self-collision: {self.scenes} random two-hand scenes (seed "
                 f"{self.seed}, first {self.first}), {self.updates_per_scene} updates each, "
                 "robots " + ", ".join(f"{k} {v}" for k, v in self.robots.items())]
        lines.append(f"  {'mode':<12s}{'updates':>9s}{'self>1mm':>10s}{'runs>1mm':>10s}"
                     f"{'worst mm':>10s}{'unreached':>11s}{'feet mm':>9s}{'limits':>8s}"
                     f"{'solver':>8s}{'raised':>8s}{'seconds':>9s}")
        for m in self.modes:
            pen = f"{m.self_penetrations}" + ("" if m.mode in AVOIDING_MODES else "*")
            worst = (f"{m.worst_self_clearance_m * 1e3:+.2f}"
                     if np.isfinite(m.worst_self_clearance_m) else "-")
            lines.append(f"  {m.mode:<12s}{m.updates:>9d}{pen:>10s}"
                         f"{m.self_penetrating_runs:>10d}{worst:>10s}{m.unreached:>11d}"
                         f"{m.worst_feet_error_m * 1e3:>9.3f}{m.limit_violations:>8d}"
                         f"{m.solver_failures:>8d}{m.exceptions:>8d}{m.seconds:>9.1f}")
        lines.append("  * mode none ignores self-collision: its penetrations are expected, not "
                     "failures")
        return "\n".join(lines + self._footer())


def run_self_scene_checks(scene: RandomScene, mode: str, updates: int,
                          tally: _Tally | None = None) -> list[Incident]:
    """Run one self-collision scene in one mode for ``updates`` updates; returns the failed
    checks (and adds the counts to ``tally``, a ``_Tally(mode, SELF_KEYS)``)."""
    if scene.self_collision is None:
        raise InvalidInput("scene", scene.describe(), "a scene of random_self_scene")
    tally = _Tally(mode, _SELF_KEYS) if tally is None else tally
    robot = _robot(scene.robot)
    sc = scene.self_collision
    incidents, incident = _incidents(scene, mode)
    tally.add("runs")
    penetrated = False
    q_last = scene.q0
    t0 = time.perf_counter()
    for i, q in _checked_updates(scene, mode, updates, tally, incident):
        q_last = q
        kin = robot.compute_kinematics(q)
        errors = task_errors(scene.levels, kin)
        tally.most("worst_feet_error_m", max(errors[t] for t in _FOOT_TASKS))
        penetrated |= _clearance(sc.measure(kin).min_clearance, i, mode, tally, incident,
                                 "self_penetration", "self pair")
    final = task_errors(scene.levels, robot.compute_kinematics(q_last))
    tally.add("unreached", int(max(final[t] for t in _HAND_TASKS) > UNREACHED_TOL_M))
    tally.add("self_penetrating_runs", int(penetrated))
    tally.add("seconds", time.perf_counter() - t0)
    return incidents


def run_self_check(scenes: int, seed: int = 0, *, updates: int = DEFAULT_UPDATES,
                   first: int = 0, modes: Sequence[str] = MODES,
                   progress: Callable[[int, float], None] | None = None) -> SelfCheckReport:
    """Run ``scenes`` random self-collision scenes (:func:`random_self_scene`, indices
    ``first .. first + scenes − 1``) in every mode; the arguments are those of
    :func:`run_check`.

    Returns:
        The :class:`SelfCheckReport` with the counts of every mode.
    """
    return cast(SelfCheckReport,
                _sweep(SWEEPS["self-collision"], scenes, seed, updates, first, modes, progress))


#: The sweeps of ``smoothik check`` by name (``--self-collision`` runs the second).
SWEEPS: dict[str, SweepKind] = {
    "obstacles": SweepKind("obstacles", random_scene, run_scene_checks, _CHECK_KEYS, ROBOTS,
                           _Tally.freeze, CheckReport),
    "self-collision": SweepKind("self-collision", random_self_scene, run_self_scene_checks,
                                _SELF_KEYS, SELF_ROBOTS, _Tally.freeze_self, SelfCheckReport),
}


# -- command line -------------------------------------------------------------------------------


def add_check_parser(sub: Any) -> None:
    """Add ``smoothik check`` to the CLI's subparsers."""
    check = sub.add_parser("check", help="randomized safety sweep: N random scenes in every mode")
    check.add_argument("--scenes", type=int, default=100, help="number of scenes (default 100)")
    check.add_argument("--seed", type=int, default=0, help="seed of the sweep (default 0)")
    check.add_argument("--updates", type=int, default=DEFAULT_UPDATES,
                       help=f"updates per scene and mode (default {DEFAULT_UPDATES})")
    check.add_argument("--first", type=int, default=0,
                       help="index of the first scene (split a long sweep in chunks)")
    check.add_argument("--json", action="store_true", help="print one JSON object")
    check.add_argument("--self-collision", action="store_true",
                       help="the self-collision sweep instead: random Talos and G1 two-hand "
                       "scenes, observers from the collision model, every auto pair checked")
    check.add_argument("--progress", action="store_true",
                       help="print the scenes done and the rate on stderr")
    # Scale-out (smoothik.sweep): same report, counters identical to the serial run.
    check.add_argument("--workers", type=int, default=None, metavar="N",
                       help="run the scenes on N local worker processes")
    check.add_argument("--ray", nargs="?", const="local", default=None, metavar="ADDRESS",
                       help="run the scenes on Ray: a local cluster (loopback, no dashboard) "
                       "or the cluster at ADDRESS (extra ray); --workers sets the actors")
    check.add_argument("--out", default=None, metavar="FILE.jsonl",
                       help="stream each scene's result to FILE as it finishes; a rerun with "
                       "the same arguments computes only the scenes missing from it")


def main_check(args: Any) -> int:
    """``smoothik check``: exit code 0 without failure, 1 with failed checks."""
    scale_out = [k for k in ("workers", "ray", "out") if getattr(args, k, None) is not None]
    if scale_out:
        from smoothik.sweep import main_sweep

        return main_sweep(args)
    if getattr(args, "self_collision", False):
        return _serial_check(args, run_self_check, "check --self-collision")
    return _serial_check(args, run_check, "check")


def _serial_check(args: Any, sweep: Callable[..., CheckReport | SelfCheckReport],
                  label: str) -> int:
    """A serial sweep from the command line: exit code 0 without failure, 1 with failed
    checks (``label`` names it in the progress lines)."""
    import json
    import sys

    def progress(done: int, elapsed: float) -> None:
        if done % max(1, args.scenes // 100) == 0 or done == args.scenes:
            print(f"{label}: {done}/{args.scenes} scenes, {elapsed:.0f} s "
                  f"({elapsed / done:.2f} s per scene)", file=sys.stderr, flush=True)

    report = sweep(args.scenes, args.seed, updates=args.updates, first=args.first,
                   progress=progress if args.progress else None)
    print(json.dumps(report.as_dict(), indent=2) if args.json else report.text())
    return 0 if report.ok else 1


__all__ = [
    "ABSURD_DEPTH_M",
    "AVOIDING_MODES",
    "CheckReport",
    "DEFAULT_UPDATES",
    "Incident",
    "LIMIT_TOL",
    "ModeCounts",
    "PENETRATION_LIMIT_M",
    "ROBOTS",
    "RandomScene",
    "SELF_ROBOTS",
    "SELF_ZONES_M",
    "SelfCheckReport",
    "SelfModeCounts",
    "SWEEPS",
    "SweepKind",
    "UNREACHED_TOL_M",
    "add_check_parser",
    "main_check",
    "random_scene",
    "random_self_scene",
    "run_check",
    "run_scene_checks",
    "run_self_check",
    "run_self_scene_checks",
    "scene_counts",
]
