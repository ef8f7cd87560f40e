"""Obstacle primitives and their distances (docs/design.md §2).

The central check: the closed forms of ``point_distances`` (used on the hot path for sphere
observers) agree with ``coal.distance`` to 1e-9 on distance and normal for every obstacle type,
penetrating or not.  Also: coal's sign/normal conventions, outward normals inside obstacles,
degenerate points, moving obstacles and the validation of every field.
"""

from __future__ import annotations

import dataclasses

import coal
import numpy as np
import pytest

from smoothik.errors import InvalidInput
from smoothik.geometry import (
    Capsule,
    Cylinder,
    DistanceQuery,
    HalfSpace,
    MovingObstacle,
    Proximity,
    Sphere,
    moving,
    point_distances,
    shape_distance,
    sphere_distances,
)

TOL = 1e-9
KINDS = ("sphere", "capsule", "segment", "point-capsule", "cylinder", "halfspace")


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def random_obstacle(kind: str, rng: np.random.Generator):
    c = rng.uniform(-1.0, 1.0, 3)
    if kind == "sphere":
        return Sphere(c, rng.uniform(0.05, 0.6))
    if kind in ("capsule", "segment"):
        radius = rng.uniform(0.05, 0.4) if kind == "capsule" else 0.0
        half = 0.5 * rng.uniform(0.1, 1.5) * unit(rng)
        return Capsule(c - half, c + half, radius)
    if kind == "point-capsule":
        return Capsule(c, c, rng.uniform(0.05, 0.4))
    if kind == "cylinder":
        return Cylinder(c, unit(rng), rng.uniform(0.05, 0.5), rng.uniform(0.1, 1.5))
    return HalfSpace(unit(rng), rng.uniform(-0.5, 0.5))


def reference_point(obstacle) -> np.ndarray:
    if isinstance(obstacle, Capsule):
        return 0.5 * (obstacle.a + obstacle.b)
    if isinstance(obstacle, HalfSpace):
        return obstacle.offset * obstacle.normal
    return obstacle.center


def cylinder_frame(cyl: Cylinder, p: np.ndarray) -> tuple[float, float, float, float]:
    """(rho, e_r, z, e_z) of a point in the cylinder's frame."""
    w = p - cyl.center
    z = float(w @ cyl.axis)
    rho = float(np.linalg.norm(w - z * cyl.axis))
    return rho, rho - cyl.radius, z, abs(z) - 0.5 * cyl.length


def coal_limitation(obstacle, c: np.ndarray) -> bool:
    """coal 3.0.3 sphere–cylinder: centre inside the cylinder with a cap nearer than the side."""
    if not isinstance(obstacle, Cylinder):
        return False
    _, e_r, _, e_z = cylinder_frame(obstacle, c)
    return e_r < 0.0 and e_z < 0.0 and e_z > e_r


def degenerate(obstacle, c: np.ndarray, eps: float = 1e-6) -> bool:
    """Placements where the normal is not unique (or nearly so): skipped in comparisons."""
    if isinstance(obstacle, Sphere):
        return bool(np.linalg.norm(c - obstacle.center) < eps)
    if isinstance(obstacle, Capsule):
        return bool(point_distances(Capsule(obstacle.a, obstacle.b, 0.0), c).distance[0] < eps)
    if isinstance(obstacle, Cylinder):
        rho, e_r, _, e_z = cylinder_frame(obstacle, c)
        inside = e_r < 0.0 and e_z < 0.0
        return rho < eps or (inside and abs(e_r - e_z) < eps)
    return False


# --------------------------------------------------------------------------------------------
# closed form vs coal
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("seed", range(3))
def test_closed_form_matches_coal_for_sphere_observers(kind: str, seed: int) -> None:
    """Closed form − radius == coal's signed distance, normal and witness points, to 1e-9."""
    rng = np.random.default_rng(1000 * seed + KINDS.index(kind))
    query = DistanceQuery()
    n_pen = n_out = 0
    for _ in range(60):
        obstacle = random_obstacle(kind, rng)
        for _ in range(10):
            spread = rng.choice([0.4, 1.5])  # near (often penetrating) or far
            centre = reference_point(obstacle) + rng.uniform(-spread, spread, 3)
            radius = float(rng.choice([0.0, rng.uniform(0.0, 0.3)]))
            if degenerate(obstacle, centre) or coal_limitation(obstacle, centre):
                continue
            R, t = rotation(rng), rng.uniform(-2.0, 2.0, 3)
            observer = Sphere(R.T @ (centre - t), radius)  # link-frame coordinates
            prox = query.shape_distance(obstacle, observer, R, t)
            closed = point_distances(obstacle, centre)
            d = closed.distance[0] - radius
            assert prox.distance == pytest.approx(d, abs=TOL)
            np.testing.assert_allclose(prox.normal, closed.normal[0], atol=TOL)
            np.testing.assert_allclose(prox.point_obstacle, closed.closest[0], atol=TOL)
            np.testing.assert_allclose(prox.point_other, centre - radius * prox.normal, atol=TOL)
            if d < 0.0:
                n_pen += 1
            else:
                n_out += 1
    assert n_pen > 10 and n_out > 10  # both regimes were exercised


def test_sphere_distances_is_closed_form_minus_radius(rng: np.random.Generator) -> None:
    obstacles = [random_obstacle(kind, rng) for kind in KINDS]
    centres = rng.uniform(-1.5, 1.5, (15, 3))
    radii = rng.uniform(0.0, 0.2, 15)
    dist, normal = sphere_distances(obstacles, centres, radii)
    assert dist.shape == (15, len(obstacles)) and normal.shape == (15, len(obstacles), 3)
    for k, obstacle in enumerate(obstacles):
        closed = point_distances(obstacle, centres)
        np.testing.assert_array_equal(dist[:, k], closed.distance - radii)
        np.testing.assert_array_equal(normal[:, k], closed.normal)
    d0, n0 = sphere_distances([], centres, 0.1)
    assert d0.shape == (15, 0) and n0.shape == (15, 0, 3)


def test_coal_cylinder_limitation_and_closed_form_is_minimal(rng: np.random.Generator) -> None:
    """coal 3.0.3 over-reports a sphere's depth in a cylinder when a cap is nearer (radial only).

    The closed form is the true minimal translation: moving the sphere by ``−d`` along its
    normal makes it touch (checked with coal in the separated regime, where both agree).
    """
    cyl = Cylinder([0.1, -0.2, 0.3], unit(rng), 0.4, 0.6)
    query = DistanceQuery()
    checked = 0
    for _ in range(200):
        local = np.array([rng.uniform(-0.15, 0.15), rng.uniform(-0.15, 0.15), 0.0])
        local[2] = rng.choice([-1.0, 1.0]) * rng.uniform(0.15, 0.29)
        rot = cyl.to_coal()[1].getRotation()
        centre = cyl.center + rot @ local
        if not coal_limitation(cyl, centre):
            continue
        radius = float(rng.uniform(0.0, 0.2))
        closed = point_distances(cyl, centre)
        d = float(closed.distance[0]) - radius
        n = closed.normal[0]
        assert abs(abs(n @ cyl.axis) - 1.0) < 1e-12  # the cap's normal
        prox = query.shape_distance(cyl, Sphere(centre, radius), np.eye(3), np.zeros(3))
        assert prox.distance < d - 1e-6  # coal: deeper than the true depth
        assert abs(prox.normal @ cyl.axis) < 1e-9  # coal: radial direction
        moved = query.shape_distance(cyl, Sphere(centre - d * n, radius), np.eye(3), np.zeros(3))
        assert moved.distance == pytest.approx(0.0, abs=1e-9)
        checked += 1
    assert checked > 20


def test_coal_sign_and_normal_conventions() -> None:
    """coal.distance(obstacle, shape): d < 0 in penetration, normal obstacle → shape.

    The witness points satisfy p2 = p1 + d n in both regimes.
    """
    obstacle = Sphere([0.0, 0.0, 0.0], 0.5)
    for x, expected in ((1.0, 0.4), (0.45, -0.15)):
        prox = shape_distance(obstacle, Sphere([0.0, 0.0, 0.0], 0.1), np.eye(3), [x, 0.0, 0.0])
        assert isinstance(prox, Proximity)
        assert prox.distance == pytest.approx(expected, abs=1e-12)
        np.testing.assert_allclose(prox.normal, [1.0, 0.0, 0.0], atol=1e-12)
        np.testing.assert_allclose(prox.point_obstacle, [0.5, 0.0, 0.0], atol=1e-12)
        np.testing.assert_allclose(
            prox.point_other, prox.point_obstacle + prox.distance * prox.normal, atol=1e-12
        )
    # the same pair in the other order flips the normal: passing the obstacle first matters
    g1, t1 = Sphere([0.0, 0.0, 0.0], 0.1).translated([0.45, 0.0, 0.0]).to_coal()
    g2, t2 = obstacle.to_coal()
    res = coal.DistanceResult()
    d = coal.distance(g1, t1, g2, t2, coal.DistanceRequest(), res)
    assert d == pytest.approx(-0.15, abs=1e-12)
    np.testing.assert_allclose(res.normal, [-1.0, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("shape_kind", ["capsule", "cylinder"])
def test_non_sphere_observers_against_halfspace(shape_kind: str, rng: np.random.Generator) -> None:
    """Capsule/cylinder observers (GJK/EPA in coal) vs a half-space: exact lowest-point formula."""
    floor = HalfSpace([0.0, 0.0, 1.0], 0.0)
    query = DistanceQuery()
    for _ in range(50):
        R, t = rotation(rng), np.array([0.0, 0.0, rng.uniform(-0.3, 0.6)])
        if shape_kind == "capsule":
            a, b, r = np.array([0.0, 0.0, -0.2]), np.array([0.1, 0.0, 0.2]), 0.05
            shape = Capsule(a, b, r)
            lowest = min((R @ a + t)[2], (R @ b + t)[2]) - r
        else:
            shape = Cylinder([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.1, 0.3)
            axis = R[:, 2]
            radial = np.sqrt(max(0.0, 1.0 - axis[2] ** 2))  # rim reach along −z
            lowest = t[2] - 0.15 * abs(axis[2]) - 0.1 * radial
        prox = query.shape_distance(floor, shape, R, t)
        assert prox.distance == pytest.approx(lowest, abs=1e-8)
        np.testing.assert_allclose(prox.normal, [0.0, 0.0, 1.0], atol=1e-9)
        np.testing.assert_allclose(
            prox.point_other, prox.point_obstacle + prox.distance * prox.normal, atol=1e-8
        )


def test_degenerate_coal_normal_falls_back_to_closed_form() -> None:
    """A sphere centred on a cylinder's axis: coal gives a zero normal, the query does not."""
    cyl = Cylinder([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.3, 1.0)
    prox = shape_distance(cyl, Sphere([0.0, 0.0, 0.0], 0.1), np.eye(3), np.zeros(3))
    assert prox.distance == pytest.approx(-0.4, abs=1e-12)
    assert np.linalg.norm(prox.normal) == pytest.approx(1.0)
    np.testing.assert_allclose(prox.normal, point_distances(cyl, np.zeros(3)).normal[0])


def test_query_is_reusable_and_matches_the_function(rng: np.random.Generator) -> None:
    query = DistanceQuery()
    for kind in KINDS:
        obstacle = random_obstacle(kind, rng)
        shape = Capsule([0.0, 0.0, 0.0], [0.2, 0.0, 0.0], 0.05)
        R, t = rotation(rng), rng.uniform(-1.0, 1.0, 3)
        a = query.shape_distance(obstacle, shape, R, t)
        b = shape_distance(obstacle, shape, R, t)
        assert a.distance == pytest.approx(b.distance, abs=1e-12)
        np.testing.assert_allclose(a.normal, b.normal, atol=1e-9)


# --------------------------------------------------------------------------------------------
# closed-form properties
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", KINDS)
def test_normals_unit_outward_and_closest_on_surface(kind: str, rng: np.random.Generator) -> None:
    """|n| = 1; p = closest + d n; d(closest) = 0; stepping along n raises d by the step."""
    for _ in range(20):
        obstacle = random_obstacle(kind, rng)
        points = reference_point(obstacle) + rng.uniform(-1.2, 1.2, (50, 3))
        prox = point_distances(obstacle, points)
        np.testing.assert_allclose(np.linalg.norm(prox.normal, axis=1), 1.0, atol=1e-12)
        np.testing.assert_allclose(
            points, prox.closest + prox.distance[:, None] * prox.normal, atol=1e-12
        )
        on_surface = point_distances(obstacle, prox.closest).distance
        np.testing.assert_allclose(on_surface, 0.0, atol=1e-9)
        keep = np.array([not degenerate(obstacle, p, eps=1e-3) for p in points])
        step = 1e-5
        moved = point_distances(obstacle, points + step * prox.normal).distance
        inside = prox.distance < -2 * step
        outside = prox.distance > 0.0
        if isinstance(obstacle, Capsule) and obstacle.radius == 0.0:
            inside[:] = False
        np.testing.assert_allclose(
            (moved - prox.distance)[keep & (inside | outside)], step, rtol=1e-5
        )


def test_sphere_closed_form_values() -> None:
    s = Sphere([1.0, 0.0, 0.0], 0.5)
    prox = point_distances(s, [[2.0, 0.0, 0.0], [1.0, 0.3, 0.0], [1.0, 0.0, 0.0]])
    np.testing.assert_allclose(prox.distance, [0.5, -0.2, -0.5])
    np.testing.assert_allclose(prox.normal, [[1, 0, 0], [0, 1, 0], [1, 0, 0]])  # centre: +x
    np.testing.assert_allclose(prox.closest, [[1.5, 0, 0], [1.0, 0.5, 0], [1.5, 0, 0]])


def test_capsule_closed_form_values_and_degenerate_axis() -> None:
    c = Capsule([0.0, 0.0, -0.5], [0.0, 0.0, 0.5], 0.2)
    pts = [[0.5, 0.0, 0.0], [0.0, 0.1, 0.3], [0.0, 0.0, 1.0], [0.0, 0.0, 0.2], [0.0, 0.0, 0.2]]
    prox = point_distances(c, pts)
    np.testing.assert_allclose(prox.distance, [0.3, -0.1, 0.3, -0.2, -0.2])
    np.testing.assert_allclose(prox.normal[:3], [[1, 0, 0], [0, 1, 0], [0, 0, 1]])
    # on the axis: a fixed unit perpendicular of the axis, the same every call
    n_axis = prox.normal[3]
    assert abs(n_axis @ [0.0, 0.0, 1.0]) < 1e-15 and np.linalg.norm(n_axis) == pytest.approx(1)
    np.testing.assert_array_equal(prox.normal[3], prox.normal[4])
    # bare segment: never negative, zero on the segment
    seg = Capsule([0.0, 0.0, -0.5], [0.0, 0.0, 0.5], 0.0)
    d = point_distances(seg, [[0.0, 0.0, 0.1], [0.3, 0.0, 0.1], [0.0, 0.0, -0.9]]).distance
    np.testing.assert_allclose(d, [0.0, 0.3, 0.4])
    assert (
        point_distances(seg, np.random.default_rng(0).normal(size=(200, 3))).distance >= 0
    ).all()
    # a == b: the capsule is a sphere
    ball = Capsule([1.0, 1.0, 1.0], [1.0, 1.0, 1.0], 0.3)
    ref = Sphere([1.0, 1.0, 1.0], 0.3)
    pts2 = np.random.default_rng(1).normal(size=(20, 3))
    np.testing.assert_allclose(
        point_distances(ball, pts2).distance, point_distances(ref, pts2).distance, atol=1e-15
    )
    np.testing.assert_allclose(point_distances(ball, [1.0, 1.0, 1.0]).normal, [[1, 0, 0]])


def test_cylinder_closed_form_regions() -> None:
    cyl = Cylinder([0.0, 0.0, 0.0], [0.0, 0.0, 2.0], 0.3, 1.0)  # axis normalised
    np.testing.assert_array_equal(cyl.axis, [0.0, 0.0, 1.0])
    pts = [
        [0.5, 0.0, 0.0],  # side
        [0.0, 0.0, 0.8],  # cap, on the axis
        [0.6, 0.0, 0.9],  # edge
        [0.2, 0.0, 0.1],  # inside, side nearer
        [0.0, 0.1, -0.45],  # inside, bottom cap nearer
        [0.0, 0.0, 0.0],  # centre: side nearer (0.3 < 0.5), radial direction undefined
    ]
    prox = point_distances(cyl, pts)
    np.testing.assert_allclose(prox.distance, [0.2, 0.3, 0.5, -0.1, -0.05, -0.3])
    np.testing.assert_allclose(
        prox.normal[:5], [[1, 0, 0], [0, 0, 1], [0.6, 0, 0.8], [1, 0, 0], [0, 0, -1]], atol=1e-15
    )
    assert abs(prox.normal[5] @ cyl.axis) < 1e-15
    np.testing.assert_allclose(prox.closest[2], [0.3, 0.0, 0.5], atol=1e-15)


def test_halfspace_closed_form_values() -> None:
    h = HalfSpace([0.0, 0.0, 2.0], 0.5)  # z ≤ 0.5
    prox = point_distances(h, [[1.0, 2.0, 1.0], [0.0, 0.0, 0.2]])
    np.testing.assert_allclose(prox.distance, [0.5, -0.3])
    np.testing.assert_allclose(prox.normal, [[0, 0, 1], [0, 0, 1]])
    np.testing.assert_allclose(prox.closest, [[1.0, 2.0, 0.5], [0.0, 0.0, 0.5]])
    prox.normal[0, 0] = 3.0  # a fresh array, not a view of the obstacle's normal
    np.testing.assert_array_equal(h.normal, [0.0, 0.0, 1.0])


def test_single_point_and_empty_point_sets() -> None:
    s = Sphere([0.0, 0.0, 0.0], 1.0)
    assert point_distances(s, [2.0, 0.0, 0.0]).distance.shape == (1,)
    empty = point_distances(s, np.zeros((0, 3)))
    assert empty.distance.shape == (0,) and empty.normal.shape == (0, 3)


# --------------------------------------------------------------------------------------------
# primitives: coal objects, translation, motion, immutability
# --------------------------------------------------------------------------------------------


def test_to_coal_is_cached_and_placed() -> None:
    c = Capsule([1.0, 0.0, 0.0], [1.0, 0.0, 2.0], 0.1)
    g, tf = c.to_coal()
    assert c.to_coal()[0] is g and c.to_coal()[1] is tf
    assert isinstance(g, coal.Capsule) and g.radius == 0.1 and g.halfLength == pytest.approx(1.0)
    np.testing.assert_allclose(tf.getTranslation(), [1.0, 0.0, 1.0])
    cyl = Cylinder([0.0, 1.0, 0.0], [1.0, 1.0, 0.0], 0.2, 0.8)
    g, tf = cyl.to_coal()
    assert isinstance(g, coal.Cylinder) and g.halfLength == pytest.approx(0.4)
    np.testing.assert_allclose(tf.getRotation() @ [0.0, 0.0, 1.0], cyl.axis, atol=1e-15)
    down = Cylinder([0.0, 0.0, 0.0], [0.0, 0.0, -1.0], 0.2, 0.8)
    R = down.to_coal()[1].getRotation()
    np.testing.assert_allclose(R @ [0.0, 0.0, 1.0], [0.0, 0.0, -1.0])
    assert np.linalg.det(R) == pytest.approx(1.0)
    h = HalfSpace([0.0, 3.0, 0.0], 0.2)
    g, _ = h.to_coal()
    assert isinstance(g, coal.Halfspace)
    np.testing.assert_allclose(g.n, [0.0, 1.0, 0.0])
    assert g.d == pytest.approx(0.2)
    assert isinstance(Sphere([0, 0, 0], 0.3).to_coal()[0], coal.Sphere)


@pytest.mark.parametrize("kind", KINDS)
def test_translated_moves_distances_with_the_shape(kind: str, rng: np.random.Generator) -> None:
    obstacle = random_obstacle(kind, rng)
    offset = rng.uniform(-1.0, 1.0, 3)
    moved = obstacle.translated(offset)
    assert type(moved) is type(obstacle) and moved is not obstacle
    assert moved.zone == obstacle.zone
    pts = rng.uniform(-2.0, 2.0, (30, 3))
    np.testing.assert_allclose(
        point_distances(moved, pts + offset).distance,
        point_distances(obstacle, pts).distance,
        atol=1e-12,
    )
    assert obstacle.translated([0.0, 0.0, 0.0]) == obstacle


def test_halfspace_translation_updates_offset() -> None:
    h = HalfSpace([0.0, 0.0, 1.0], 0.1, zone=0.2)
    assert h.translated([5.0, 0.0, 0.3]) == HalfSpace([0.0, 0.0, 1.0], 0.4, zone=0.2)


def test_moving_obstacle_at_time() -> None:
    ball = Sphere([0.0, 0.0, 0.0], 0.2, zone=0.1)
    m = moving(ball, lambda t: [0.5 * t, 0.0, 0.0])
    assert isinstance(m, MovingObstacle)
    assert m.at(0.0) == ball
    assert m.at(2.0) == Sphere([1.0, 0.0, 0.0], 0.2, zone=0.1)
    wall = moving(HalfSpace([1.0, 0.0, 0.0], 0.0), lambda t: np.array([t, 0.0, 0.0]))
    assert wall.at(0.25).offset == pytest.approx(0.25)
    with pytest.raises(InvalidInput, match="trajectory"):
        moving(ball, lambda t: [t, t]).at(1.0)
    with pytest.raises(InvalidInput, match="nan"):
        m.at(float("nan"))
    with pytest.raises(InvalidInput, match="trajectory"):
        moving(ball, [1.0, 2.0, 3.0])  # type: ignore[arg-type]
    with pytest.raises(InvalidInput, match="shape"):
        moving(m, lambda t: [0, 0, 0])  # type: ignore[arg-type]


def test_shapes_are_frozen_with_read_only_float_arrays() -> None:
    s = Sphere([1, 2, 3], 1)
    assert s.center.dtype == np.float64 and isinstance(s.radius, float)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.radius = 2.0  # type: ignore[misc]
    with pytest.raises(ValueError):
        s.center[0] = 5.0
    src = np.array([0.0, 0.0, 1.0])
    c = Cylinder(src, src, 0.1, 0.2)
    src[2] = 9.0  # the shape holds its own copy
    assert c.center[2] == 1.0 and c.axis[2] == 1.0
    for arr in (Capsule([0, 0, 0], [1, 0, 0], 0.1).a, HalfSpace([0, 1, 0], 0).normal, c.axis):
        assert not arr.flags.writeable


def test_value_equality_and_hash() -> None:
    a = Capsule([0, 0, 0], [1, 0, 0], 0.1)
    b = Capsule([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], 0.1)
    assert a == b and hash(a) == hash(b) and len({a, b}) == 1
    assert a != Capsule([0, 0, 0], [1, 0, 0], 0.1, zone=0.2)
    assert a != Sphere([0, 0, 0], 0.1)
    assert "Capsule(a=" in repr(a) and "_coal" not in repr(a)


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------

NAN = float("nan")
INVALID = [
    (lambda: Sphere([0, 0], 1.0), "Sphere.center", [0, 0]),
    (lambda: Sphere([0, 0, NAN], 1.0), "Sphere.center", "nan"),
    (lambda: Sphere("abc", 1.0), "Sphere.center", "abc"),
    (lambda: Sphere([0, 0, 0], -0.1), "Sphere.radius", -0.1),
    (lambda: Sphere([0, 0, 0], float("inf")), "Sphere.radius", "inf"),
    (lambda: Sphere([0, 0, 0], True), "Sphere.radius", True),
    (lambda: Sphere([0, 0, 0], 1.0, zone=0.0), "Sphere.zone", 0.0),
    (lambda: Sphere([0, 0, 0], 1.0, zone=-1.0), "Sphere.zone", -1.0),
    (lambda: Capsule([0, 0, 0], [1, 0], 0.1), "Capsule.b", [1, 0]),
    (lambda: Capsule([0, 0, float("inf")], [1, 0, 0], 0.1), "Capsule.a", "inf"),
    (lambda: Capsule([0, 0, 0], [1, 0, 0], -1.0), "Capsule.radius", -1.0),
    (lambda: Capsule([0, 0, 0], [1, 0, 0], 0.1, zone=0.0), "Capsule.zone", 0.0),
    (lambda: Cylinder([0, 0, 0], [0, 0, 0], 0.1, 1.0), "Cylinder.axis", [0, 0, 0]),
    (lambda: Cylinder([0, 0, 0], [0, 0, 1], 0.1, 0.0), "Cylinder.length", 0.0),
    (lambda: Cylinder([0, 0, 0], [0, 0, 1], 0.1, -2.0), "Cylinder.length", -2.0),
    (lambda: Cylinder([0, 0, 0], [0, 0, 1], -0.1, 1.0), "Cylinder.radius", -0.1),
    (lambda: Cylinder([[0, 0, 0]], [0, 0, 1], 0.1, 1.0), "Cylinder.center", [[0, 0, 0]]),
    (lambda: Cylinder([0, 0, 0], [0, 0, 1], 0.1, 1.0, zone=NAN), "Cylinder.zone", "nan"),
    (lambda: HalfSpace([0, 0, 0], 0.0), "HalfSpace.normal", [0, 0, 0]),
    (lambda: HalfSpace([0, 0, 1], NAN), "HalfSpace.offset", "nan"),
    (lambda: HalfSpace([0, 0, 1], "x"), "HalfSpace.offset", "x"),
    (lambda: HalfSpace([0, 0, 1], 0.0, zone=0.0), "HalfSpace.zone", 0.0),
    (lambda: Sphere([0, 0, 0], 1.0).translated([1, 2]), "offset", [1, 2]),
    (lambda: HalfSpace([0, 0, 1], 0.0).translated([NAN, 0, 0]), "offset", "nan"),
    (lambda: point_distances(Sphere([0, 0, 0], 1.0), [[0, 0]]), "points", [[0, 0]]),
    (lambda: point_distances(Sphere([0, 0, 0], 1.0), [[0, 0, NAN]]), "points", "nan"),
    (lambda: point_distances("ball", [0, 0, 0]), "obstacle", "ball"),
    (lambda: sphere_distances([Sphere([0, 0, 0], 1.0)], [[0, 0, 0]], [-1.0]), "radii", -1.0),
    (lambda: sphere_distances([Sphere([0, 0, 0], 1.0)], [[0, 0, 0]], [1, 2]), "radii", [1, 2]),
    (lambda: sphere_distances([Sphere([0, 0, 0], 1.0)], [[0, 0]], 0.1), "centres", [[0, 0]]),
    (
        lambda: sphere_distances(
            [moving(Sphere([0, 0, 0], 1), lambda t: [0, 0, 0])], [[0, 0, 0]], 0
        ),
        "obstacle",
        "MovingObstacle",
    ),
    (
        lambda: shape_distance(
            Sphere([0, 0, 0], 1.0), Sphere([0, 0, 0], 1), 2 * np.eye(3), [0, 0, 0]
        ),
        "rotation",
        "2.",
    ),
    (
        lambda: shape_distance(Sphere([0, 0, 0], 1.0), Sphere([0, 0, 0], 1), np.eye(2), [0, 0, 0]),
        "rotation",
        "1.",
    ),
    (
        lambda: shape_distance(Sphere([0, 0, 0], 1.0), Sphere([0, 0, 0], 1), np.eye(3), [0, 0]),
        "translation",
        [0, 0],
    ),
    (
        lambda: shape_distance(Sphere([0, 0, 0], 1), HalfSpace([0, 0, 1], 0), np.eye(3), [0, 0, 0]),
        "shape",
        "HalfSpace",
    ),
    (
        lambda: shape_distance("wall", Sphere([0, 0, 0], 1), np.eye(3), [0, 0, 0]),
        "obstacle",
        "wall",
    ),
    (lambda: DistanceQuery(gjk_tolerance=0.0), "gjk_tolerance", 0.0),
]


@pytest.mark.parametrize(("make", "name", "shown"), INVALID)
def test_validation_errors_name_the_argument_and_value(make, name: str, shown) -> None:
    with pytest.raises(InvalidInput) as info:
        make()
    assert info.value.name == name
    assert isinstance(info.value, ValueError)
    message = str(info.value)
    assert name in message and "expected" in message
    assert str(shown) in message


def test_capsule_with_equal_end_points_is_allowed() -> None:
    c = Capsule([1.0, 2.0, 3.0], [1.0, 2.0, 3.0], 0.5)
    assert c.to_coal()[0].halfLength == 0.0
