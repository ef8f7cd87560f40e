"""``smoothik bench cores``: the compiled core's four targets, each core measured in one run.

The targets of the compiled-core issue, for every core of ``--core`` (both by default), all
runners interleaved in one process (:func:`smoothik.bench.measure.interleave`):

=====================  ======================================================================
``pick-a-book``        the humanoid scene, progressive: median per update ≤ 300 µs
``talos-4-levels``     feet > CoM > hand > posture (scene ``talos-reach``): ``pink_ratio``
                       (against pink with daqp, the same tasks, pink's errors beside ours)
                       ≤ 1, and ``floor_ratio`` (against the bare Pinocchio kinematics and
                       daqp solves of the same run) ≤ 2
``talos-table-wall``   the same 4 levels with 7 observers, a table and a wall, as a new user
                       would set them up: median ≤ 500 µs
=====================  ======================================================================

Every result carries the per-stage medians (``stages_us``: kinematics, tasks, pass1,
observers, pass2, integrate) and, for the compiled core, the speed-up over the Python one.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from smoothik.bench.measure import Progress, Stats, interleave, runs_needed, update_stats
from smoothik.bench.pink_ref import PinkRunner, level_costs_for, pink_available
from smoothik.bench.runs import FloorRunner, SceneRunner, record_floor
from smoothik.geometry import Cylinder, HalfSpace
from smoothik.options import SolverOptions
from smoothik.scenes import SceneSetup, get_scene
from smoothik.scenes.humanoids import talos_observers
from smoothik.scenes.talos import RIGHT_HAND, talos_reach_setup

#: Targets of the compiled-core issue (reported, never asserted).
PICK_A_BOOK_TARGET_US = 300.0
PINK_RATIO_TARGET = 1.0
FLOOR_RATIO_TARGET = 2.0
TABLE_WALL_TARGET_US = 500.0
#: The pink backend the pink_ratio target is about.
PINK_SOLVER = "daqp"
#: Updates of the Talos runs (the scene's own length).
TALOS_STEPS = 100


def talos_table_wall_setup() -> SceneSetup:
    """Talos' 4 levels (``talos-reach``) with its 7 observers, a table under the hand's path
    and a wall just beyond its target."""
    base = talos_reach_setup()
    robot = base.robot
    kin = robot.compute_kinematics(base.q0)
    hand = kin.frame_placement(robot.frame_id(RIGHT_HAND)).translation
    target = hand + np.array([0.25, -0.10, 0.15])
    obstacles = (
        # A round table top 15 cm below the hand's start, 5 cm thick [m].
        Cylinder([target[0], target[1], hand[2] - 0.175], [0.0, 0.0, 1.0], 0.30, 0.05,
                 zone=0.05),
        # A wall 5 cm beyond the target: x <= target_x + 0.05 stays free.
        HalfSpace([-1.0, 0.0, 0.0], -(target[0] + 0.05), zone=0.05),
    )
    return SceneSetup(robot=robot, q0=base.q0, levels=base.levels,
                      obstacles=lambda i: obstacles, observers=talos_observers(),
                      ik_options=dict(base.ik_options), goal_task=base.goal_task)


def _units(opts: Any) -> int:
    cores = tuple(getattr(opts, "cores", ("python", "compiled")))
    pinks = 1 if pink_available() else 0
    return runs_needed(3 * len(cores) + 1 + pinks, opts.repeat, opts.warmup)


def run_cores(opts: Any, progress: Progress) -> list[Any]:
    """The four targets for every core of ``opts.cores``, interleaved."""
    from smoothik.bench.cases import CaseResult, Target, _errors

    cores: Sequence[str] = tuple(getattr(opts, "cores", ("python", "compiled")))
    pab = get_scene("pick-a-book")
    pab_steps = opts.steps_or(pab.default_steps)
    talos_steps = opts.steps_or(TALOS_STEPS)
    talos = get_scene("talos-reach")
    builders: dict[str, tuple[Callable[[], SceneSetup], str, int]] = {
        "pick-a-book": (pab.build, "progressive", pab_steps),
        "talos-4-levels": (talos.build, talos.default_mode, talos_steps),
        "talos-table-wall": (talos_table_wall_setup, "progressive", talos_steps),
    }
    runners: dict[str, Callable[[], np.ndarray]] = {}
    scene_runners: dict[tuple[str, str], SceneRunner] = {}
    for core in cores:
        for case, (build, mode, steps) in builders.items():
            runner = SceneRunner(build(), mode, steps, solver=SolverOptions(core=core))
            scene_runners[case, core] = runner
            runners[f"{case}/{core}"] = runner
    # The floor: Pinocchio's kinematics and daqp's solves of the level QPs of the same run (the
    # Python core records them; daqp is the fastest exact solver of these QPs).
    talos_setup = talos.build()
    record = record_floor(talos.build(), talos.default_mode, talos_steps,
                          solver=SolverOptions(qp_solver=("daqp", "proxsuite"), core="python"))
    floor = FloorRunner(talos_setup.robot, record, 1e-9, 300)
    runners["floor"] = floor
    pink: PinkRunner | None = None
    if pink_available():
        pink = PinkRunner(talos_setup, PINK_SOLVER, talos_steps,
                          level_costs_for(talos_setup.levels(0, talos_setup.q0)))
        runners[f"pink-{PINK_SOLVER}"] = pink
    times = interleave(runners, opts.repeat, warmup=opts.warmup, progress=progress)
    stats: dict[str, Stats] = {name: update_stats(t) for name, t in times.items()}
    floor_us = stats["floor"].median
    results = []
    for (case, core), runner in scene_runners.items():
        st = stats[f"{case}/{core}"]
        rec = runner.record
        fields: dict[str, Any] = {
            "core": core,
            "steps": runner.steps,
            "stages_us": runner.stage_medians_us(),
            "qp_solves_per_update": float(np.mean(rec.qp_solves)) if rec.qp_solves else 0.0,
            "promoted_max": int(max(rec.promoted, default=0)),
            "final_errors": runner.final_errors(),
        }
        if core != "python" and (case, "python") in scene_runners:
            fields["speedup_vs_python"] = stats[f"{case}/python"].median / st.median
        targets = []
        if case == "pick-a-book":
            targets.append(Target(f"pick-a-book progressive median ({core})", st.median,
                                  PICK_A_BOOK_TARGET_US, "µs"))
        elif case == "talos-table-wall":
            targets.append(Target(f"talos 4 levels + 7 observers + table + wall ({core})",
                                  st.median, TABLE_WALL_TARGET_US, "µs"))
        else:
            ratio = st.median / floor_us
            fields["floor_us"] = floor_us
            fields["floor_ratio"] = ratio
            fields["floor"] = {"kinematics_us": float(np.median(floor.kinematics_s) * 1e6),
                               "qp_us": float(np.median(floor.qp_s) * 1e6),
                               "qp_solves_per_update": record.qps_per_update}
            targets.append(Target(f"talos floor_ratio ({core})", ratio, FLOOR_RATIO_TARGET, "×"))
            errors = {"smoothik": _errors(talos_setup, runner.steps, rec.trajectory)}
            if pink is not None:
                pink_st = stats[f"pink-{PINK_SOLVER}"]
                fields["pink_us"] = pink_st.median
                fields["pink_ratio"] = st.median / pink_st.median
                errors[f"pink-{PINK_SOLVER}"] = _errors(talos_setup, runner.steps,
                                                        pink.trajectory)
                targets.append(Target(f"talos pink_ratio ({PINK_SOLVER}, {core})",
                                      fields["pink_ratio"], PINK_RATIO_TARGET, "×"))
            else:
                fields["pink_ratio"] = None
                fields["skipped"] = "pin-pink is not installed: pip install 'smoothik[bench]'"
            fields["task_errors"] = errors
        levels, observers, obstacles = runner.sizes()
        results.append(CaseResult(f"cores:{case}", runner.robot.name, runner.robot.nv, levels,
                                  observers, obstacles, runner.mode, st, fields,
                                  tuple(targets)))
    return results


__all__ = ["run_cores", "talos_table_wall_setup"]
