"""Tests of smoothik.hierarchy against independent brute-force references.

References written here, sharing no code with the solver:

* :func:`lexicographic_reference` -- sequential least squares with truncated pseudo-inverses and
  explicit null-space projectors P = I - pinv(A P) A P (unbounded, damping 0);
* :func:`brute_force_bounded` -- each level solved by enumerating which bounds are active and
  solving every equality-constrained KKT system (tiny n only).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from smoothik.errors import EmptyStack, InvalidInput, ShapeMismatch, SolverError
from smoothik.hierarchy import (
    HierarchySolution,
    HierarchySolver,
    LinearInequalities,
    solve_hierarchy,
)

BOUND_TOL = 1e-9
RES_TOL = 1e-7
DATA = Path(__file__).parent / "data"
# Statuses of a bounded level whose answer was checked (which of them depends on which solver
# succeeded, which may differ between machines: tests accept either).
VERIFIED = ("solved", "solved_fallback")

# A division by zero or an invalid operation inside the solver is a bug even when the result
# happens to come out right.
pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")

Levels = list[tuple[Any, ...]]


# ---------------------------------------------------------------------------- references


def _truncated_pinv(m: np.ndarray) -> tuple[np.ndarray, float]:
    """Pseudo-inverse dropping singular values <= 1e-9 max(1, s_max); smallest kept one."""
    u, s, vt = np.linalg.svd(m, full_matrices=False)
    keep = s > 1e-9 * max(1.0, float(s[0]) if s.size else 0.0)
    kept = float(s[keep][-1]) if keep.any() else np.inf
    return (vt[keep].T / s[keep]) @ u[:, keep].T, kept


def _sqrt_w(level: tuple[Any, ...]) -> np.ndarray:
    w = level[2] if len(level) > 2 else 1.0
    return np.sqrt(np.broadcast_to(np.asarray(w, dtype=float), np.shape(level[1])))


def lexicographic_reference(
    levels: Levels, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """x, per-level residuals, final null-space projector and smallest kept singular value."""
    x = np.zeros(n)
    proj = np.eye(n)
    s_min = np.inf
    for level in levels:
        a, b = np.asarray(level[0], float), np.asarray(level[1], float)
        if a.shape[0] == 0:
            continue
        sw = _sqrt_w(level)
        aw, bw = a * sw[:, None], b * sw
        ap = aw @ proj
        pinv, kept = _truncated_pinv(ap)
        s_min = min(s_min, kept)
        x = x + pinv @ (bw - aw @ x)
        proj = proj - pinv @ ap
    residuals = np.array([np.linalg.norm(np.asarray(lv[0]) @ x - lv[1]) for lv in levels])
    return x, residuals, proj, s_min


def brute_force_bounded(
    levels: Levels, lower: np.ndarray, upper: np.ndarray, damping: float
) -> list[np.ndarray | None]:
    """Per level, its optimum under the box by enumerating active bounds (3^n KKT solves)."""
    n = lower.size
    eq_rows = np.zeros((0, n))
    eq_vals = np.zeros(0)
    out: list[np.ndarray | None] = []
    for level in levels:
        a, b = np.asarray(level[0], float), np.asarray(level[1], float)
        if a.shape[0] == 0:
            out.append(None)
            continue
        sw = _sqrt_w(level)
        aw, bw = a * sw[:, None], b * sw
        best: tuple[float, np.ndarray] | None = None
        for combo in itertools.product((0, 1, 2), repeat=n):
            pattern = np.array(combo)
            fix = pattern > 0
            x = np.where(pattern == 1, lower, upper)
            if not np.isfinite(x[fix]).all():
                continue
            free = ~fix
            nf, ne = int(free.sum()), eq_rows.shape[0]
            kkt = np.block(
                [
                    [aw[:, free].T @ aw[:, free] + damping * np.eye(nf), eq_rows[:, free].T],
                    [eq_rows[:, free], np.zeros((ne, ne))],
                ]
            )
            rhs = np.concatenate(
                [aw[:, free].T @ (bw - aw[:, fix] @ x[fix]), eq_vals - eq_rows[:, fix] @ x[fix]]
            )
            x[free] = np.linalg.lstsq(kkt, rhs, rcond=1e-13)[0][:nf]
            if ne and np.abs(eq_rows @ x - eq_vals).max() > 1e-8:
                continue
            if (x < lower - 1e-9).any() or (x > upper + 1e-9).any():
                continue
            f = 0.5 * np.sum((aw @ x - bw) ** 2) + 0.5 * damping * x @ x
            if best is None or f < best[0] - 1e-13:
                best = (f, x.copy())
        assert best is not None  # the previous optimum is always feasible
        out.append(best[1])
        eq_rows = np.vstack([eq_rows, aw])
        eq_vals = np.concatenate([eq_vals, aw @ best[1]])
    return out


# ---------------------------------------------------------------------------- random stacks


def random_level(rng: np.random.Generator, n: int, kind: str, previous: Levels) -> tuple[Any, ...]:
    m = int(rng.integers(1, n + 1))
    if kind == "full":
        a = rng.standard_normal((m, n))
    elif kind == "lowrank":  # rank-deficient: A = U V with inner dimension < rows
        inner = int(rng.integers(1, max(2, min(m, n))))
        a = rng.standard_normal((m, inner)) @ rng.standard_normal((inner, n))
    elif kind == "dup" and any(len(lv[1]) for lv in previous):  # rows of a higher level
        sources = [lv[0] for lv in previous if len(lv[1])]
        pick = sources[int(rng.integers(0, len(sources)))]
        a = pick[rng.integers(0, pick.shape[0], size=m)] * rng.choice([1.0, -2.0])
    elif kind == "empty":
        a = np.zeros((0, n))
    else:
        a = rng.standard_normal((m, n))
    b = rng.standard_normal(a.shape[0])
    if a.shape[0] and rng.random() < 0.3:
        return (a, b, rng.uniform(0.1, 10.0, a.shape[0]) if rng.random() < 0.5 else 3.0)
    return (a, b)


KINDS = {
    "full_rank": ("full",),
    "rank_deficient": ("lowrank", "lowrank", "full"),
    "duplicated": ("dup", "full", "lowrank"),
    "mixed": ("full", "lowrank", "dup", "empty"),
}


def random_stack(
    rng: np.random.Generator, n: int, family: str, posture: bool | None = None
) -> Levels:
    levels: Levels = []
    for _ in range(int(rng.integers(2, 6))):
        levels.append(random_level(rng, n, str(rng.choice(KINDS[family])), levels))
    if not any(len(lv[1]) for lv in levels):
        levels.append(random_level(rng, n, "full", levels))
    if posture if posture is not None else rng.random() < 0.5:  # full-rank posture at the bottom
        a = np.eye(n) if rng.random() < 0.5 else rng.standard_normal((n, n))
        levels.append((a, rng.standard_normal(n)))
    return levels


def random_box(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Box bounds containing 0 (some exactly at 0, some infinite)."""
    lower = -rng.uniform(0.0, 1.0, n) * (rng.random(n) < 0.9)
    upper = rng.uniform(0.0, 1.0, n)
    lower[rng.random(n) < 0.1] = -np.inf
    upper[rng.random(n) < 0.1] = np.inf
    return lower, upper


def assert_in_bounds(x: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
    assert np.all(x >= lower - BOUND_TOL), float(np.max(lower - x))
    assert np.all(x <= upper + BOUND_TOL), float(np.max(x - upper))


# ---------------------------------------------------------------------------- unbounded


@pytest.mark.parametrize("family", sorted(KINDS))
def test_matches_lexicographic_reference(family: str) -> None:
    """60 seeded stacks per family (240 in all), n in {5, 12, 38}, damping 0 and 1e-12."""
    rng = np.random.default_rng(sorted(KINDS).index(family))
    solver = HierarchySolver()
    n_deficient = n_unique = n_damped = 0
    for _ in range(60):
        n = int(rng.choice([5, 12, 38]))
        levels = random_stack(rng, n, family)
        x_ref, res_ref, proj, s_min = lexicographic_reference(levels, n)
        rows = np.array([len(lv[1]) for lv in levels])

        sol = solver.solve(levels, damping=0.0)
        assert [s == "empty" for s in sol.status] == list(rows == 0)
        assert "solved" not in sol.status  # no bounds, never a QP
        np.testing.assert_allclose(sol.residuals, res_ref, rtol=RES_TOL, atol=RES_TOL)
        assert sum(sol.ranks) == n - round(float(np.trace(proj)))
        n_deficient += int(np.any((np.array(sol.ranks) < rows) & (rows > 0)))
        if np.abs(proj).max() < 1e-8:  # the lexicographic solution is unique
            n_unique += 1
            np.testing.assert_allclose(sol.x, x_ref, rtol=RES_TOL, atol=RES_TOL)

        # A tiny damping only shifts the result by ~damping / s^2 (s kept singular values).
        if 1e-12 / s_min**2 <= 1e-9:
            n_damped += 1
            damped = solver.solve(levels, damping=1e-12)
            np.testing.assert_allclose(damped.residuals, res_ref, rtol=RES_TOL, atol=RES_TOL)
            if np.abs(proj).max() < 1e-8:
                np.testing.assert_allclose(damped.x, x_ref, rtol=RES_TOL, atol=RES_TOL)
    # The families really exercise what they claim.
    if family != "full_rank":
        assert n_deficient >= 20
    assert n_unique >= 10
    assert n_damped >= 30


def test_damping_regularises_towards_zero() -> None:
    """One underdetermined level: x = argmin |A x - b|_W^2 + d |x|^2 (augmented lstsq)."""
    rng = np.random.default_rng(7)
    a, b, w = rng.standard_normal((4, 9)), rng.standard_normal(4), rng.uniform(0.5, 2.0, 4)
    for damping in (1e-8, 1e-2, 1.0):
        sol = solve_hierarchy([(a, b, w)], damping=damping)
        sw = np.sqrt(w)
        stacked = np.vstack([sw[:, None] * a, np.sqrt(damping) * np.eye(9)])
        x = np.linalg.lstsq(stacked, np.concatenate([sw * b, np.zeros(9)]), rcond=None)[0]
        np.testing.assert_allclose(sol.x, x, rtol=1e-9, atol=1e-12)
        assert sol.status == ("closed_form",) and sol.ranks == (4,)


def test_scalar_weight_equals_scaled_rows() -> None:
    rng = np.random.default_rng(3)
    a0, b0 = rng.standard_normal((3, 6)), rng.standard_normal(3)
    a1, b1 = rng.standard_normal((8, 6)), rng.standard_normal(8)
    weighted = solve_hierarchy([(a0, b0), (a1, b1, 4.0)], damping=1e-3)
    scaled = solve_hierarchy([(a0, b0), (2.0 * a1, 2.0 * b1)], damping=1e-3)
    np.testing.assert_allclose(weighted.x, scaled.x, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(weighted.residuals[1] * 2.0, scaled.residuals[1], rtol=1e-10)


def test_per_row_weights_trade_off_within_a_level() -> None:
    """Two incompatible rows: the heavier one wins in proportion to the weights."""
    a = np.array([[1.0], [1.0]])
    b = np.array([0.0, 1.0])
    sol = solve_hierarchy([(a, b, np.array([1.0, 3.0]))], damping=0.0)
    assert sol.x[0] == pytest.approx(0.75, abs=1e-12)
    np.testing.assert_allclose(sol.residuals, [np.hypot(0.75, 0.25)], rtol=1e-12)


# ---------------------------------------------------------------------------- bounds


@pytest.mark.parametrize("damping", [1e-4, 0.0])
def test_bounded_matches_brute_force(damping: float) -> None:
    """Tiny stacks (n <= 4): every level's residual equals the enumerated optimum."""
    rng = np.random.default_rng(11 if damping else 12)
    solver = HierarchySolver()
    n_bounded = 0
    for _ in range(40):
        n = int(rng.integers(2, 5))
        levels = random_stack(rng, n, "mixed", posture=rng.random() < 0.3)
        lower, upper = -rng.uniform(0.05, 1.0, n), rng.uniform(0.05, 1.0, n)
        sol = solver.solve(levels, lower, upper, damping=damping)
        assert_in_bounds(sol.x, lower, upper)
        n_bounded += "solved" in sol.status
        for k, x_k in enumerate(brute_force_bounded(levels, lower, upper, damping)):
            if x_k is None:
                assert sol.residuals[k] == 0.0 and sol.status[k] == "empty"
                continue
            expected = np.linalg.norm(np.asarray(levels[k][0]) @ x_k - levels[k][1])
            assert sol.residuals[k] == pytest.approx(expected, abs=RES_TOL, rel=RES_TOL)
    assert n_bounded >= 20  # the bounds did bite


def test_strict_priority_with_bounds() -> None:
    """Removing, changing or adding lower levels never improves nor degrades a higher one."""
    rng = np.random.default_rng(2024)
    shared = HierarchySolver()
    n_solved = 0
    for trial in range(60):
        n = int(rng.choice([3, 5, 12, 38]))
        levels = random_stack(rng, n, "mixed")
        lower, upper = random_box(rng, n)
        damping = float(rng.choice([0.0, 1e-12, 1e-8, 1e-4]))
        sol = shared.solve(levels, lower, upper, damping)
        assert_in_bounds(sol.x, lower, upper)
        n_solved += sol.status.count("solved")
        for k in range(len(levels)):
            if not any(len(lv[1]) for lv in levels[: k + 1]):
                continue  # an all-empty prefix is not a problem (EmptyStack)
            alone = solve_hierarchy(levels[: k + 1], lower, upper, damping)
            assert_in_bounds(alone.x, lower, upper)
            assert sol.residuals[k] <= alone.residuals[k] + RES_TOL
            np.testing.assert_allclose(sol.residuals[: k + 1], alone.residuals, atol=RES_TOL)
        # Change the last level and add one more: the levels above keep their residuals.
        changed = [
            *levels[:-1],
            random_level(rng, n, "full", levels),
            random_level(rng, n, "full", levels),
        ]
        other = shared.solve(changed, lower, upper, damping)
        assert_in_bounds(other.x, lower, upper)
        k_top = len(levels) - 1
        assert np.all(other.residuals[:k_top] <= sol.residuals[:k_top] + RES_TOL), trial
    assert n_solved >= 60


def test_conflicting_levels_cannot_move_the_higher_one() -> None:
    rng = np.random.default_rng(5)
    for bounded in (False, True):
        a = rng.standard_normal((3, 7))
        b_hi, b_lo = rng.standard_normal(3), rng.standard_normal(3)
        lower, upper = (-0.2 * np.ones(7), 0.3 * np.ones(7)) if bounded else (None, None)
        alone = solve_hierarchy([(a, b_hi)], lower, upper)
        both = solve_hierarchy([(a, b_hi), (a, b_lo)], lower, upper)
        np.testing.assert_allclose(both.x, alone.x, atol=1e-9)
        assert both.residuals[0] == pytest.approx(alone.residuals[0], abs=1e-9)
        assert both.ranks[1] == 0
        if lower is not None and upper is not None:
            assert "solved" in both.status
            assert_in_bounds(both.x, lower, upper)


def test_bounds_excluding_zero_start_from_the_clipped_point() -> None:
    """lower > 0 on some coordinates: feasible result, even for a level that ignores them."""
    rng = np.random.default_rng(9)
    a = np.hstack([rng.standard_normal((2, 3)), np.zeros((2, 3))])  # never touches x[3:]
    lower = np.array([-1.0, -1.0, -1.0, 0.5, 0.5, -np.inf])
    upper = np.array([1.0, 1.0, 1.0, 2.0, np.inf, -0.25])
    sol = solve_hierarchy([(a, rng.standard_normal(2))], lower, upper, damping=1e-6)
    assert_in_bounds(sol.x, lower, upper)
    # The damping pulls the untouched coordinates as close to 0 as the box allows.
    np.testing.assert_allclose(sol.x[3:], [0.5, 0.5, -0.25], atol=1e-9)


def test_bound_just_below_the_unconstrained_optimum_is_enforced() -> None:
    """A violation of 1e-8 (well above the 1e-9 promise) must trigger the QP, not slip by."""
    rng = np.random.default_rng(31)
    levels = [(rng.standard_normal((3, 8)), rng.standard_normal(3)), (np.eye(8), np.zeros(8))]
    x_free = solve_hierarchy(levels).x
    for gap in (1e-8, 1e-6):
        upper = np.full(8, np.inf)
        upper[2] = x_free[2] - gap
        sol = solve_hierarchy(levels, None, upper)
        assert sol.status[0] == "solved"
        assert sol.x[2] <= upper[2] + BOUND_TOL
        assert sol.x[2] == pytest.approx(upper[2], abs=1e-12)  # active, exactly on the bound


def test_previous_level_a_hair_outside_a_bound() -> None:
    """Level 0 lands 5e-11 above x0 <= 1 (accepted, < 1e-9); level 1 cannot move x0 and
    needs the QP for x1: the QP must stay solvable and never make x0 worse."""
    levels = [
        (np.array([[1.0, 0.0]]), np.array([1.0 + 5e-11])),
        (np.array([[0.0, 1.0]]), np.array([5.0])),
    ]
    lower, upper = np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    sol = solve_hierarchy(levels, lower, upper, damping=0.0)
    assert sol.status[0] == "closed_form" and sol.status[1] in VERIFIED
    assert np.isfinite(sol.x).all()
    assert_in_bounds(sol.x, lower, upper)
    np.testing.assert_allclose(sol.x, [1.0 + 5e-11, 1.0], atol=1e-12)


def test_one_sided_bounds() -> None:
    rng = np.random.default_rng(4)
    a, b = rng.standard_normal((5, 5)), 3.0 * rng.standard_normal(5)
    upper = np.full(5, 0.1)
    sol = solve_hierarchy([(a, b)], None, upper)
    assert np.all(sol.x <= upper + BOUND_TOL)
    free = solve_hierarchy([(a, b)])
    assert sol.residuals[0] >= free.residuals[0] - 1e-12
    lower_only = solve_hierarchy([(a, b)], -upper, None)
    assert np.all(lower_only.x >= -upper - BOUND_TOL)


def test_infinite_bounds_equal_no_bounds() -> None:
    rng = np.random.default_rng(8)
    levels = random_stack(rng, 12, "mixed")
    free = solve_hierarchy(levels)
    inf = solve_hierarchy(levels, np.full(12, -np.inf), np.full(12, np.inf))
    np.testing.assert_allclose(inf.x, free.x, atol=1e-12)
    assert all(s != "solved" for s in inf.status)


# ---------------------------------------------------------------------------- status, reuse


def test_status_reporting() -> None:
    rng = np.random.default_rng(1)
    n = 6
    task = (rng.standard_normal((2, n)), rng.standard_normal(2))
    posture = (np.eye(n), rng.standard_normal(n))
    extra = (rng.standard_normal((3, n)), rng.standard_normal(3))
    empty = (np.zeros((0, n)), np.zeros(0))

    sol = solve_hierarchy([task, empty, posture, extra])
    assert sol.status == ("closed_form", "empty", "closed_form", "no_freedom")
    assert sol.ranks == (2, 0, 4, 0)
    assert sol.iterations == (0, 0, 0, 0)
    assert sol.residuals[1] == 0.0
    assert len(sol.solve_time_s) == 4 and all(t >= 0.0 for t in sol.solve_time_s)
    assert sol.total_time_s == pytest.approx(sum(sol.solve_time_s))

    wide = np.full(n, 100.0)  # inactive bounds: still closed form
    assert solve_hierarchy([task, posture], -wide, wide).status == ("closed_form", "closed_form")

    tight = np.full(n, 1e-3)  # the posture target is far outside: the QP is needed
    bitten = solve_hierarchy([task, posture], -tight, tight)
    assert bitten.status[1] in VERIFIED
    assert_in_bounds(bitten.x, -tight, tight)


def test_solution_is_immutable() -> None:
    sol = solve_hierarchy([(np.eye(3), np.ones(3))])
    assert isinstance(sol, HierarchySolution)
    with pytest.raises(ValueError):
        sol.x[0] = 1.0
    with pytest.raises(AttributeError):
        sol.x = np.zeros(3)  # type: ignore[misc]


PROXSUITE_FIRST = ("proxsuite", "daqp")


def _bounded_problem(rng: np.random.Generator) -> tuple[Levels, np.ndarray, np.ndarray]:
    n = 10
    levels: Levels = [
        (rng.standard_normal((3, n)), 2.0 * rng.standard_normal(3)),
        (rng.standard_normal((2, n)), 2.0 * rng.standard_normal(2), 2.0),
        (np.eye(n), rng.standard_normal(n)),
    ]
    return levels, -0.3 * np.ones(n), 0.3 * np.ones(n)


def test_qp_objects_are_reused_and_results_match_a_fresh_solver() -> None:
    # proxsuite's object cache: proxsuite first (with daqp first, as by default, proxsuite
    # only builds objects for the levels daqp fails on).
    rng = np.random.default_rng(21)
    levels, lower, upper = _bounded_problem(rng)
    solver = HierarchySolver(qp_solver=PROXSUITE_FIRST, core="python")
    first = solver.solve(levels, lower, upper)
    assert sum(s in VERIFIED for s in first.status) >= 2
    assert solver.n_qp_built >= 1  # proxsuite comes first: it ran, on an object of its own
    for _ in range(15):  # same shapes, new data: warm starts on the cached objects
        levels = [
            (lv[0], lv[1] + 0.05 * rng.standard_normal(lv[1].shape), *lv[2:]) for lv in levels
        ]
        reused = solver.solve(levels, lower, upper)
        fresh = HierarchySolver(core="python").solve(levels, lower, upper)
        assert reused.status == fresh.status
        np.testing.assert_allclose(reused.x, fresh.x, atol=1e-9)
        np.testing.assert_allclose(reused.residuals, fresh.residuals, atol=1e-9)
    # A new shape (one coordinate unbounded: fewer inequality rows) builds new objects.
    built = solver.n_qp_built
    lower[0], upper[0] = -np.inf, np.inf
    solver.solve(levels, lower, upper)
    assert solver.n_qp_built > built


def test_solve_hierarchy_uses_the_given_solver_only() -> None:
    rng = np.random.default_rng(22)
    levels, lower, upper = _bounded_problem(rng)
    # n_qp_built counts proxsuite objects (the Python core)
    solver = HierarchySolver(qp_solver=PROXSUITE_FIRST, core="python")
    solve_hierarchy(levels, lower, upper)  # a fresh, throw-away solver
    assert solver.n_qp_built == 0
    via = solve_hierarchy(levels, lower, upper, solver=solver)
    assert solver.n_qp_built > 0
    direct = HierarchySolver().solve(levels, lower, upper)
    np.testing.assert_allclose(via.x, direct.x, atol=1e-9)


def test_solver_error_carries_level_status_and_residual() -> None:
    rng = np.random.default_rng(23)
    levels, lower, upper = _bounded_problem(rng)
    solver = HierarchySolver(max_iter=1, eps_abs=1e-12, fallback=False, qp_solver="proxsuite")
    with pytest.raises(SolverError) as info:
        solver.solve(levels, lower, upper)
    err = info.value
    assert err.level == 0  # the first level already needs the QP
    assert err.status.startswith("PROXQP_") and err.status != "PROXQP_SOLVED"
    assert np.isfinite(err.residual) and err.residual >= 0.0
    assert "level 0" in str(err) and "max_iter=1" in err.detail
    # The failure is not cached: a solver with a sane budget solves the same problem.
    assert HierarchySolver().solve(levels, lower, upper).status[0] == "solved"


# ---------------------------------------------------------------------------- validation

A2 = np.ones((2, 3))
B2 = np.zeros(2)
OK_LEVEL = (A2, B2)


def _with(a: Any = A2, b: Any = B2, *w: Any) -> tuple:
    return (a, b, *w)


BAD_INPUTS: list[tuple[str, Callable[[], Any], type[Exception], tuple[str, ...]]] = [
    ("levels None", lambda: solve_hierarchy(None), EmptyStack, ("levels", "None")),  # type: ignore[arg-type]
    ("levels str", lambda: solve_hierarchy("ab"), EmptyStack, ("'ab'",)),  # type: ignore[arg-type]
    ("levels generator", lambda: solve_hierarchy(iter([OK_LEVEL])), EmptyStack, ("levels",)),  # type: ignore[arg-type]
    ("levels empty", lambda: solve_hierarchy([]), EmptyStack, ("[]",)),
    (
        "only empty levels",
        lambda: solve_hierarchy([(np.zeros((0, 3)), np.zeros(0))]),
        EmptyStack,
        ("at least one row",),
    ),
    ("level not a tuple", lambda: solve_hierarchy([A2]), InvalidInput, ("levels[0]",)),  # type: ignore[list-item]
    (
        "level of length 4",
        lambda: solve_hierarchy([(A2, B2, 1.0, 2.0)]),  # type: ignore[list-item]
        InvalidInput,
        ("levels[0]",),
    ),
    (
        "A 1-D",
        lambda: solve_hierarchy([OK_LEVEL, _with(np.ones(3))]),
        ShapeMismatch,
        ("levels[1].A", "(3,)"),
    ),
    (
        "b wrong length",
        lambda: solve_hierarchy([OK_LEVEL, _with(A2, np.zeros(3))]),
        ShapeMismatch,
        ("levels[1].b", "(3,)"),
    ),
    (
        "columns differ",
        lambda: solve_hierarchy([OK_LEVEL, _with(np.ones((2, 4)))]),
        ShapeMismatch,
        ("levels[1].A", "(2, 4)", "3 columns"),
    ),
    (
        "weights wrong length",
        lambda: solve_hierarchy([_with(A2, B2, np.ones(3))]),
        ShapeMismatch,
        ("levels[0].weights", "(3,)"),
    ),
    (
        "weight <= 0",
        lambda: solve_hierarchy([OK_LEVEL, _with(A2, B2, np.array([1.0, -2.0]))]),
        InvalidInput,
        ("levels[1].weights[1]", "-2.0"),
    ),
    (
        "weight NaN",
        lambda: solve_hierarchy([_with(A2, B2, np.array([np.nan, 1.0]))]),
        InvalidInput,
        ("levels[0].weights[0]", "nan"),
    ),
    (
        "scalar weight 0",
        lambda: solve_hierarchy([_with(A2, B2, 0.0)]),
        InvalidInput,
        ("levels[0].weights", "0.0"),
    ),
    (
        "scalar weight inf",
        lambda: solve_hierarchy([_with(A2, B2, np.inf)]),
        InvalidInput,
        ("levels[0].weights", "inf"),
    ),
    (
        "A non-finite",
        lambda: solve_hierarchy([OK_LEVEL, _with(np.array([[1.0, 2.0, np.nan], [0, 0, 0]]))]),
        InvalidInput,
        ("levels[1].A[0, 2]", "nan"),
    ),
    (
        "b non-finite",
        lambda: solve_hierarchy([_with(A2, np.array([0.0, -np.inf]))]),
        InvalidInput,
        ("levels[0].b[1]", "-inf"),
    ),
    (
        "A not numeric",
        lambda: solve_hierarchy([_with([["a", "b", "c"]], [0.0])]),
        InvalidInput,
        ("levels[0]",),
    ),
    (
        "lower wrong length",
        lambda: solve_hierarchy([OK_LEVEL], lower=np.zeros(4)),
        InvalidInput,
        ("lower", "(4,)"),
    ),
    (
        "upper NaN",
        lambda: solve_hierarchy([OK_LEVEL], upper=np.array([1.0, np.nan, 1.0])),
        InvalidInput,
        ("upper[1]", "nan"),
    ),
    (
        "lower +inf",
        lambda: solve_hierarchy([OK_LEVEL], lower=np.array([0.0, 0.0, np.inf])),
        InvalidInput,
        ("lower[2]", "inf"),
    ),
    (
        "lower > upper",
        lambda: solve_hierarchy([OK_LEVEL], np.array([0.0, 2.0, 0.0]), np.ones(3)),
        InvalidInput,
        ("lower[1]", "2.0", "upper[1]"),
    ),
    (
        "damping < 0",
        lambda: solve_hierarchy([OK_LEVEL], damping=-1e-3),
        InvalidInput,
        ("damping", "-0.001"),
    ),
    (
        "damping NaN",
        lambda: solve_hierarchy([OK_LEVEL], damping=float("nan")),
        InvalidInput,
        ("damping", "nan"),
    ),
    (
        "damping inf",
        lambda: solve_hierarchy([OK_LEVEL], damping=np.inf),
        InvalidInput,
        ("damping", "inf"),
    ),
    ("eps_abs <= 0", lambda: HierarchySolver(eps_abs=0.0), InvalidInput, ("eps_abs", "0.0")),
    ("max_iter < 1", lambda: HierarchySolver(max_iter=0), InvalidInput, ("max_iter", "0")),
    (
        "rank_tol NaN",
        lambda: HierarchySolver(rank_tol=float("nan")),
        InvalidInput,
        ("rank_tol", "nan"),
    ),
]


@pytest.mark.parametrize(
    ("call", "exc", "fragments"),
    [pytest.param(call, exc, frag, id=name) for name, call, exc, frag in BAD_INPUTS],
)
def test_validation_errors(
    call: Callable[[], Any], exc: type[Exception], fragments: tuple[str, ...]
) -> None:
    with pytest.raises(exc) as info:
        call()
    assert type(info.value) is exc
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, (fragment, message)


def test_validation_accepts_lists_and_zero_row_levels() -> None:
    # Array-likes are accepted at run time even though the annotations say ndarray.
    levels: Any = [([[1.0, 0.0]], [2.0]), (np.zeros((0, 2)), [])]
    sol = solve_hierarchy(levels, lower=[-5, -5])  # type: ignore[arg-type]
    np.testing.assert_allclose(sol.x, [2.0, 0.0], atol=1e-6)
    assert sol.status == ("closed_form", "empty")


# ---------------------------------------------------------------------------- property


@st.composite
def small_problems(draw: st.DrawFn) -> tuple[Levels, np.ndarray, np.ndarray, float]:
    n = draw(st.integers(1, 6))
    elems = st.floats(-3.0, 3.0, allow_nan=False, width=32)
    levels: Levels = []
    for _ in range(draw(st.integers(1, 4))):
        m = draw(st.integers(0, 6))
        a = np.array(draw(st.lists(elems, min_size=m * n, max_size=m * n)), float).reshape(m, n)
        if m and draw(st.booleans()):  # make it rank deficient
            a[-1] = a[0] * draw(st.sampled_from([1.0, -1.0, 0.0]))
        b = np.array(draw(st.lists(elems, min_size=m, max_size=m)), float)
        levels.append((a, b))
    if not any(len(lv[1]) for lv in levels):
        levels.append((np.eye(n), np.ones(n)))
    half = st.floats(0.0, 2.0, allow_nan=False)
    lower = -np.array(draw(st.lists(half, min_size=n, max_size=n)))
    upper = np.array(draw(st.lists(half, min_size=n, max_size=n)))
    damping = draw(st.sampled_from([0.0, 1e-10, 1e-6, 1e-2]))
    return levels, lower, upper, damping


@settings(
    max_examples=80, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(small_problems())
def test_property_bounds_priority_and_determinism(
    problem: tuple[Levels, np.ndarray, np.ndarray, float],
) -> None:
    levels, lower, upper, damping = problem
    sol = solve_hierarchy(levels, lower, upper, damping)
    assert np.isfinite(sol.x).all()
    assert_in_bounds(sol.x, lower, upper)
    assert len(sol.residuals) == len(sol.status) == len(sol.ranks) == len(levels)
    assert sum(sol.ranks) <= lower.size
    for k in range(len(levels)):
        if any(len(lv[1]) for lv in levels[: k + 1]):
            alone = solve_hierarchy(levels[: k + 1], lower, upper, damping)
            assert sol.residuals[k] <= alone.residuals[k] + RES_TOL
    # Reusing a solver (warm starts) gives the same answer as fresh ones.
    solver = HierarchySolver()
    solver.solve(levels, lower, upper, damping)
    again = solver.solve(levels, lower, upper, damping)
    np.testing.assert_allclose(again.x, sol.x, atol=1e-9)


@pytest.mark.parametrize("damping", [0.0, 1e-8])
def test_regression_nearly_dependent_bounded_stack(damping: float) -> None:
    """Found by a Hypothesis run: level 1's feasible set is the single point y = 0, a vertex
    with three active rows in two free directions, two of them nearly dependent (5.96e-8).
    proxsuite stalls, the polish and both dual active-set fallbacks fail; the primal
    active-set last resort from y = 0 must solve it.  Which method answers depends on the
    core and on rounding (the compiled dual active set may, from another null-space basis):
    the answer must be a checked one."""
    levels = [
        (np.array([[0, 0, 1, 0, 0, 1], [0, 1, 5.96e-8, 0, 1, 0], [0, 0, 0, 0, 0, 0.0]]),
         np.array([0, -2, 0.0])),
        (np.array([[0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 1.0]]), np.array([0, 0.0])),
    ]
    lower = np.array([-0.0, -0.0, -1, -0.0, -1, -0.0])
    upper = np.array([0, 1, 0, 0, 0, 1.0])
    sol = HierarchySolver().solve(levels, lower, upper, damping=damping)
    assert_in_bounds(sol.x, lower, upper)
    alone = HierarchySolver().solve(levels[:1], lower, upper, damping=damping)
    assert sol.residuals[0] <= alone.residuals[0] + RES_TOL
    # Level 1 may not do worse than leaving level 0's answer as it is.
    a1, b1 = levels[1]
    assert sol.residuals[1] <= np.linalg.norm(a1 @ alone.x - b1) + RES_TOL
    assert sol.status[1] in ("solved", "solved_fallback")


# ---------------------------------------------------------------------------- general inequalities


@st.composite
def problems_with_inequalities(
    draw: st.DrawFn,
) -> tuple[Levels, np.ndarray, np.ndarray, float, LinearInequalities]:
    levels, lower, upper, damping = draw(small_problems())
    n = lower.size
    p = draw(st.integers(1, 5))
    elems = st.floats(-2.0, 2.0, allow_nan=False, width=32)
    G = np.array(draw(st.lists(elems, min_size=p * n, max_size=p * n)), float).reshape(p, n)
    # x = 0 feasible, as Δq = 0 is for obstacle rows; some rows one-sided, some tight at 0.
    g_lo = -np.array(draw(st.lists(st.sampled_from([0.0, 0.05, 0.5, np.inf]), min_size=p,
                                   max_size=p)))
    g_hi = np.array(draw(st.lists(st.sampled_from([0.0, 0.3, np.inf]), min_size=p, max_size=p)))
    return levels, lower, upper, damping, LinearInequalities(G, g_lo, g_hi)


@settings(max_examples=80, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(problems_with_inequalities())
def test_property_general_inequalities_hold_and_priority_is_kept(
    problem: tuple[Levels, np.ndarray, np.ndarray, float, LinearInequalities],
) -> None:
    levels, lower, upper, damping, ineq = problem
    sol = solve_hierarchy(levels, lower, upper, damping, inequalities=ineq)
    assert np.isfinite(sol.x).all()
    assert_in_bounds(sol.x, lower, upper)
    assert ineq.violation(sol.x) <= BOUND_TOL
    for k in range(len(levels)):
        if any(len(lv[1]) for lv in levels[: k + 1]):
            alone = solve_hierarchy(levels[: k + 1], lower, upper, damping, inequalities=ineq)
            assert sol.residuals[k] <= alone.residuals[k] + RES_TOL


@pytest.mark.parametrize("seed", range(40))
def test_one_level_with_inequalities_matches_a_direct_qp(seed: int) -> None:
    """With damping > 0 a single level has a unique minimiser: compare with quadprog solving
    the QP in x directly (box and general rows stacked as G x ≤ h), no null space involved."""
    import qpsolvers

    rng = np.random.default_rng(seed)
    n, m, p = int(rng.integers(2, 9)), int(rng.integers(1, 7)), int(rng.integers(1, 6))
    A, b = rng.normal(size=(m, n)), 3.0 * rng.normal(size=m)
    lower, upper = -rng.uniform(0.1, 1.0, n), rng.uniform(0.1, 1.0, n)
    G = rng.normal(size=(p, n))
    g_lo = -rng.uniform(0.0, 0.3, p)
    damping = 1e-3
    sol = solve_hierarchy([(A, b)], lower, upper, damping,
                          inequalities=LinearInequalities.at_least(G, g_lo))
    ref = qpsolvers.solve_qp(A.T @ A + damping * np.eye(n), -A.T @ b, -G, -g_lo,
                             lb=lower, ub=upper, solver="quadprog")
    assert ref is not None
    np.testing.assert_allclose(sol.x, ref, atol=1e-6)
    assert np.all(G @ sol.x >= g_lo - BOUND_TOL)


def test_inequalities_alone_without_box_bounds() -> None:
    # Reach x = (2, 2) but x0 + x1 <= 1: the answer is the projection (0.5, 0.5).
    ineq = LinearInequalities(np.array([[1.0, 1.0]]), np.array([-np.inf]), np.array([1.0]))
    sol = solve_hierarchy([(np.eye(2), np.array([2.0, 2.0]))], damping=0.0, inequalities=ineq)
    np.testing.assert_allclose(sol.x, [0.5, 0.5], atol=1e-9)


@pytest.mark.parametrize(
    ("make", "error"),
    [
        (lambda: LinearInequalities(np.ones(3), np.zeros(3), np.zeros(3)), ShapeMismatch),
        (lambda: LinearInequalities(np.ones((2, 3)), np.zeros(3), np.zeros(2)), ShapeMismatch),
        (lambda: LinearInequalities(np.ones((1, 3)), np.ones(1), np.zeros(1)), InvalidInput),
        (lambda: LinearInequalities(np.full((1, 3), np.nan), np.zeros(1), np.ones(1)),
         InvalidInput),
        (lambda: LinearInequalities(np.ones((1, 3)), np.array([np.nan]), np.ones(1)),
         InvalidInput),
    ],
)
def test_malformed_inequalities_are_rejected(make: Callable[[], Any], error: type) -> None:
    with pytest.raises(error):
        make()


def test_inequalities_that_exclude_the_start_point_are_rejected() -> None:
    ineq = LinearInequalities.at_least(np.array([[1.0, 0.0]]), np.array([0.5]))
    with pytest.raises(InvalidInput, match="start point"):
        solve_hierarchy([(np.eye(2), np.ones(2))], inequalities=ineq)
    with pytest.raises(ShapeMismatch):
        solve_hierarchy([(np.eye(3), np.ones(3))],
                        inequalities=LinearInequalities.at_least(np.eye(2), -np.ones(2)))


# ---------------------------------------------------------------------------- QP solver order


def _random_bounded(seed: int) -> tuple[Levels, np.ndarray, np.ndarray, LinearInequalities | None]:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 12))
    levels: Levels = []
    for _ in range(int(rng.integers(1, 5))):
        m = int(rng.integers(1, n + 1))
        levels.append((rng.standard_normal((m, n)), 2.0 * rng.standard_normal(m)))
    levels.append((np.eye(n), rng.standard_normal(n)))
    lower, upper = -rng.uniform(0.0, 0.5, n), rng.uniform(0.0, 0.5, n)
    ineq = None
    if seed % 2:
        p = int(rng.integers(1, 6))
        ineq = LinearInequalities.at_least(rng.standard_normal((p, n)), -rng.uniform(0, 0.2, p))
    return levels, lower, upper, ineq


@pytest.mark.parametrize("seed", range(30))
def test_qp_solver_orders_agree(seed: int) -> None:
    """daqp first (the default), proxsuite first (the design card's order) and proxsuite alone
    solve the same strictly convex level QPs: the same x to solver tolerance."""
    levels, lower, upper, ineq = _random_bounded(seed)
    answers = [HierarchySolver(qp_solver=order, core="python").solve(levels, lower, upper,
                                                                     1e-6, ineq)
               for order in (("daqp", "proxsuite"), PROXSUITE_FIRST, ("proxsuite",), ("daqp",))]
    answers.append(HierarchySolver(core="compiled").solve(levels, lower, upper, 1e-6, ineq))
    for sol in answers[1:]:
        np.testing.assert_allclose(sol.x, answers[0].x, atol=1e-8)
        np.testing.assert_allclose(sol.residuals, answers[0].residuals, atol=1e-8)
    for sol in answers:
        assert_in_bounds(sol.x, lower, upper)
        assert ineq is None or ineq.violation(sol.x) <= BOUND_TOL


def test_daqp_first_reuse_changes_nothing_and_answers_are_optimal() -> None:
    """What a user relies on, whichever backend answers a level on this machine: the same
    answers with and without reuse, and each one the bounded lexicographic optimum."""
    rng = np.random.default_rng(24)
    levels, lower, upper = _bounded_problem(rng)
    assert HierarchySolver().qp_solver == ("proxsuite", "daqp")  # the design card's order
    solver = HierarchySolver(qp_solver=("daqp", "proxsuite"), core="python")
    for _ in range(10):
        levels = [
            (lv[0], lv[1] + 0.05 * rng.standard_normal(lv[1].shape), *lv[2:]) for lv in levels
        ]
        reused = solver.solve(levels, lower, upper)
        fresh = HierarchySolver(qp_solver=("daqp", "proxsuite"), core="python").solve(
            levels, lower, upper)
        assert reused.status == fresh.status
        assert sum(s in VERIFIED for s in reused.status) >= 2  # the bounds bite
        np.testing.assert_allclose(reused.x, fresh.x, rtol=0, atol=1e-10)
        assert_in_bounds(reused.x, lower, upper)
        for k, x_k in enumerate(brute_force_bounded(levels, lower, upper, 1e-8)):
            assert x_k is not None
            expected = np.linalg.norm(np.asarray(levels[k][0]) @ x_k - levels[k][1])
            assert reused.residuals[k] == pytest.approx(expected, abs=RES_TOL, rel=RES_TOL)


def test_daqp_spurious_infeasibility_is_retried() -> None:
    """A level of the problem above on which daqp reports infeasibility (exit flag -1) on a
    machine whose BLAS rounds differently: its feasible set is, to rounding, the point y = 0
    (9 of 10 bound rows active there, 7 variables) and 5 of 7 directions have only the damping
    (1e-8) as curvature.  y = 0 is feasible, so the flag is spurious; the level must still be
    solved by daqp, exactly, and agree with the independent primal active-set method."""
    from smoothik.hierarchy.qp_solvers import daqp_level as _daqp_level
    from smoothik.hierarchy.qp_solvers import kkt_ok as _kkt_ok
    from smoothik.hierarchy.qp_solvers import primal_active_set as _primal_active_set

    data = np.load(DATA / "daqp_spurious_infeasible.npz")
    h, g, c, lo, up = (data[k] for k in "hgclu")
    y, _, status, _ = _daqp_level(h, g, c, lo, up, 300)
    assert y is not None, status
    assert (c @ y >= lo - 1e-10).all() and (c @ y <= up + 1e-10).all()
    ref = _primal_active_set(h, g, c, lo, up)
    assert ref is not None

    def objective(v: np.ndarray) -> float:
        return float(0.5 * v @ (h * v) + g @ v)

    assert objective(y) == pytest.approx(objective(ref), abs=1e-12)
    assert not _kkt_ok(np.ones_like(y), np.zeros(len(lo)), h, g, c, lo, up)  # the check bites


@pytest.mark.parametrize("bad", ["cvxopt", (), ("daqp", "daqp"), ("daqp", 3)])
def test_unknown_qp_solver_is_rejected(bad: Any) -> None:
    with pytest.raises(InvalidInput, match="qp_solver"):
        HierarchySolver(qp_solver=bad)


def test_a_rejected_daqp_answer_goes_to_proxsuite(monkeypatch: pytest.MonkeyPatch) -> None:
    """An answer that fails the optimality check is never kept: proxsuite solves the level."""
    from smoothik.hierarchy import qp_solvers

    monkeypatch.setattr(qp_solvers, "kkt_ok", lambda *args: False)
    levels, lower, upper = _bounded_problem(np.random.default_rng(25))
    solver = HierarchySolver(core="python")  # the Python chain's order
    sol = solver.solve(levels, lower, upper)
    assert solver.n_qp_built > 0 and sum(s in VERIFIED for s in sol.status) >= 2
    monkeypatch.undo()
    np.testing.assert_allclose(sol.x, HierarchySolver().solve(levels, lower, upper).x, atol=1e-8)


def test_kkt_check_rejects_wrong_signs_and_stationarity() -> None:
    from smoothik.hierarchy.qp_solvers import kkt_ok as _kkt_ok

    # min ½‖y‖² − 2 y₀  s.t.  y₀ ≤ 1: optimum y = (1, 0), multiplier +1 on the upper bound.
    h, g = np.ones(2), np.array([-2.0, 0.0])
    c, lo, up = np.array([[1.0, 0.0]]), np.array([-np.inf]), np.array([1.0])
    y = np.array([1.0, 0.0])
    assert _kkt_ok(y, np.array([1.0]), h, g, c, lo, up)
    assert not _kkt_ok(y, np.array([-1.0]), h, g, c, lo, up)  # lower side: infinite bound
    assert not _kkt_ok(y, np.array([0.5]), h, g, c, lo, up)  # not stationary
    assert not _kkt_ok(np.array([0.5, 0.0]), np.array([1.5]), h, g, c, lo, up)  # off its bound
    assert not _kkt_ok(np.array([np.nan, 0.0]), np.array([1.0]), h, g, c, lo, up)


NEEDLES = {
    # seed 302: two bound rows of level 2 opposite up to level 0's 5.96e-8 coupling.
    "opposite-rows": (
        [(np.array([[1.0, -5.96046448e-08, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0]]),
          np.zeros(2)),
         (np.zeros((2, 5)), np.zeros(2)),
         (np.array([[0.0, -1.5, 0.0, 0.0, 1.0]]), np.array([-2.0]))],
        np.array([-1.0, -0.0, -1.0, -0.0, -1.0]), np.array([0.0, 0.5, 0.0, 0.0, 0.0]),
        LinearInequalities(np.zeros((1, 5)), np.array([-0.0]), np.array([0.0]))),
    # seed 303: a general equality row x₄ = 1e-8 x₁ against the bounds x₄ ≤ 0 ≤ x₁.
    "coupled-equality": (
        [(np.array([[0.0, 0, 0, 0, 1, 1], [0, 1, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0]]),
          np.array([1.0, 1.0, 0.0]))],
        np.array([-0.0, -0.0, -0.0, -0.0, -1.0, -0.0]), np.array([0.0, 1, 0, 0, 0, 1]),
        LinearInequalities(np.array([[0.0, 9.99999994e-09, 0.0, 0.0, -1.0, 0.0]]),
                           np.array([-0.0]), np.array([0.0]))),
}


@pytest.mark.parametrize("case", sorted(NEEDLES))
def test_regression_needle_feasible_sets(case: str) -> None:
    """Found by the general-inequalities property with fresh seeds (302, 303; 3000 examples
    each).  The feasible set is nearly a ray or a point: bound and general rows are dependent
    up to a 1e-8 coupling; daqp reports infeasibility, proxsuite's answer cannot be polished,
    and the primal active set, whose multipliers are then inaccurate, used to drop and re-add
    the same row forever (it now stops there: the point is a KKT point to that accuracy)."""
    levels, lower, upper, ineq = NEEDLES[case]
    sol = solve_hierarchy(levels, lower, upper, 0.0, inequalities=ineq)
    assert_in_bounds(sol.x, lower, upper)
    assert ineq.violation(sol.x) <= BOUND_TOL
    for k in range(len(levels)):
        alone = solve_hierarchy(levels[: k + 1], lower, upper, 0.0, inequalities=ineq)
        assert sol.residuals[k] <= alone.residuals[k] + RES_TOL


def test_an_unchecked_answer_is_never_labelled_solved(monkeypatch: pytest.MonkeyPatch) -> None:
    """When every checked method fails, proxsuite's unpolished answer (within the bounds) is
    kept with the status "unverified" — before, it was reported as "solved"."""
    from smoothik import hierarchy
    from smoothik.hierarchy import qp_solvers

    monkeypatch.setattr(qp_solvers, "polish", lambda *args: None)
    monkeypatch.setattr(qp_solvers, "exact_box_qp", lambda *args: None)
    monkeypatch.setattr(qp_solvers, "primal_active_set", lambda *args: None)
    monkeypatch.setattr(qp_solvers, "daqp_level",
                        lambda *args: (None, 0, "DAQP_EXITFLAG_-1", np.inf))
    # proxsuite run tightly enough that its raw answer is inside the bounds.
    monkeypatch.setattr(qp_solvers, "PROXSUITE_EPS_FACTOR", 1e-3)
    levels, lower, upper = _bounded_problem(np.random.default_rng(26))
    sol = HierarchySolver(core="python").solve(levels, lower, upper)  # the Python chain
    assert "unverified" in sol.status and "solved" not in sol.status
    assert set(sol.status) <= set(hierarchy.LEVEL_STATUSES)
    assert_in_bounds(sol.x, lower, upper)
    with pytest.raises(SolverError):  # without proxsuite's answer there is nothing left
        HierarchySolver(qp_solver="daqp", core="python").solve(levels, lower, upper)
