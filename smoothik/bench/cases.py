"""The cases of ``smoothik bench``: what is run, against what, and which figures come out.

=================  ==========================================================================
``pick-a-book``    the paper's humanoid scene (``smoothik.scenes.humanoids``) in every mode
``talos-4-levels`` Talos, feet 1 > CoM 2 > right hand 3 > posture 4 (scene ``talos-reach``),
                   against its *floor*: the same run's bare Pinocchio kinematics and QP
                   solves (:mod:`smoothik.bench.runs`); ``floor_ratio = median / floor``
``talos-vs-pink``  the same run against the same tasks as one weighted problem in pink
                   (daqp and proxqp); ``pink_ratio = smoothik / pink`` and the task errors
                   both reach
``moving-targets`` Talos with its targets moved every update by ``with_target`` against the
                   same targets left fixed (:mod:`smoothik.bench.moving`)
``scaling``        chain sweeps: observers 1 → 64, obstacles 1 → 32, levels 1 → 8, DoF
                   6 → 60; least-squares slopes and how well a line fits
=================  ==========================================================================

``sweep-throughput`` (:mod:`smoothik.bench.throughput`): scenes per second of ``smoothik
check`` on 1–2 processes and 1–2 Ray actors against serial, and their start-up costs.

``self-collision`` (:mod:`smoothik.bench.selfcollision`): Talos and G1 auto self-collision
pairs, the cost per checked pair per update.

Every case interleaves its runs in one process (:func:`smoothik.bench.measure.interleave`).
Targets are measured and reported, never asserted.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from smoothik.bench.cores import _units as cores_units
from smoothik.bench.cores import run_cores
from smoothik.bench.measure import (
    LineFit,
    PlaneFit,
    Progress,
    Stats,
    fit_line,
    fit_plane,
    interleave,
    runs_needed,
    update_stats,
)
from smoothik.bench.pink_ref import PINK_SOLVERS, PinkRunner, level_costs_for, pink_available
from smoothik.bench.runs import FloorRunner, SceneRunner, max_errors_along, record_floor
from smoothik.geometry import Sphere
from smoothik.limits import JointLimits
from smoothik.models import CHAIN_SEGMENT_LENGTH_M
from smoothik.observers import Observer
from smoothik.robot import Robot, load_robot
from smoothik.scenes import SceneSetup, get_scene
from smoothik.tasks import Level, PositionTask, PostureTask
from smoothik.two_pass import MODES, task_errors

#: Targets of the benchmark issue (reported, not asserted).
PICK_A_BOOK_TARGET_US = 300.0
PINK_RATIO_TARGET = 1.0
FLOOR_RATIO_TARGET = 1.5
PAIR_TARGET_US = 1.0
#: An R² at least this high reads as "grows linearly".
LINEAR_R2 = 0.98


@dataclass(frozen=True)
class BenchOptions:
    """How much to measure.

    Attributes:
        repeat: timed runs of every runner (after ``warmup`` untimed ones).
        steps: updates per run; ``None`` keeps each case's own (the scene's length).
        warmup: untimed runs of every runner first (QP objects, caches).
        cores: the cores the ``cores`` case measures (:mod:`smoothik.bench.cores`).
    """

    repeat: int = 5
    steps: int | None = None
    warmup: int = 1
    cores: tuple[str, ...] = ("python", "compiled")

    def steps_or(self, default: int) -> int:
        return default if self.steps is None else self.steps


@dataclass(frozen=True)
class Target:
    """A figure of the issue's targets: met when ``measured ≤ limit``."""

    name: str
    measured: float
    limit: float
    unit: str

    @property
    def met(self) -> bool:
        return bool(self.measured <= self.limit)

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "measured": self.measured, "limit": self.limit,
                "unit": self.unit, "met": self.met}


@dataclass(frozen=True)
class CaseResult:
    """One JSON object of ``smoothik bench --json``.

    Attributes:
        case, robot, nv, levels, observers, obstacles, mode: what was run.
        update_us: per-update time of ``IK.step`` [µs] (median over repeats of each update,
            then median / p10 / p90 over the updates).
        fields: the case's comparison figures (JSON-ready: floor, pink, sweeps, errors, ...).
        targets: the issue's targets this case measures.
    """

    case: str
    robot: str
    nv: int
    levels: int
    observers: int
    obstacles: int
    mode: str
    update_us: Stats
    fields: Mapping[str, Any] = field(default_factory=dict)
    targets: tuple[Target, ...] = ()

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "case": self.case, "robot": self.robot, "nv": self.nv, "levels": self.levels,
            "observers": self.observers, "obstacles": self.obstacles, "mode": self.mode,
            "update_us": self.update_us.to_json(),
        }
        out.update(self.fields)
        out["targets"] = [t.to_json() for t in self.targets]
        return out


@dataclass(frozen=True)
class BenchCase:
    """A named case: ``run(options, progress)`` → its results; ``units`` for the progress."""

    name: str
    description: str
    run: Callable[[BenchOptions, Progress], list[CaseResult]]
    units: Callable[[BenchOptions], int]


def _base(case: str, runner: SceneRunner, stats: Stats, fields: Mapping[str, Any],
          targets: Sequence[Target] = ()) -> CaseResult:
    levels, observers, obstacles = runner.sizes()
    return CaseResult(case, runner.robot.name, runner.robot.nv, levels, observers, obstacles,
                      runner.mode, stats, dict(fields), tuple(targets))


def _run_details(runner: SceneRunner) -> dict[str, Any]:
    rec = runner.record
    return {
        "steps": runner.steps,
        "stages_us": runner.stage_medians_us(),
        "qp_solves_per_update": float(np.mean(rec.qp_solves)) if rec.qp_solves else 0.0,
        "promoted_max": int(max(rec.promoted, default=0)),
        "final_errors": runner.final_errors(),
    }


# -- pick-a-book ----------------------------------------------------------------------------------

PICK_A_BOOK_STEPS = 200


def run_pick_a_book(opts: BenchOptions, progress: Progress) -> list[CaseResult]:
    """The humanoid scene in every mode, interleaved."""
    scene = get_scene("pick-a-book")
    steps = opts.steps_or(scene.default_steps)
    runners = {mode: SceneRunner(scene.build(), mode, steps) for mode in MODES}
    times = interleave(runners, opts.repeat, warmup=opts.warmup, progress=progress)
    results = []
    for mode, runner in runners.items():
        stats = update_stats(times[mode])
        targets = ([Target("pick-a-book progressive median", stats.median,
                           PICK_A_BOOK_TARGET_US, "µs")] if mode == "progressive" else [])
        results.append(_base("pick-a-book", runner, stats, _run_details(runner), targets))
    return results


# -- Talos: floor and pink ----------------------------------------------------------------------

TALOS_SCENE = "talos-reach"


def run_talos_floor(opts: BenchOptions, progress: Progress) -> list[CaseResult]:
    """Talos' 4 levels against the bare kinematics and QP solves of the same run."""
    scene = get_scene(TALOS_SCENE)
    steps = opts.steps_or(scene.default_steps)
    setup = scene.build()
    mode = scene.default_mode
    runner = SceneRunner(setup, mode, steps)
    record = record_floor(scene.build(), mode, steps)
    floor = FloorRunner(setup.robot, record, runner.ik.solver.eps_abs, runner.ik.solver.max_iter)
    times = interleave({"smoothik": runner, "floor": floor}, opts.repeat, warmup=opts.warmup,
                       progress=progress)
    stats = update_stats(times["smoothik"])
    floor_stats = update_stats(times["floor"])
    ratio = stats.median / floor_stats.median
    fields = {
        "floor_us": floor_stats.median,
        "floor_ratio": ratio,
        "floor": {
            "update_us": floor_stats.to_json(),
            "kinematics_us": float(np.median(floor.kinematics_s) * 1e6),
            "qp_us": float(np.median(floor.qp_s) * 1e6),
            "kinematics_calls_per_update": record.kinematics_per_update,
            "qp_solves_per_update": record.qps_per_update,
        },
        **_run_details(runner),
    }
    return [_base("talos-4-levels", runner, stats, fields,
                  [Target("talos floor_ratio", ratio, FLOOR_RATIO_TARGET, "×")])]


def _limit_violation(robot: Robot, trajectory: Sequence[np.ndarray]) -> float:
    limits = JointLimits.from_robot(robot)
    return max((limits.violation(q) for q in trajectory), default=0.0)


def _errors(setup: SceneSetup, steps: int, trajectory: Sequence[np.ndarray]) -> dict[str, Any]:
    q = trajectory[-1]
    return {
        "final": task_errors(setup.levels(steps, q), setup.robot.compute_kinematics(q)),
        "max_along_run": max_errors_along(setup, trajectory),
        "limit_violation": _limit_violation(setup.robot, trajectory),
    }


def run_talos_vs_pink(opts: BenchOptions, progress: Progress) -> list[CaseResult]:
    """Talos' 4 levels against the same tasks as one weighted problem in pink."""
    scene = get_scene(TALOS_SCENE)
    steps = opts.steps_or(scene.default_steps)
    setup = scene.build()
    runner = SceneRunner(setup, scene.default_mode, steps)
    runners: dict[str, Callable[[], np.ndarray]] = {"smoothik": runner}
    pinks: dict[str, PinkRunner] = {}
    costs = level_costs_for(setup.levels(0, setup.q0))
    if pink_available():
        for solver in PINK_SOLVERS:
            pinks[solver] = PinkRunner(setup, solver, steps, costs)
            runners[f"pink-{solver}"] = pinks[solver]
    times = interleave(runners, opts.repeat, warmup=opts.warmup, progress=progress)
    stats = update_stats(times["smoothik"])
    fields: dict[str, Any] = dict(_run_details(runner))
    errors = {"smoothik": _errors(setup, steps, runner.record.trajectory)}
    targets = []
    if pinks:
        pink_stats = {s: update_stats(times[f"pink-{s}"]) for s in pinks}
        fields["pink_us"] = {s: st.to_json() for s, st in pink_stats.items()}
        fields["pink_ratio"] = {s: stats.median / st.median for s, st in pink_stats.items()}
        fields["pink_level_costs"] = list(costs)
        for s, pr in pinks.items():
            errors[f"pink-{s}"] = _errors(setup, steps, pr.trajectory)
            targets.append(Target(f"pink_ratio ({s})", fields["pink_ratio"][s],
                                  PINK_RATIO_TARGET, "×"))
    else:
        fields["pink_us"] = None
        fields["pink_ratio"] = None
        fields["skipped"] = "pin-pink is not installed: pip install 'smoothik[bench]'"
    fields["task_errors"] = errors
    return [_base("talos-vs-pink", runner, stats, fields, targets)]


# -- moving targets --------------------------------------------------------------------------


def run_moving(opts: BenchOptions, progress: Progress) -> list[CaseResult]:
    """Talos' loop: targets fixed, retargeted in place, moved, rebuilt (see
    :mod:`smoothik.bench.moving`)."""
    from smoothik.bench.moving import MOVING_STEPS, WAYS, run_moving_targets

    steps = opts.steps_or(MOVING_STEPS)
    out = run_moving_targets(steps, opts.repeat, opts.warmup, progress)
    stats = out["stats"]
    robot = out["robot"]
    fields = {
        "steps": steps,
        "ways_us": {way: stats[way].to_json() for way in WAYS},
        "retargeted_over_fixed": out["retargeted_over_fixed"],
        "moved_over_rebuilt": out["moved_over_rebuilt"],
        "same_answers": out["same_answers"],
    }
    return [CaseResult("moving-targets", robot.name, robot.nv, 4, 0, 0, "none",
                       stats["moved"], fields)]


# -- scaling --------------------------------------------------------------------------------------

SCALING_STEPS = 30
OBSERVER_COUNTS = (1, 2, 4, 8, 16, 32, 64)
OBSTACLE_COUNTS = (1, 2, 4, 8, 16, 32)
LEVEL_COUNTS = (1, 2, 3, 4, 5, 6, 7, 8)
CHAIN_LENGTHS = (6, 12, 24, 36, 48, 60)
#: Chain of the observer and obstacle sweeps; observers per obstacle in the obstacle sweep.
PAIR_CHAIN, PAIR_OBSERVERS = 16, 16
#: Chain of the level sweep.
LEVEL_CHAIN = 24
#: Initial bend of every chain joint [rad] and bound on each joint's step [rad per update].
CHAIN_BEND_RAD, CHAIN_STEP_RAD = 0.08, 0.05


@dataclass(frozen=True)
class SweepPoint:
    """One point of a sweep: its setup and where it sits on the fitted line."""

    value: int
    x: float
    setup: SceneSetup
    mode: str


@dataclass(frozen=True)
class SweepResult:
    """A sweep: per point the update time, and the least-squares line through them.

    Attributes:
        name: ``observers``, ``obstacles``, ``levels`` or ``dof``.
        values: the swept parameter's values.
        x: the fit's abscissa per point (observer–obstacle pairs, levels, DoF).
        unit: what the slope is per.
        update_us: per point, the :class:`Stats` of its updates [µs].
        fit: the line ``update_us.median ≈ intercept + slope · x``.
        fit_with_qp: the same with the number of level QPs per update as a second variable,
            when that number changes along the sweep (else None).
        qp_solves_per_update: per point, level QPs handed to proxsuite per update.
        promoted_max: per point, the most observers promoted in one update.
    """

    name: str
    robot: str
    mode: str
    values: tuple[int, ...]
    x: tuple[float, ...]
    unit: str
    update_us: tuple[Stats, ...]
    fit: LineFit
    qp_solves_per_update: tuple[float, ...]
    promoted_max: tuple[int, ...]
    fit_with_qp: PlaneFit | None = None

    @property
    def linear(self) -> bool:
        return bool(math.isfinite(self.fit.r2) and self.fit.r2 >= LINEAR_R2)

    def to_json(self) -> dict[str, Any]:
        return {
            "robot": self.robot, "mode": self.mode, "values": list(self.values),
            "x": list(self.x), "slope_unit": f"µs per {self.unit}",
            "median_us": [s.median for s in self.update_us],
            "p10_us": [s.p10 for s in self.update_us],
            "p90_us": [s.p90 for s in self.update_us],
            "fit": self.fit.to_json(), "linear": self.linear,
            "fit_with_qp": None if self.fit_with_qp is None else self.fit_with_qp.to_json(),
            "qp_solves_per_update": list(self.qp_solves_per_update),
            "promoted_max": list(self.promoted_max),
        }


_CHAINS: dict[int, Robot] = {}


def _chain(n: int) -> Robot:
    if n not in _CHAINS:
        _CHAINS[n] = load_robot(f"chain{n}")
    return _CHAINS[n]


def chain_setup(n_joints: int, *, observers: int = 0, obstacles: int = 0,
                position_levels: int = 0) -> SceneSetup:
    """A chain of ``n_joints`` in a gentle arc, for the sweeps.

    Levels: ``position_levels`` position tasks, one per level, at the ends of links spread
    along the chain (each asks 5 cm toward −x, +y); without them, the tip's position (1) and
    the posture (2).  ``observers`` spheres (radius 4 cm) spread over the segments,
    ``obstacles`` spheres 1 m above the chain's plane: every pair is checked each update and
    none is ever promoted (the cost of watching, not of avoiding).
    """
    robot = _chain(n_joints)
    q0 = np.full(robot.nq, CHAIN_BEND_RAD)
    kin = robot.compute_kinematics(q0)
    seg = CHAIN_SEGMENT_LENGTH_M
    end = np.array([seg, 0.0, 0.0])
    if position_levels:
        levels = []
        for j in range(position_levels):
            k = max(1, round((j + 1) * n_joints / position_levels))
            frame = f"link_{k}"
            start = kin.point_position(robot.frame_id(frame), end)
            levels.append(Level([PositionTask(frame, start + [-0.05, 0.05, 0.0], end,
                                              name=f"{frame} end", gain=0.5,
                                              max_step=0.02)]))
    else:
        tip = kin.frame_placement(robot.frame_id("tip")).translation.copy()
        levels = [
            Level([PositionTask("tip", tip + [-0.2, 0.2, 0.0], name="tip", gain=0.5,
                                max_step=0.02)]),
            Level([PostureTask(np.zeros(robot.nq), gain=0.05, name="posture")]),
        ]
    per_link = max(1, math.ceil(observers / n_joints))
    obs = []
    for i in range(observers):
        link, slot = i % n_joints + 1, i // n_joints
        obs.append(Observer(f"link_{link}", Sphere([(slot + 0.5) * seg / per_link, 0.0, 0.0],
                                                   0.04), name=f"o{i}"))
    obst = tuple(Sphere([0.1 * j, 0.0, 1.0], 0.05, zone=0.10) for j in range(obstacles))
    return SceneSetup(robot=robot, q0=q0, levels=lambda i, q: levels,
                      obstacles=lambda i: obst, observers=obs,
                      ik_options={"max_joint_step": CHAIN_STEP_RAD})


def _sweep_points(name: str) -> tuple[str, list[SweepPoint]]:
    if name == "observers":
        return "observer–obstacle pair", [
            SweepPoint(n, n * 1.0, chain_setup(PAIR_CHAIN, observers=n, obstacles=1),
                       "progressive") for n in OBSERVER_COUNTS]
    if name == "obstacles":
        return "observer–obstacle pair", [
            SweepPoint(k, k * PAIR_OBSERVERS * 1.0,
                       chain_setup(PAIR_CHAIN, observers=PAIR_OBSERVERS, obstacles=k),
                       "progressive") for k in OBSTACLE_COUNTS]
    if name == "levels":
        return "level", [SweepPoint(n, n * 1.0, chain_setup(LEVEL_CHAIN, position_levels=n),
                                    "none") for n in LEVEL_COUNTS]
    if name == "dof":
        return "DoF", [SweepPoint(n, n * 1.0, chain_setup(n), "none") for n in CHAIN_LENGTHS]
    raise KeyError(name)


SWEEPS = ("observers", "obstacles", "levels", "dof")


def _scaling_units(opts: BenchOptions) -> int:
    n = len(OBSERVER_COUNTS) + len(OBSTACLE_COUNTS) + len(LEVEL_COUNTS) + len(CHAIN_LENGTHS)
    return runs_needed(n, opts.repeat, opts.warmup)


def run_sweep(name: str, opts: BenchOptions, progress: Progress) -> tuple[SweepResult,
                                                                           dict[int, Stats]]:
    """One sweep, its points interleaved; returns the sweep and each point's stats."""
    unit, points = _sweep_points(name)
    steps = opts.steps_or(SCALING_STEPS)
    runners = {str(p.value): SceneRunner(p.setup, p.mode, steps) for p in points}
    times = interleave(runners, opts.repeat, warmup=opts.warmup, progress=progress)
    stats = {p.value: update_stats(times[str(p.value)]) for p in points}
    fit = fit_line([p.x for p in points], [stats[p.value].median for p in points])
    recs = [runners[str(p.value)].record for p in points]
    n_qp = [float(np.mean(r.qp_solves)) for r in recs]
    sweep = SweepResult(
        name, points[-1].setup.robot.name if name != "dof" else "chainN", points[0].mode,
        tuple(p.value for p in points), tuple(p.x for p in points), unit,
        tuple(stats[p.value] for p in points), fit,
        tuple(n_qp), tuple(int(max(r.promoted, default=0)) for r in recs),
        fit_plane([p.x for p in points], n_qp, [stats[p.value].median for p in points]),
    )
    return sweep, stats


def run_scaling(opts: BenchOptions, progress: Progress) -> list[CaseResult]:
    """The four sweeps; the case's own figures are those of the base point (chain16, 16
    observers, 1 obstacle, tip + posture, progressive)."""
    sweeps = {}
    base: Stats | None = None
    for name in SWEEPS:
        sweep, stats = run_sweep(name, opts, progress)
        sweeps[name] = sweep
        if name == "observers":
            base = stats[PAIR_OBSERVERS]
    assert base is not None
    targets = [Target(f"µs per observer–obstacle pair ({n} sweep)", sweeps[n].fit.slope,
                      PAIR_TARGET_US, "µs") for n in ("observers", "obstacles")]
    fields = {
        "sweeps": {n: s.to_json() for n, s in sweeps.items()},
        "slopes_us": {
            "per_pair_observers_sweep": sweeps["observers"].fit.slope,
            "per_pair_obstacles_sweep": sweeps["obstacles"].fit.slope,
            "per_level": sweeps["levels"].fit.slope,
            "per_dof": sweeps["dof"].fit.slope,
        },
        "steps": opts.steps_or(SCALING_STEPS),
    }
    robot = _chain(PAIR_CHAIN)
    return [CaseResult("scaling", robot.name, robot.nv, 2, PAIR_OBSERVERS, 1, "progressive",
                       base, fields, tuple(targets))]


def _run_throughput(opts: BenchOptions, progress: Progress) -> list[CaseResult]:
    from smoothik.bench.throughput import run_throughput  # imports this module

    return run_throughput(opts, progress)


def _throughput_units(opts: BenchOptions) -> int:
    from smoothik.bench.throughput import throughput_units

    return throughput_units(opts)


def _run_self_collision(opts: BenchOptions, progress: Progress) -> list[CaseResult]:
    from smoothik.bench.selfcollision import run_self_collision  # imports this module

    return run_self_collision(opts, progress)


def _self_collision_units(opts: BenchOptions) -> int:
    from smoothik.bench.selfcollision import self_collision_units

    return self_collision_units(opts)


def _units(n_runners: int) -> Callable[[BenchOptions], int]:
    return lambda opts: runs_needed(n_runners, opts.repeat, opts.warmup)


CASES: dict[str, BenchCase] = {
    case.name: case
    for case in (
        BenchCase("pick-a-book", "human22 picks a book, back to a wall; modes none, hard, "
                  "progressive", run_pick_a_book, _units(len(MODES))),
        BenchCase("talos-4-levels", "Talos feet > CoM > hand > posture vs its Pinocchio + "
                  "proxsuite floor", run_talos_floor, _units(2)),
        BenchCase("talos-vs-pink", "the same Talos run vs one weighted pink problem (daqp, "
                  "proxqp)", run_talos_vs_pink,
                  lambda o: runs_needed(1 + (len(PINK_SOLVERS) if pink_available() else 0),
                                        o.repeat, o.warmup)),
        BenchCase("moving-targets", "Talos, targets moved by with_target every update vs "
                  "fixed, and vs levels rebuilt", run_moving, _units(4)),
        BenchCase("scaling", "chain sweeps: observers, obstacles, levels, DoF",
                  run_scaling, _scaling_units),
        BenchCase("cores", "the compiled-core targets for each core of --core (pick-a-book, "
                  "talos vs pink and floor, talos + table + wall)", run_cores, cores_units),
        BenchCase("sweep-throughput", "smoothik check scenes per second: serial, 1-2 "
                  "processes, 1-2 Ray actors; start-up costs", _run_throughput,
                  _throughput_units),
        BenchCase("self-collision", "Talos and G1 auto self-collision pairs: measure and "
                  "the update's guard rows and promotions, per pair", _run_self_collision,
                  _self_collision_units),
    )
}


__all__ = ["CASES", "BenchCase", "BenchOptions", "CaseResult", "SweepResult", "Target",
           "chain_setup"]
