"""``smoothik check --self-collision`` (issue 15): random Talos and G1 two-hand scenes, the
body kept out of itself in ``hard`` and ``progressive``."""

from __future__ import annotations

import json

import numpy as np
import pytest

import smoothik as sik
from smoothik.check import (
    PENETRATION_LIMIT_M,
    SELF_ROBOTS,
    UNREACHED_TOL_M,
    random_scene,
    random_self_scene,
    run_self_check,
    run_self_scene_checks,
)
from smoothik.cli import main
from smoothik.errors import InvalidInput, UnknownName
from smoothik.tasks import FrameTask, PositionTask

SCENES = 4
UPDATES = 30


@pytest.fixture(scope="module")
def report():
    return run_self_check(SCENES, seed=0, updates=UPDATES)


def test_avoiding_modes_keep_the_body_out_of_itself(report):
    for name in ("hard", "progressive"):
        m = report.mode(name)
        assert m.self_penetrations == 0 and m.self_penetrating_runs == 0
        assert m.worst_self_clearance_m > -PENETRATION_LIMIT_M
        assert m.worst_feet_error_m < 1e-3  # the fixed feet stay put
        assert m.failures == 0
    assert report.ok and report.failures == 0


def test_mode_none_goes_through_the_body(report):
    """The same scenes without avoidance penetrate: the sweep's scenes do test something."""
    none = report.mode("none")
    assert none.self_penetrations > 0 and none.self_penetrating_runs > 0
    assert none.worst_self_clearance_m < -0.01
    assert none.failures == 0  # expected penetrations are not failures


def test_counts_are_consistent(report):
    assert sum(report.robots.values()) == SCENES
    assert set(report.robots) == set(SELF_ROBOTS)
    assert all(report.robots[r] > 0 for r in SELF_ROBOTS)
    for m in report.modes:
        assert m.runs == SCENES
        # No run stopped early (nothing failed), so every update was done.
        assert m.updates == SCENES * UPDATES
        assert m.self_penetrating_runs <= m.runs and m.self_penetrations <= m.updates
        assert (m.self_penetrations > 0) == (m.self_penetrating_runs > 0)
        assert 0 <= m.unreached <= m.runs
        assert m.shortened_steps <= m.updates
    assert report.incidents == ()
    data = report.as_dict()
    assert data["sweep"] == "self-collision" and data["ok"] is True
    assert data["modes"]["hard"]["self_penetrations"] == 0
    json.dumps(data)  # every figure is JSON


def test_unreached_counts_the_final_hand_errors(report):
    """Recount ``unreached`` in one mode from the scenes' own final errors."""
    from smoothik.check import _robot
    from smoothik.scenes import scene_updates
    from smoothik.two_pass import IK, task_errors

    unreached = 0
    for k in range(SCENES):
        scene = random_self_scene(0, k)
        robot = _robot(scene.robot)
        ik = IK(robot, mode="progressive", safeguards=sik.Safeguards(on_failure="keep"),
                **scene.ik_options)
        q = scene.q0
        for update in scene_updates(scene.setup(), ik, UPDATES):
            q = update.result.q
        errors = task_errors(scene.levels, robot.compute_kinematics(q))
        unreached += max(errors["left hand"], errors["right hand"]) > UNREACHED_TOL_M
    assert report.mode("progressive").unreached == unreached


def test_scenes_are_deterministic_two_hand_and_start_outside_the_body():
    for k in range(3):
        a, b = random_self_scene(7, k), random_self_scene(7, k)
        np.testing.assert_array_equal(a.q0, b.q0)
        ta = [t.target for lv in a.levels for t in lv.tasks if isinstance(t, PositionTask)]
        tb = [t.target for lv in b.levels for t in lv.tasks if isinstance(t, PositionTask)]
        assert len(ta) == 2  # both hands driven
        np.testing.assert_array_equal(np.array(ta), np.array(tb))
        assert isinstance(a.levels[0].tasks[0], FrameTask)  # the feet first
        assert a.self_collision is not None and a.obstacles == ()
        robot = a.setup().robot
        assert a.self_collision.distances(robot, a.q0).min_clearance > 0.0
    assert random_self_scene(7, 0, "g1").robot == "g1"
    assert random_self_scene(7, 0, "talos").robot == "talos"


def test_bad_input():
    with pytest.raises(UnknownName):
        random_self_scene(0, 0, "chain15")
    with pytest.raises(InvalidInput, match="scene"):
        run_self_scene_checks(random_scene(0, 0), "hard", 1)
    with pytest.raises(InvalidInput, match="scenes"):
        run_self_check(0)


def test_cli(capsys):
    assert main(["check", "--self-collision", "--scenes", "1", "--updates", "3",
                 "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["scenes"] == 1 and set(data["modes"]) == {"none", "hard", "progressive"}
    assert all(m["updates"] == 3 for m in data["modes"].values())
    assert main(["check", "--self-collision", "--scenes", "0"]) == 2
    assert "scenes" in capsys.readouterr().err
