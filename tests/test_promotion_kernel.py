"""The observers' promotions by the compiled core (smoothik._core.observer_promotions) against
the reference (``observer_motion(..., "jacobian")`` then ``find_promotions``).

One call moves every anchor by pass 1's step, screens the observers entering a zone or an
obstacle, corrects each candidate against every obstacle and writes its anchor's Jacobian. The
reference sums its twists and crosses through NumPy (BLAS, einsum), so the two agree to
rounding, not bit for bit: the same observers promoted, against the same obstacles, in the same
states, with the same displacements and Jacobians to 1e-12.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

import smoothik as sik
from smoothik import core, viscosity
from smoothik.correction import STATES
from smoothik.errors import InvalidInput
from smoothik.geometry import Capsule, Cylinder, HalfSpace, ObstacleBatch, Sphere
from smoothik.observers import Observer, ObserverSet, observe, observer_motion
from smoothik.options import Avoidance
from smoothik.promotion import (
    compiled_promotions_apply,
    find_promotions,
    find_promotions_compiled,
)

needs_core = pytest.mark.skipif(not core.available(), reason="compiled core not built")
TOL = 1e-12  # relative to the compared quantity's scale (at least 1 m or 1 m/rad)


def _observers(robot: sik.Robot, rng: np.random.Generator) -> ObserverSet:
    frames = [robot.frame_names[int(i)] for i in rng.integers(1, robot.model.nframes, 6)]
    observers = [Observer(frames[0], Sphere([0.0, 0.0, 0.0], 0.05)),
                 Observer(frames[1], Sphere([0.02, -0.01, 0.03], 0.04)),
                 Observer(frames[2], Capsule([0.0, 0.0, -0.05], [0.0, 0.0, 0.05], 0.03)),
                 Observer(frames[3], Sphere([0.01, 0.0, 0.0], 0.02)),
                 Observer(frames[4], Cylinder([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], 0.03, 0.04)),
                 Observer(frames[5], Sphere([0.0, 0.03, 0.0], 0.03))]
    return ObserverSet.from_observers(robot, observers)


def _obstacles(rng: np.random.Generator, near: np.ndarray) -> list[sik.Obstacle]:
    return [Sphere(near + rng.uniform(-0.15, 0.15, 3), 0.08, zone=float(rng.uniform(0.05, 0.3))),
            Cylinder(near + rng.uniform(-0.2, 0.2, 3), rng.normal(size=3), 0.06, 0.15,
                     zone=float(rng.uniform(0.05, 0.3))),
            HalfSpace(rng.normal(size=3), float(rng.uniform(-0.3, 0.3)),
                      zone=float(rng.uniform(0.05, 0.2))),
            Capsule(near, near + rng.uniform(-0.2, 0.2, 3), 0.04,
                    zone=float(rng.uniform(0.05, 0.4)))]


def _assert_close(a: np.ndarray, b: np.ndarray) -> None:
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    assert np.abs(a - b).max(initial=0.0) <= TOL * max(1.0, float(np.abs(b).max(initial=0.0)))


@needs_core
@pytest.mark.parametrize("name", ["talos", "chain15", "human22"])
def test_compiled_promotions_equal_the_reference(name: str) -> None:
    robot = sik.load_robot(name)
    rng = np.random.default_rng(11)
    oset = _observers(robot, rng)
    seen: Counter[str] = Counter()
    for trial in range(40):
        q = robot.random_configuration(rng)
        kin = robot.compute_kinematics(q, core="compiled")
        near = kin.frame_placement(oset.observers[int(rng.integers(len(oset)))].frame).translation
        obstacles = _obstacles(rng, near)
        reference = ObstacleBatch(obstacles, core="python")
        compiled = ObstacleBatch(obstacles, core="compiled")
        state = observe(oset, kin, reference)
        dq = rng.normal(scale=0.15, size=robot.nv)
        hard_only = trial % 5 == 4
        law = viscosity.smoothstep if trial % 2 else viscosity.linear
        overlap = "paper" if trial % 3 == 2 else "bounded"
        motion_of_obstacles = start = None
        if trial % 4 == 3:  # the obstacles moved over the update
            motion_of_obstacles = rng.normal(scale=0.03, size=(len(obstacles), 3))
            before = ObstacleBatch([o.translated(-dx) for o, dx in
                                    zip(obstacles, motion_of_obstacles, strict=True)],
                                   core="python")
            start = observe(oset, kin, before).distances
        motion = observer_motion(oset, kin, state, reference, dq, "jacobian")
        ref = find_promotions(oset, kin, state, motion, reference, law, hard_only,
                              motion_of_obstacles, start, overlap)
        got = find_promotions_compiled(oset, kin, state, dq, compiled, law, hard_only,
                                       motion_of_obstacles, start, overlap)
        assert [(p.observer, p.obstacle_index, p.state) for p in got] == \
            [(p.observer, p.obstacle_index, p.state) for p in ref]
        for g, r in zip(got, ref, strict=True):
            assert g.distance == r.distance  # read from the same state
            _assert_close(np.array(g.end_distance), np.array(r.end_distance))
            for field in ("delta", "corrected", "jacobian", "normal"):
                _assert_close(getattr(g, field), getattr(r, field))
            assert g.jacobian.shape == (3, robot.nv)
            seen[g.state] += 1
        seen["trials with promotions"] += bool(ref)
    # The draws put observers in zones and inside obstacles, in most trials.
    assert seen["zone"] > 0 and seen["hard"] > 0
    assert seen["trials with promotions"] >= 20


@needs_core
def test_a_projected_candidate_is_corrected_by_the_reference(monkeypatch) -> None:
    """Where the compiled correction needs the bounded rule's projection (state -1), the
    reference corrects that candidate: the same promotion as the reference's."""
    robot = sik.load_robot("chain15")
    rng = np.random.default_rng(4)
    oset = _observers(robot, rng)
    from smoothik import promotion

    real_ext = core.extension()
    real = real_ext.observer_promotions
    calls = Counter[str]()

    def every_candidate_projected(*args, **kwargs):  # type: ignore[no-untyped-def]
        out = real(*args, **kwargs)
        if out is not None:
            out[2][:] = np.where(out[2] != 0, -1, 0)  # correct every promoted one by the reference
            calls["projected"] += int((out[2] == -1).sum())
        return out

    class _Ext:  # the extension, its promotions sent to the reference
        observer_promotions = staticmethod(every_candidate_projected)

        def __getattr__(self, name: str) -> object:
            return getattr(real_ext, name)

    ext = _Ext()
    monkeypatch.setattr(promotion._core_switch, "extension", lambda: ext)
    compared = 0
    for _ in range(20):
        q = robot.random_configuration(rng)
        kin = robot.compute_kinematics(q, core="compiled")
        near = kin.frame_placement(oset.observers[0].frame).translation
        obstacles = _obstacles(rng, near)
        reference = ObstacleBatch(obstacles, core="python")
        state = observe(oset, kin, reference)
        dq = rng.normal(scale=0.15, size=robot.nv)
        motion = observer_motion(oset, kin, state, reference, dq, "jacobian")
        ref = find_promotions(oset, kin, state, motion, reference, viscosity.linear, False)
        got = find_promotions_compiled(oset, kin, state, dq,
                                       ObstacleBatch(obstacles, core="compiled"),
                                       viscosity.linear, False)
        assert [(p.observer, p.state) for p in got] == [(p.observer, p.state) for p in ref]
        for g, r in zip(got, ref, strict=True):
            _assert_close(g.corrected, r.corrected)
        compared += len(ref)
    assert calls["projected"] > 0 and compared > 0


@needs_core
def test_compiled_promotions_refuse_what_they_cannot_do() -> None:
    robot = sik.load_robot("chain15")
    oset = _observers(robot, np.random.default_rng(0))
    kin = robot.compute_kinematics(robot.neutral(), core="compiled")
    obstacles = [Sphere([0.3, 0.0, 0.5], 0.1, zone=0.2)]
    on_python = ObstacleBatch(obstacles, core="python")
    state = observe(oset, kin, on_python)
    dq = np.zeros(robot.nv)

    def custom(x):  # type: ignore[no-untyped-def]
        return np.clip(1.0 - x, 0.0, 1.0)

    with pytest.raises(InvalidInput):  # obstacles on the Python core
        find_promotions_compiled(oset, kin, state, dq, on_python, viscosity.linear, False)
    on_compiled = ObstacleBatch(obstacles, core="compiled")
    with pytest.raises(InvalidInput):  # a custom law
        find_promotions_compiled(oset, kin, state, dq, on_compiled, custom, False)
    assert not compiled_promotions_apply(on_python, Avoidance(), False)
    assert not compiled_promotions_apply(on_compiled, Avoidance(viscosity=custom), False)
    assert not compiled_promotions_apply(on_compiled, Avoidance(observer_motion="exact"), False)
    assert compiled_promotions_apply(on_compiled, Avoidance(), False)
    # Inconsistent shapes are refused by the kernel itself.
    with pytest.raises(ValueError):
        core.extension().observer_promotions(
            on_compiled.native_kernel, kin.data.J, oset.support, dq[:-1], state.anchors,
            state.distances, state.normals, oset.is_sphere, oset.radii, on_compiled.zones, 0,
            False, False)
    with pytest.raises(ValueError):  # moved obstacles without their start distances
        core.extension().observer_promotions(
            on_compiled.native_kernel, kin.data.J, oset.support, dq, state.anchors,
            state.distances, state.normals, oset.is_sphere, oset.radii, on_compiled.zones, 0,
            False, False, np.zeros((1, 3)), None)
    assert STATES == ("free", "zone", "hard")
