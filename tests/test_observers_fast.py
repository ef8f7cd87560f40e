"""The vectorised observer kinematics against the per-observer reference they replaced.

``observer_motion`` ("jacobian"), ``approach_limits`` and ``_placements`` work on every observer
at once (frame twists from the world joint Jacobian masked by each frame's support, anchor
motion ``v₀ + ω × a``).  The reference below is the former implementation — one
``Kinematics.point_jacobian`` per observer (per pair for non-spheres) and a Python loop over the
frames — kept here to check the new one reproduces it to rounding, on random configurations of
the chain and of Talos with the scenes' observers and obstacles.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest

import smoothik as sik
from smoothik.geometry import ObstacleBatch, Sphere
from smoothik.guard import approach_limits
from smoothik.observers import (
    Observer,
    ObserverSet,
    _placements,
    observe,
    observer_motion,
)
from smoothik.robot import Kinematics, Robot
from smoothik.scenes import get_scene

# Rounding only: the two compute the same sums in a different order (metres, metres per unit
# of Δq).
TOL = 1e-12


def reference_placements(frame_ids: np.ndarray, oMf: Sequence) -> tuple[np.ndarray, np.ndarray]:
    R = np.empty((len(frame_ids), 3, 3))
    p = np.empty((len(frame_ids), 3))
    for j, fid in enumerate(frame_ids):
        placement = oMf[int(fid)]
        R[j] = placement.rotation
        p[j] = placement.translation
    return R, p


def reference_displacement(oset: ObserverSet, kin: Kinematics, local_anchors: np.ndarray,
                           n_obstacles: int, dq: np.ndarray) -> np.ndarray:
    disp = np.empty(local_anchors.shape)
    for i in range(len(oset)):
        fid = int(oset.frame_ids[i])
        if i in oset.sphere_index:
            disp[i] = kin.point_jacobian(fid, local_anchors[i, 0]) @ dq
        else:
            for j in range(n_obstacles):
                disp[i, j] = kin.point_jacobian(fid, local_anchors[i, j]) @ dq
    return disp


def reference_rows(oset: ObserverSet, kin: Kinematics, state: sik.observers.ObserverState,
                   zones: np.ndarray, reach: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    dist = state.distances
    close = np.argwhere(dist < reach * zones[None, :])
    rows = np.empty((len(close), kin.robot.nv))
    for r, (i, k) in enumerate(close):
        fid = int(oset.frame_ids[i])
        anchor = state.local_anchors[i, 0 if i in oset.sphere_index else k]
        rows[r] = state.normals[i, k] @ kin.point_jacobian(fid, anchor)
    return rows, -np.maximum(dist[close[:, 0], close[:, 1]], 0.0)


def _cases() -> list[tuple[str, Robot, tuple, list]]:
    chain = get_scene("chain-sphere").build()
    talos = get_scene("talos-wall-reach").build()  # spheres and a capsule, four obstacles
    pick = get_scene("pick-a-book").build()  # free-flyer human, a wall
    # Several observers per link, interleaved (the placements are read once per distinct frame).
    shared = tuple(o for pair in zip(chain.observers, reversed(chain.observers), strict=True)
                   for o in pair) + tuple(
        Observer(o.frame, Sphere(o.shape.center + [0.01, 0.02, 0.0], 0.01), name=f"{o.name}+")
        for o in chain.observers if isinstance(o.shape, Sphere))
    return [
        ("chain15", chain.robot, tuple(chain.observers), list(chain.obstacles(0))),
        ("chain15-shared-links", chain.robot, shared, list(chain.obstacles(0))),
        ("talos", talos.robot, tuple(talos.observers), list(talos.obstacles(0))),
        ("human22", pick.robot, tuple(pick.observers), list(pick.obstacles(0))),
    ]


CASES = _cases()


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_vectorised_observer_kinematics_match_the_reference(case: tuple) -> None:
    _, robot, observers, obstacles = case
    oset = ObserverSet.from_observers(robot, observers)
    batch = ObstacleBatch(obstacles)
    rng = np.random.default_rng(7)
    # A large reach makes every pair a row, so approach_limits is exercised whatever the
    # configuration's distances.
    reach = 1e3
    for trial in range(12):
        q = robot.q0.copy() if trial == 0 else robot.random_configuration(rng, margin=0.05)
        kin = robot.compute_kinematics(q)
        R, p = _placements(oset, kin.data.oMf)
        R_ref, p_ref = reference_placements(oset.frame_ids, kin.data.oMf)
        np.testing.assert_array_equal(R, R_ref)
        np.testing.assert_array_equal(p, p_ref)

        state = observe(oset, kin, batch)
        dq = 0.05 * rng.standard_normal(robot.nv)
        motion = observer_motion(oset, kin, state, batch, dq, "jacobian")
        ref = reference_displacement(oset, kin, state.local_anchors, len(batch), dq)
        np.testing.assert_allclose(motion.displacement, ref, rtol=0.0, atol=TOL)

        limits = approach_limits(oset, kin, state, batch, reach=reach)
        rows, lower = reference_rows(oset, kin, state, batch.zones, reach=reach)
        assert limits is not None and limits.matrix.shape == rows.shape
        np.testing.assert_allclose(limits.matrix, rows, rtol=0.0, atol=TOL)
        np.testing.assert_array_equal(limits.lower, lower)


def test_support_mask_reproduces_every_frame_jacobian() -> None:
    """data.J masked by the observer's support, shifted to the frame: pinocchio's LWA frame
    Jacobian, on a floating base robot."""
    _, robot, observers, _ = CASES[1]
    oset = ObserverSet.from_observers(robot, observers)
    kin = robot.compute_kinematics(robot.random_configuration(np.random.default_rng(3)))
    J = kin.data.J
    for i, fid in enumerate(oset.frame_ids):
        ref = kin.frame_jacobian(int(fid))
        origin = kin.frame_placement(int(fid)).translation
        masked = J * oset.support[i]
        lin = masked[:3] - np.cross(origin, masked[3:], axis=0)  # v(o) = v₀ + ω × o
        np.testing.assert_allclose(np.vstack([lin, masked[3:]]), ref, rtol=0.0, atol=TOL)


def test_no_observer_or_no_close_pair() -> None:
    _, robot, observers, obstacles = CASES[0]
    kin = robot.compute_kinematics(robot.q0)
    empty = ObserverSet.from_observers(robot, ())
    batch = ObstacleBatch(obstacles)
    assert approach_limits(empty, kin, observe(empty, kin, batch), batch) is None
    R, p = _placements(empty, kin.data.oMf)
    assert R.shape == (0, 3, 3) and p.shape == (0, 3)
    oset = ObserverSet.from_observers(robot, observers)
    state = observe(oset, kin, batch)
    assert approach_limits(oset, kin, state, batch, reach=0.0) is None
