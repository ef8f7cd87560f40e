"""The one scene loop (issue 13 item 7): ``scene_updates`` feeds ``run_scene``, ``smoothik
check`` and ``smoothik bench``; each consumer sees the same updates."""

from __future__ import annotations

import numpy as np
import pytest

from smoothik.bench.runs import SceneRunner
from smoothik.errors import InvalidInput
from smoothik.geometry import obstacle_displacement
from smoothik.scenes import SceneUpdate, get_scene, run_scene, scene_updates
from smoothik.two_pass import IK

#: Updates of chain-moving-sphere: its sphere reaches the chain's zones after about 50, so the
#: obstacle's motion changes the steps from then on.
MOVING_STEPS = 80


@pytest.fixture(scope="module")
def moving():
    scene = get_scene("chain-moving-sphere")
    setup = scene.build()
    ik = IK(setup.robot, mode="progressive", **setup.ik_options)
    return scene, setup, list(scene_updates(setup, ik, MOVING_STEPS))


def test_records_chain_and_name_their_inputs(moving):
    _, setup, updates = moving
    assert [u.index for u in updates] == list(range(MOVING_STEPS))
    assert all(isinstance(u, SceneUpdate) for u in updates)
    np.testing.assert_array_equal(updates[0].q, setup.q0)
    for before, after in zip(updates, updates[1:], strict=False):
        np.testing.assert_array_equal(after.q, before.result.q)
    for u in updates:
        assert u.step_s > 0.0
        (sphere,) = u.obstacles
        np.testing.assert_allclose(sphere.center, setup.obstacles(u.index + 1)[0].center,
                                   atol=0.0)
        expected = obstacle_displacement(setup.obstacles(u.index)[0], sphere)
        assert u.obstacle_motion is not None
        np.testing.assert_allclose(u.obstacle_motion[0], expected, atol=0.0)


def test_run_scene_is_the_loop(moving):
    scene, _, updates = moving
    run = run_scene(scene, mode="progressive", steps=MOVING_STEPS)
    np.testing.assert_allclose(np.array(run.trajectory[1:]),
                               np.array([u.result.q for u in updates]), atol=1e-12)
    assert list(run.promoted) == [len(u.result.promoted) for u in updates]


def test_bench_runner_passes_the_obstacle_motion(moving):
    """The bench's runner replays run_scene's trajectory, moving obstacle included; without
    the obstacle's motion the same updates go elsewhere (so the motion is really passed)."""
    scene, setup, updates = moving
    runner = SceneRunner(scene.build(), "progressive", MOVING_STEPS)
    times = runner()
    assert times.shape == (MOVING_STEPS,) and (times > 0).all()
    reference = np.array([u.result.q for u in updates])
    np.testing.assert_allclose(np.array(runner.record.trajectory[1:]), reference, atol=1e-12)
    ik = IK(setup.robot, mode="progressive", **setup.ik_options)
    q = setup.q0.copy()
    blind = []
    for i in range(MOVING_STEPS):
        q = ik.step(q, setup.levels(i, q), setup.obstacles(i + 1), setup.observers).q
        blind.append(q)
    assert np.abs(np.array(blind) - reference).max() > 1e-6


def test_consumer_may_stop_early(moving):
    _, setup, updates = moving
    ik = IK(setup.robot, mode="progressive", **setup.ik_options)
    loop = scene_updates(setup, ik, MOVING_STEPS)
    first = [next(loop) for _ in range(3)]
    loop.close()
    for a, b in zip(first, updates, strict=False):
        np.testing.assert_allclose(a.result.q, b.result.q, atol=1e-12)


@pytest.mark.parametrize("steps", [-1, 2.5, True, "3"])
def test_bad_steps_raise(moving, steps):
    _, setup, _ = moving
    ik = IK(setup.robot, mode="none", **setup.ik_options)
    with pytest.raises(InvalidInput, match="steps"):
        next(scene_updates(setup, ik, steps))


def test_first_self_clearance_is_measured_at_the_start():
    """The run's first self clearance is that of ``setup.q0`` — on G1, whose stance is not
    the robot's reference configuration, where a fresh SelfCollision's first ``distances``
    would measure if its "auto" pairs were resolved during that call."""
    setup = get_scene("g1-self-collision").build()
    sc, robot = setup.self_collision, setup.robot
    run = run_scene("g1-self-collision", mode="none", steps=1, setup=setup)
    at_start = sc.distances(robot, setup.q0).min_clearance
    at_reference = sc.distances(robot, robot.q0).min_clearance
    assert abs(at_start - at_reference) > 1e-4  # the two configurations differ here
    assert run.self_clearance[0] == pytest.approx(at_start, abs=1e-12)
