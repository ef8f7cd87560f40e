"""Fixes found by review (issue 12): each test here failed before its fix."""

from __future__ import annotations

import numpy as np
import pytest

import smoothik as sik
from smoothik import guard
from smoothik.correction import correct, correct_displacement
from smoothik.errors import FrameNotFound, JointNotFound, OutsideLimits, UnknownName
from smoothik.geometry import ObstacleBatch
from smoothik.guard import approach_rows
from smoothik.observers import (
    ObserverSet,
    observe,
    observe_at,
    observer_motion,
)
from smoothik.promotion import find_promotions
from smoothik.scenes.chain import chain_observers
from smoothik.stack import build_stack, correct_effectors
from smoothik.viscosity import linear


def _chain_levels(goal: np.ndarray) -> list[sik.Level]:
    return [sik.Level([sik.PositionTask("tip", goal, gain=0.5, max_step=0.05)]),
            sik.Level([sik.PostureTask(np.zeros(15), gain=0.05)])]


# ------------------------------------------------------------------------- empty levels


def test_an_empty_first_level_is_skipped_like_anywhere_else(chain15):
    """``[Level([])] + levels`` crashed (the top-level refinement concatenated nothing); the
    hierarchy skips empty levels, so the update must equal the one without it."""
    q0 = np.full(15, 0.1)
    levels = _chain_levels(np.array([0.6, 0.9, 0.0]))
    ik = sik.IK(chain15, max_joint_step=0.1)
    plain = ik.step(q0, levels)
    padded = ik.step(q0, [sik.Level([])] + levels)
    np.testing.assert_allclose(padded.dq, plain.dq, rtol=0, atol=1e-12)
    np.testing.assert_allclose(padded.user_residuals[1:], plain.user_residuals, atol=1e-12)
    assert padded.user_residuals[0] == 0.0
    solved = ik.solve(q0, [sik.Level([])] + levels, max_iterations=5)
    np.testing.assert_allclose(solved.q, ik.solve(q0, levels, max_iterations=5).q, atol=1e-12)


# ------------------------------------------------------------------ shortened steps


def _user_residuals(ik: sik.IK, q: np.ndarray, levels, obstacles, dq: np.ndarray) -> np.ndarray:
    """‖A_k dq − b_k‖ of the user levels, rebuilt independently of the step's bookkeeping."""
    kin = ik.robot.compute_kinematics(q)
    stack = build_stack(levels, kin)
    stack, _ = correct_effectors(stack, ObstacleBatch(obstacles), linear, ik.mode == "hard")
    return np.array([level.residual(dq) for level in stack.levels])


@pytest.mark.parametrize("deep_checks", [2, 3])
def test_a_shortened_step_reports_what_was_applied(chain15, monkeypatch, deep_checks):
    """With ``step_scale < 1`` the solution and the user residuals described the unscaled
    step; they must describe ``dq`` as applied.  The first ``deep_checks`` landings of each
    update read 1 m deep (the full step, then the second-order retry), so that the guard halves
    the step whatever the solver's rounding; the halved one is measured for real."""
    observers = chain_observers()
    sphere = sik.Sphere([0.5, 0.35, 0.0], 0.2, zone=0.1)
    levels = _chain_levels(np.array([0.3, 0.8, 0.0]))
    ik = sik.IK(chain15, mode="hard", max_joint_step=0.1)
    real_observe_at = guard.observe_at
    checks = {"n": 0}

    def first_deep(*args, **kwargs):
        state = real_observe_at(*args, **kwargs)
        checks["n"] += 1
        if checks["n"] > deep_checks:
            return state
        return type(state)(state.anchors, state.local_anchors, state.distances - 1.0,
                           state.normals)

    monkeypatch.setattr(guard, "observe_at", first_deep)
    q = np.full(15, 0.05)
    shortened = 0
    for _ in range(5):
        checks["n"] = 0
        result = ik.step(q, levels, [sphere], observers)
        assert result.solution is not None
        np.testing.assert_array_equal(result.solution.x, result.dq)
        expected = _user_residuals(ik, q, levels, [sphere], result.dq)
        np.testing.assert_allclose(result.user_residuals, expected, rtol=1e-9, atol=1e-12)
        shortened += 0.0 < result.step_scale < 1.0
        q = result.q
    assert shortened == 5


def test_a_step_given_up_reports_a_zero_step_and_checks_every_landing(chain15, monkeypatch):
    """No shortened step is safe (the landing always reads deep inside): the step is 0, the
    residuals are those of Δq = 0, and no landing is computed without being checked (the last
    halving used to be computed and thrown away)."""
    observers = chain_observers()
    sphere = sik.Sphere([0.5, 0.35, 0.0], 0.2, zone=0.1)
    q0 = np.full(15, 0.05)
    levels = _chain_levels(np.array([0.3, 0.8, 0.0]))
    ik = sik.IK(chain15, mode="hard", max_joint_step=0.1)
    counts = {"land": 0, "measure": 0}
    real_refine, real_observe_at = ik.refiner, guard.observe_at

    def refine(*args, **kwargs):  # called once per landing (the top level's refinement)
        counts["land"] += 1
        return real_refine(*args, **kwargs)

    def deep(*args, **kwargs):
        counts["measure"] += 1
        state = real_observe_at(*args, **kwargs)
        return type(state)(state.anchors, state.local_anchors, state.distances - 1.0,
                           state.normals)

    monkeypatch.setattr(ik, "refiner", refine)
    monkeypatch.setattr(guard, "observe_at", deep)
    result = ik.step(q0, levels, [sphere], observers)
    assert result.step_scale == 0.0
    np.testing.assert_array_equal(result.q, q0)
    np.testing.assert_array_equal(result.dq, np.zeros(15))
    np.testing.assert_allclose(result.user_residuals,
                               _user_residuals(ik, q0, levels, [sphere], np.zeros(15)),
                               rtol=1e-12, atol=1e-15)
    # Every landing is measured once; at most the second-order retry and the halvings.
    assert counts["land"] == counts["measure"]
    assert counts["land"] <= 2 + guard.MAX_STEP_HALVINGS


# ---------------------------------------------------------- capsule observers' anchors


def test_a_capsule_anchor_is_corrected_with_its_own_distances(chain15):
    """A tilted capsule: its lower end faces a floor (closest, promoted), its upper part is in
    a sphere's zone.  The lower anchor must be corrected with *its* distances to both obstacles
    (it is outside the sphere's zone), not with those of the anchor facing the sphere."""
    q = np.zeros(15)
    q[4] = 0.6  # link_5 tilted up by 0.6 rad
    kin = chain15.compute_kinematics(q)
    frame = kin.frame_placement("link_5")
    capsule = sik.Capsule([0.0, 0.0, 0.0], [0.12, 0.0, 0.0], 0.02)
    oset = ObserverSet.from_observers(chain15, [sik.Observer("link_5", capsule)])
    lower_end = frame.translation
    upper_end = frame.act(np.array([0.12, 0.0, 0.0]))
    floor = sik.HalfSpace([0.0, 1.0, 0.0], lower_end[1] - 0.02 - 0.004, zone=0.05)
    ball = sik.Sphere(upper_end - np.array([0.0, 0.05 + 0.02 + 0.03, 0.0]), 0.05, zone=0.04)
    batch = ObstacleBatch([floor, ball])
    state = observe(oset, kin, batch)
    dq = np.zeros(15)
    dq[0] = -0.02  # swings link_5 down, toward both
    motion = observer_motion(oset, kin, state, batch, dq, "jacobian")
    promotions = find_promotions(oset, kin, state, motion, batch, linear, hard_only=False)
    assert len(promotions) == 1 and promotions[0].obstacle_index == 0
    anchor = state.anchors[0, 0]
    # Preconditions: the anchor facing the ball is in its zone, the one facing the floor not.
    assert state.distances[0, 1] < ball.zone
    own = ObstacleBatch([ball]).sphere_distances(anchor[None])[0][0, 0]
    assert own > ball.zone
    expected = correct_displacement(anchor, motion.displacement[0, 0], [floor, ball])
    np.testing.assert_allclose(promotions[0].corrected, expected, rtol=0, atol=1e-12)


# ------------------------------------------------------------ the guard's own rows


def test_the_second_order_retry_reads_its_pairs_from_the_rows(chain15):
    """The retry recognised its rows by their count, which matched only with the default
    reach; with rows built for another reach it silently gave up."""
    observers = chain_observers()
    oset = ObserverSet.from_observers(chain15, observers)
    q = np.full(15, 0.1)
    kin = chain15.compute_kinematics(q)
    sphere = sik.Sphere([0.6, 0.45, 0.0], 0.15, zone=0.1)
    batch = ObstacleBatch([sphere])
    state = observe(oset, kin, batch)
    rows = approach_rows(oset, kin, state, batch, reach=10.0)
    assert rows is not None and len(rows.observer_index) == len(observers)
    dq = np.full(15, 0.05)
    landed = observe_at(oset, chain15, chain15.integrate(q, dq), batch).distances.copy()
    i, k = int(rows.observer_index[3]), int(rows.obstacle_index[3])
    landed[i, k] -= 0.01  # one pair lost 1 cm against its linear prediction
    tighter = guard._second_order_limits(rows, state, dq, landed)
    assert tighter is not None
    changed = np.flatnonzero(tighter.lower != rows.limits.lower)
    assert 3 in changed


# -------------------------------------------------------------------- overlap rules


def test_overlap_paper_is_exactly_the_weighted_average():
    """Two overlapping sphere zones hold the end point: ``"paper"`` is Σ η_k Δc_k / Σ η_k."""
    spheres = [sik.Sphere([0.0, 0.0, 0.0], 0.3, zone=0.3),
               sik.Sphere([0.45, 0.2, 0.0], 0.25, zone=0.3)]
    point = np.array([0.214, 0.314, -0.038])
    delta = np.array([-0.008, -0.048, 0.03])
    end = point + delta
    eta, dcs = [], []
    for s in spheres:
        gap = np.linalg.norm(point - s.center) - s.radius
        d1 = np.linalg.norm(end - s.center) - s.radius
        n = (end - s.center) / np.linalg.norm(end - s.center)
        dn = float(n @ delta)
        assert 0.0 < d1 < s.zone and gap < s.zone and dn < 0.0  # started inside, approaching
        e = 1.0 - d1 / s.zone
        eta.append(e)
        dcs.append(delta - e * dn * n)
    average = sum(e * dc for e, dc in zip(eta, dcs, strict=True)) / sum(eta)
    paper = correct_displacement(point, delta, spheres, overlap="paper")
    np.testing.assert_allclose(paper, average, rtol=0, atol=1e-9)
    bounded = correct_displacement(point, delta, spheres)
    assert np.linalg.norm(bounded - paper) > 1e-4  # the default projects this one
    with pytest.raises(UnknownName, match="overlap"):
        correct_displacement(point, delta, spheres, overlap="mean")
    with pytest.raises(UnknownName, match="overlap"):
        correct(delta, [0.1], [0.1], [[0.0, 1.0, 0.0]], [0.2], overlap="mean")  # type: ignore[arg-type]


def test_ik_passes_the_overlap_rule_down(chain15):
    """The tip's asked displacement ends where two sphere zones overlap (the case above, moved
    onto the tip): pass 1 corrects it by the rule IK was given."""
    q0 = np.full(15, 0.08)
    tip = chain15.compute_kinematics(q0).frame_placement("tip").translation.copy()
    shift = tip - np.array([0.214, 0.314, -0.038])
    spheres = [sik.Sphere(np.array([0.0, 0.0, 0.0]) + shift, 0.3, zone=0.3),
               sik.Sphere(np.array([0.45, 0.2, 0.0]) + shift, 0.25, zone=0.3)]
    delta = np.array([-0.008, -0.048, 0.03])
    levels = [sik.Level([sik.PositionTask("tip", tip + delta, gain=1.0, max_step=1.0)])]
    corrected = {}
    for rule in ("bounded", "paper"):
        ik = sik.IK(chain15, max_joint_step=0.1, avoidance=sik.Avoidance(overlap=rule))
        (record,) = ik.step(q0, levels, spheres).corrected_effectors
        np.testing.assert_allclose(record.asked, delta, atol=1e-12)
        expected = correct_displacement(tip, delta, spheres, overlap=rule)  # type: ignore[arg-type]
        np.testing.assert_allclose(record.corrected, expected, rtol=0, atol=1e-12)
        corrected[rule] = record.corrected
    assert np.linalg.norm(corrected["bounded"] - corrected["paper"]) > 1e-4
    with pytest.raises(UnknownName, match="overlap"):
        sik.Avoidance(overlap="mean")


# ------------------------------------------------------------------- bad input


def test_q_outside_the_limits_raises_naming_each_joint(chain15):
    q = np.zeros(15)
    hi = float(chain15.upper_limits[2])
    q[2] = hi + 5.0
    levels = _chain_levels(np.array([0.5, 0.5, 0.0]))
    ik = sik.IK(chain15, max_joint_step=0.1)
    with pytest.raises(OutsideLimits, match="joint_3") as info:
        ik.step(q, levels)
    (name, value, lower, upper), = info.value.joints
    assert name == "joint_3" and value == hi + 5.0 and upper == hi and lower < upper
    with pytest.raises(OutsideLimits):
        ik.solve(q, levels)
    q[2] = hi + 1e-7  # rounding: accepted
    ik.step(q, levels)


def test_recover_brings_a_joint_back_no_faster_than_the_step_bound(chain15):
    q = np.zeros(15)
    hi = float(chain15.upper_limits[2])
    q[2] = hi + 0.35
    levels = _chain_levels(np.array([0.5, 0.5, 0.0]))
    ik = sik.IK(chain15, max_joint_step=0.1,
                safeguards=sik.Safeguards(outside_limits="recover"))
    values = [q[2]]
    for _ in range(6):
        result = ik.step(q, levels)
        assert result.outside_limits == (("joint_3",) if q[2] > hi + 1e-6 else ())
        assert np.abs(result.dq).max() <= 0.1 + 1e-12
        q = result.q
        values.append(q[2])
    assert values[-1] <= hi + 1e-12  # back within its limits
    assert np.diff(values).min() >= -0.1 - 1e-12  # never faster than the step bound
    with pytest.raises(UnknownName, match="outside_limits"):
        sik.Safeguards(outside_limits="clip")


def test_frame_placement_takes_a_name_and_unknown_names_are_explained(chain15):
    kin = chain15.compute_kinematics(np.zeros(15))
    np.testing.assert_array_equal(kin.frame_placement("tip").translation,
                                  kin.frame_placement(chain15.frame_id("tip")).translation)
    with pytest.raises(FrameNotFound, match="did you mean 'tip'"):
        kin.frame_placement("tipp")
    with pytest.raises(JointNotFound, match="did you mean 'joint_1'"):
        chain15.joint_id("joint_1x")
    with pytest.raises(JointNotFound, match="e.g. 'joint_1'"):  # nothing alike: examples
        chain15.joint_id("elbow")


@pytest.mark.parametrize("argv", [["run", "chain-sphere", "--plot", "/nonexistent/x.png"],
                                  ["run", "chain-sphere", "--record", "/nonexistent/r.html"],
                                  ["bench", "pick-a-book", "--out", "/nonexistent/b.json"]])
def test_unwritable_outputs_fail_before_the_run(argv, capsys, monkeypatch):
    """A one-line error and exit code 2, before any update is computed."""
    from smoothik import bench, cli, scenes

    def no_run(*args, **kwargs):
        raise AssertionError("the run started before the output path was checked")

    monkeypatch.setattr(scenes, "run_scene", no_run)
    monkeypatch.setattr(bench, "main_bench", no_run)
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not exist" in err[0] and err[0].startswith("smoothik: error:")


def test_recover_next_to_an_obstacle_keeps_the_guard_solvable(chain15):
    """The forced move back within the limits violated a guard row at the solver's start point
    (an observer 2 mm from a sphere, driven straight at it): the step raised InvalidInput.  The
    row may not get worse than the forced move makes it, and the step is solved."""
    hi = float(chain15.upper_limits[2])
    q = np.zeros(15)
    q[2] = hi + 0.35
    observers = chain_observers()
    back = q.copy()
    back[2] -= 0.1

    def centres(config: np.ndarray) -> np.ndarray:
        kin = chain15.compute_kinematics(config)
        return np.array([kin.point_position(o.frame, o.shape.center) for o in observers])

    start, moved = centres(q), centres(back)
    i = int(np.argmax(np.linalg.norm(moved - start, axis=1)))
    u = (moved[i] - start[i]) / np.linalg.norm(moved[i] - start[i])
    ball = sik.Sphere(start[i] + u * (observers[i].shape.radius + 0.002 + 0.1), 0.1, zone=0.05)
    levels = [sik.Level([sik.PositionTask("tip", [0.5, 0.5, 0.0], max_step=0.02)])]
    ik = sik.IK(chain15, max_joint_step=0.1,
                safeguards=sik.Safeguards(outside_limits="recover"))
    result = ik.step(q, levels, [ball], observers)
    assert result.ok and result.outside_limits == ("joint_3",)
    assert result.dq[2] == pytest.approx(-0.1, abs=1e-12)  # the joint comes back at the bound


def test_daqp_claiming_infeasibility_is_retried_on_any_machine(monkeypatch):
    """Whatever this machine's rounding: a first daqp answer "infeasible" (exit -1) is retried
    with proximal regularisation, and the retried answer is checked and used."""
    import daqp

    from smoothik.hierarchy import qp_solvers

    real = daqp.solve
    calls: list[dict] = []

    def first_infeasible(*args, **kwargs):
        calls.append(kwargs)
        if len(calls) == 1:
            y, fval, _, info = real(*args, **kwargs)
            return y, fval, -1, info
        return real(*args, **kwargs)

    h, g = np.array([2.0, 1e-8]), np.array([-4.0, 0.0])
    c, lo, up = np.eye(2), np.array([-1.0, -1.0]), np.array([1.0, 1.0])
    monkeypatch.setattr(qp_solvers.daqp, "solve", first_infeasible)
    y, _, status, _ = qp_solvers.daqp_level(h, g, c, lo, up, 300)
    assert status == "DAQP_SOLVED" and len(calls) == 2 and calls[1]["eps_prox"] > 0
    np.testing.assert_allclose(y, [1.0, 0.0], atol=1e-9)


def test_moving_obstacles_need_their_start_distances(chain15):
    observers = chain_observers()
    oset = ObserverSet.from_observers(chain15, observers)
    kin = chain15.compute_kinematics(np.full(15, 0.1))
    batch = ObstacleBatch([sik.Sphere([0.6, 0.45, 0.0], 0.15, zone=0.1)])
    state = observe(oset, kin, batch)
    motion = observer_motion(oset, kin, state, batch, np.full(15, 0.01), "jacobian")
    with pytest.raises(sik.errors.InvalidInput, match="start_distances"):
        find_promotions(oset, kin, state, motion, batch, linear, False,
                        obstacle_motion=np.array([[0.0, -0.01, 0.0]]))
