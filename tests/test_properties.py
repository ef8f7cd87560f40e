"""Property tests (Hypothesis) of the trust issue.

* random robots (chain15, Talos, human22), configurations within the limits, tasks and
  obstacles (the sweep's generator, :func:`smoothik.check.random_scene`): every update's ``q``
  is finite and within the joint limits; in ``hard`` and ``progressive`` no observer ends more
  than 1 mm inside an obstacle;
* strict priority: each level's residual is no worse than with the levels below it removed;
* :func:`smoothik.correct_displacement`: never increases the normal approach, never changes the
  tangential part in a zone, idempotent where its end point lies outside every zone.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import smoothik as sik
from smoothik.check import LIMIT_TOL, PENETRATION_LIMIT_M, ROBOTS, random_scene
from smoothik.correction import correct
from smoothik.geometry import ObstacleBatch, point_distances, sphere_distances
from smoothik.hierarchy import HierarchySolver, LinearInequalities
from smoothik.observers import ObserverSet, observe_at

UPDATES = 10

seeds = st.integers(min_value=0, max_value=2**32 - 1)


# -- whole updates ---------------------------------------------------------------------------


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(robot=st.sampled_from(ROBOTS), seed=seeds, mode=st.sampled_from(sik.MODES))
def test_updates_stay_finite_within_limits_and_out_of_obstacles(robot: str, seed: int,
                                                                mode: str) -> None:
    scene = random_scene(seed, 0, robot)
    bot = _cached(robot)
    ik = sik.IK(bot, mode=mode, **scene.ik_options)
    oset = ObserverSet.from_observers(bot, scene.observers)
    batch = ObstacleBatch(scene.obstacles)
    assert observe_at(oset, bot, scene.q0, batch).min_clearance() > 0.0  # starts outside
    q = scene.q0
    for _ in range(UPDATES):
        result = ik.step(q, scene.levels, scene.obstacles, scene.observers)
        q = result.q
        assert result.ok
        assert np.isfinite(q).all() and np.isfinite(result.dq).all()
        assert ik.limits.violation(q) <= LIMIT_TOL
        if mode != "none":
            depth = -observe_at(oset, bot, q, batch).min_clearance()
            assert depth <= PENETRATION_LIMIT_M, (scene.describe(), depth)


_ROBOTS: dict[str, sik.Robot] = {}


def _cached(name: str) -> sik.Robot:
    if name not in _ROBOTS:
        _ROBOTS[name] = sik.load_robot(name)
    return _ROBOTS[name]


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(robot=st.sampled_from(ROBOTS), seed=seeds)
def test_strict_priority_of_the_user_levels(robot: str, seed: int) -> None:
    """Each level's residual with every level is no worse (to 1e-7) than with the levels below
    it removed (mode none: the stack is the user's; joint bounds active)."""
    scene = random_scene(seed, 0, robot)
    bot = _cached(robot)
    options = {k: v for k, v in scene.ik_options.items() if k == "max_joint_step"}
    full = sik.IK(bot, mode="none", **options).step(scene.q0, scene.levels).user_residuals
    for k in range(len(scene.levels) - 1):
        alone = sik.IK(bot, mode="none", **options).step(scene.q0, scene.levels[: k + 1])
        assert full[k] <= alone.user_residuals[k] + 1e-7, (k, full, alone.user_residuals)


@st.composite
def stacks(draw: Any) -> tuple[Any, ...]:
    n = draw(st.integers(2, 8))
    rng = np.random.default_rng(draw(seeds))
    levels = []
    for _ in range(draw(st.integers(1, 4))):
        m = int(rng.integers(1, n + 1))
        A = rng.normal(size=(m, n))
        if rng.random() < 0.3:  # rank-deficient level
            A[-1] = A[0]
        levels.append((A, rng.normal(size=m)))
    width = rng.uniform(0.05, 2.0, n)
    lower = -width * rng.uniform(0.0, 1.0, n)
    upper = lower + width
    G = rng.normal(size=(int(rng.integers(0, 4)), n))  # rows G x >= G x0 - slack
    x0 = np.clip(0.0, lower, upper)
    ineq = (LinearInequalities.at_least(G, G @ x0 - rng.uniform(0.0, 0.5, len(G)))
            if len(G) else None)
    return levels, lower, upper, ineq


@settings(max_examples=60, deadline=None)
@given(problem=stacks(), damping=st.sampled_from([0.0, 1e-6, 1e-3]))
def test_strict_priority_of_the_hierarchy_with_bounds(problem: Any, damping: float) -> None:
    """Random stacks (rank-deficient levels, box bounds, linear inequalities): each level's
    residual is no worse than with the levels below it removed."""
    levels, lower, upper, ineq = problem
    full = HierarchySolver().solve(levels, lower, upper, damping, ineq)
    assert (full.x >= lower - 1e-9).all() and (full.x <= upper + 1e-9).all()
    for k in range(len(levels) - 1):
        alone = HierarchySolver().solve(levels[: k + 1], lower, upper, damping, ineq)
        assert full.residuals[k] <= alone.residuals[k] + 1e-7


# -- correct_displacement --------------------------------------------------------------------

coord = st.floats(-0.6, 0.6, allow_nan=False)
vec = st.tuples(coord, coord, coord).map(np.array)
direction = vec.filter(lambda v: np.linalg.norm(v) > 1e-3)
radius = st.floats(0.0, 0.3)
zone = st.floats(0.01, 0.3)
obstacles = st.one_of(
    st.builds(sik.Sphere, vec, radius, zone),
    st.builds(lambda a, d, r, z: sik.Capsule(a, a + 0.5 * d, r, z), vec, direction, radius, zone),
    st.builds(sik.Cylinder, vec, direction, radius, st.floats(0.01, 0.6), zone),
    st.builds(sik.HalfSpace, direction, st.floats(-0.5, 0.5), zone),
)
displacements = st.tuples(vec, st.floats(0.0, 0.5)).map(lambda t: t[0] * t[1])
observer_radius = st.sampled_from([0.0, 0.02, 0.08])


def _near(obstacle: Any, point: np.ndarray, where: float, r: float) -> np.ndarray:
    """``point`` moved along its normal to ``where`` zone thicknesses from the obstacle (so
    that the displacements start in or near the zone, where the corrections act)."""
    prox = point_distances(obstacle, point)
    return point + (where * obstacle.zone + r - float(prox.distance[0])) * prox.normal[0]


def _end_normals(point: np.ndarray, delta: np.ndarray, obs: list, r: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    d, n = sphere_distances(obs, np.stack((point, point + delta)), r)
    return d, n[1]


def _approach(n: np.ndarray, delta: np.ndarray) -> float:
    """How far a displacement moves toward the obstacle of unit normal ``n`` [m] (≥ 0)."""
    return max(0.0, -float(n @ delta))


@settings(max_examples=300, deadline=None)
@given(point=vec, delta=displacements, obstacle=obstacles, r=observer_radius,
       where=st.floats(-0.2, 1.5))
def test_correction_never_increases_the_normal_approach(point: np.ndarray, delta: np.ndarray,
                                                        obstacle: Any, r: float,
                                                        where: float) -> None:
    point = _near(obstacle, point, where, r)
    corrected = sik.correct_displacement(point, delta, obstacle, radius=r)
    _, n = _end_normals(point, delta, [obstacle], r)
    assert _approach(n[0], corrected) <= _approach(n[0], delta) + 1e-12


@settings(max_examples=300, deadline=None)
@given(point=vec, delta=displacements, obstacle=obstacles, r=observer_radius,
       where=st.floats(-0.2, 1.5))
def test_correction_keeps_the_tangential_part_in_a_zone(point: np.ndarray, delta: np.ndarray,
                                                        obstacle: Any, r: float,
                                                        where: float) -> None:
    point = _near(obstacle, point, where, r)
    corrected = sik.correct_displacement(point, delta, obstacle, radius=r)
    d, n = _end_normals(point, delta, [obstacle], r)
    event("end point in the zone" if 0.0 <= d[1, 0] < obstacle.zone else "elsewhere")
    if 0.0 <= d[1, 0] < obstacle.zone:  # the end point is in the zone (not inside)
        nk = n[0]
        np.testing.assert_allclose(corrected - (nk @ corrected) * nk,
                                   delta - (nk @ delta) * nk, atol=1e-12)


@settings(max_examples=300, deadline=None)
@given(point=vec, delta=displacements, obs=st.lists(obstacles, min_size=1, max_size=4),
       r=observer_radius)
def test_correction_is_idempotent_outside_every_zone(point: np.ndarray, delta: np.ndarray,
                                                     obs: list, r: float) -> None:
    corrected = sik.correct_displacement(point, delta, obs, radius=r)
    end, _ = sphere_distances(obs, (point + corrected)[None], r)
    if (end[0] >= np.array([o.zone for o in obs])).all():
        np.testing.assert_array_equal(sik.correct_displacement(point, corrected, obs, radius=r),
                                      corrected)


# Found by the property below (several obstacles): the viscosity-weighted average ignores the
# obstacles that do not act (here the floor: the asked motion is tangential to it), so the zone
# correction of one obstacle (the slanted wall B) made the point approach the other one by
# 10.7 mm, inside its zone, although the asked displacement did not approach it at all.  The
# correction now projects such approaches out after averaging (correction.py).
#   A = HalfSpace([0, 0, 1], 0.0, zone=0.1)                  (floor z <= 0)
#   B = HalfSpace([1, 0, -1]/sqrt(2), -0.0854, zone=0.1)     (a wall 5 cm from the point)
#   correct_displacement([0, 0, 0.05], [-0.03, 0, 0], [A, B]) = [-0.0193, 0, -0.0107]
_N_B = np.array([1.0, 0.0, -1.0]) / np.sqrt(2.0)
FLOOR_AND_WALL = [sik.HalfSpace([0, 0, 1], 0.0, zone=0.1),
                  sik.HalfSpace(_N_B, float(_N_B @ [0, 0, 0.05]) - 0.05, zone=0.1)]


def test_correction_never_increases_the_approach_toward_any_of_several_obstacles() -> None:
    point, delta = np.array([0.0, 0.0, 0.05]), np.array([-0.03, 0.0, 0.0])
    corrected = sik.correct_displacement(point, delta, FLOOR_AND_WALL)
    _, n = _end_normals(point, delta, FLOOR_AND_WALL, 0.0)
    for k in range(len(FLOOR_AND_WALL)):
        assert _approach(n[k], corrected) <= _approach(n[k], delta) + 1e-12
    # ... and the wall's damping is still applied: the point approaches it less than asked.
    assert _approach(n[1], corrected) < _approach(n[1], delta) - 1e-3


def _feasible(normals: np.ndarray, bound: np.ndarray) -> bool:
    """Whether some shift s, no longer than the bounds in each axis (``|s_i| ≤ max|bound|``),
    has ``normals @ s ≥ bound`` (HiGHS, independent of the code).  Unbounded, nearly opposite
    normals with a slight tilt are "satisfied" metres away: no correction."""
    from scipy.optimize import linprog

    half_width = float(np.abs(bound).max())
    lp = linprog(np.zeros(3), A_ub=-normals, b_ub=-bound,
                 bounds=[(-half_width, half_width)] * 3, method="highs")
    return bool(lp.status == 0)


@settings(max_examples=400, deadline=None)
@given(point=vec, delta=displacements, obs=st.lists(obstacles, min_size=2, max_size=4),
       r=observer_radius, where=st.floats(-0.2, 1.5))
def test_correction_with_several_obstacles_never_increases_an_approach_in_a_zone(
        point: np.ndarray, delta: np.ndarray, obs: list, r: float, where: float) -> None:
    """Toward every obstacle whose zone holds the asked end point, the corrected displacement
    approaches no more than asked, and no obstacle is predicted (to first order) to be
    entered — whenever some displacement satisfies all of that; when only staying out is
    possible (a narrow wedge), the corrected end point is predicted out of every obstacle."""
    point = _near(obs[0], point, where, r)
    d, n = _end_normals(point, delta, obs, r)
    zones = np.array([o.zone for o in obs])
    result = correct(delta, d[0], d[1], n, zones)
    np.testing.assert_array_equal(result.delta, sik.correct_displacement(point, delta, obs,
                                                                         radius=r))
    shift = result.delta - delta
    out_bound = -d[1]
    bound = np.where(d[1] < zones, np.maximum(out_bound, np.minimum(-(n @ delta), 0.0)),
                     out_bound)
    if result.state == "free":
        return
    if _feasible(n, bound - 1e-9):
        event("every bound can hold")
        assert (n @ shift - bound >= -1e-9).all()
    elif _feasible(n, out_bound - 1e-9):
        event("only staying out can hold")
        assert (n @ shift - out_bound >= -1e-9).all()
    else:
        event("no displacement is out of every obstacle")


def test_correction_in_a_narrow_wedge_stays_out() -> None:
    """Found in review: a sphere and a wall whose normals are at 155° (n₁·n₂ = −0.905).  The
    sequential projections of the approach and out bounds alternated and ended 1.2 mm inside
    the sphere after 16 pushes; the exact projection ends out of both."""
    obs = [sik.Sphere([0.11020928, -0.1916215, 0.09152304], 0.19823209278014714, zone=0.1),
           sik.HalfSpace([0.87355514, -0.08018799, 0.48007427], -0.07149084363634214,
                         zone=0.1)]
    point, delta = np.zeros(3), np.array([-0.0120063, -0.11233976, -0.02820439])
    corrected = sik.correct_displacement(point, delta, obs)
    end, _ = sphere_distances(obs, (point + corrected)[None], 0.0)
    assert (end[0] >= 0.0).all()
    _, n = _end_normals(point, delta, obs, 0.0)
    assert _approach(n[1], corrected) <= _approach(n[1], delta) + 1e-12
