"""What the scale-out tests share (tests/test_parallel.py, tests/test_ray.py)."""

from __future__ import annotations

from typing import Any

import numpy as np

import smoothik as sik
from smoothik.batch import Problem
from smoothik.check import random_scene

SEED, SCENES, UPDATES = 2027, 20, 10


def without_times(obj: Any) -> Any:
    """A report's JSON without its wall times (the only fields that may differ)."""
    if isinstance(obj, dict):
        return {k: without_times(v) for k, v in obj.items()
                if k not in ("seconds", "seconds_per_scene")}
    if isinstance(obj, list):
        return [without_times(v) for v in obj]
    return obj


def batch_problems(n: int = 100) -> list[Problem]:
    """n problems from random scenes (three robots, all modes) and a few broken ones.

    daqp first: proxsuite's dense solver is not bit-reproducible from run to run (fresh QP
    objects given the same arrays return x differing in the last bits, measured on about
    half the level QPs of a Talos update), and about 1 in 100 of these problems then ends
    1e-11..1e-9 m apart, in one process as in two; daqp's answers repeat exactly.
    """
    problems = []
    for i in range(n):
        s = random_scene(SEED, i)
        problems.append(Problem(s.robot, s.levels, s.q0, s.obstacles, s.observers,
                                dict(s.ik_options, mode=sik.MODES[i % 3],
                                     solver=sik.SolverOptions(qp_solver=("daqp", "proxsuite"))),
                                max_iterations=6))
    if n < 42:
        return problems
    good = problems[0]
    problems[7] = Problem(good.robot, (sik.Level([sik.PositionTask("no_such_frame",
                                                                   [0, 0, 0])]),))
    problems[13] = Problem(good.robot, good.levels, np.zeros(3))
    problems[29] = Problem("r2d2", good.levels)
    problems[41] = Problem(good.robot, good.levels, ik_options={"no_such_option": 1})
    return problems
