"""The compiled core (smoothik._core) against the Python reference (smoothik.hierarchy).

The reference for equality is the Python core with daqp first: both are exact dual active-set
methods, so they agree to rounding amplified by the level's conditioning.  (proxsuite's answer is
only polished on its active set, which the check accepts within its tolerance: on the g1 scene
it was measured 9e-4 away from both exact answers on one level with damping-only curvature.)
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import smoothik as sik
from smoothik import core
from smoothik.errors import InvalidInput, SolverError, UnknownName
from smoothik.hierarchy import HierarchySolver, LinearInequalities, qp_solvers, validate
from smoothik.scenes import get_scene, run_scene, scene_names

ROOT = Path(__file__).resolve().parents[1]
EXACT_FIRST = ("daqp", "proxsuite")
# Scene level problems: damping-only curvature (1e-6) in the last levels amplifies rounding; the
# two Python orders differ by up to 1.5e-9 there and the compiled core by up to 6.7e-9 [rad].
SCENE_DQ_TOL = 1e-7
RES_TOL = 1e-9
# Scene level problems: every level's objective, where a damping-only direction moves a
# residual by more than RES_TOL (see _compare).
SCENE_OBJECTIVE_TOL = 1e-9
BOUND_TOL = 1e-9

# The tests that need the extension; the installation tests below run without it too.
# SMOOTHIK_REQUIRE_CORE=1 (CI) turns the skip into a failure: the build must have made it.
needs_core = pytest.mark.skipif(
    not core.available() and os.environ.get("SMOOTHIK_REQUIRE_CORE") != "1",
    reason="smoothik._core is not built")


def test_the_compiled_core_is_built() -> None:
    if os.environ.get("SMOOTHIK_REQUIRE_CORE") != "1" and not core.available():
        pytest.skip("smoothik._core is not built (SMOOTHIK_REQUIRE_CORE=1 makes this a failure)")
    assert core.available(), "smoothik._core did not build or import"


def _same_statuses(python: tuple[str, ...], compiled: tuple[str, ...]) -> bool:
    # "solved_fallback" in the compiled core means its answer failed the check and the Python
    # chain solved the level: the same level problem, solved.
    norm = {"solved_fallback": "solved"}
    return [norm.get(s, s) for s in python] == [norm.get(s, s) for s in compiled]


def _level_objectives(levels: Any, damping: float, x: np.ndarray) -> np.ndarray:
    """Each level's objective ``½‖A_k x − b_k‖²_W + ½ λ‖x‖²`` at ``x``."""
    out = []
    for level in levels:
        A, b = np.asarray(level[0], dtype=float), np.asarray(level[1], dtype=float)
        w = np.broadcast_to(np.asarray(level[2] if len(level) > 2 else 1.0, dtype=float),
                            b.shape)
        r = A @ x - b
        out.append(0.5 * float(np.sum(w * r * r)) + 0.5 * damping * float(x @ x))
    return np.array(out)


def _compare(problem: tuple[Any, ...], dq_tol: float, relative: bool,
             objective_tol: float | None = None, exact: np.ndarray | None = None) -> None:
    """The compiled answer against the reference's: statuses, ranks, Δq, residuals, bounds.

    ``exact``: the problem's answer computed in high precision (:func:`_exact_hierarchy`); Δq is
    then held to it instead of to the reference's Δq, whose own rounding it measures.

    ``objective_tol``: where a residual differs by more than RES_TOL, accept it when every
    level's objective agrees to ``objective_tol`` (relative to max(1, f)).  For the scenes'
    problems, whose last levels steer directions that the levels above leave damping-only
    (curvature 1e-6): a 5e-16 difference in a higher level's objective then moves the last
    level's residual by 1e-9 (g1-obstacles, on one machine of this kind: 1.8e-9 in a residual
    of 0.26, every level's objective equal to 1.5e-8 relative, the two Python QP orders
    1.5e-10 apart).
    """
    levels, lower, upper, damping, ineq, eps_abs = problem
    ref = HierarchySolver(core="python", eps_abs=eps_abs, qp_solver=EXACT_FIRST).solve(
        levels, lower, upper, damping, ineq)
    got = HierarchySolver(core="compiled", eps_abs=eps_abs).solve(
        levels, lower, upper, damping, ineq)
    assert _same_statuses(ref.status, got.status), (ref.status, got.status)
    assert ref.ranks == got.ranks
    scale = max(1.0, float(np.abs(ref.x).max())) if relative else 1.0
    if exact is None:
        assert np.abs(got.x - ref.x).max() <= dq_tol * scale
    else:
        assert np.abs(got.x - exact).max() <= dq_tol * scale, (
            np.abs(got.x - exact).max() / scale, "the reference's error:",
            np.abs(ref.x - exact).max() / scale)
    residuals_agree = np.all(np.abs(got.residuals - ref.residuals)
                             <= RES_TOL * np.maximum(1.0, ref.residuals))
    if not residuals_agree and objective_tol is not None:
        f_ref = _level_objectives(levels, damping, ref.x)
        f_got = _level_objectives(levels, damping, got.x)
        residuals_agree = np.all(np.abs(f_got - f_ref) <= objective_tol * np.maximum(1.0, f_ref))
    assert residuals_agree, (got.residuals, ref.residuals)
    if lower is not None:
        assert np.all(got.x >= lower - BOUND_TOL) and np.all(got.x <= upper + BOUND_TOL)
    if ineq is not None:
        assert ineq.violation(got.x) <= BOUND_TOL
    assert not got.x.flags.writeable and got.x.shape == ref.x.shape


# ------------------------------------------------------------------ every scene


def _scene_solver(name: str, **changes: Any) -> sik.SolverOptions:
    """The scene's own solver options (its QP order, say) with ``changes``."""
    own = get_scene(name).build().ik_options.get("solver") or sik.SolverOptions()
    return dataclasses.replace(own, **changes)


def _record_scene(name: str, steps: int, mode: str) -> list[tuple[Any, ...]]:
    """The level problems a Python-core run of the scene solves, as given to the solver."""
    problems: list[tuple[Any, ...]] = []
    real = HierarchySolver.solve_problem

    def spy(self: HierarchySolver, problem: sik.HierarchyProblem, **kwargs: Any) -> Any:
        problems.append((
            [(np.array(level.A), np.array(level.b), np.array(level.w))
             for level in problem.levels],
            None if problem.lower is None else np.array(problem.lower),
            None if problem.upper is None else np.array(problem.upper),
            problem.damping, problem.inequalities, self.eps_abs))
        return real(self, problem, **kwargs)

    HierarchySolver.solve_problem = spy  # type: ignore[method-assign]
    try:
        run_scene(name, mode=mode, steps=steps, solver=_scene_solver(name, core="python"))
    finally:
        HierarchySolver.solve_problem = real  # type: ignore[method-assign]
    return problems


# Level problems that are not well posed to the solvers' tolerances: on talos-self-collision a
# bound row of a damping-only level carries a multiplier of 6e5, so the 1.9e-12 by which daqp
# (primal tolerance 1e-11) may cross it moves that level's optimum by 0.1 rad along a nearly
# free direction (objective -3.68e-6 against the exactly feasible -3.07e-6 the compiled core
# finds; both pass the optimality check).  The answers differ by more than 1e-9 there, so the
# scene is compared by its run instead (test below).
ILL_POSED_SCENES = ("talos-self-collision",)


@needs_core
@pytest.mark.parametrize("name", [n for n in scene_names() if n not in ILL_POSED_SCENES])
def test_both_cores_solve_every_scene_problem_alike(name: str) -> None:
    scene = get_scene(name)
    modes = ("progressive", "hard") if name.startswith("chain") else (scene.default_mode,)
    problems = [p for mode in modes
                for p in _record_scene(name, min(25, scene.default_steps), mode)]
    assert problems
    for problem in problems:
        _compare(problem, SCENE_DQ_TOL, relative=False, objective_tol=SCENE_OBJECTIVE_TOL)


@needs_core
@pytest.mark.parametrize("name", ILL_POSED_SCENES)
def test_both_cores_run_the_ill_posed_scenes_safely(name: str) -> None:
    """What a user relies on where the level problems are not unique to tolerance: with
    either core the run keeps every pair out (1 mm), the feet fixed (1 µm) and the limits."""
    steps = min(25, get_scene(name).default_steps)
    for core_name in ("compiled", "python"):
        run = run_scene(name, steps=steps, solver=_scene_solver(name, core=core_name))
        robot = run.setup.robot
        lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
        finite = (np.abs(lo) < 1e10) & (np.abs(hi) < 1e10)
        for q in run.trajectory:
            assert np.all(q[finite] >= lo[finite] - 1e-9) and np.all(q[finite] <= hi[finite] + 1e-9)
        assert run.min_self_clearance > -1e-3 and run.min_clearance > -1e-3
        kin = robot.compute_kinematics(run.trajectory[-1])
        levels = run.setup.levels(steps, run.trajectory[-1])
        feet = [t for t in levels[0].tasks if "foot" in t.name]
        assert feet and max(np.linalg.norm(t.compute_error(kin)[:3]) for t in feet) < 1e-6


@needs_core
@pytest.mark.parametrize("name", ["pick-a-book", "chain-sphere"])
def test_compiled_runs_keep_joint_limits_and_clearance(name: str) -> None:
    steps = 30
    run_c = run_scene(name, steps=steps, solver=_scene_solver(name, core="compiled"))
    run_p = run_scene(name, steps=steps,
                      solver=_scene_solver(name, core="python", qp_solver=EXACT_FIRST))
    robot = run_c.setup.robot
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    finite = (np.abs(lo) < 1e10) & (np.abs(hi) < 1e10)  # URDF "no limit" is ±1.8e308
    for q in run_c.trajectory:
        assert np.all(q[finite] >= lo[finite] - 1e-9) and np.all(q[finite] <= hi[finite] + 1e-9)
    # The same run to rounding over these updates (the same clearances, the same goal error).
    np.testing.assert_allclose(run_c.clearance, run_p.clearance, atol=1e-6)
    np.testing.assert_allclose(run_c.trajectory[-1], run_p.trajectory[-1], atol=1e-6)


# ------------------------------------------------------------------ random stacks


@st.composite
def stacks(draw: st.DrawFn) -> tuple[Any, ...]:
    """Rank-deficient bounded stacks: A = B C with rank below the rows, boxes that may bind,
    fixed and unbounded coordinates, weights, general inequalities feasible at the start."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n = draw(st.integers(2, 12))
    levels = []
    for _ in range(draw(st.integers(1, 4))):
        m = draw(st.integers(1, 7))
        rank = draw(st.integers(0, min(m, n)))
        a = rng.standard_normal((m, rank)) @ rng.standard_normal((rank, n))
        b = rng.standard_normal(m)
        kind = draw(st.sampled_from(["none", "scalar", "rows"]))
        if kind == "none":
            levels.append((a, b))
        elif kind == "scalar":
            levels.append((a, b, float(rng.uniform(0.1, 10.0))))
        else:
            levels.append((a, b, rng.uniform(0.1, 10.0, m)))
    lower = upper = None
    if draw(st.booleans()):
        width = draw(st.sampled_from([0.05, 0.3, 2.0]))
        lower = -width * rng.uniform(0.2, 1.0, n)
        upper = width * rng.uniform(0.2, 1.0, n)
        shift = rng.uniform(-0.5, 0.5, n) * width * draw(st.sampled_from([0.0, 1.0]))
        lower, upper = lower + shift, upper + shift  # bounds need not contain 0
        if draw(st.booleans()):
            i = int(rng.integers(n))
            lower[i] = upper[i] = shift[i]  # a fixed coordinate
        if draw(st.booleans()):
            i = int(rng.integers(n))
            lower[i], upper[i] = -np.inf, np.inf
    ineq = None
    if draw(st.booleans()):
        p = draw(st.integers(1, 5))
        g = rng.standard_normal((p, n))
        x0 = np.zeros(n) if lower is None else np.clip(0.0, lower, upper)
        gx = g @ x0
        ineq = LinearInequalities(g, gx - rng.uniform(0.0, 0.2, p), gx + rng.uniform(0.0, 0.2, p))
    damping = draw(st.sampled_from([1e-8, 1e-6, 1e-3]))
    return levels, lower, upper, damping, ineq, 1e-9


@needs_core
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problem=stacks())
def test_both_cores_agree_on_random_rank_deficient_bounded_stacks(problem: tuple[Any, ...]) -> None:
    _compare(problem, 1e-9, relative=True)


@needs_core
@pytest.mark.parametrize("seed", range(40))
def test_both_cores_agree_when_a_first_level_leaves_columns_untouched(seed: int) -> None:
    # A feet level does not move the arms: the compiled core splits the zero columns off a
    # first level.  Below it a dense level and a posture-like level move every column, so no
    # direction is left to the damping alone (where the reference's QP tolerance, not the
    # split, would decide the digits).
    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 14))
    m1 = int(rng.integers(1, n))
    a1 = rng.standard_normal((m1, n))
    a1[:, rng.permutation(n)[:int(rng.integers(1, n))]] = 0.0
    if m1 > 1 and rng.random() < 0.5:
        a1[-1] = a1[0]  # rank-deficient, as two feet rows can be
    m2 = int(rng.integers(1, 4))
    levels = [(a1, rng.standard_normal(m1)), (rng.standard_normal((m2, n)),
              rng.standard_normal(m2), 2.0), (np.eye(n), rng.standard_normal(n), 0.1)]
    width = float(rng.choice([0.05, 0.3, 2.0]))
    lower, upper = -width * rng.uniform(0.2, 1.0, n), width * rng.uniform(0.2, 1.0, n)
    _compare((levels, lower, upper, float(rng.choice([1e-6, 1e-3])), None, 1e-9), 1e-9,
             relative=True)


@needs_core
@pytest.mark.parametrize("bounded", [False, True])
@pytest.mark.parametrize("seed", range(20))
def test_both_cores_agree_when_levels_below_solved_ones_leave_directions_untouched(
        seed: int, bounded: bool) -> None:
    # A humanoid's limbs: observers promoted on one arm (with the base) above the feet (base
    # and legs), a level on the head, a posture on every joint.  Below the arm's levels the
    # null space keeps the legs' and the head's directions as they are, so the feet's and the
    # head's rows leave columns of M = A Z exactly zero: the compiled core turns only the
    # used columns of Z.  Every seed's blocks, rows and bounds differ.
    rng = np.random.default_rng(seed)
    sizes = rng.integers(2, 7, 4)  # base, arm, legs, head
    starts = np.concatenate([[0], np.cumsum(sizes)])
    n = int(starts[-1])
    block = [np.arange(starts[i], starts[i + 1]) for i in range(4)]

    def rows_on(m: int, *parts: int) -> np.ndarray:
        a = np.zeros((m, n))
        cols = np.concatenate([block[p] for p in parts])
        a[:, cols] = rng.standard_normal((m, cols.size))
        return a

    rows_and_weights = [(rows_on(int(rng.integers(1, 4)), 0, 1), 1.0),
                        (rows_on(int(rng.integers(1, 4)), 0, 1), 1.0),
                        (rows_on(int(rng.integers(2, 7)), 0, 2), 2.0),
                        (rows_on(int(rng.integers(1, 3)), 3), 1.0),
                        (np.eye(n), 0.1)]
    levels = [(a, rng.standard_normal(a.shape[0]), w) for a, w in rows_and_weights]
    lower = upper = None
    if bounded:
        width = float(rng.choice([0.05, 0.3, 2.0]))
        lower, upper = -width * rng.uniform(0.2, 1.0, n), width * rng.uniform(0.2, 1.0, n)
    _compare((levels, lower, upper, float(rng.choice([1e-6, 1e-3])), None, 1e-9), 1e-9,
             relative=True)


@needs_core
@pytest.mark.parametrize("damping", [0.0, 1e-6, 1e-3])
@pytest.mark.parametrize("seed", range(25))
def test_both_cores_agree_on_wide_levels_of_full_row_rank(seed: int, damping: float) -> None:
    # The usual level (a few well-conditioned rows, many free directions): the compiled core
    # solves it on a Cholesky factor of R R' (M' = Q R) instead of an SVD, and its dual QP on
    # that factor when a bound binds (the SVD route when the damping is 0).  Narrow boxes make
    # bounds bind on most seeds; a feet-like first level leaves some columns untouched.
    rng = np.random.default_rng(seed)
    n = int(rng.integers(6, 30))
    a1 = rng.standard_normal((int(rng.integers(1, n // 2 + 1)), n))
    a1[:, rng.permutation(n)[:int(rng.integers(0, n - a1.shape[0]))]] = 0.0
    m2, m3 = int(rng.integers(1, 4)), int(rng.integers(1, 4))
    levels = [(a1, 2.0 * rng.standard_normal(a1.shape[0])),
              (rng.standard_normal((m2, n)), rng.standard_normal(m2), 3.0),
              (rng.standard_normal((m3, n)), rng.standard_normal(m3), rng.uniform(0.5, 2, m3))]
    width = float(rng.choice([0.02, 0.3, 5.0]))
    lower, upper = -width * rng.uniform(0.2, 1.0, n), width * rng.uniform(0.2, 1.0, n)
    ineq = None
    if seed % 3 == 0:
        g = rng.standard_normal((2, n))
        ineq = LinearInequalities(g, np.full(2, -0.05), np.full(2, 0.05))
    _compare((levels, lower, upper, damping, ineq, 1e-9), 1e-9, relative=True)


@needs_core
@pytest.mark.parametrize("damping", [1e-6, 1e-3])
@pytest.mark.parametrize("ratio", [1e-3, 1e-6, 3e-8])
@pytest.mark.parametrize("seed", range(12))
def test_both_cores_agree_on_ill_conditioned_wide_levels(seed: int, ratio: float,
                                                         damping: float) -> None:
    # A level of full row rank whose smallest singular value is `ratio` of its largest (the
    # feet of a humanoid with nearly straight knees: 1e-8), yet above the rank tolerance: too
    # ill-conditioned for the Cholesky factor of R R' + lambda I, the compiled core solves it,
    # when damped, as the least-squares problem [R'; sqrt(lambda) I] (hierarchy.cpp,
    # wide_level_damped), and its dual QP on that factor when a bound binds.  (Undamped, such
    # a level is as sensitive as its condition number: any two exact methods then differ by
    # about cond · eps relative, 1e-8 here, and the SVD decides it.)  Columns left untouched
    # as the feet's; half the seeds unbounded (the closed form), half in boxes, narrow ones
    # making bounds bind (the dual QP).
    rng = np.random.default_rng(seed)
    n = int(rng.integers(8, 30))
    m1 = int(rng.integers(2, n // 2 + 1))
    used = rng.permutation(n)[:int(rng.integers(m1 + 1, n + 1))]
    u, _ = np.linalg.qr(rng.standard_normal((m1, m1)))
    v, _ = np.linalg.qr(rng.standard_normal((used.size, m1)))
    s = 3.0 * np.logspace(0.0, np.log10(ratio), m1)
    a1 = np.zeros((m1, n))
    a1[:, used] = u @ np.diag(s) @ v.T
    m2 = int(rng.integers(1, 4))
    levels = [(a1, 2.0 * rng.standard_normal(m1)),
              (rng.standard_normal((m2, n)), rng.standard_normal(m2), 3.0),
              (np.eye(n), rng.standard_normal(n), 0.1)]
    if seed % 2:  # below a promoted observer's row, as in pass 2: the step is no longer 0 there
        levels.insert(0, (rng.standard_normal((1, n)), rng.standard_normal(1)))
    lower = upper = ineq = None
    if seed % 4 >= 2:
        width = float(rng.choice([0.02, 0.3, 5.0]))
        lower, upper = -width * rng.uniform(0.2, 1.0, n), width * rng.uniform(0.2, 1.0, n)
    if seed % 4 == 3:
        ineq = LinearInequalities(rng.standard_normal((2, n)), np.full(2, -0.05),
                                  np.full(2, 0.05))
    # Unbounded, the answer is the closed form, computable in 40 digits: at a condition of 1e8
    # each core's rounding reaches about 1e-9 relative (the reference's 2e-9 on seed 1), so the
    # compiled answer is held to the exact one rather than to the reference's rounding.
    exact = _exact_hierarchy(levels, damping) if lower is None else None
    _compare((levels, lower, upper, damping, ineq, 1e-9), 1e-9, relative=True, exact=exact)


def _exact_hierarchy(levels: list[tuple[Any, ...]], damping: float,
                     digits: int = 40) -> np.ndarray:
    """The answer of an unbounded hierarchy of full-rank levels in ``digits`` decimal digits
    (mpmath): level k's step y minimises ``‖√W (A (x + Z y) − b)‖² + λ ‖x + Z y‖²`` in the
    null space Z of the levels above, which it then leaves as the null space of ``√W A Z``."""
    import mpmath

    with mpmath.workdps(digits):
        n = np.asarray(levels[0][0]).shape[1]
        x = mpmath.zeros(n, 1)
        z = mpmath.eye(n)
        for level in levels:
            a = np.asarray(level[0], dtype=float)
            w = np.broadcast_to(np.asarray(level[2] if len(level) > 2 else 1.0, dtype=float),
                                (a.shape[0],))
            sqrt_w = mpmath.diag([mpmath.sqrt(mpmath.mpf(v)) for v in w])
            a_mp = mpmath.matrix(a.tolist())
            m_mat = sqrt_w * a_mp * z
            c = sqrt_w * (mpmath.matrix(np.asarray(level[1], dtype=float).tolist()) - a_mp * x)
            hessian = m_mat.T * m_mat + damping * mpmath.eye(z.cols)
            y = mpmath.lu_solve(hessian, m_mat.T * c - damping * (z.T * x))
            x = x + z * y
            rank = min(m_mat.rows, m_mat.cols)
            if rank == z.cols:
                break  # no freedom left: the levels below cannot move x
            q, _ = mpmath.qr(m_mat.T, mode="full")  # its last columns span the null space
            z = z * q[:, rank:]
        return np.array([float(x[i]) for i in range(n)])


@needs_core
@pytest.mark.parametrize("damping", [0.0, 1e-6, 1e-3])
@pytest.mark.parametrize("seed", range(8))
def test_both_cores_agree_on_levels_the_levels_above_already_decide(seed: int,
                                                                     damping: float) -> None:
    # A level whose rows lie in the span of the rows above (a hand's position that its pose
    # task above already fixes, as on Talos at a table and a wall): rank 0, solved without a
    # decomposition by the compiled core, only its damping moving x.  Odd seeds in a box that
    # binds, seeds 2, 3, 6, 7 with a second such level lower down.
    rng = np.random.default_rng(300 + seed)
    n = int(rng.integers(6, 20))
    m0 = int(rng.integers(2, n - 2))
    a0 = rng.standard_normal((m0, n))
    combo = rng.standard_normal((int(rng.integers(1, 4)), m0))
    levels = [(a0, rng.standard_normal(m0)),
              (combo @ a0, rng.standard_normal(combo.shape[0]), 2.0),
              (rng.standard_normal((2, n)), rng.standard_normal(2))]
    if seed % 4 >= 2:
        levels.append((rng.standard_normal((1, 2)) @ levels[2][0], rng.standard_normal(1)))
    lower = upper = None
    if seed % 2:
        lower, upper = -0.05 * rng.uniform(0.2, 1.0, n), 0.05 * rng.uniform(0.2, 1.0, n)
    _compare((levels, lower, upper, damping, None, 1e-9), 1e-9, relative=True)
    got = HierarchySolver(core="compiled").solve(levels, lower, upper, damping)
    assert got.ranks[1] == 0


# Where the smallest singular value of a first level sits against the rank tolerance
# rank_tol max(1, s_max) (3e-9 here): below it (0.5, 0.8: rank m - 1), just above (1.3: the
# SVD decides), or above the compiled core's certificate (2, 4: wide_level_damped).
RANK_EDGE = (0.5, 0.8, 1.3, 2.0, 4.0)
# Such a level's null space moves by eps · cond (up to 2e9 here) under rounding, by any exact
# method, and the levels below with it: the two cores' steps differ by up to 1.6e-7 [rad].
RANK_EDGE_DQ_TOL = 1e-6


@needs_core
@pytest.mark.parametrize("edge", RANK_EDGE)
@pytest.mark.parametrize("seed", range(8))
def test_both_cores_decide_the_rank_alike_at_the_rank_tolerance(seed: int, edge: float) -> None:
    # The feet of pick-a-book as its knees straighten: a first level whose s_min / s_max falls
    # through 1e-9, the rank tolerance, over the run.  The same ranks on both cores, the
    # answers within the level's own sensitivity; odd seeds below a promoted row, seeds 2, 3,
    # 6, 7 in a narrow box.
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(12, 30))
    m1 = int(rng.integers(3, 13))
    used = rng.permutation(n)[:int(rng.integers(m1 + 1, n + 1))]
    u, _ = np.linalg.qr(rng.standard_normal((m1, m1)))
    v, _ = np.linalg.qr(rng.standard_normal((used.size, m1)))
    s = np.concatenate([3.0 * np.logspace(0.0, -1.0, m1 - 1), [3.0 * edge * 1e-9]])
    a1 = np.zeros((m1, n))
    a1[:, used] = u @ np.diag(s) @ v.T
    levels = [(a1, 2.0 * rng.standard_normal(m1)),
              (rng.standard_normal((2, n)), rng.standard_normal(2), 3.0),
              (np.eye(n), rng.standard_normal(n), 0.1)]
    if seed % 2:
        levels.insert(0, (rng.standard_normal((1, n)), rng.standard_normal(1)))
    lower = upper = None
    if seed % 4 >= 2:
        lower, upper = -0.05 * rng.uniform(0.2, 1.0, n), 0.05 * rng.uniform(0.2, 1.0, n)
    damping = 1e-6
    ref = HierarchySolver(core="python", qp_solver=EXACT_FIRST).solve(levels, lower, upper,
                                                                       damping)
    got = HierarchySolver(core="compiled").solve(levels, lower, upper, damping)
    assert got.ranks == ref.ranks
    if lower is not None:
        assert np.all(got.x >= lower - BOUND_TOL) and np.all(got.x <= upper + BOUND_TOL)
    if "solved_fallback" not in ref.status:
        assert _same_statuses(ref.status, got.status), (ref.status, got.status)
        assert np.abs(got.x - ref.x).max() <= RANK_EDGE_DQ_TOL * max(1.0, np.abs(ref.x).max())
        return
    # Where the reference's exact solvers both failed a level and its chain took the first
    # answer within the bounds (a degenerate level QP), the compiled answer must be as good
    # level by level, in priority order: strict priority is that order.
    f_ref = _level_objectives(levels, damping, ref.x)
    f_got = _level_objectives(levels, damping, got.x)
    for fr, fg in zip(f_ref, f_got, strict=True):
        tol = SCENE_OBJECTIVE_TOL * max(1.0, fr)
        assert fg <= fr + tol, (f_got, f_ref)
        if fg < fr - tol:
            break


@needs_core
@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), r=st.integers(1, 30), m=st.integers(1, 40))
def test_dual_qp_matches_daqp(seed: int, r: int, m: int) -> None:
    """The compiled dual active set alone: the same exact minimiser as daqp, checked KKT."""
    from smoothik import _core  # type: ignore[attr-defined]

    rng = np.random.default_rng(seed)
    h = rng.uniform(1e-3, 10.0, r)
    g = rng.standard_normal(r)
    c = rng.standard_normal((m, r))
    lo = -rng.uniform(0.0, 1.0, m)
    hi = rng.uniform(0.0, 1.0, m)
    lo[rng.random(m) < 0.2] = -np.inf
    y, lam, status, _ = _core.dual_qp(h, g, c, lo, hi)
    y_ref, _, flag, _ = qp_solvers.daqp_level(h, g, c, lo, hi, 300)
    assert status == 0 and y is not None and y_ref is not None
    assert qp_solvers.kkt_ok(y, lam, h, g, c, lo, hi)
    assert np.all(c @ y >= lo - 1e-10) and np.all(c @ y <= hi + 1e-10)
    np.testing.assert_allclose(y, y_ref, atol=1e-8 * (1.0 + np.abs(y_ref).max()))


# ------------------------------------------------------------------ fallback and failures


def _bounded_stack(seed: int) -> tuple[Any, ...]:
    rng = np.random.default_rng(seed)
    n = 8
    levels = [(rng.standard_normal((3, n)), 3 * rng.standard_normal(3)),
              (rng.standard_normal((2, n)) @ rng.standard_normal((n, n)), rng.standard_normal(2)),
              (np.eye(n), rng.standard_normal(n))]
    return levels, -0.3 * np.ones(n), 0.3 * np.ones(n)


def _solve_forced_fallback(solver: HierarchySolver, levels: Any, lower: Any,
                           upper: Any) -> sik.HierarchySolution:
    stack = validate.validate_levels(levels)
    lo, hi, width = validate.validate_bounds(lower, upper, stack.n)
    return core.solve_compiled(solver, stack, lo, hi, width, 1e-8, None, force_fallback=True)


@needs_core
def test_a_level_the_compiled_core_hands_back_is_solved_by_the_python_chain() -> None:
    levels, lower, upper = _bounded_stack(3)
    ref = HierarchySolver(core="python", qp_solver=EXACT_FIRST).solve(levels, lower, upper)
    assert "solved" in ref.status
    solver = HierarchySolver(core="compiled", qp_solver=EXACT_FIRST)
    got = _solve_forced_fallback(solver, levels, lower, upper)
    assert got.status == tuple("solved_fallback" if s == "solved" else s for s in ref.status)
    assert solver.n_core_fallbacks == ref.status.count("solved")
    np.testing.assert_allclose(got.x, ref.x, atol=1e-9)
    np.testing.assert_allclose(got.residuals, ref.residuals, atol=1e-9)


@needs_core
def test_a_solver_error_of_the_fallback_is_raised_not_swallowed(
        monkeypatch: pytest.MonkeyPatch) -> None:
    levels, lower, upper = _bounded_stack(4)
    solver = HierarchySolver(core="compiled")

    def fail(*args: Any) -> Any:
        raise SolverError(int(args[0]), "TEST_FAILURE", 1.0, "simulated")

    monkeypatch.setattr(solver, "_solve_qp", fail)
    with pytest.raises(SolverError, match="TEST_FAILURE") as info:
        _solve_forced_fallback(solver, levels, lower, upper)
    assert info.value.level == 0


@needs_core
def test_a_status_of_the_python_chain_that_says_more_is_kept(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A level handed back reads "solved_fallback", unless the Python chain's own status says
    more (e.g. an answer it could not verify): that one is kept."""
    levels, lower, upper = _bounded_stack(7)
    solver = HierarchySolver(core="compiled")
    real = solver._solve_qp

    def unverified(*args: Any) -> Any:
        x_new, n_it, _how, ex = real(*args)
        return x_new, n_it, "unverified", ex

    monkeypatch.setattr(solver, "_solve_qp", unverified)
    got = _solve_forced_fallback(solver, levels, lower, upper)
    assert "unverified" in got.status and "solved_fallback" not in got.status


@needs_core
def test_a_compiled_answer_failing_its_check_goes_to_the_fallback() -> None:
    # One iteration cannot finish these levels: the compiled solver stops, the Python chain
    # (whose iteration limit is the same but whose fallbacks are not limited) solves them.
    levels, lower, upper = _bounded_stack(5)
    solver = HierarchySolver(core="compiled", max_iter=1)
    got = solver.solve(levels, lower, upper)
    ref = HierarchySolver(core="python", qp_solver=EXACT_FIRST).solve(levels, lower, upper)
    assert "solved_fallback" in got.status and solver.n_core_fallbacks >= 1
    np.testing.assert_allclose(got.x, ref.x, atol=1e-8)


def _bad_inputs() -> list[tuple[Any, ...]]:
    a, b = np.eye(3), np.ones(3)
    nan_a = a.copy()
    nan_a[1, 2] = np.nan
    return [
        ([(a, np.ones(2))], None, None, 1e-8, None),
        ([(a, b)], np.ones(3), np.zeros(3), 1e-8, None),
        ([(a, b)], None, None, -1.0, None),
        ([(a, b)], None, None, 1e-8, LinearInequalities.at_least(np.eye(3), np.ones(3))),
        ([(a, b), (np.zeros((0, 3)), np.zeros(0), -1.0)], None, None, 1e-8, None),
        ([(a, b, np.array([1.0, 0.0, 1.0]))], None, None, 1e-8, None),
        ([(nan_a, b)], None, None, 1e-8, None),
        ([(a, b)], np.array([0.0, np.nan, 0.0]), None, 1e-8, None),
        ([(a, b)], None, np.full(2, 1.0), 1e-8, None),
        ([(a, b), (np.eye(4), np.ones(4))], None, None, 1e-8, None),
        ([], None, None, 1e-8, None),
        ([(a, b)], -np.ones(3), np.ones(3), 1e-8, LinearInequalities.at_least(np.ones((1, 4)),
                                                                             np.zeros(1))),
    ]


@needs_core
@pytest.mark.parametrize("case", range(len(_bad_inputs())))
def test_both_cores_reject_the_same_bad_inputs(case: int) -> None:
    """The same exception, with the same message, from either core."""
    levels, lower, upper, damping, ineq = _bad_inputs()[case]
    errors = []
    for core_name in core.CORES:
        with pytest.raises(InvalidInput) as info:
            HierarchySolver(core=core_name).solve(levels, lower, upper, damping, ineq)
        errors.append((type(info.value), str(info.value)))
    assert errors[0] == errors[1]


def test_unknown_core_names_are_rejected() -> None:
    with pytest.raises(UnknownName):
        HierarchySolver(core="fortran")
    with pytest.raises(UnknownName):
        sik.IK(sik.load_robot("chain15"), solver=sik.SolverOptions(core="fortran"))


# ------------------------------------------------------------------ installation


def test_without_the_extension_smoothik_warns_once_and_runs_the_python_core() -> None:
    """A machine without a compiler: the package imports, warns once, and gives the Python
    reference's answers (the import failure simulated by blocking smoothik._core)."""
    script = textwrap.dedent("""
        import sys, warnings
        sys.modules["smoothik._core"] = None  # import smoothik._core now raises ImportError
        import numpy as np
        import smoothik as sik
        from smoothik import core
        assert not core.available()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            robot = sik.load_robot("chain15")
            ik = sik.IK(robot, max_joint_step=0.1)
            sik.IK(robot, solver=sik.SolverOptions(core="compiled"))
            levels = [sik.Level([sik.PositionTask("tip", [0.3, 0.4, 0.0])])]
            step = ik.step(np.full(robot.nq, 0.1), levels)
        missing = [w for w in caught if issubclass(w.category, core.CompiledCoreMissing)]
        assert len(missing) == 1, [str(w.message) for w in caught]
        assert ik.solver.core == "python"
        ref = sik.IK(robot, max_joint_step=0.1, solver=sik.SolverOptions(core="python")).step(
            np.full(robot.nq, 0.1), levels)
        assert np.array_equal(step.q, ref.q)
        print("OK")
    """)
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         env=env, timeout=300, check=False)
    assert out.returncode == 0 and out.stdout.strip().endswith("OK"), out.stderr


@pytest.mark.skipif(shutil.which("cmake") is None, reason="needs cmake on PATH")
def test_the_build_without_a_compiler_configures_a_pure_python_install(tmp_path: Path) -> None:
    """CMakeLists.txt with no usable C++ compiler: a warning, no failure (the wheel then holds
    the Python package only)."""
    env = {**os.environ, "CXX": str(tmp_path / "no-such-compiler")}
    out = subprocess.run(
        ["cmake", "-S", str(ROOT), "-B", str(tmp_path / "build"), "-DSKBUILD_STATE=wheel"],
        capture_output=True, text=True, env=env, timeout=300, check=False)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "no C++ compiler found" in out.stderr


@needs_core
def test_the_no_copy_path_gives_what_the_validated_path_gives() -> None:
    """Arrays as the validation makes them go to the extension without copies; the same problem
    given as lists and Fortran-ordered arrays (validated and stacked in Python) must give the
    same solution, bit for bit."""
    levels, lower, upper = _bounded_stack(6)
    w = np.linspace(0.5, 2.0, 2)
    fast_levels = [levels[0] + (3.0,), levels[1] + (w,), levels[2]]
    slow_levels = [(a.tolist(), list(b), *rest) for a, b, *rest in fast_levels]
    slow_levels[2] = (np.asfortranarray(levels[2][0]), levels[2][1])
    ineq = LinearInequalities.at_least(np.ones((1, 8)), np.array([-0.5]))
    calls: list[bool] = []
    real = core.solve_fast

    def spy(*args: Any) -> Any:
        out = real(*args)
        calls.append(out is not None)
        return out

    solver = HierarchySolver(core="compiled")
    try:
        core.solve_fast = spy  # type: ignore[assignment]
        fast = solver.solve(fast_levels, lower, upper, 1e-6, ineq)
        slow = solver.solve(slow_levels, list(lower), list(upper), 1e-6, ineq)
    finally:
        core.solve_fast = real  # type: ignore[assignment]
    assert calls == [True, False]
    assert np.array_equal(fast.x, slow.x) and fast.status == slow.status
    assert np.array_equal(fast.residuals, slow.residuals) and fast.ranks == slow.ranks


@needs_core
def test_bench_cores_measures_both_cores_in_one_run() -> None:
    import json

    from smoothik.bench import BenchOptions, results_json, run_bench

    opts = BenchOptions(repeat=1, steps=2, warmup=0, cores=("python", "compiled"))
    rows = json.loads(results_json(run_bench(["cores"], opts)))
    by = {(r["case"], r["core"]): r for r in rows}
    cases = ("cores:pick-a-book", "cores:talos-4-levels", "cores:talos-table-wall")
    assert set(by) == {(c, core) for c in cases for core in ("python", "compiled")}
    for (_case, core_name), row in by.items():
        assert row["update_us"]["median"] > 0 and {"pass1", "total"} <= set(row["stages_us"])
        assert row["targets"] and all(t["measured"] > 0 for t in row["targets"])
        assert ("speedup_vs_python" in row) == (core_name == "compiled")
    talos = by["cores:talos-4-levels", "compiled"]
    assert talos["floor_ratio"] > 0 and talos["floor"]["qp_solves_per_update"] >= 0
    # The same task errors from either core (the same steps to rounding).
    errs = {c: by["cores:talos-4-levels", c]["task_errors"]["smoothik"]["final"]
            for c in ("python", "compiled")}
    for name, value in errs["python"].items():
        assert abs(errs["compiled"][name] - value) <= 1e-9


@needs_core
def test_degenerate_vertices_where_daqp_reports_infeasibility() -> None:
    """Bounded levels whose bounds are active at the start and whose rows are nearly dependent
    (daqp reports infeasibility on three of these, proxsuite and its polish solve them): the
    compiled answers match the Python reference's."""
    rng = np.random.default_rng(21)
    n = 10
    levels: list[tuple[Any, ...]] = [
        (rng.standard_normal((3, n)), 2.0 * rng.standard_normal(3)),
        (rng.standard_normal((2, n)), 2.0 * rng.standard_normal(2), 2.0),
        (np.eye(n), rng.standard_normal(n)),
    ]
    lower, upper = -0.3 * np.ones(n), 0.3 * np.ones(n)
    for _ in range(16):
        levels = [(lv[0], lv[1] + 0.05 * rng.standard_normal(lv[1].shape), *lv[2:])
                  for lv in levels]
        ref = HierarchySolver(core="python").solve(levels, lower, upper)
        got = HierarchySolver(core="compiled").solve(levels, lower, upper)
        assert _same_statuses(ref.status, got.status)
        np.testing.assert_allclose(got.x, ref.x, atol=1e-9)
        np.testing.assert_allclose(got.residuals, ref.residuals, atol=1e-9)


@needs_core
def test_cli_bench_core_flag_chooses_the_cores(capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from smoothik.cli import main

    code = main(["bench", "cores", "--core", "compiled", "--repeat", "1", "--steps", "1",
                 "--json"])
    assert code == 0
    rows = json.loads(capsys.readouterr().out)
    assert rows and {r["core"] for r in rows} == {"compiled"}
    assert all("speedup_vs_python" not in r for r in rows)
