"""The ``self-collision`` case of ``smoothik bench`` (issue 15): what the self-collision pairs
cost per update, per checked pair.

For Talos and G1 with ``SelfCollision(observers_from_collision(robot), pairs="auto")``, at
``steps`` random configurations within the joint limits:

* ``measure``: every pair's distance, normal and witness points (:meth:`SelfCollision.measure`);
* ``update``: what :meth:`smoothik.IK.step` adds per update — the measure, the guard rows of
  the close pairs and the promotions under a pass-1 step (:class:`SelfPass`).

Both run on kinematics computed beforehand (the update computes them anyway) and are reported
per update and per pair, for the compiled kernels (the default core; the target) and for the
NumPy reference (``python_update_us``, ``python_per_pair_us``) in the same run; the issue's
target is 1 µs per checked pair per update (reported, never asserted).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable

import numpy as np

from smoothik.bench.cases import PAIR_TARGET_US, BenchOptions, CaseResult, Target
from smoothik.bench.measure import (
    Progress,
    Stats,
    interleave,
    per_update_us,
    runs_needed,
    update_stats,
)
from smoothik.collision import observers_from_collision
from smoothik.core import resolve
from smoothik.robot import Kinematics, load_robot
from smoothik.selfcollision import SelfCollision, SelfPass
from smoothik.viscosity import linear

ROBOTS = ("talos", "g1")
DEFAULT_STEPS = 50
#: Pass-1 step used for the promotions [rad]: a typical bounded update.
STEP_RAD = 0.02


def _runners(name: str, steps: int) -> tuple[dict, dict]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        robot = load_robot(name)
    sc = SelfCollision(observers_from_collision(robot))
    pairs = len(sc.pairs_for(robot))
    rng = np.random.default_rng(0)
    configs = [robot.random_configuration(rng, margin=0.1) for _ in range(steps)]
    steps_dq = [STEP_RAD * rng.uniform(-1.0, 1.0, robot.nv) for _ in range(steps)]
    kins = []
    for q in configs:  # each its own data: the views stay valid side by side
        kins.append(Kinematics(robot, q, robot.model.createData(), False))  # never stale

    def measure() -> np.ndarray:
        out = np.empty(steps)
        for k, kin in enumerate(kins):
            t = time.perf_counter()
            sc.measure(kin)
            out[k] = time.perf_counter() - t
        return out

    def update(core: str) -> Callable[[], np.ndarray]:
        def run() -> np.ndarray:
            out = np.empty(steps)
            for k, kin in enumerate(kins):
                t = time.perf_counter()
                sp = SelfPass(sc, kin, core=core)
                sp.guard_rows()
                sp.promotions(steps_dq[k], linear, False)
                out[k] = time.perf_counter() - t
            return out
        return run

    info = {"robot": robot, "pairs": pairs, "observers": len(sc.observers)}
    return {f"{name}:measure": measure, f"{name}:update": update(resolve(None)),
            f"{name}:update:python": update("python")}, info


def run_self_collision(opts: BenchOptions, progress: Progress) -> list[CaseResult]:
    """Talos and G1, measure and update runners interleaved in one process."""
    steps = opts.steps_or(DEFAULT_STEPS)
    runners: dict = {}
    infos = {}
    for name in ROBOTS:
        r, info = _runners(name, steps)
        runners.update(r)
        infos[name] = info
    times = interleave(runners, opts.repeat, warmup=opts.warmup, progress=progress)
    results = []
    for name in ROBOTS:
        info = infos[name]
        robot, pairs = info["robot"], info["pairs"]
        upd: Stats = update_stats(times[f"{name}:update"])
        meas = Stats.of(per_update_us(times[f"{name}:measure"]))
        ref: Stats = update_stats(times[f"{name}:update:python"])
        per_pair = upd.median / max(pairs, 1)
        results.append(CaseResult(
            "self-collision", robot.name, robot.nv, 0, info["observers"], 0, "progressive",
            upd,
            {"pairs": pairs, "measure_us": meas.to_json(), "per_pair_us": per_pair,
             "measure_per_pair_us": meas.median / max(pairs, 1), "steps": steps,
             "core": resolve(None), "python_update_us": ref.median,
             "python_per_pair_us": ref.median / max(pairs, 1)},
            (Target("self-collision per checked pair per update", per_pair, PAIR_TARGET_US,
                    "us"),)))
    return results


def self_collision_units(opts: BenchOptions) -> int:
    """Runs the progress bar counts: three runners per robot."""
    return runs_needed(3 * len(ROBOTS), opts.repeat, opts.warmup)


__all__ = ["run_self_collision", "self_collision_units"]
