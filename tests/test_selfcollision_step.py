"""IK.step / IK.solve with self_collision (issue 15): the paper's machinery on the relative
motion of the pairs keeps the body out of itself."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import smoothik as sik
from smoothik.errors import InvalidInput, SmoothIKError
from smoothik.guard import PENETRATION_TOL_M
from smoothik.selfcollision import SelfPass
from smoothik.viscosity import linear


def _chain_scene() -> tuple[sik.Robot, sik.SelfCollision, list[sik.Level], np.ndarray]:
    """A 15-link chain whose tip is asked into a post fixed to its own base."""
    robot = sik.load_robot("chain15")
    obs = [sik.Observer(f"link_{k}", sik.Capsule([0, 0, 0], [0.1, 0, 0], 0.02), name=f"c{k}")
           for k in range(1, 16)]
    obs.append(sik.Observer("base", sik.Sphere([0.6, 0.5, 0.0], 0.15), name="post"))
    sc = sik.SelfCollision(obs, zone=0.05)
    levels = [sik.Level([sik.PositionTask("tip", [0.6, 0.5, 0.0], max_step=0.02)])]
    return robot, sc, levels, np.full(robot.nq, 0.05)


def test_chain_goes_through_itself_without_and_stays_out_with_avoidance() -> None:
    robot, sc, levels, q0 = _chain_scene()
    assert len(sc.pairs_for(robot)) == 105  # 14 adjacent pairs of the 120 left out
    runs = {}
    for mode in ("none", "hard", "progressive"):
        ik = sik.IK(robot, mode=mode, max_joint_step=0.1)
        runs[mode] = ik.solve(q0, levels, max_iterations=150, self_collision=sc)
    # Without avoidance the tip reaches the post's centre: capsule and post overlap by 17 cm.
    assert runs["none"].min_self_clearance == pytest.approx(-0.17, abs=1e-3)
    for mode in ("hard", "progressive"):
        res = runs[mode]
        # The bar is 1 mm; the guard holds pairs at its 0.1 mm tolerance (plus the
        # rounding it accepts per update, 1e-8 m).
        assert res.min_self_clearance >= -PENETRATION_TOL_M - 150 * 1e-8, mode
        # Checked on its own along the whole trajectory, not only as reported.
        worst = min(sc.distances(robot, q).min_clearance for q in res.trajectory)
        assert worst == pytest.approx(res.min_self_clearance, abs=1e-12)
        assert res.errors["tip position"] > 0.15  # it stays outside the post
    assert len(runs["progressive"].self_clearance) == len(runs["progressive"].trajectory)


def test_step_reports_the_self_distances_at_its_input() -> None:
    robot, sc, levels, q0 = _chain_scene()
    ik = sik.IK(robot, mode="progressive", max_joint_step=0.1)
    q = ik.solve(q0, levels, max_iterations=30, self_collision=sc).q
    result = ik.step(q, levels, self_collision=sc)
    ref = sc.distances(robot, q)
    assert np.array_equal(result.self_distances, ref.distances)
    assert result.min_self_clearance == ref.min_clearance
    assert ik.step(q, levels).self_distances.size == 0
    assert ik.step(q, levels).min_self_clearance == float("inf")
    with pytest.raises(InvalidInput, match="self_collision"):
        ik.step(q, levels, self_collision=sc.observers)  # type: ignore[arg-type]


def test_promotions_follow_the_correction_rules() -> None:
    robot, sc, levels, q0 = _chain_scene()
    ik = sik.IK(robot, mode="none", max_joint_step=0.1)
    # Walk toward the post until some pair is inside the zone.
    q = q0
    for _ in range(200):
        q = ik.step(q, levels).q
        if sc.distances(robot, q).min_clearance < 0.03:
            break
    kin = robot.compute_kinematics(q)
    sp = SelfPass(sc, kin)
    state = sp.state
    dq = ik.step(q, levels).first.x  # pass 1 of an update without avoidance
    kin = robot.compute_kinematics(q)
    sp = SelfPass(sc, kin)
    promotions = sp.promotions(dq, linear, hard_only=False)
    assert promotions
    index = {p: k for k, p in enumerate(state.pairs)}
    rel = sp.relative_motion(dq)
    J = sc.relative_jacobians(kin, state)
    for p in promotions:
        k = index[p.pair]
        assert np.allclose(p.delta, rel[k]) and np.allclose(p.delta, J[k] @ dq, atol=1e-12)
        assert np.allclose(p.jacobian, J[k])
        assert np.allclose(p.normal, -state.normals[k])
        dn = p.normal @ p.delta
        assert p.end_distance == pytest.approx(p.distance + dn)
        tangential = p.delta - dn * p.normal
        assert np.allclose(p.corrected - (p.normal @ p.corrected) * p.normal, tangential)
        if p.state == "hard":  # pushed onto the surface at first order
            assert p.distance + p.normal @ p.corrected == pytest.approx(0.0, abs=1e-12)
        elif p.distance < sc.zone:  # inside the zone already: (1 − η) of the approach kept
            eta = float(linear(p.end_distance, sc.zone))
            assert p.normal @ p.corrected == pytest.approx((1 - eta) * dn, abs=1e-12)
    # Hard-only mode promotes the hard pairs only.
    assert all(p.state == "hard" for p in sp.promotions(dq, linear, hard_only=True))


def test_guard_rows_are_the_first_order_distance_change() -> None:
    robot, sc, levels, q0 = _chain_scene()
    ik = sik.IK(robot, mode="progressive", max_joint_step=0.1)
    q = ik.solve(q0, levels, max_iterations=40, self_collision=sc).q
    kin = robot.compute_kinematics(q)
    sp = SelfPass(sc, kin)
    rows = sp.guard_rows()
    assert rows is not None
    close = np.flatnonzero(sp.state.distances < 2 * sc.zone)
    assert rows.matrix.shape == (close.size, robot.nv)
    assert rows.violation(np.zeros(robot.nv)) == 0.0  # Δq = 0 always satisfies them
    v = np.random.default_rng(0).normal(size=robot.nv)
    eps = 1e-6
    rate = (sc.distances(robot, robot.integrate(q, eps * v)).distances
            - sc.distances(robot, robot.integrate(q, -eps * v)).distances) / (2 * eps)
    assert np.allclose(rows.matrix @ v, rate[close], atol=1e-5)


def test_self_collision_and_obstacles_together() -> None:
    robot, sc, levels, q0 = _chain_scene()
    ball = sik.Sphere([1.0, 0.5, 0.0], 0.08, zone=0.05)  # on the chain's way to the post
    observers = [sik.Observer(f"link_{k}", sik.Sphere([0.05, 0, 0], 0.03)) for k in range(1, 16)]
    runs = {mode: sik.IK(robot, mode=mode, max_joint_step=0.1).solve(
        q0, levels, [ball], observers, max_iterations=100, self_collision=sc)
        for mode in ("none", "progressive")}
    assert runs["none"].min_clearance < -0.05 and runs["none"].min_self_clearance < -0.1
    res = runs["progressive"]
    assert res.min_self_clearance >= -PENETRATION_TOL_M - 100 * 1e-8
    assert res.min_clearance >= -PENETRATION_TOL_M - 100 * 1e-8


def _talos() -> sik.Robot:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            robot = sik.load_robot("talos")
            robot.collision_model()
        except SmoothIKError as exc:
            pytest.skip(f"talos: no collision model here ({exc})")
    return robot


def test_talos_hands_across_the_body() -> None:
    """Feet fixed, CoM kept, each hand asked to the other side of the torso.  The pairs go
    below the feet level (``below_levels=1``): above it, as the paper places promoted
    effectors, they may move the feet (6 mm here; this test compared the feet with stale
    kinematics, the same data, until reading stale kinematics raised)."""
    robot = _talos()
    sc = sik.SelfCollision(sik.observers_from_collision(robot), zone=0.05, below_levels=1)
    kin = robot.compute_kinematics(robot.q0)
    torso = kin.frame_placement("torso_2_link").translation
    feet = [sik.FrameTask(f, kin.frame_placement(f)) for f in ("left_sole_link",
                                                               "right_sole_link")]
    levels = [sik.Level([*feet, sik.CoMTask(kin.com)]),
              sik.Level([sik.PositionTask("gripper_left_base_link", torso + [0.05, -0.15, 0],
                                          max_step=0.02),
                         sik.PositionTask("gripper_right_base_link", torso + [0.05, 0.15, 0],
                                          max_step=0.02)]),
              sik.Level([sik.PostureTask(robot.q0, gain=0.05)])]
    for mode in ("none", "progressive"):
        ik = sik.IK(robot, mode=mode, max_joint_step=0.05,
                    solver=sik.SolverOptions(qp_solver=("daqp", "proxsuite")))
        res = ik.solve(robot.q0, levels, max_iterations=40, self_collision=sc)
        if mode == "none":
            assert res.min_self_clearance < -0.01
            continue
        assert res.min_self_clearance >= -1e-3
        end = robot.compute_kinematics(res.q)
        for foot in feet:  # the feet where they were at q0 (the tasks' targets)
            drift = end.frame_placement(foot.frame).translation - foot.target.translation
            assert np.linalg.norm(drift) < 1e-3


def test_below_levels_puts_the_pairs_under_the_users_highest_levels() -> None:
    robot, sc, levels, q0 = _chain_scene()
    with pytest.raises(InvalidInput, match="below_levels"):
        sik.SelfCollision(sc.observers, below_levels=-1)
    two = [levels[0], sik.Level([sik.PostureTask(np.zeros(robot.nq), gain=0.05)])]
    under = sik.SelfCollision(sc.observers, zone=sc.zone, below_levels=1)
    ik = sik.IK(robot, mode="progressive", max_joint_step=0.1)
    q = q0
    for _ in range(100):  # until an update promotes pairs
        result = ik.step(q, two, self_collision=under)
        if result.self_promoted:
            break
        q = result.q
    assert result.self_promoted
    assert result.step_scale == 1.0  # so the residuals are the solved stack's
    # Stack: [obstacle promotions (none)] + user level 0 + the pairs' level(s) + user level 1.
    n_self = len(result.solution.residuals) - len(two)
    assert n_self >= 1 and not result.promoted
    assert result.user_residuals.shape == (2,)
    assert result.user_residuals[0] == result.solution.residuals[0]
    assert result.user_residuals[1] == result.solution.residuals[-1]
    # The user residuals are those of the user's own levels for the applied step.
    kin = robot.compute_kinematics(q)
    tip = two[0].tasks[0]
    A = tip.compute_jacobian(kin)
    residual = float(np.linalg.norm(A @ result.dq - _tip_rhs(tip, kin)))
    assert result.user_residuals[0] == pytest.approx(residual, abs=1e-9)


def _tip_rhs(task: sik.PositionTask, kin: sik.Kinematics) -> np.ndarray:
    """The right-hand side the position task asks of ``J Δq`` (its clamped correction)."""
    from smoothik.stack import build_stack

    stack = build_stack([sik.Level([task])], kin)
    return np.asarray(stack.levels[0].b)
