"""Per-update cost of the observer–obstacle measurement, this tree against a baseline revision.

Talos's observers (``talos_observers``: six spheres on the arms and the hand, a capsule on the
torso) at ``q0`` against nine obstacles of every kind.  Both geometries run in this one process
(the baseline's ``smoothik/geometry.py`` is read from git and loaded as a module of its own),
interleaved (A B, B A, ...); every figure is the median over repeats of one call's time [µs]:

* ``spheres``: ``ObstacleBatch.sphere_distances`` of the six sphere observers (the hot path);
* ``coal``: the capsule observer against the nine obstacles by ``DistanceQuery`` (coal);
* ``measure``: both, what ``observers.observe`` does per update beyond the kinematics;
* ``batch``: building the ``ObstacleBatch`` (once per update when obstacles move);
* ``point_distances``: the nine obstacles one at a time (not on the update's path).

Usage: ``PYTHONPATH=. python benchmarks/obstacle_distances.py [--baseline REV] [--repeat N]``.
The default baseline is the last revision with the single-module ``smoothik/geometry.py``.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import time
import types
from collections.abc import Callable
from pathlib import Path

import numpy as np

from smoothik import geometry, load_robot
from smoothik.scenes.humanoids import talos_observers

BASELINE = "6f818652527659a05742641ce466e3a3d7d1ec8b"
REPO = Path(__file__).resolve().parent.parent

# (kind, parameters): the scene talos-wall-reach's four obstacles and five more around Talos.
OBSTACLES: tuple[tuple[str, tuple], ...] = (
    ("HalfSpace", ([-1.0, 0.0, 0.0], -0.60, 0.05)),
    ("Sphere", ([0.35, -0.30, 0.95], 0.07, 0.05)),
    ("Capsule", ([0.30, 0.05, 0.6], [0.30, 0.05, 1.6], 0.04, 0.05)),
    ("Cylinder", ([0.50, -0.30, 0.595], [0.0, 0.0, 1.0], 0.20, 0.05, 0.05)),
    ("Sphere", ([0.20, 0.40, 1.10], 0.10, 0.05)),
    ("Capsule", ([-0.40, -0.50, 0.2], [-0.40, 0.50, 0.2], 0.05, 0.08)),
    ("Cylinder", ([0.0, 0.6, 1.0], [1.0, 0.0, 0.0], 0.05, 0.6, 0.05)),
    ("HalfSpace", ([0.0, 0.0, -1.0], -1.9, 0.10)),
    ("Sphere", ([-0.35, 0.0, 1.2], 0.08, 0.05)),
)


def load_baseline(rev: str) -> types.ModuleType:
    """The baseline's ``smoothik/geometry.py`` as a module named ``geometry_baseline``."""
    try:
        src = subprocess.run(["git", "show", f"{rev}:smoothik/geometry.py"], cwd=REPO,
                             check=True, capture_output=True, text=True).stdout
    except subprocess.CalledProcessError as exc:
        sys.exit(f"no smoothik/geometry.py at {rev}: {exc.stderr.strip()}")
    module = types.ModuleType("geometry_baseline")
    sys.modules[module.__name__] = module  # dataclasses resolve annotations through it
    exec(compile(src, f"{rev}:smoothik/geometry.py", "exec"), module.__dict__)
    return module


def workload(geo: types.ModuleType) -> dict[str, Callable[[], object]]:
    """The calls to time, built with the geometry module ``geo``."""
    robot = load_robot("talos")
    kin = robot.compute_kinematics(robot.q0)
    observers = talos_observers()
    placements = [kin.data.oMf[robot.frame_id(o.frame)] for o in observers]
    spheres = [(o.shape, M) for o, M in zip(observers, placements, strict=True)
               if type(o.shape).__name__ == "Sphere"]
    centres = np.array([M.rotation @ s.center + M.translation for s, M in spheres])
    radii = np.array([s.radius for s, _ in spheres])
    others = [(getattr(geo, type(o.shape).__name__)(o.shape.a, o.shape.b, o.shape.radius),
               np.array(M.rotation), np.array(M.translation))
              for o, M in zip(observers, placements, strict=True)
              if type(o.shape).__name__ == "Capsule"]
    obstacles = [getattr(geo, kind)(*args) for kind, args in OBSTACLES]
    batch = geo.ObstacleBatch(obstacles)
    query = geo.DistanceQuery()

    def coal_pairs() -> None:
        for shape, R, p in others:
            for o in obstacles:
                query.shape_distance(o, shape, R, p)

    def measure() -> None:
        batch.sphere_distances(centres, radii)
        coal_pairs()

    return {
        "spheres": lambda: batch.sphere_distances(centres, radii),
        "coal": coal_pairs,
        "measure": measure,
        "batch": lambda: geo.ObstacleBatch(obstacles),
        "point_distances": lambda: [geo.point_distances(o, centres) for o in obstacles],
    }


def per_call_us(fn: Callable[[], object], inner: int) -> float:
    start = time.perf_counter_ns()
    for _ in range(inner):
        fn()
    return (time.perf_counter_ns() - start) / inner / 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--baseline", default=BASELINE, help="git revision (default: %(default)s)")
    parser.add_argument("--repeat", type=int, default=15)
    parser.add_argument("--inner", type=int, default=200)
    args = parser.parse_args()
    runs = {"before": workload(load_baseline(args.baseline)), "after": workload(geometry)}
    times: dict[str, dict[str, list[float]]] = {side: {k: [] for k in runs[side]}
                                                 for side in runs}
    for side in runs:  # once untimed
        for fn in runs[side].values():
            fn()
    for r in range(args.repeat):
        order = ("before", "after") if r % 2 == 0 else ("after", "before")
        for name in runs["after"]:
            for side in order:
                times[side][name].append(per_call_us(runs[side][name], args.inner))
    print(f"{'per call [µs]':<16}{'before':>10}{'after':>10}{'after/before':>14}")
    for name in runs["after"]:
        before = statistics.median(times["before"][name])
        after = statistics.median(times["after"][name])
        print(f"{name:<16}{before:>10.2f}{after:>10.2f}{after / before:>14.3f}")


if __name__ == "__main__":
    main()
