"""The hierarchy alone: the level problems of three bench runs, replayed through each core.

Every ``HierarchySolver.solve_problem`` call of a run (pass 1, pass 2, the guard's re-solves,
the refinement) is recorded with the compiled core: pick-a-book progressive (200 updates),
Talos 4 levels (scene ``talos-reach``, 100 updates) and Talos 4 levels with 7 observers, a
table and a wall (100 updates, ``smoothik bench cores``).  Then each core solves every
recorded problem, ``trusted=True`` as the IK does, interleaved round by round in one process:

* ``compiled``: the C++ hierarchy (smoothik._core), the whole call from Python;
* ``python``: the reference with daqp first (``qp_solver=("daqp", "proxsuite")``; proxsuite
  first would add its ~2 ms per bounded level).

Printed per run: problems, the median over rounds of the mean time per solve [µs] of each
core, the compiled core's own time in its levels (its ``solve_time_s``), and the largest
difference of the two cores' ``x`` relative to ``max(1, |x|)``.

Run: ``PYTHONPATH=. python benchmarks/hierarchy_replay.py [--rounds N]``.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from smoothik.bench.cores import talos_table_wall_setup
from smoothik.bench.runs import SceneRunner
from smoothik.hierarchy import HierarchySolver
from smoothik.options import SolverOptions
from smoothik.problem import HierarchyProblem
from smoothik.scenes import get_scene


def record(which: str) -> list[HierarchyProblem]:
    """Every problem one run of ``which`` solves, in order."""
    problems: list[HierarchyProblem] = []
    real = HierarchySolver.solve_problem

    def spy(self: HierarchySolver, problem: HierarchyProblem, **kwargs: Any) -> Any:
        problems.append(problem)
        return real(self, problem, **kwargs)

    compiled = SolverOptions(core="compiled")
    if which == "pick-a-book":
        scene = get_scene("pick-a-book")
        runner = SceneRunner(scene.build(), "progressive", scene.default_steps, solver=compiled)
    elif which == "talos-4-levels":
        scene = get_scene("talos-reach")
        runner = SceneRunner(scene.build(), scene.default_mode, 100, solver=compiled)
    else:
        runner = SceneRunner(talos_table_wall_setup(), "progressive", 100, solver=compiled)
    HierarchySolver.solve_problem = spy  # type: ignore[method-assign]
    try:
        runner()
    finally:
        HierarchySolver.solve_problem = real  # type: ignore[method-assign]
    return problems


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7)
    args = parser.parse_args()
    solvers = {"compiled": HierarchySolver(core="compiled"),
               "python": HierarchySolver(core="python", qp_solver=("daqp", "proxsuite"))}
    for which in ("pick-a-book", "talos-4-levels", "talos-table-wall"):
        problems = record(which)
        per_round: dict[str, list[float]] = {name: [] for name in solvers}
        order = list(solvers)
        for k in range(args.rounds):
            for name in (order if k % 2 == 0 else order[::-1]):
                solver = solvers[name]
                start = time.perf_counter()
                for p in problems:
                    solver.solve_problem(p, trusted=True)
                per_round[name].append((time.perf_counter() - start) / len(problems))
        ref = [solvers["python"].solve_problem(p, trusted=True) for p in problems]
        got = [solvers["compiled"].solve_problem(p, trusted=True) for p in problems]
        diff = max(float(np.abs(g.x - r.x).max() / max(1.0, float(np.abs(r.x).max())))
                   for g, r in zip(got, ref, strict=True))
        levels_us = float(np.median([sum(g.solve_time_s) for g in got])) * 1e6
        med = {name: float(np.median(t)) * 1e6 for name, t in per_round.items()}
        print(f"{which}: {len(problems)} problems; per solve: compiled {med['compiled']:.1f} µs "
              f"(its levels {levels_us:.1f} µs, median), python {med['python']:.1f} µs "
              f"({med['python'] / med['compiled']:.1f}×); largest |Δx| / max(1, |x|) "
              f"{diff:.1e}")


if __name__ == "__main__":
    main()
