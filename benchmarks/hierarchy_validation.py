"""What validating constant inputs costs a hierarchy solve: ``solve`` against a trusted problem.

A Talos-sized problem (38 variables; four levels: feet 12 rows > CoM 3 > right hand 6 >
posture 38 weighted rows; box bounds on the step, some of them binding; 10 general inequality
rows ``G x ≥ -d`` that ``x = 0`` satisfies, as the approach limits of the observers are) is
solved over and over by the same :class:`~smoothik.hierarchy.HierarchySolver`, for each core:

* ``solve``: the public entry point with the levels as ``(A, b, w)`` tuples, which validates
  everything (shapes, finite rows, weights, bounds, damping, inequalities);
* ``solve_problem``: ``solve_problem(problem)`` on the same data as a
  :class:`~smoothik.problem.HierarchyProblem` (levels as :class:`~smoothik.problem.LevelRows`),
  validated as ``solve``;
* ``trusted``: ``solve_problem(problem, trusted=True)``, which validates nothing.

The compiled core checks what it reads in C++ (a few µs) and so never ran the Python validation
on tuples; the last line times the Python preparation alone, validation against the trusted
stacking.

Every runner is timed in the same process, interleaved (A B C, C B A, ...); the figure is the
median over rounds of the mean time per call in a round, in µs; the ratios are of medians.
All must give the same ``x``, bit for bit (checked, printed).  The Python core runs with
``qp_solver=("daqp", "proxsuite")``: proxsuite first would add its ~2 ms per bounded level,
whose noise on a shared machine exceeds what validation costs.

Run: ``PYTHONPATH=. python benchmarks/hierarchy_validation.py [--rounds N] [--calls N]``.
On a tree whose ``solve_problem`` has no ``trusted`` keyword, ``trusted`` times the plain
``solve_problem`` (the figure "before").
"""

from __future__ import annotations

import argparse
import inspect
import statistics
import time
from collections.abc import Callable

import numpy as np

from smoothik import core as core_switch
from smoothik.hierarchy import HierarchySolver, LinearInequalities
from smoothik.problem import HierarchyProblem, LevelRows

NV = 38


def talos_problem(seed: int = 0) -> HierarchyProblem:
    """The Talos-sized problem described above (the same for every seed-mate)."""
    rng = np.random.default_rng(seed)
    # The free-flyer (6 columns) moves with everything; the legs with the feet and the CoM.
    feet = rng.standard_normal((12, NV)) * (rng.random((12, NV)) < 0.4)
    com = rng.standard_normal((3, NV))
    hand = rng.standard_normal((6, NV)) * (rng.random((6, NV)) < 0.5)
    levels = (
        LevelRows(feet, 1e-3 * rng.standard_normal(12), 1.0),
        LevelRows(com, 0.01 * rng.standard_normal(3), 1.0),
        LevelRows(hand, 0.05 * rng.standard_normal(6), rng.uniform(0.5, 2.0, 6)),
        LevelRows(np.eye(NV), 0.02 * rng.standard_normal(NV), np.full(NV, 1e-2)),
    )
    lower = -rng.uniform(0.005, 0.05, NV)
    upper = rng.uniform(0.005, 0.05, NV)
    lower[:6], upper[:6] = -np.inf, np.inf  # the free-flyer is not bounded
    g_rows = rng.standard_normal((10, NV))
    ineq = LinearInequalities.at_least(g_rows, -rng.uniform(0.001, 0.02, 10))
    return HierarchyProblem(levels, lower, upper, 1e-6, ineq)


def runners(solver: HierarchySolver, problem: HierarchyProblem
            ) -> dict[str, Callable[[], np.ndarray]]:
    """The ways of solving ``problem`` compared, by name."""
    tuples = [(lv.A, lv.b, lv.w) for lv in problem.levels]
    args = (problem.lower, problem.upper, problem.damping)
    has_trusted = "trusted" in inspect.signature(solver.solve_problem).parameters

    def validated() -> np.ndarray:
        return solver.solve(tuples, *args, inequalities=problem.inequalities).x

    def problem_validated() -> np.ndarray:
        return solver.solve_problem(problem).x

    def trusted() -> np.ndarray:
        if has_trusted:
            return solver.solve_problem(problem, trusted=True).x
        return solver.solve_problem(problem).x

    return {"solve": validated, "problem": problem_validated, "trusted": trusted}


def preparations(problem: HierarchyProblem) -> dict[str, Callable[[], object]]:
    """The Python preparation alone: validation (what ``solve`` runs on the Python core)
    against the trusted stacking (what ``solve_problem(trusted=True)`` runs), when the tree has
    both."""
    from smoothik.hierarchy import validate

    tuples = [(lv.A, lv.b, lv.w) for lv in problem.levels]

    def validation() -> object:
        st = validate.validate_levels(tuples)
        validate.validate_bounds(problem.lower, problem.upper, st.n)
        return st

    out: dict[str, Callable[[], object]] = {"validation": validation}
    try:
        from smoothik.hierarchy.nullspace import StackedRows, box_of
    except ImportError:  # the tree before the split
        return out

    def trusted() -> object:
        st = StackedRows.from_rows(problem.levels)
        box_of(problem.lower, problem.upper, st.n)
        return st

    out["trusted"] = trusted
    return out


def measure(run: dict[str, Callable[[], np.ndarray]], rounds: int, calls: int
            ) -> dict[str, float]:
    for fn in run.values():  # warm up (proxsuite objects, caches)
        for _ in range(20):
            fn()
    samples: dict[str, list[float]] = {name: [] for name in run}
    names = list(run)
    for i in range(rounds):
        for name in (names if i % 2 == 0 else names[::-1]):
            fn = run[name]
            t0 = time.perf_counter()
            for _ in range(calls):
                fn()
            samples[name].append((time.perf_counter() - t0) / calls * 1e6)
    return {name: statistics.median(v) for name, v in samples.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rounds", type=int, default=31)
    parser.add_argument("--calls", type=int, default=200)
    opts = parser.parse_args()
    problem = talos_problem()
    cores = ("compiled", "python") if core_switch.available() else ("python",)
    for core in cores:
        orders = (("proxsuite", "daqp"),) if core == "compiled" else (("daqp", "proxsuite"),)
        for order in orders:
            solver = HierarchySolver(core=core, qp_solver=order)
            run = runners(solver, problem)
            xs = [fn() for fn in run.values()]
            same = all(np.array_equal(xs[0], x) for x in xs[1:])
            status = solver.solve_problem(problem).status
            med = measure(run, opts.rounds, opts.calls)
            label = core if core == "compiled" else f"python, {order[0]} first"
            print(f"{label:<24} solve {med['solve']:7.1f} µs  solve_problem "
                  f"{med['problem']:7.1f} µs  trusted {med['trusted']:7.1f} µs  "
                  f"trusted/solve {med['trusted'] / med['solve']:.3f}  trusted/solve_problem "
                  f"{med['trusted'] / med['problem']:.3f}  same x: {same}  "
                  f"levels: {', '.join(status)}")
    prep = measure(preparations(problem), opts.rounds, opts.calls)  # type: ignore[arg-type]
    line = f"{'preparation alone':<24} validation {prep['validation']:7.1f} µs"
    if "trusted" in prep:
        line += (f"  trusted stacking {prep['trusted']:7.1f} µs  "
                 f"ratio {prep['trusted'] / prep['validation']:.3f}")
    print(line)


if __name__ == "__main__":
    main()
