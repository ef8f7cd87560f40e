"""The compiled self-collision kernels (smoothik._core.SelfKernel) against the NumPy reference.

Both implement the same arithmetic in the same order; on this kind of machine they agree bit
for bit (the progressive self-collision scenes rely on it), elsewhere to rounding: the tests
allow 1e-12 so that they hold on any CPU NumPy dispatches differently on.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import smoothik as sik
from smoothik import core
from smoothik.errors import SmoothIKError
from smoothik.selfcollision import SelfPass, _closed_form
from smoothik.viscosity import linear

needs_core = pytest.mark.skipif(not core.available(), reason="compiled core not built")
TOL = 1e-12  # [m], [1] for normals


def _close(a: np.ndarray, b: np.ndarray, tol: float = TOL) -> bool:
    return a.shape == b.shape and bool(np.all(np.abs(a - b) <= tol * np.maximum(1.0, np.abs(b))))


@needs_core
@pytest.mark.parametrize("name", ["talos", "g1"])
def test_compiled_and_python_self_pass_agree(name: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            robot = sik.load_robot(name)
            sc = sik.SelfCollision(sik.observers_from_collision(robot))
        except SmoothIKError as exc:
            pytest.skip(f"{name}: no collision model here ({exc})")
    rng = np.random.default_rng(3)
    promoted = 0
    for _ in range(20):
        kin = robot.compute_kinematics(robot.random_configuration(rng), with_com=False)
        ref, got = SelfPass(sc, kin, core="python"), SelfPass(sc, kin, core="compiled")
        assert got._native is not None and ref._native is None
        for field in ("distances", "normals", "witness_a", "witness_b", "local_a", "local_b"):
            assert _close(getattr(got.state, field), getattr(ref.state, field)), field
        ref.reach = got.reach = 10.0  # many close pairs: many guard rows
        rows_ref, rows_got = ref.guard_rows(), got.guard_rows()
        assert rows_ref is not None and rows_got is not None
        assert _close(rows_got.matrix, rows_ref.matrix) and _close(rows_got.lower, rows_ref.lower)
        dq = 0.05 * rng.uniform(-1.0, 1.0, robot.nv)
        assert _close(got.relative_motion(dq), ref.relative_motion(dq))
        every = np.arange(len(ref))
        assert _close(got._jacobians_of(every), ref._jacobians_of(every))
        pr, pg = ref.promotions(dq, linear, False), got.promotions(dq, linear, False)
        assert [(p.pair, p.state) for p in pg] == [(p.pair, p.state) for p in pr]
        for a, b in zip(pg, pr, strict=True):
            assert _close(a.corrected, b.corrected) and _close(a.jacobian, b.jacobian)
        promoted += len(pr)
        q_next = robot.random_configuration(rng)
        assert _close(got.distances_at(q_next), ref.distances_at(q_next))
    assert promoted  # the promotion path was exercised


@needs_core
def test_compiled_kernel_on_degenerate_placements() -> None:
    # Placements set by hand: capsule axes that cross (no direction from the closest points:
    # the fallback normal), parallel and coincident axes, spheres (segments that are points)
    # on each side, a capsule shorter than a nanometre.
    robot = sik.load_robot("chain15")
    obs = [sik.Observer("link_1", sik.Capsule([-0.1, 0, 0], [0.1, 0, 0], 0.02), name="cx"),
           sik.Observer("link_3", sik.Capsule([0, -0.1, 0], [0, 0.1, 0], 0.03), name="cy"),
           sik.Observer("link_5", sik.Capsule([-0.1, 0, 0], [0.1, 0, 0], 0.01), name="cx2"),
           sik.Observer("link_7", sik.Sphere([0, 0, 0], 0.04), name="s"),
           sik.Observer("link_9", sik.Sphere([0, 0, 0], 0.05), name="s2"),
           sik.Observer("link_11", sik.Capsule([0, 0, 0], [1e-12, 0, 0], 0.02), name="tiny")]
    names = [o.name for o in obs]
    sc = sik.SelfCollision(obs, pairs=[(a, b) for i, a in enumerate(names) for b in names[i + 1:]])
    res = sc._resolve(robot)
    assert res.native is not None
    rng = np.random.default_rng(0)
    layouts = [np.zeros((len(obs), 3)),  # every centre at the origin: axes meet everywhere
               np.array([[0, 0, 0], [0, 0, 0.1], [0, 0.2, 0], [0.05, 0, 0], [0.05, 0, 0],
                         [0, 0, 0.3]], dtype=float)]
    for _ in range(20):
        layouts.append(rng.normal(scale=0.1, size=(len(obs), 3)))
    for centres in layouts:
        H = np.tile(np.eye(4), (len(obs), 1, 1))
        H[:, :3, 3] = centres
        dist, normal, wa, wb = _closed_form(res.kernel, H, True)
        got = res.native.measure(H)
        assert _close(got[0], dist) and _close(got[1], normal)
        assert _close(got[2], wa) and _close(got[3], wb)
        assert np.allclose(np.linalg.norm(got[1], axis=1), 1.0, atol=1e-12)
        assert _close(res.native.measure(H, False)[0], dist)


@needs_core
def test_compiled_kernel_rejects_inconsistent_input() -> None:
    robot = sik.load_robot("chain15")
    sc = sik.SelfCollision([sik.Observer("link_1", sik.Sphere([0, 0, 0], 0.05), name="a"),
                            sik.Observer("link_9", sik.Sphere([0, 0, 0], 0.05), name="b")],
                           pairs=[("a", "b")])
    native = sc._resolve(robot).native
    with pytest.raises(ValueError, match="placements"):
        native.measure(np.zeros((3, 4, 4)))
    with pytest.raises(IndexError):
        native.relative_jacobians(np.zeros((6, robot.nv)), np.zeros((1, 3)), np.zeros((1, 3)),
                                  np.array([5], dtype=np.int64))
