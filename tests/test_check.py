"""``smoothik check``: the randomized safety sweep (CI runs 300 scenes, 10 updates each)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from smoothik.check import ROBOTS, random_scene, run_check
from smoothik.cli import main
from smoothik.errors import UnknownName
from smoothik.geometry import ObstacleBatch
from smoothik.observers import ObserverSet, observe_at
from smoothik.robot import load_robot

CI_SCENES = 300
CI_UPDATES = 10


def test_ci_sweep_finds_no_failure(capsys: pytest.CaptureFixture[str]) -> None:
    """300 random scenes × 3 modes × 10 updates (about a minute on the 2-core CI machine):
    no penetration beyond 1 mm in hard/progressive, no limit violation, no NaN, no solver
    failure, nothing raised; mode none does penetrate (the scenes do provoke contacts)."""
    code = main(["check", "--scenes", str(CI_SCENES), "--seed", "2026",
                 "--updates", str(CI_UPDATES), "--json"])
    report = json.loads(capsys.readouterr().out)
    assert report["scenes"] == CI_SCENES and set(report["robots"]) == set(ROBOTS)
    assert min(report["robots"].values()) > CI_SCENES / 5
    modes = report["modes"]
    for mode in ("hard", "progressive"):
        counts = modes[mode]
        assert counts["updates"] == CI_SCENES * CI_UPDATES, counts
        assert counts["worst_clearance_m"] > -1e-3, counts
    for counts in modes.values():
        assert counts["limit_violations"] == counts["non_finite"] == 0, counts
        assert counts["solver_failures"] == counts["exceptions"] == 0, counts
    assert modes["none"]["penetrations"] > 0 and not modes["none"]["penetration_is_failure"]
    assert report["failures"] == 0 and report["ok"], report["incidents"][:5]
    assert code == 0


def test_scenes_are_reproducible_and_start_outside_every_obstacle() -> None:
    for index in range(12):
        a, b = random_scene(7, index), random_scene(7, index)
        assert a.robot == b.robot and np.array_equal(a.q0, b.q0)
        assert a.obstacles == b.obstacles and 1 <= len(a.obstacles) <= 10
        robot = load_robot(a.robot)
        oset = ObserverSet.from_observers(robot, a.observers)
        assert observe_at(oset, robot, a.q0, ObstacleBatch(a.obstacles)).min_clearance() > 0.0
    assert random_scene(7, 3, "talos").robot == "talos"
    with pytest.raises(UnknownName):
        random_scene(7, 3, "r2d2")


def test_chunks_add_up_and_text_report(capsys: pytest.CaptureFixture[str]) -> None:
    whole = run_check(4, seed=11, updates=3)
    parts = [run_check(2, seed=11, updates=3, first=f) for f in (0, 2)]
    for name in ("none", "hard", "progressive"):
        assert whole.mode(name).updates == sum(p.mode(name).updates for p in parts)
        assert whole.mode(name).penetrations == sum(p.mode(name).penetrations for p in parts)
    assert main(["check", "--scenes", "2", "--seed", "11", "--updates", "3"]) == 0
    text = capsys.readouterr().out
    assert "progressive" in text and "no failure" in text and "s per scene" in text


def test_a_broken_distance_is_counted_not_hidden(monkeypatch: pytest.MonkeyPatch) -> None:
    """A distance query that returns -DBL_MAX (coal 3.0.3 did, at EPA tolerance 1e-9, for the
    pair of test_trust.DEEP_CYLINDER; DistanceQuery now retries and raises GeometryError) is
    counted as a failed check, even in mode none.  The broken backend is simulated here."""
    import smoothik as sik
    from smoothik import geometry
    from smoothik.check import RandomScene, run_scene_checks

    def broken(self: object, obstacle: object, shape: object, placement: object,
               rotation: object, translation: object) -> geometry.Proximity:
        far = np.full(3, 1e307)
        return geometry.Proximity(-float(np.finfo(np.float64).max), np.array([1.0, 0.0, 0.0]),
                                  -far, far)

    cylinder = sik.Cylinder([0.3, 0.0, 0.0], [0.0, 0.0, 1.0], 0.05, 0.2)
    capsule = sik.Capsule([0.0, 0.0, 0.05], [0.0, 0.0, 0.3], 0.15)
    scene = RandomScene(0, 0, "chain15", np.zeros(15),
                        (sik.Level([sik.PostureTask(np.zeros(15))]),), (cylinder,),
                        (sik.Observer("link_1", capsule),), {"max_joint_step": 0.05})
    assert run_scene_checks(scene, "none", 2) == []  # a sound query: nothing to report
    # The hot path's query (shape_distance validates, then asks it).
    monkeypatch.setattr(geometry.DistanceQuery, "distance_at", broken)
    incidents = run_scene_checks(scene, "none", 2)
    assert [i.kind for i in incidents] == ["distance", "distance"]


@pytest.mark.parametrize(("index", "mode", "updates"), [(1924, "hard", 21),
                                                          (8183, "progressive", 18)])
def test_sweep_scenes_whose_level_qp_every_solver_failed(index: int, mode: str,
                                                         updates: int) -> None:
    """Two of the 7 solver failures of the 10 000-scene sweep (`smoothik check --scenes 10000
    --seed 0`): a degenerate vertex where proxsuite, daqp, quadprog and the primal active set
    all failed; daqp on bounds widened by 2.5e-9 solves it (the last resort of
    smoothik/hierarchy/qp_solvers.py)."""
    from smoothik.check import random_scene, run_scene_checks

    assert run_scene_checks(random_scene(0, index), mode, updates) == []
