"""The obstacles' distances by the compiled core (smoothik._core.ObstacleKernel) against NumPy.

``ObstacleBatch(obstacles, core="compiled")`` evaluates every kind's closed form in one call;
the NumPy kernels of smoothik.geometry.shapes stay the reference.  Both sum their dot products
in the same order, so on this kind of machine they agree bit for bit; the tests allow a few
units in the last place (another CPU may vectorise NumPy's einsum otherwise), and they check
the degenerate points where a normal comes from a fallback direction.
"""

from __future__ import annotations

import numpy as np
import pytest

from smoothik import core
from smoothik.errors import InvalidInput
from smoothik.geometry import Capsule, Cylinder, HalfSpace, ObstacleBatch, Sphere

needs_core = pytest.mark.skipif(not core.available(), reason="compiled core not built")
ULP_TOL = 1e-15  # relative to max(1, |value|): a few units in the last place


def _obstacles() -> list:
    return [Sphere([0.1, 0.2, 0.3], 0.2), HalfSpace([0.2, 0.3, 1.0], 0.3),
            Capsule([0.0, 0.0, 0.0], [0.3, 0.1, 0.2], 0.1),
            Capsule([0.5, 0.5, 0.5], [0.5, 0.5, 0.5], 0.1),  # a point: a sphere
            Capsule([0.1, 0.0, 0.0], [0.4, 0.0, 0.0], 0.0),  # a bare segment
            Cylinder([0.2, -0.1, 0.4], [0.0, 0.0, 1.0], 0.3, 0.2),
            Cylinder([0.0, 0.0, 0.0], [1.0, 2.0, 3.0], 0.1, 0.5),
            HalfSpace([0.0, 0.0, 1.0], 0.0), Sphere([0.0, 0.0, 0.0], 0.0)]


def _degenerate_points() -> np.ndarray:
    """Points where a direction is undefined or a closed form switches region."""
    return np.array([
        [0.1, 0.2, 0.3],    # the first sphere's centre
        [0.0, 0.0, 0.0],    # a capsule's end, a cylinder's centre, the point sphere
        [0.15, 0.05, 0.1],  # on the first capsule's axis
        [0.5, 0.5, 0.5],    # the point capsule itself
        [0.25, 0.0, 0.0],   # on the bare segment
        [0.2, -0.1, 0.6],   # on the first cylinder's axis, on its top cap
        [0.5, -0.1, 0.6],   # on its rim
        [0.5, -0.1, 0.5],   # on its side, inside the cap planes
        [0.2, -0.1, 0.4],   # its centre
        [1.0, 1.0, 0.0],    # on the floor plane
    ])


@needs_core
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_kernels_equal_numpy(seed: int) -> None:
    rng = np.random.default_rng(seed)
    obstacles = _obstacles()
    for subset in (obstacles, obstacles[:1], obstacles[1:2], [obstacles[5], obstacles[1]],
                   [obstacles[k] for k in rng.permutation(len(obstacles))]):
        reference = ObstacleBatch(subset)
        compiled = ObstacleBatch(subset, core="compiled")
        assert reference.core == "python" and compiled.core == "compiled"
        points = np.vstack([rng.uniform(-1.5, 1.5, (300, 3)), _degenerate_points()])
        for radii in (rng.uniform(0.0, 0.2, len(points)), 0.05, 0.0, 1):
            d_ref, n_ref = reference.sphere_distances(points, radii)
            d, n = compiled.sphere_distances(points, radii)
            assert d.shape == d_ref.shape and n.shape == n_ref.shape
            assert (np.abs(d - d_ref) <= ULP_TOL * np.maximum(1.0, np.abs(d_ref))).all()
            assert np.abs(n - n_ref).max() <= ULP_TOL
            assert np.allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-12)
            assert d.flags.writeable and n.flags.writeable


@needs_core
def test_compiled_kernel_rejects_bad_shapes() -> None:
    compiled = ObstacleBatch([Sphere([0.0, 0.0, 0.0], 0.1)], core="compiled")
    with pytest.raises(ValueError):
        compiled.sphere_distances(np.zeros((2, 2)), 0.0)
    with pytest.raises(ValueError):
        compiled.sphere_distances(np.zeros((2, 3)), np.zeros(3))
    ext = core.extension()
    with pytest.raises(ValueError):
        ext.ObstacleKernel(np.array([4], dtype=np.int64), np.zeros((1, 11)))
    with pytest.raises(ValueError):
        ext.ObstacleKernel(np.array([0], dtype=np.int64), np.zeros((1, 10)))


@needs_core
def test_sphere_observers_go_to_the_rows_asked() -> None:
    """observe_spheres with rows and n_rows: each sphere's pairs in its row of the whole set's
    arrays (what a mixed observer set's measure fills around), the other rows zero; rows
    outside the arrays are refused."""
    import smoothik as sik

    robot = sik.load_robot("chain15")
    oMf = robot.compute_kinematics(robot.q0).data.oMf
    kernel = ObstacleBatch(_obstacles(), core="compiled").native_kernel
    frames = np.array([3, 7], dtype=np.int64)
    centres, radii = np.array([[0.0, 0.0, 0.1], [0.05, 0.0, 0.0]]), np.array([0.02, 0.0])
    alone = kernel.observe_spheres(oMf, frames, centres, radii)
    placed = kernel.observe_spheres(oMf, frames, centres, radii, np.array([3, 0]), 4)
    for got, own in zip(placed, alone, strict=True):
        assert got.shape == (4, *own.shape[1:])
        assert np.array_equal(got[[3, 0]], own)
        assert not got[[1, 2]].any()
    for rows, n_rows in ((np.array([0, 4]), 4), (np.array([0]), 4), (np.array([-1, 0]), 4)):
        with pytest.raises(ValueError):
            kernel.observe_spheres(oMf, frames, centres, radii, rows, n_rows)


def test_an_unknown_core_still_validates_the_obstacles() -> None:
    with pytest.raises(InvalidInput):
        ObstacleBatch(["not an obstacle"], core="compiled")  # type: ignore[list-item]


@needs_core
@pytest.mark.parametrize("name", ["talos", "chain15"])
def test_compiled_observation_equals_the_reference(name: str) -> None:
    """Every observer–obstacle pair measured with the compiled core's kernels (the sphere
    observers in one call, the others through coal as the reference does) equals the
    reference's measure: anchors, local anchors, distances and normals."""
    import smoothik as sik
    from smoothik.observers import Observer, ObserverSet, observe, observe_at

    robot = sik.load_robot(name)
    rng = np.random.default_rng(11)
    frames = [robot.frame_names[int(i)] for i in rng.integers(1, robot.model.nframes, 5)]
    observers = [Observer(frames[0], Sphere([0.0, 0.0, 0.0], 0.05)),
                 Observer(frames[1], Sphere([0.02, -0.01, 0.03], 0.04)),
                 Observer(frames[1], Sphere([0.0, 0.05, 0.0], 0.0)),
                 Observer(frames[2], Capsule([0.0, 0.0, -0.05], [0.0, 0.0, 0.05], 0.03)),
                 Observer(frames[3], Sphere([0.01, 0.0, 0.0], 0.02))]
    oset = ObserverSet.from_observers(robot, observers)
    spheres_only = ObserverSet.from_observers(robot, [o for o in observers
                                                      if isinstance(o.shape, Sphere)])
    for _ in range(5):
        q = robot.random_configuration(rng)
        kin = robot.compute_kinematics(q)
        hand = kin.frame_placement(frames[0]).translation
        obstacles = [Sphere(hand + rng.uniform(-0.2, 0.2, 3), 0.1),
                     Cylinder(hand + rng.uniform(-0.2, 0.2, 3), rng.normal(size=3), 0.1, 0.2),
                     HalfSpace(rng.normal(size=3), float(rng.uniform(-0.5, 0.5))),
                     Capsule(hand, hand + rng.uniform(-0.2, 0.2, 3), 0.05)]
        reference = ObstacleBatch(obstacles)
        compiled = ObstacleBatch(obstacles, core="compiled")
        for observer_set in (oset, spheres_only):
            pairs = [(observe(observer_set, kin, reference), observe(observer_set, kin, compiled)),
                     (observe_at(observer_set, robot, q, reference),
                      observe_at(observer_set, robot, q, compiled))]
            for ref, got in pairs:
                for field in ("anchors", "local_anchors", "distances", "normals"):
                    a, b = getattr(got, field), getattr(ref, field)
                    assert a.shape == b.shape
                    assert (np.abs(a - b) <= 10 * ULP_TOL * np.maximum(1.0, np.abs(b))).all(), \
                        field
