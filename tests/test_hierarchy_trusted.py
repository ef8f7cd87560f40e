"""``HierarchySolver.solve_problem(problem, trusted=True)``: no validation, the same answers.

The trusted path skips the Python validation (the IK pipeline builds its rows from checked
pieces); it must give the very ``x`` of the validated ``solve``, bit for bit, on either core.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import pytest

from smoothik import core
from smoothik.errors import InvalidInput, ShapeMismatch
from smoothik.hierarchy import HierarchySolver, LinearInequalities, qp_solvers, validate
from smoothik.hierarchy.level_qp import LevelQP, QPSettings
from smoothik.hierarchy.nullspace import StackedRows
from smoothik.problem import HierarchyProblem, LevelRows

CORES = ["python", pytest.param("compiled", marks=pytest.mark.skipif(
    not core.available() and os.environ.get("SMOOTHIK_REQUIRE_CORE") != "1",
    reason="smoothik._core is not built"))]


def _random_problem(seed: int) -> HierarchyProblem:
    """Levels of mixed weights (none, scalar, numpy scalar, per row), an empty level, fixed
    and unbounded coordinates, general rows that x = 0 satisfies."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 16))
    levels = []
    for k in range(int(rng.integers(2, 5))):
        m = int(rng.integers(1, n + 2))
        a, b = rng.standard_normal((m, n)), rng.standard_normal(m)
        weights: list[Any] = [1.0, 2.5, np.float64(0.5), rng.uniform(0.1, 3.0, m)]
        levels.append(LevelRows(a, b, weights[k % 4]))
    levels.insert(1, LevelRows.empty(n))
    lower, upper = -rng.uniform(0.0, 0.5, n), rng.uniform(0.0, 0.5, n)
    lower[0] = upper[0] = 0.0  # a fixed coordinate
    lower[1] = -np.inf
    p = int(rng.integers(1, 6))
    ineq = LinearInequalities.at_least(rng.standard_normal((p, n)), -rng.uniform(0.0, 0.3, p))
    return HierarchyProblem(tuple(levels), lower, upper, float(rng.choice([0.0, 1e-8, 1e-4])),
                            ineq)


@pytest.mark.parametrize("core_name", CORES)
@pytest.mark.parametrize("seed", range(12))
def test_trusted_gives_the_validated_answer_bit_for_bit(core_name: str, seed: int) -> None:
    problem = _random_problem(seed)
    solver = HierarchySolver(core=core_name, qp_solver=("daqp", "proxsuite"))
    tuples = [(lv.A, lv.b, lv.w) for lv in problem.levels]
    ref = solver.solve(tuples, problem.lower, problem.upper, problem.damping,
                       problem.inequalities)
    got = solver.solve_problem(problem, trusted=True)
    assert np.array_equal(got.x, ref.x)
    assert np.array_equal(got.residuals, ref.residuals)
    assert got.status == ref.status and got.ranks == ref.ranks
    assert np.array_equal(solver.solve_problem(problem).x, ref.x)
    # The answer is a real one: within the bounds and the general rows.
    assert problem.lower is not None and problem.upper is not None
    assert np.all(got.x >= problem.lower) and np.all(got.x <= problem.upper)
    assert problem.inequalities is not None
    assert problem.inequalities.violation(got.x) <= 1e-9


@pytest.mark.parametrize("core_name", CORES)
def test_trusted_runs_no_validation(core_name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """With ``trusted`` the validation functions are not called at all (they would raise)."""
    problem = _random_problem(3)
    expected = HierarchySolver(core=core_name).solve_problem(problem).x

    def refuse(*args: Any) -> Any:
        raise AssertionError("validation ran on a trusted problem")

    from smoothik.hierarchy import solver as solver_module

    for name in ("validate_levels", "validate_bounds", "validate_damping",
                 "validate_inequalities"):
        monkeypatch.setattr(solver_module, name, refuse)
    got = HierarchySolver(core=core_name).solve_problem(problem, trusted=True)
    assert np.array_equal(got.x, expected)
    if core_name == "python":  # (the compiled core checks tuples and LevelRows in C++)
        with pytest.raises(AssertionError, match="validation ran"):
            HierarchySolver(core=core_name).solve_problem(problem)  # untrusted: validated


@pytest.mark.parametrize("core_name", CORES)
def test_untrusted_problem_is_validated_with_the_usual_errors(core_name: str) -> None:
    good = _random_problem(5)
    bad_a = good.levels[0].A.copy()
    bad_a[0, 1] = np.nan
    nan_rows = HierarchyProblem((LevelRows(bad_a, good.levels[0].b),) + good.levels[1:],
                                good.lower, good.upper, good.damping, good.inequalities)
    solver = HierarchySolver(core=core_name)
    with pytest.raises(InvalidInput, match=r"levels\[0\]\.A\[0, 1\]"):
        solver.solve_problem(nan_rows)
    crossed = HierarchyProblem(good.levels, good.upper + 1.0, good.upper, good.damping)
    with pytest.raises(InvalidInput, match="lower"):
        solver.solve_problem(crossed)
    narrow = LinearInequalities(np.ones((1, 2)), np.zeros(1), np.ones(1))
    with pytest.raises(ShapeMismatch, match="inequalities.matrix"):
        solver.solve_problem(HierarchyProblem(good.levels, inequalities=narrow))


@pytest.mark.skipif(not core.available(), reason="smoothik._core is not built")
def test_compiled_trusted_hands_what_it_cannot_read_to_the_validation() -> None:
    """The compiled core checks what it reads; a trusted problem it declines (a NaN row) goes
    to the validated path, which names the culprit instead of solving garbage."""
    good = _random_problem(7)
    bad_b = good.levels[0].b.copy()
    bad_b[-1] = np.inf
    problem = HierarchyProblem((LevelRows(good.levels[0].A, bad_b),) + good.levels[1:],
                               good.lower, good.upper, good.damping, good.inequalities)
    with pytest.raises(InvalidInput, match=r"levels\[0\]\.b"):
        HierarchySolver(core="compiled").solve_problem(problem, trusted=True)


def test_trusted_stacking_matches_the_validated_one() -> None:
    problem = _random_problem(9)
    trusted = StackedRows.from_rows(problem.levels)
    checked = validate.validate_levels(list(problem.levels))
    assert trusted.starts == checked.starts and trusted.nonempty == checked.nonempty
    assert np.array_equal(trusted.a, checked.a) and np.array_equal(trusted.b, checked.b)
    for sw_t, sw_c in zip(trusted.sqrt_w, checked.sqrt_w, strict=True):
        assert type(sw_t) is type(sw_c) and np.array_equal(sw_t, sw_c)


def test_the_fallback_chain_is_the_named_solvers_in_order() -> None:
    prox = qp_solvers.Proxsuite()
    names = [s.name for s in qp_solvers.build_chain(("daqp", "proxsuite"), True, prox)]
    assert names == ["daqp", "proxsuite", "qpsolvers", "primal_active_set", "daqp_widened"]
    strict = qp_solvers.build_chain(("proxsuite",), False, prox)
    assert [(s.name, s.status) for s in strict] == [("proxsuite", "solved")]
    # Every link solves a small box QP to the same exact minimiser: y = clip(-g / h).
    h, g = np.array([2.0, 1.0]), np.array([-4.0, 0.5])
    qp = LevelQP(0, h, g, np.eye(2), np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    settings = QPSettings(eps_abs=1e-9, max_iter=100)
    for link in qp_solvers.build_chain(("daqp", "proxsuite"), True, prox):
        attempt = link.solve(qp, settings)
        assert attempt.candidates, link.name
        np.testing.assert_allclose(attempt.candidates[0][0], [1.0, -0.5], atol=1e-8)
