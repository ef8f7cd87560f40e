"""The structure of one update (issue 13): the problems it solves can be inspected and solved
again, what it reports is what it did, each configuration is measured once, and kinematics
read after a later computation raise instead of answering for another configuration."""

from __future__ import annotations

import numpy as np
import pytest

import smoothik as sik
from smoothik import observers as observers_module
from smoothik.errors import StaleKinematics
from smoothik.scenes import get_scene
from smoothik.scenes.chain import chain_observers


def _chain_case() -> tuple[list[sik.Level], list[sik.Sphere], list[sik.Observer]]:
    levels = [sik.Level([sik.PositionTask("tip", [0.15, 0.30, 0.0], gain=0.5, max_step=0.02)]),
              sik.Level([sik.PostureTask(np.zeros(15), gain=0.05)])]
    return levels, [sik.Sphere([0.55, 0.35, 0.0], 0.15, zone=0.1)], chain_observers()


def _same_problem(a: sik.HierarchyProblem, b: sik.HierarchyProblem) -> None:
    assert len(a.levels) == len(b.levels)
    for x, y in zip(a.levels, b.levels, strict=True):
        np.testing.assert_array_equal(x.A, y.A)
        np.testing.assert_array_equal(x.b, y.b)
        np.testing.assert_array_equal(np.broadcast_to(x.w, x.b.shape),
                                      np.broadcast_to(y.w, y.b.shape))
    np.testing.assert_array_equal(a.lower, b.lower)
    np.testing.assert_array_equal(a.upper, b.upper)
    assert a.damping == b.damping
    assert (a.inequalities is None) == (b.inequalities is None)
    if a.inequalities is not None and b.inequalities is not None:
        np.testing.assert_array_equal(a.inequalities.matrix, b.inequalities.matrix)
        np.testing.assert_array_equal(a.inequalities.lower, b.inequalities.lower)


def test_build_problem_is_what_pass_one_solves_and_solves_the_same(chain15):
    levels, obstacles, observers = _chain_case()
    ik = sik.IK(chain15, max_joint_step=0.1)
    q = chain15.q0.copy()
    promoted = 0
    for _ in range(60):
        problem = ik.build_problem(q, levels, obstacles, observers)
        result = ik.step(q, levels, obstacles, observers)
        assert result.first is not None and result.solution is not None
        _same_problem(problem, result.problems[0])
        np.testing.assert_allclose(ik.solver.solve_problem(problem).x, result.first.x,
                                   rtol=0, atol=1e-12)
        # The user's residuals are those of the applied step in the last problem solved.
        last = result.problems[-1]
        residuals = last.residuals(result.dq)
        np.testing.assert_allclose(residuals[-len(levels):], result.user_residuals,
                                   rtol=1e-9, atol=1e-12)
        assert len(result.problems) == (2 if result.second is not None else 1)
        promoted += bool(result.promoted)
        q = result.q
    assert promoted > 0, "the case must promote observers to check pass 2"


def test_promotions_report_the_motion_they_corrected(chain15):
    """Each promoted observer's ``delta`` is its anchor's motion under pass 1's step, its
    ``distance`` the measured one, and its rows sit in the level the policy gave it."""
    levels, obstacles, observers = _chain_case()
    ik = sik.IK(chain15, max_joint_step=0.1)
    q = chain15.q0.copy()
    checked = 0
    for _ in range(60):
        result = ik.step(q, levels, obstacles, observers)
        assert result.first is not None
        names = [o.name for o in observers]
        for p in result.promoted:
            np.testing.assert_allclose(p.delta, p.jacobian @ result.first.x, rtol=0, atol=1e-12)
            i = names.index(p.observer.name)
            assert p.distance == result.observer_distances[i, p.obstacle_index]
            level = result.problems[1].levels[p.level]
            assert any(np.array_equal(level.A[r:r + 3], p.jacobian)
                       for r in range(0, level.A.shape[0], 3))
            checked += 1
        q = result.q
    assert checked > 0


@pytest.mark.parametrize("core", ["compiled", "python"])
def test_each_configuration_is_measured_once_per_update(chain15, monkeypatch, core):
    """The observer–obstacle pairs are measured at ``q`` once (the context) and at each landing
    once; never twice at the same placements within an update (either core)."""
    levels, obstacles, observers = _chain_case()
    ik = sik.IK(chain15, max_joint_step=0.1, solver=sik.SolverOptions(core=core))
    seen: list[bytes] = []
    real = observers_module._measure
    real_native = observers_module._measure_native

    def measure(oset, batch, R, p):  # the reference's measure
        seen.append(np.concatenate([R.ravel(), p.ravel()]).tobytes())
        return real(oset, batch, R, p)

    def measure_native(oset, batch, oMf):  # the compiled core's measure (default core)
        R, p = observers_module._placements(oset, oMf)
        seen.append(np.concatenate([R.ravel(), p.ravel()]).tobytes())
        return real_native(oset, batch, oMf)

    monkeypatch.setattr(observers_module, "_measure", measure)
    monkeypatch.setattr(observers_module, "_measure_native", measure_native)
    q = chain15.q0.copy()
    for _ in range(40):
        seen.clear()
        result = ik.step(q, levels, obstacles, observers)
        assert len(seen) == len(set(seen)), "a configuration was measured twice"
        assert len(seen) >= 2  # at q, and at the landing
        q = result.q


def test_kinematics_read_after_a_later_computation_raise(chain15):
    q1, q2 = np.full(15, 0.1), np.full(15, -0.2)
    kin1 = chain15.compute_kinematics(q1)
    placement = kin1.frame_placement("tip")
    tip1 = placement.translation.copy()
    com1 = kin1.com.copy()
    kin2 = chain15.compute_kinematics(q2)
    assert kin2.valid and not kin1.valid
    for read in (lambda: kin1.frame_jacobian("tip"), lambda: kin1.frame_placement("tip"),
                 lambda: kin1.point_jacobian("tip", np.zeros(3)), lambda: kin1.com,
                 lambda: kin1.com_jacobian, lambda: kin1.data):
        with pytest.raises(StaleKinematics, match="stale"):
            read()
    # What was read before is a copy: the later computation did not change it.
    np.testing.assert_array_equal(placement.translation, tip1)
    assert not np.allclose(kin2.frame_placement("tip").translation, tip1)
    np.testing.assert_array_equal(chain15.compute_kinematics(q1).com, com1)
    # copy=False is the data's own placement, for immediate use: the next computation moves it.
    view = chain15.compute_kinematics(q2).frame_placement("tip", copy=False)
    at_q2 = view.translation.copy()
    chain15.compute_kinematics(q1)
    np.testing.assert_array_equal(view.translation, tip1)
    assert not np.array_equal(at_q2, tip1)
    # Kinematics on a data of their own are never stale.
    own = sik.Kinematics(chain15, q1, chain15.model.createData(), False)
    chain15.compute_kinematics(q2)
    assert own.valid
    np.testing.assert_allclose(own.frame_placement("tip").translation, tip1, atol=1e-15)


def test_a_task_must_implement_the_contract():
    class HalfDone(sik.Task):
        def compute_error(self, kin: sik.Kinematics) -> np.ndarray:
            return np.zeros(1)

    with pytest.raises(TypeError, match="compute_jacobian"):
        HalfDone()  # type: ignore[abstract]


def test_the_centre_of_mass_is_computed_only_for_a_task_that_needs_it():
    scene = get_scene("pick-a-book").build()
    needs = [level.needs_com for level in scene.levels(0, scene.q0)]
    tasks = [[t for t in level.tasks] for level in scene.levels(0, scene.q0)]
    assert needs == [any(isinstance(t, sik.CoMTask) for t in ts) for ts in tasks]
    assert any(needs) and not all(needs)
    assert sik.CoMTask.needs_com and not sik.PositionTask.needs_com


def test_the_guard_rows_built_unchecked_are_the_checked_ones(chain15):
    """The guard builds its rows without re-checking them each update: the same arrays as
    the checked constructor gives, and a pass keeps them as it kept the checked ones."""
    from smoothik.guard import approach_rows
    from smoothik.observers import ObserverSet, observe

    levels, obstacles, observers = _chain_case()
    oset = ObserverSet.from_observers(chain15, observers)
    kin = chain15.compute_kinematics(np.full(15, 0.1))
    batch = sik.geometry.ObstacleBatch(obstacles)
    rows = approach_rows(oset, kin, observe(oset, kin, batch), batch, reach=10.0)
    assert rows is not None
    checked = sik.LinearInequalities.at_least(rows.limits.matrix, rows.limits.lower)
    for name in ("matrix", "lower", "upper"):
        got, want = getattr(rows.limits, name), getattr(checked, name)
        assert got.dtype == want.dtype and got.flags.c_contiguous
        np.testing.assert_array_equal(got, want)


def test_a_fresh_self_collision_measures_where_it_is_asked():
    """Resolving the auto pairs measures at the reference configuration on the look-ahead
    data; a fresh SelfCollision's first distances() read their placements after it."""
    robot = sik.load_robot("g1")
    q = robot.q0.copy()
    q[7:] += 0.2  # every joint moved: not the reference configuration
    q = np.clip(q, robot.model.lowerPositionLimit, robot.model.upperPositionLimit)
    observers = sik.observers_from_collision(robot)
    first = sik.SelfCollision(observers).distances(robot, q).distances
    warm = sik.SelfCollision(observers)
    warm.distances(robot, robot.q0)
    np.testing.assert_array_equal(first, warm.distances(robot, q).distances)
    assert not np.array_equal(first, warm.distances(robot, robot.q0).distances)
