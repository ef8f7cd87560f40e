"""Capsule and cylinder observers measured by the compiled core through coal's C++ library.

``smoothik._core.CoalObstacles.observe_shapes`` runs the queries of
:func:`smoothik.observers._measure_shape` (the reference, coal from Python) in C++, on the same
coal library and the same inputs: the observers' arrays must be the reference's bit for bit,
penetrations and the pairs it hands back included.  The extension links that library, so it
must run beside the very coal version it was built against.
"""

from __future__ import annotations

import coal
import numpy as np
import pytest

import smoothik as sik
from smoothik import core
from smoothik.bench.cores import talos_table_wall_setup
from smoothik.geometry import Capsule, Cylinder, HalfSpace, ObstacleBatch, Sphere
from smoothik.observers import ObserverSet, _measure, _placements, observe

needs_core = pytest.mark.skipif(not core.available(), reason="compiled core not built")
FIELDS = ("anchors", "local_anchors", "distances", "normals")


def _random_shape(rng: np.random.Generator) -> Capsule | Cylinder:
    a = rng.normal(size=3) * 0.1
    if rng.random() < 0.5:
        return Capsule(a, a + rng.normal(size=3) * 0.2, 0.02 + 0.1 * rng.random())
    axis = rng.normal(size=3)
    return Cylinder(a, axis / np.linalg.norm(axis), 0.02 + 0.1 * rng.random(),
                    0.05 + 0.2 * rng.random())


def _random_obstacles(rng: np.random.Generator, centre: np.ndarray) -> list:
    """One obstacle of each kind around ``centre`` [m]: most observers overlap one."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    c = centre + rng.normal(size=3) * 0.15
    return [Sphere(c, 0.05 + 0.2 * rng.random()), Capsule(c, c + rng.normal(size=3) * 0.3, 0.1),
            Cylinder(c + 0.1, axis, 0.2, 0.3), HalfSpace(axis, float(axis @ c))]


def _compared(oset: ObserverSet, kin: sik.Kinematics, obstacles: list) -> tuple:
    compiled = observe(oset, kin, ObstacleBatch(obstacles, core="compiled"))
    reference = _measure(oset, ObstacleBatch(obstacles), *_placements(oset, kin.placements))
    return compiled, reference


@needs_core
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_coal_queries_equal_the_reference(seed: int) -> None:
    robot = sik.load_robot("chain15")
    rng = np.random.default_rng(seed)
    frames = [robot.model.frames[i].name for i in range(1, robot.model.nframes)]
    overlapping = 0
    for _ in range(40):
        observers = [sik.Observer(frames[rng.integers(len(frames))], _random_shape(rng))
                     for _ in range(4)]
        observers.insert(2, sik.Observer(frames[0], Sphere([0.0, 0.0, 0.01], 0.05)))
        q = rng.uniform(-1.0, 1.0, robot.nq)
        kin = robot.compute_kinematics(q)
        centre = kin.frame_placement(robot.frame_id(observers[0].frame)).translation
        oset = ObserverSet.from_observers(robot, observers)
        compiled, reference = _compared(oset, kin, _random_obstacles(rng, centre))
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(compiled, name), getattr(reference, name),
                                          err_msg=name)
        overlapping += int((reference.distances[oset.other_index] < 0.0).sum())
    assert overlapping > 20  # penetrations (EPA) are compared, not only separations


@needs_core
def test_a_pair_without_a_normal_is_handed_to_the_reference() -> None:
    """A cylinder observer centred in a sphere obstacle: coal gives no direction; the
    reference's own fallback (the closed-form normal at the centre) answers for it."""
    robot = sik.load_robot("chain15")
    kin = robot.compute_kinematics(np.zeros(robot.nq))
    frame = robot.model.frames[1].name
    origin = kin.frame_placement(robot.frame_id(frame)).translation
    oset = ObserverSet.from_observers(robot, [
        sik.Observer(frame, Capsule([0.0, 0.0, -0.05], [0.0, 0.0, 0.05], 0.02)),
        sik.Observer(frame, Cylinder([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.02, 0.1))])
    obstacles = [Sphere(origin, 0.5)]
    batch = ObstacleBatch(obstacles, core="compiled")
    n = len(oset)
    arrays = (np.zeros((n, 1, 3)), np.zeros((n, 1, 3)), np.zeros((n, 1)), np.zeros((n, 1, 3)))
    left = batch.native_coal.observe_shapes(
        kin.placements, *oset.coal_shapes, oset.other_index, oset.query.request.gjk_tolerance,
        oset.query.epa_tolerances, *arrays)
    assert list(left) == [1]  # the cylinder; the capsule was measured
    compiled, reference = _compared(oset, kin, obstacles)
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(compiled, name), getattr(reference, name))
    assert np.linalg.norm(compiled.normals[1, 0]) == pytest.approx(1.0)


@needs_core
def test_an_update_measures_its_capsule_observer_alike_on_both_cores() -> None:
    """Talos with its torso capsule between a table and a wall: the distances an update
    measures at its start, and where it lands, are the same with either core."""
    setup = talos_table_wall_setup()
    results = {}
    for name in ("compiled", "python"):
        options = {**setup.ik_options, "solver": sik.SolverOptions(core=name)}
        ik = sik.IK(setup.robot, mode="progressive", **options)
        q = setup.q0
        distances = []
        for i in range(3):
            step = ik.step(q, setup.levels(i, q), setup.obstacles(i), setup.observers)
            distances.append(step.observer_distances)
            q = step.q
        results[name] = (np.array(distances), q)
    torso = [o.name for o in setup.observers].index("torso")
    np.testing.assert_array_equal(results["compiled"][0][0], results["python"][0][0])
    np.testing.assert_allclose(results["compiled"][0][:, torso], results["python"][0][:, torso],
                               rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(results["compiled"][1], results["python"][1], rtol=0.0, atol=1e-9)


@needs_core
def test_the_core_runs_beside_the_coal_it_was_built_against() -> None:
    assert core.extension().coal_version == coal.__version__
    assert core.coal_mismatch("3.0.3", "3.0.3") is None
    why = core.coal_mismatch("3.0.3", "3.1.0")
    assert isinstance(why, ImportError)
    assert "3.0.3" in str(why) and "3.1.0" in str(why) and "reinstall" in str(why)
