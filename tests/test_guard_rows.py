"""The guard's rows by the compiled core (smoothik._core.approach_rows) against NumPy.

``guard.approach_rows`` builds the linearised non-penetration rows ``nᵀ J_a Δq ≥ −max(d, 0)`` of
every close observer–obstacle pair; on the compiled core one call does it.  NumPy's matrix
product sums through BLAS, whose order is the kernel's, so the two agree to rounding, not bit for
bit; the pairs, their order and the lower bounds are the same.
"""

from __future__ import annotations

import numpy as np
import pytest

import smoothik as sik
from smoothik import core
from smoothik.geometry import Capsule, Cylinder, HalfSpace, ObstacleBatch, Sphere
from smoothik.guard import REACH, approach_rows
from smoothik.observers import Observer, ObserverSet, observe

needs_core = pytest.mark.skipif(not core.available(), reason="compiled core not built")
ROW_TOL = 1e-14  # relative to the row's largest entry: BLAS's order against a plain sum


def _setup(name: str, seed: int) -> tuple[sik.Robot, ObserverSet, np.random.Generator]:
    robot = sik.load_robot(name)
    rng = np.random.default_rng(seed)
    frames = [robot.frame_names[int(i)] for i in rng.integers(1, robot.model.nframes, 4)]
    observers = [Observer(frames[0], Sphere([0.0, 0.0, 0.0], 0.05)),
                 Observer(frames[1], Sphere([0.02, -0.01, 0.03], 0.04)),
                 Observer(frames[2], Capsule([0.0, 0.0, -0.05], [0.0, 0.0, 0.05], 0.03)),
                 Observer(frames[3], Sphere([0.01, 0.0, 0.0], 0.02))]
    return robot, ObserverSet.from_observers(robot, observers), rng


@needs_core
@pytest.mark.parametrize("name", ["talos", "chain15", "human22"])
def test_compiled_guard_rows_equal_the_reference(name: str) -> None:
    robot, oset, rng = _setup(name, 3)
    compared = 0
    for _ in range(8):
        q = robot.random_configuration(rng)
        ref_kin = robot.compute_kinematics(q)
        centre = ref_kin.frame_placement(oset.observers[0].frame).translation
        obstacles = ObstacleBatch([
            Sphere(centre + rng.uniform(-0.2, 0.2, 3), 0.1, zone=0.2),
            Cylinder(centre + rng.uniform(-0.2, 0.2, 3), rng.normal(size=3), 0.1, 0.2, zone=0.3),
            HalfSpace(rng.normal(size=3), float(rng.uniform(-0.5, 0.5)), zone=0.1),
            Capsule(centre, centre + rng.uniform(-0.2, 0.2, 3), 0.05, zone=0.5)])
        state = observe(oset, ref_kin, obstacles)
        ref = approach_rows(oset, ref_kin, state, obstacles)
        got = approach_rows(oset, robot.compute_kinematics(q, core="compiled"), state, obstacles)
        if ref is None:
            assert got is None
            continue
        assert got is not None
        np.testing.assert_array_equal(got.observer_index, ref.observer_index)
        np.testing.assert_array_equal(got.obstacle_index, ref.obstacle_index)
        np.testing.assert_array_equal(got.limits.lower, ref.limits.lower)
        np.testing.assert_array_equal(got.limits.upper, ref.limits.upper)
        a, b = got.limits.matrix, ref.limits.matrix
        assert a.shape == b.shape == (len(ref.limits.lower), robot.nv)
        scale = np.maximum(1.0, np.abs(b).max(axis=1, keepdims=True))
        assert (np.abs(a - b) <= ROW_TOL * scale).all()
        # Joints outside an observer's support stay exactly zero.
        assert (a[oset.support[got.observer_index] == 0.0] == 0.0).all()
        compared += 1
    assert compared >= 4  # most draws put some pair within reach


@needs_core
def test_no_close_pair_gives_no_rows_on_either_core() -> None:
    robot, oset, _ = _setup("chain15", 5)
    q = robot.neutral()
    far = ObstacleBatch([Sphere([50.0, 0.0, 0.0], 0.1, zone=0.1)])
    state = observe(oset, robot.compute_kinematics(q), far)
    assert (state.distances > REACH * 0.1).all()
    for c in ("python", "compiled"):
        assert approach_rows(oset, robot.compute_kinematics(q, core=c), state, far) is None


@needs_core
def test_the_compiled_guard_rows_refuse_inconsistent_shapes() -> None:
    from smoothik import _core  # type: ignore[attr-defined]

    n, k, nv = 2, 3, 7
    ok = dict(joint_jacobians=np.zeros((6, nv)), support=np.ones((n, nv)),
              distances=np.zeros((n, k)), normals=np.zeros((n, k, 3)),
              anchors=np.zeros((n, k, 3)), zones=np.ones(k), reach=2.0)
    assert _core.approach_rows(**ok) is not None
    for key, bad in (("joint_jacobians", np.zeros((3, nv))), ("support", np.ones((n, nv + 1))),
                     ("normals", np.zeros((n, k, 2))), ("anchors", np.zeros((n + 1, k, 3))),
                     ("zones", np.ones(k + 1))):
        with pytest.raises(ValueError):
            _core.approach_rows(**{**ok, key: bad})
