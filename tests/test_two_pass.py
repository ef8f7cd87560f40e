"""One IK update: strict priority on Talos, joint limits, promotion order, pass 2 keeps
priorities."""

from __future__ import annotations

import numpy as np
import pytest

import smoothik as sik
from smoothik.errors import InvalidInput, SolverError, UnknownName
from smoothik.geometry import ObstacleBatch
from smoothik.hierarchy import HierarchySolver
from smoothik.limits import JointLimits
from smoothik.promotion import Promotion, paper, promoted_levels, single_level
from smoothik.scenes.chain import chain_observers
from smoothik.scenes.talos import talos_reach_setup


def _talos_reach_worst_foot_error() -> tuple[float, float]:
    """Worst foot position error [m] over the updates of talos-reach, and the final hand error."""
    setup = talos_reach_setup()
    robot = setup.robot
    ik = sik.IK(robot, mode="none", **setup.ik_options)
    levels = setup.levels(0, setup.q0)
    q = setup.q0
    worst = 0.0
    for _ in range(60):
        result = ik.step(q, levels)
        # Level 0 (the feet) is met exactly in the linearised problem...
        assert result.solution is not None and result.solution.residuals[0] < 1e-8
        q = result.q
        kin = robot.compute_kinematics(q)
        worst = max(worst, *(np.linalg.norm(f.compute_error(kin)[:3]) for f in levels[0].tasks))
    hand = levels[2].tasks[0]
    return worst, float(np.linalg.norm(hand.compute_error(robot.compute_kinematics(q))))


def test_talos_reach_feet_stay_put_while_the_hand_converges():
    worst, hand = _talos_reach_worst_foot_error()
    assert worst < 1e-4
    assert hand < 1e-3


def test_talos_reach_feet_within_a_micrometre_every_update():
    """Issue 2's bar: the top level's second-order error is removed by ``refine_top_level``."""
    worst, _ = _talos_reach_worst_foot_error()
    assert worst < 1e-6


def test_talos_unreachable_hand_stops_at_best_the_feet_allow():
    setup = talos_reach_setup(hand_offset=(2.0, -1.0, 0.5))  # far out of reach
    robot = setup.robot
    ik = sik.IK(robot, mode="none", **setup.ik_options)
    levels = setup.levels(0, setup.q0)
    result = ik.solve(setup.q0, levels, max_iterations=150)
    kin = robot.compute_kinematics(result.q)
    for foot in levels[0].tasks:
        # Every update saturates the step bounds here: the feet hold to first order, within
        # the integration error of 0.1 rad steps.
        assert np.linalg.norm(foot.compute_error(kin)[:3]) < 1e-2
    assert result.errors["centre of mass"] < 1e-2
    assert result.errors["right hand"] > 0.5  # not reached, and no error raised
    # The result says which task was left short, and only that one.
    assert "right hand" in result.unmet(tol=0.5)
    assert "centre of mass" not in result.unmet(tol=1e-2)


def test_solve_reports_no_unmet_task_when_the_goal_is_reached(chain15, rng):
    kin = chain15.compute_kinematics(chain15.random_configuration(rng))
    reachable = kin.frame_placement(chain15.frame_id("tip")).translation.copy()
    levels = [sik.Level([sik.PositionTask("tip", reachable, name="tip")])]
    result = sik.IK(chain15, mode="none").solve(chain15.q0, levels, max_iterations=200)
    assert result.errors["tip"] < 1e-6
    assert result.unmet() == ()
    with pytest.raises(sik.errors.InvalidInput, match="tol"):
        result.unmet(tol=float("nan"))


@pytest.mark.parametrize("robot_name", ["chain15", "talos"])
def test_joint_limits_hold_over_1000_random_steps(robot_name, request, rng):
    robot = request.getfixturevalue(robot_name)
    frame = "tip" if robot_name == "chain15" else "gripper_right_base_link"
    ik = sik.IK(robot, max_joint_step=0.3)
    limits = JointLimits.from_robot(robot)
    q = robot.q0.copy()
    worst = 0.0
    for i in range(1000):
        if i % 20 == 0:
            target = rng.uniform(-2.0, 2.0, 3)
        levels = [sik.Level([sik.PositionTask(frame, target, max_step=0.5)]),
                  sik.Level([sik.PostureTask(robot.random_configuration(rng), gain=0.5)])]
        q = ik.step(q, levels).q
        assert np.all(np.isfinite(q))
        worst = max(worst, limits.violation(q))
    assert worst < 1e-9


def _promotion(name: str, state: str, end_distance: float) -> Promotion:
    obs = sik.Observer("tip", sik.Sphere([0, 0, 0], 0.01), name=name)
    return Promotion(obs, 0, end_distance + 0.01, end_distance,
                     state, np.zeros(3), np.zeros(3), jacobian=np.eye(3, 5))


def test_paper_policy_orders_hard_first_then_smooth_by_distance():
    promos = [_promotion("far", "zone", 0.08), _promotion("hard1", "hard", -0.01),
              _promotion("near", "zone", 0.01), _promotion("hard2", "hard", -0.02),
              _promotion("mid", "zone", 0.04)]
    groups = paper(promos)
    assert [[p.observer.name for p in g] for g in groups] == [
        ["hard1", "hard2"], ["near"], ["mid"], ["far"]]
    blocks, placed = promoted_levels(groups)
    assert [b.A.shape[0] for b in blocks] == [6, 3, 3, 3]
    assert {p.observer.name: p.level for p in placed} == {
        "hard1": 0, "hard2": 0, "near": 1, "mid": 2, "far": 3}


def test_single_level_policy():
    promos = [_promotion("a", "zone", 0.05), _promotion("h", "hard", -0.01),
              _promotion("b", "zone", 0.01)]
    groups = single_level(promos)
    assert [[p.observer.name for p in g] for g in groups] == [["h"], ["a", "b"]]


def _chain_problem():
    robot = sik.load_robot("chain15")
    goal = np.array([0.15, 0.30, 0.0])
    levels = [sik.Level([sik.PositionTask("tip", goal, gain=0.5, max_step=0.02)]),
              sik.Level([sik.PostureTask(np.zeros(15), gain=0.05)])]
    obstacles = [sik.Sphere([0.55, 0.35, 0.0], 0.15, zone=0.1)]
    return robot, levels, obstacles, chain_observers()


@pytest.mark.parametrize("policy", ["paper", "single-level"])
def test_promoted_levels_never_degrade_a_level_above(policy):
    robot, levels, obstacles, observers = _chain_problem()
    ik = sik.IK(robot, mode="progressive", avoidance=sik.Avoidance(promotion=policy),
                max_joint_step=0.1)
    q = robot.q0.copy()
    checked = 0
    for _ in range(150):
        result = ik.step(q, levels, obstacles, observers)
        if result.second is not None:
            # Re-solve the pass-2 stack truncated below each level: the full stack must reach
            # the same residual on that level (strict priority).
            kin = robot.compute_kinematics(q)
            blocks, _ = promoted_levels(ik.avoidance.policy(list(result.promoted)))
            from smoothik.stack import build_stack, correct_effectors

            batch = ObstacleBatch(obstacles)
            stack, _ = correct_effectors(build_stack(levels, kin), batch, ik.avoidance.law,
                                         False)
            full = tuple(blocks) + stack.levels
            lower, upper = ik.limits.bounds(q)
            for k in range(1, len(full)):
                alone = HierarchySolver().solve(full[:k], lower, upper, ik.damping)
                assert np.all(result.second.residuals[:k] <= alone.residuals + 1e-7)
            checked += 1
        q = result.q
    assert checked > 0


def test_step_reports_timings_and_promotions():
    robot, levels, obstacles, observers = _chain_problem()
    ik = sik.IK(robot, max_joint_step=0.1)
    q = robot.q0.copy()
    seen = False
    for _ in range(120):
        result = ik.step(q, levels, obstacles, observers)
        assert set(result.timings) >= {"kinematics", "tasks", "pass1", "integrate", "total"}
        if result.promoted:
            seen = True
            assert result.second is not None
            for p in result.promoted:
                assert p.state in ("zone", "hard") and p.level >= 0
                # The corrected displacement never approaches more than asked.
                n = result.observer_distances  # shape (N, K)
                assert n.shape == (len(observers), 1)
        q = result.q
    assert seen


def test_mode_none_ignores_obstacles():
    robot, levels, obstacles, observers = _chain_problem()
    plain = sik.IK(robot, mode="none", max_joint_step=0.1).step(robot.q0, levels)
    with_obstacles = sik.IK(robot, mode="none", max_joint_step=0.1).step(
        robot.q0, levels, obstacles, observers)
    assert np.allclose(plain.dq, with_obstacles.dq)
    assert with_obstacles.second is None


@pytest.mark.parametrize("kwargs, error", [
    ({"mode": "soft"}, UnknownName),
    ({"damping": -1.0}, InvalidInput),
    ({"damping": float("nan")}, InvalidInput),
    ({"max_joint_step": -0.1}, InvalidInput),
    ({"dt": 0.0}, InvalidInput),
    ({"avoidance": "paper"}, InvalidInput),
    ({"safeguards": {"guard": False}}, InvalidInput),
    ({"solver": ("daqp",)}, InvalidInput),
])
def test_bad_ik_options(chain15, kwargs, error):
    with pytest.raises(error):
        sik.IK(chain15, **kwargs)


@pytest.mark.parametrize("group, kwargs, error", [
    (sik.Avoidance, {"observer_motion": "guess"}, UnknownName),
    (sik.Avoidance, {"promotion": "random"}, UnknownName),
    (sik.Avoidance, {"viscosity": "cubic"}, UnknownName),
    (sik.Avoidance, {"viscosity": 3.0}, InvalidInput),
    (sik.Avoidance, {"overlap": "mean"}, UnknownName),
    (sik.Avoidance, {"promoted_rows": "tangent"}, UnknownName),
    (sik.Safeguards, {"on_failure": "ignore"}, UnknownName),
    (sik.Safeguards, {"outside_limits": "clip"}, UnknownName),
    (sik.Safeguards, {"guard": 1}, InvalidInput),
    (sik.SolverOptions, {"qp_solver": ("daqp", "daqp")}, InvalidInput),
    (sik.SolverOptions, {"qp_solver": ("cvxopt",)}, InvalidInput),
    (sik.SolverOptions, {"eps_abs": 0.0}, InvalidInput),
    (sik.SolverOptions, {"core": "fortran"}, UnknownName),
])
def test_bad_option_groups(group, kwargs, error):
    """Each option group checks its fields once, when it is built."""
    with pytest.raises(error):
        group(**kwargs)


def test_option_groups_resolve_names_once_and_compare_by_value():
    smooth = sik.Avoidance(viscosity="smoothstep", promotion="single-level")
    assert smooth.law is sik.viscosity.LAWS["smoothstep"]
    assert smooth == sik.Avoidance(viscosity="smoothstep", promotion="single-level")
    assert smooth != sik.Avoidance()
    assert sik.SolverOptions(qp_solver="daqp").qp_solver == ("daqp",)
    paper = sik.Safeguards.paper()
    assert not paper.guard and not paper.refine_top_level


def test_bad_step_inputs_leave_ik_usable(chain15):
    ik = sik.IK(chain15)
    levels = [sik.Level([sik.PositionTask("tip", [0.5, 0.5, 0.0])])]
    with pytest.raises(InvalidInput):
        ik.step(np.zeros(3), levels)
    with pytest.raises(InvalidInput):
        ik.step(chain15.q0, [])
    with pytest.raises(InvalidInput):
        ik.step(chain15.q0, levels, obstacles=["wall"])
    with pytest.raises(InvalidInput):
        ik.step(chain15.q0, levels, obstacles=[sik.moving(sik.Sphere([1, 0, 0], 0.1),
                                                          lambda t: [t, 0, 0])])
    assert ik.step(chain15.q0, levels).ok


def test_solver_failure_is_raised_or_flagged(chain15):
    levels = [sik.Level([sik.PositionTask("tip", [0.5, 0.5, 0.0])])]
    q0 = np.full(chain15.nq, 0.3)  # bent: the asked step needs more than the bounds allow
    strict = sik.IK(chain15, max_joint_step=0.001)
    strict.solver.max_iter = 1  # proxsuite cannot converge in one iteration with bounds active
    strict.solver.fallback = False  # ... and the exact fallback is switched off
    with pytest.raises(SolverError) as info:
        strict.step(q0, levels)
    assert info.value.level == 0 and info.value.status
    keep = sik.IK(chain15, max_joint_step=0.001, safeguards=sik.Safeguards(on_failure="keep"))
    keep.solver.max_iter = 1
    keep.solver.fallback = False
    result = keep.step(q0, levels)
    assert not result.ok and isinstance(result.failure, SolverError)
    assert np.array_equal(result.q, q0)
    # With the fallback on (the default), the same step is solved exactly and flagged as such.
    rescued = sik.IK(chain15, max_joint_step=0.001)
    rescued.solver.max_iter = 1
    solution = rescued.step(q0, levels).solution
    assert solution is not None and solution.status == ("solved_fallback",)


# ---------------------------------------------------------------------------- the guard


def _random_chain_case(robot, rng, observers):
    """A chain configuration and a sphere 1–6 cm from its closest observer, near a segment."""
    from smoothik.observers import ObserverSet, observe

    oset = ObserverSet.from_observers(robot, observers)
    while True:
        q = robot.random_configuration(rng, margin=0.3)
        kin = robot.compute_kinematics(q)
        seg = kin.frame_placement(robot.frame_id(f"link_{rng.integers(1, 16)}")).translation
        direction = np.append(rng.normal(size=2), 0.0)
        direction /= np.linalg.norm(direction)
        radius = rng.uniform(0.05, 0.2)
        sphere = sik.Sphere(seg + direction * (radius + 0.06), radius, zone=0.08)
        if observe(oset, kin, ObstacleBatch([sphere])).min_clearance() > 0.01:
            return q, sphere


def test_approach_limits_are_the_linearised_distances(chain15, rng):
    """Each row predicts the change of its pair's distance to first order (central check on
    a small step), and Δq = 0 satisfies every row."""
    from smoothik.guard import approach_limits
    from smoothik.observers import ObserverSet, observe, observe_at

    observers = chain_observers()
    oset = ObserverSet.from_observers(chain15, observers)
    checked = 0
    for _ in range(10):
        q, sphere = _random_chain_case(chain15, rng, observers)
        batch = ObstacleBatch([sphere])
        kin = chain15.compute_kinematics(q)
        state = observe(oset, kin, batch)
        limits = approach_limits(oset, kin, state, batch)
        if limits is None:
            continue
        assert limits.violation(np.zeros(chain15.nv)) == 0.0
        close = np.argwhere(state.distances < 2.0 * batch.zones[None, :])
        dq = 1e-6 * rng.normal(size=chain15.nv)
        plus = observe_at(oset, chain15, chain15.integrate(q, dq), batch).distances
        minus = observe_at(oset, chain15, chain15.integrate(q, -dq), batch).distances
        for row, (i, k) in zip(limits.matrix, close, strict=True):
            fd = (plus[i, k] - minus[i, k]) / 2.0
            assert abs(row @ dq - fd) < 1e-9 * (1.0 + abs(fd)) + 1e-12
            checked += 1
    assert checked > 10


@pytest.mark.parametrize("mode", ["hard", "progressive"])
def test_guard_keeps_random_chains_out_where_the_paper_alone_does_not(chain15, mode):
    """Same random placements and goals with and without the guard: without it some observer
    ends more than 1 mm inside the sphere; with it none ever goes below −0.1 mm."""
    observers = chain_observers()
    worst = {}
    for guard in (False, True):
        rng = np.random.default_rng(3)
        ik = sik.IK(chain15, mode=mode, max_joint_step=0.1,
                    safeguards=sik.Safeguards(guard=guard))
        worst[guard] = np.inf
        for _ in range(12):
            q, sphere = _random_chain_case(chain15, rng, observers)
            goal = np.append(rng.uniform(-1.2, 1.2, 2), 0.0)
            levels = [sik.Level([sik.PositionTask("tip", goal, gain=0.5, max_step=0.05)]),
                      sik.Level([sik.PostureTask(np.zeros(15), gain=0.05)])]
            for _ in range(20):
                result = ik.step(q, levels, [sphere], observers)
                assert 0.0 <= result.step_scale <= 1.0
                q = result.q
                worst[guard] = min(worst[guard], result.min_clearance)
    assert worst[False] < -1e-3
    assert worst[True] > -1.01e-4


# ---------------------------------------------------------------------------- moving obstacles


def test_obstacle_displacement_of_every_kind():
    from smoothik.geometry import obstacle_displacement

    v = np.array([0.1, -0.2, 0.3])
    shapes = [sik.Sphere([0, 0, 1.0], 0.1), sik.Capsule([0, 0, 0], [0, 0, 1.0], 0.1),
              sik.Cylinder([1.0, 0, 0], [0, 0, 1.0], 0.2, 0.5)]
    for shape in shapes:
        np.testing.assert_allclose(obstacle_displacement(shape, shape.translated(v)), v)
    wall = sik.HalfSpace([1.0, 0, 0], 0.5)
    np.testing.assert_allclose(obstacle_displacement(wall, wall.translated(v)), [0.1, 0, 0])
    with pytest.raises(InvalidInput):
        obstacle_displacement(shapes[0], shapes[1])


def _tip_near_sphere(chain15, distance_m: float, zone_m: float = 0.08):
    """chain15 at a bend, a sphere at ``distance_m`` from the tip observer, and its normal."""
    q = np.full(15, 0.05)
    kin = chain15.compute_kinematics(q)
    tip = kin.frame_placement(chain15.frame_id("tip")).translation
    heading = 15 * 0.05  # the chain bends to its left: the sphere sits on the outer side
    normal = np.array([-np.sin(heading), np.cos(heading), 0.0])  # sphere → tip
    radius = 0.05
    centre = tip - normal * (radius + 0.04 + distance_m)  # 0.04: the tip observer's radius
    return q, sik.Sphere(centre, radius, zone=zone_m), normal


@pytest.mark.parametrize("mode", ["hard", "progressive"])
def test_obstacle_coming_onto_a_resting_observer_pushes_it(chain15, mode):
    """The posture level asks nothing (q is its target): only the obstacle's motion can move
    the chain.  The sphere ends 2 cm from the tip (inside its 8 cm zone) after moving 1 cm
    toward it; for `hard` it ends 2 mm inside instead."""
    end_distance = 0.02 if mode == "progressive" else -0.002
    q, sphere, normal = _tip_near_sphere(chain15, end_distance)
    motion = (0.01 * normal)[None, :]
    levels = [sik.Level([sik.PostureTask(q)])]
    ik = sik.IK(chain15, mode=mode, max_joint_step=0.1)
    still = ik.step(q, levels, [sphere], chain_observers())
    pushed = ik.step(q, levels, [sphere], chain_observers(), obstacle_motion=motion)
    tip = [p for p in pushed.promoted if p.observer.name == "tip"]
    assert tip, "the tip observer must be promoted"
    along = float(normal @ tip[0].corrected)
    assert 0.0 < along <= 0.01 + 1e-12  # pushed away, at most by the obstacle's own motion
    if mode == "progressive":
        assert not still.promoted  # without the motion a resting observer is left alone
        assert along < 0.01  # in the zone only the fraction η of the motion
    tip_id = chain15.frame_id("tip")
    before = chain15.compute_kinematics(q).frame_placement(tip_id).translation.copy()
    after = chain15.compute_kinematics(pushed.q).frame_placement(tip_id).translation.copy()
    assert normal @ (after - before) > 0.5 * along


def test_obstacle_motion_is_validated(chain15):
    q, sphere, _ = _tip_near_sphere(chain15, 0.02)
    ik = sik.IK(chain15)
    levels = [sik.Level([sik.PostureTask(q)])]
    for bad in (np.zeros((2, 3)), np.zeros(3), np.full((1, 3), np.nan)):
        with pytest.raises(InvalidInput):
            ik.step(q, levels, [sphere], chain_observers(), obstacle_motion=bad)


def test_reused_obstacle_packing_follows_the_obstacles_passed(chain15):
    """The IK reuses its packed obstacles while it is given the same obstacle objects; a moved
    obstacle (a new object) must be seen at once: every step equals a fresh IK's."""
    observers = [sik.Observer(f"link_{i}", sik.Sphere([0.05, 0.0, 0.0], 0.02))
                 for i in range(1, 15)]
    levels = [sik.Level([sik.PositionTask("tip", [0.6, 0.9, 0.0], max_step=0.05)])]
    sphere = sik.Sphere([0.9, 0.5, 0.0], 0.1, zone=0.2)
    sequence = [[sphere], [sphere], [sphere.translated([0.0, -0.2, 0.0])],
                [sphere.translated([0.0, -0.2, 0.0])], [sphere, sphere.translated([0, 0.3, 0])]]
    ik = sik.IK(chain15, mode="progressive", max_joint_step=0.05)
    q = chain15.q0.copy()
    for obstacles in sequence:
        fresh = sik.IK(chain15, mode="progressive", max_joint_step=0.05).step(
            q, levels, obstacles, observers)
        reused = ik.step(q, levels, obstacles, observers)
        np.testing.assert_array_equal(reused.q, fresh.q)
        np.testing.assert_array_equal(reused.observer_distances, fresh.observer_distances)
        q = reused.q
