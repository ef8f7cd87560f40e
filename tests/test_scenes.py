"""The paper's case studies, measured: the outcomes the issues ask for, in every mode and in
both observer-motion modes."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import smoothik as sik
from smoothik.cli import main
from smoothik.geometry import ObstacleBatch
from smoothik.observers import ObserverSet, observe
from smoothik.scenes import get_scene, run_scene
from smoothik.scenes.chain import CHAIN_SPHERE_ZONE_M as ZONE_M
from smoothik.scenes.chain import chain_observers

MOTIONS = ["jacobian", "exact"]


@pytest.fixture(scope="module", params=MOTIONS)
def chain_sphere_runs(request):
    return {mode: run_scene("chain-sphere", mode=mode, observer_motion=request.param)
            for mode in ("none", "hard", "progressive")}


def test_chain_sphere_none_penetrates(chain_sphere_runs):
    assert chain_sphere_runs["none"].min_clearance < -0.02


def test_chain_sphere_hard_does_not_penetrate_but_grazes(chain_sphere_runs):
    hard = chain_sphere_runs["hard"]
    assert hard.min_clearance > -1e-3
    assert hard.min_clearance < 0.2 * ZONE_M


def test_chain_sphere_progressive_reaches_with_clearance(chain_sphere_runs):
    prog, hard = chain_sphere_runs["progressive"], chain_sphere_runs["hard"]
    assert prog.final_errors["tip position"] < 5e-3
    assert prog.min_clearance >= 0.3 * ZONE_M
    assert prog.min_clearance >= 3 * max(hard.min_clearance, 1e-4)


# How deep the moving sphere gets into an observer [m].  The sphere comes 3.3 mm closer every
# update; an observer it has entered may not go deeper (the guard) and is pushed out by its
# promotion, so how deep it gets depends on when the promotions switch on, which rounding
# decides in this grazing run: from starts 1e-9 rad apart, measured on both cores, -0.1 to
# -0.9 mm with the exact observer motion and -0.3 to -1.6 mm with the linear prediction,
# which lags the sphere.  The bounds hold for every start, not for a lucky one.
MOVING_SPHERE_DEPTH_M = {"exact": 1e-3, "jacobian": 2e-3}


@pytest.mark.parametrize("motion", MOTIONS)
@pytest.mark.parametrize("mode", ["hard", "progressive"])
def test_chain_moving_sphere_pushes_the_chain_aside_and_it_comes_back(mode, motion):
    scene = get_scene("chain-moving-sphere")
    rng = np.random.default_rng(0)
    for k in range(3):
        setup = scene.build()
        if k:  # the same start to rounding
            setup = dataclasses.replace(setup, q0=setup.q0 + rng.uniform(-1e-9, 1e-9, 15))
        run = run_scene(scene, mode=mode, observer_motion=motion, setup=setup)
        assert run.min_clearance > -MOVING_SPHERE_DEPTH_M[motion]
        assert run.extra["max_tip_deviation_m"] > 0.01  # the chain was really pushed
        assert run.final_errors["tip position"] < 5e-3


def test_chain_moving_sphere_none_penetrates():
    run = run_scene("chain-moving-sphere", mode="none")
    assert run.min_clearance < -0.02


@pytest.mark.parametrize("mode", ["hard", "progressive"])
def test_random_obstacles_around_the_chain_are_never_penetrated(mode):
    """200 random spheres and half-spaces around the chain, random goals: no observer ever
    ends deeper than 1 mm inside an obstacle."""
    rng = np.random.default_rng(7 if mode == "hard" else 8)
    robot = sik.load_robot("chain15")
    observers = chain_observers()
    ik = sik.IK(robot, mode=mode, max_joint_step=0.1)
    worst = np.inf
    for _ in range(200):
        q = robot.random_configuration(rng, margin=0.3)
        kin = robot.compute_kinematics(q)
        # Place the obstacle near a random segment but outside every observer.
        seg = kin.frame_placement(robot.frame_id(f"link_{rng.integers(1, 16)}")).translation
        direction = rng.normal(size=3)
        direction[2] = 0.0  # the chain is planar: obstacles in its plane
        direction /= np.linalg.norm(direction)
        radius = rng.uniform(0.05, 0.2)
        if rng.random() < 0.8:
            obstacle = sik.Sphere(seg + direction * (radius + 0.06), radius, zone=0.08)
        else:
            obstacle = sik.HalfSpace(-direction, -direction @ seg - 0.06, zone=0.08)
        start = observe(ObserverSet.from_observers(robot, observers), kin,
                        ObstacleBatch([obstacle])).min_clearance()
        if start < 0.005:
            continue
        goal = rng.uniform([-1.2, -1.2, -0.2], [1.2, 1.2, 0.2])
        levels = [sik.Level([sik.PositionTask("tip", goal, gain=0.5, max_step=0.05)]),
                  sik.Level([sik.PostureTask(np.zeros(15), gain=0.05)])]
        for _ in range(30):
            result = ik.step(q, levels, [obstacle], observers)
            q = result.q
            worst = min(worst, result.min_clearance)
    assert worst > -1e-3


@pytest.fixture(scope="module", params=MOTIONS)
def book_runs(request):
    return {mode: run_scene("pick-a-book", mode=mode, observer_motion=request.param)
            for mode in ("none", "progressive")}


def test_pick_a_book_without_avoidance_reaches_through_the_wall(book_runs):
    run = book_runs["none"]
    assert run.extra["hand_to_book_m"] < 0.02
    assert run.min_clearance < -0.05


def test_pick_a_book_with_avoidance_stays_out_and_does_not_reach(book_runs):
    run = book_runs["progressive"]
    assert run.min_clearance > -1e-3
    assert run.final_errors["centre of mass"] < 1e-3
    assert run.extra["hand_to_book_m"] > 0.05  # the book is not reached, as for a real person


def test_pick_a_book_with_avoidance_keeps_the_feet_fixed(book_runs):
    assert book_runs["progressive"].extra["feet_drift_m"] < 1e-3


def test_cli_run_json(capsys):
    assert main(["run", "chain-sphere", "--mode", "hard", "--steps", "5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scene"] == "chain-sphere" and out["mode"] == "hard" and out["steps"] == 5
    for key in ("robot", "nv", "final_errors", "update_ms", "min_clearance_m", "promoted_max"):
        assert key in out
    assert set(out["update_ms"]) == {"median", "p95"}


def test_cli_scenes_lists_every_scene(capsys):
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    for name in ("talos-reach", "chain-sphere", "chain-moving-sphere", "pick-a-book"):
        assert name in out


@pytest.mark.parametrize("argv", [["run", "no-such-scene"], ["run", "chain-sphere", "--mode",
                                                                "soft"]])
def test_cli_errors_exit_2_with_one_line(argv, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("smoothik: error:") and "\n" not in err


@pytest.mark.parametrize(("scene", "mode"), [
    ("talos-wall-reach", "progressive"),
    ("g1-obstacles", "progressive"),
    ("g1-obstacles", "hard"),
    ("talos-wall-reach", "hard"),
])
def test_robot_humanoids_stay_out_with_the_feet_fixed(scene, mode):
    run = run_scene(scene, mode=mode)
    assert run.min_clearance > -1e-3
    assert run.extra["feet_drift_m"] < 1e-3
    assert run.final_errors["centre of mass"] < 1e-2


@pytest.mark.parametrize("scene", ["talos-wall-reach", "g1-obstacles"])
def test_robot_humanoids_without_avoidance_pass_through(scene):
    assert run_scene(scene, mode="none").min_clearance < -0.05
