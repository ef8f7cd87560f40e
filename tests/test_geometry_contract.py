"""The obstacle contract and its one batched kernel set (smoothik.geometry, issue 13).

The kernels are checked against scalar references written here with ``math`` only (distance,
normal and the witness point computed by its own formula, not as ``p − d·n``), to 1e-12; the
batch against the single-obstacle path; and the contract against an obstacle kind defined in
this file, which the batch, the stack's validation, the correction and coal accept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import coal
import numpy as np
import pytest

from smoothik.correction import correct_displacement
from smoothik.errors import InvalidInput
from smoothik.geometry import (
    Capsule,
    Cylinder,
    HalfSpace,
    Obstacle,
    ObstacleBatch,
    Sphere,
    moving,
    obstacle_displacement,
    point_distances,
    shape_distance,
)
from smoothik.stack import validate_obstacles

EXACT = 1e-12
FAR_FROM_AXIS = 1e-3  # [m] nearer an axis or centre the normal is ill-conditioned (skipped)

Vec = tuple[float, float, float]


def _v(a: np.ndarray) -> Vec:
    return (float(a[0]), float(a[1]), float(a[2]))


def _sub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _add(a: Vec, b: Vec, s: float = 1.0) -> Vec:
    return (a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2])


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _scale(a: Vec, s: float) -> Vec:
    return (s * a[0], s * a[1], s * a[2])


def reference(o: Obstacle, p: Vec) -> tuple[float, Vec, Vec] | None:
    """Signed distance, outward normal and nearest surface point of ``p``, by scalar maths;
    None where the normal is ill-conditioned (near a centre or an axis, or a side/cap tie)."""
    if isinstance(o, Sphere):
        v = _sub(p, _v(o.center))
        r = math.sqrt(_dot(v, v))
        if r < FAR_FROM_AXIS:
            return None
        n = _scale(v, 1.0 / r)
        return r - o.radius, n, _add(_v(o.center), n, o.radius)
    if isinstance(o, Capsule):
        a, ab = _v(o.a), _sub(_v(o.b), _v(o.a))
        t = min(max(_dot(_sub(p, a), ab) / _dot(ab, ab), 0.0), 1.0) if _dot(ab, ab) else 0.0
        q = _add(a, ab, t)
        v = _sub(p, q)
        r = math.sqrt(_dot(v, v))
        if r < FAR_FROM_AXIS:
            return None
        n = _scale(v, 1.0 / r)
        return r - o.radius, n, _add(q, n, o.radius)
    if isinstance(o, Cylinder):
        c, u, h = _v(o.center), _v(o.axis), 0.5 * o.length
        w = _sub(p, c)
        z = _dot(w, u)
        radial = _add(w, u, -z)
        rho = math.sqrt(_dot(radial, radial))
        e_r, e_z = rho - o.radius, abs(z) - h
        if rho < FAR_FROM_AXIS or abs(e_r - e_z) < FAR_FROM_AXIS:
            return None
        ur = _scale(radial, 1.0 / rho)
        cap_n = _scale(u, math.copysign(1.0, z))
        cap_centre = _add(c, cap_n, h)
        if e_r > 0.0 and e_z > 0.0:  # nearest: the rim
            d = math.hypot(e_r, e_z)
            return d, _scale(_add(_scale(ur, e_r), cap_n, e_z), 1.0 / d), _add(cap_centre, ur,
                                                                               o.radius)
        if e_r > e_z:  # nearest: the side, at the same height
            return e_r, ur, _add(_add(c, u, z), ur, o.radius)
        return e_z, cap_n, _add(cap_centre, radial)  # nearest: the cap, straight above
    assert isinstance(o, HalfSpace)
    n = _v(o.normal)
    d = _dot(n, p) - o.offset
    foot = _add(p, n, -d)
    return d, n, foot


def _obstacles(rng: np.random.Generator) -> list[Obstacle]:
    def unit() -> np.ndarray:
        v = rng.normal(size=3)
        return v / np.linalg.norm(v)

    out: list[Obstacle] = []
    for _ in range(3):
        c = rng.uniform(-0.5, 0.5, 3)
        out += [Sphere(c, rng.uniform(0.0, 0.4), zone=0.1),
                Capsule(c, c + rng.uniform(-0.6, 0.6, 3), rng.uniform(0.0, 0.3), zone=0.05),
                Capsule(c, c, rng.uniform(0.05, 0.3)),
                Cylinder(c, unit(), rng.uniform(0.05, 0.4), rng.uniform(0.1, 1.0), zone=0.2),
                HalfSpace(unit(), rng.uniform(-0.5, 0.5), zone=0.07)]
    return out


def test_kernels_match_scalar_references(rng: np.random.Generator) -> None:
    points = rng.uniform(-1.2, 1.2, (400, 3))
    checked = 0
    for o in _obstacles(rng):
        prox = point_distances(o, points)
        for i, p in enumerate(points):
            ref = reference(o, _v(p))
            if ref is None:
                continue
            d, n, w = ref
            assert prox.distance[i] == pytest.approx(d, abs=EXACT)
            np.testing.assert_allclose(prox.normal[i], n, rtol=0, atol=EXACT)
            np.testing.assert_allclose(prox.closest[i], w, rtol=0, atol=EXACT)
            checked += 1
    assert checked > 0.9 * 15 * len(points)


def test_batch_of_balls_matches_references_with_witness_points(rng: np.random.Generator
                                                               ) -> None:
    obstacles = _obstacles(rng)
    rng.shuffle(obstacles)  # interleaved kinds: the batch scatters each kind to its columns
    centres = rng.uniform(-1.2, 1.2, (300, 3))
    radii = rng.uniform(0.0, 0.1, 300)
    prox = ObstacleBatch(obstacles).sphere_proximities(centres, radii)
    assert prox.distance.shape == (300, len(obstacles))
    for k, o in enumerate(obstacles):
        for i, p in enumerate(centres):
            ref = reference(o, _v(p))
            if ref is None:
                continue
            d, n, w = ref
            assert prox.distance[i, k] == pytest.approx(d - radii[i], abs=EXACT)
            np.testing.assert_allclose(prox.normal[i, k], n, rtol=0, atol=EXACT)
            np.testing.assert_allclose(prox.point_obstacle[i, k], w, rtol=0, atol=EXACT)
            np.testing.assert_allclose(prox.point_sphere[i, k], p - radii[i] * np.array(n),
                                       rtol=0, atol=EXACT)


def test_batch_equals_batches_of_one_and_scalar_radii(rng: np.random.Generator) -> None:
    obstacles = _obstacles(rng)
    centres = rng.uniform(-1.0, 1.0, (50, 3))
    batch = ObstacleBatch(obstacles)
    d, n = batch.sphere_distances(centres, 0.03)
    np.testing.assert_array_equal(batch.zones, [o.zone for o in obstacles])
    for k, o in enumerate(obstacles):
        one = point_distances(o, centres)
        np.testing.assert_allclose(d[:, k], one.distance - 0.03, rtol=0, atol=1e-15)
        np.testing.assert_allclose(n[:, k], one.normal, rtol=0, atol=1e-15)
    same_kind = [o for o in obstacles if isinstance(o, HalfSpace)]
    d1, n1 = ObstacleBatch(same_kind).sphere_distances(centres, np.full(50, 0.03))
    cols = [k for k, o in enumerate(obstacles) if isinstance(o, HalfSpace)]
    np.testing.assert_array_equal(d1, d[:, cols])
    np.testing.assert_array_equal(n1, n[:, cols])


def test_results_are_fresh_writable_arrays() -> None:
    wall = HalfSpace([1.0, 0.0, 0.0], 0.5)
    batch = ObstacleBatch([wall])
    _, n = batch.sphere_distances(np.zeros((2, 3)))
    n[:] = 7.0  # a broadcast of the wall's normal would refuse this or alter the wall
    np.testing.assert_array_equal(wall.normal, [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(batch.sphere_distances(np.zeros((1, 3)))[1], [[[1, 0, 0]]])
    assert ObstacleBatch([]).sphere_distances(np.zeros((3, 3)))[0].shape == (3, 0)


def test_non_obstacles_are_refused_by_the_batch() -> None:
    with pytest.raises(InvalidInput, match="obstacle"):
        ObstacleBatch([Sphere([0, 0, 0], 0.1), object()])  # type: ignore[list-item]
    with pytest.raises(InvalidInput, match=r"\.at\(t\)"):
        ObstacleBatch([moving(Sphere([0, 0, 0], 0.1), lambda t: [t, 0.0, 0.0])])  # type: ignore


@dataclass(frozen=True, eq=False)
class Floor(Obstacle):
    """An obstacle kind defined outside the package: ``{x : x_z ≤ height}``."""

    height: float
    zone: float = 0.05

    @classmethod
    def pack(cls, items):
        return (np.array([f.height for f in items]),)

    @staticmethod
    def kernel(points, packed):
        (height,) = packed
        up = np.broadcast_to([0.0, 0.0, 1.0], (points.shape[0], height.shape[0], 3))
        return points[:, 2:3] - height[None], up

    def translated(self, offset):
        return Floor(self.height + float(np.asarray(offset)[2]), self.zone)

    def displacement_to(self, moved):
        return np.array([0.0, 0.0, moved.height - self.height])

    def coal_shape(self):
        return coal.Halfspace(np.array([0.0, 0.0, 1.0]), self.height), coal.Transform3s()


def test_the_contract_is_all_a_new_obstacle_kind_needs(rng: np.random.Generator) -> None:
    floor, plane = Floor(0.2, zone=0.1), HalfSpace([0.0, 0.0, 1.0], 0.2, zone=0.1)
    ball = Sphere([0.3, 0.0, 0.9], 0.1)
    assert validate_obstacles(floor) == (floor,)
    assert validate_obstacles([ball, floor]) == (ball, floor)
    centres = rng.uniform(-1.0, 1.0, (20, 3))
    d, n = ObstacleBatch([ball, floor]).sphere_distances(centres, 0.05)
    d_ref, n_ref = ObstacleBatch([ball, plane]).sphere_distances(centres, 0.05)
    np.testing.assert_allclose(d, d_ref, rtol=0, atol=1e-15)
    np.testing.assert_allclose(n, n_ref, rtol=0, atol=1e-15)
    p, delta = np.array([0.0, 0.0, 0.25]), np.array([0.1, 0.0, -0.2])
    np.testing.assert_allclose(correct_displacement(p, delta, floor, radius=0.02),
                               correct_displacement(p, delta, plane, radius=0.02), atol=1e-15)
    capsule = Capsule([0.0, 0.0, 0.0], [0.0, 0.0, 0.3], 0.05)
    got = shape_distance(floor, capsule, np.eye(3), [0.0, 0.0, 0.4])
    assert got.distance == pytest.approx(0.15, abs=1e-9)
    np.testing.assert_allclose(obstacle_displacement(floor, floor.translated([1, 2, 3])),
                               [0, 0, 3])
    assert floor == Floor(0.2, zone=0.1) and hash(floor) == hash(Floor(0.2, zone=0.1))
    assert floor != Floor(0.2) and floor != plane
    assert floor.to_coal() is floor.to_coal()
