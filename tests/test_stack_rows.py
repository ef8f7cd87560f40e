"""A whole stack's rows by the compiled core (smoothik._core.stack_rows) against the reference.

``build_stack`` on kinematics of the compiled core makes one call for every task of smoothik's
own (:mod:`smoothik.tasks.specs`); :func:`smoothik.stack.reference_stack` asks each task's own
``compute_rows``.  With the compiled frame rows on both sides the two must agree bit for bit
(the right-hand sides, clamps, weights, the centre of mass's and the joints' rows repeat the
reference's arithmetic; a clamp's norm to the last bit of a BLAS dot product); against the
pure Python kinematics, to rounding.  The joint bounds
(smoothik._core.joint_bounds) and the refinement's rows (refine_rows) likewise.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest

import smoothik as sik
from smoothik import core
from smoothik.errors import FrameNotFound, InvalidInput
from smoothik.guard import guard_kernel
from smoothik.hierarchy import HierarchySolver
from smoothik.limits import JointLimits
from smoothik.refine import Refiner, TopLevel
from smoothik.scenes import get_scene
from smoothik.stack import build_stack, reference_stack
from smoothik.tasks.specs import task_spec

needs_core = pytest.mark.skipif(not core.available(), reason="compiled core not built")
TOL = 1e-11  # [m], [rad]; [m or rad per unit of Δq] for Jacobians


@dataclass(frozen=True)
class _Height(sik.Task):
    """A task defined outside smoothik: the height of a frame's origin [m]."""

    frame: str = ""
    height: float = 0.0

    def compute_error(self, kin: sik.Kinematics) -> np.ndarray:
        fid = kin.robot.frame_id(self.frame)
        return np.array([kin.frame_placement(fid, copy=False).translation[2] - self.height])

    def compute_jacobian(self, kin: sik.Kinematics) -> np.ndarray:
        return kin.frame_jacobian(kin.robot.frame_id(self.frame))[2:3]


class _ShiftedPosition(sik.PositionTask):
    """A subclass of an own task that changes its error: its rows must be its own."""

    def compute_error(self, kin: sik.Kinematics) -> np.ndarray:
        return super().compute_error(kin) + 0.01


def _levels(robot: sik.Robot, rng: np.random.Generator, far: bool) -> list[sik.Level]:
    """Every kind of task on random frames, their targets near (no clamp) or far (clamped)."""
    frames = [robot.frame_names[int(i)] for i in rng.integers(1, robot.model.nframes, 5)]
    reach = 2.0 if far else 1e-3
    here = robot.compute_kinematics(robot.random_configuration(rng), core="python")
    axis = rng.standard_normal(3)
    turn = pin.exp3((2.5 if far else 1e-3) * axis / np.linalg.norm(axis))

    def near(frame: str) -> np.ndarray:
        return here.frame_placement(frame).translation + rng.uniform(-reach, reach, 3)

    joint = str(robot.model.names[robot.model.njoints - 1])  # a revolute one (1 dof)
    pose = sik.FrameTask(frames[0], pin.SE3(turn, near(frames[0])),
                         weight=list(rng.uniform(0.5, 2.0, 6)))
    return [
        sik.Level([pose, sik.PositionTask(frames[1], near(frames[1]),
                                          local_point=rng.uniform(-0.1, 0.1, 3))]),
        sik.Level([sik.CoMTask(here.com + rng.uniform(-reach, reach, 3), axes="xy",
                               weight=3.0),
                   sik.OrientationTask(frames[2], turn @ here.frame_placement(
                       frames[2]).rotation)]),
        sik.Level([sik.CoMTask(here.com + rng.uniform(-reach, reach, 3), axes="z"),
                   _Height(frame=frames[3], height=0.5),
                   _ShiftedPosition(frames[4], near(frames[4])),
                   sik.JointTask([joint], [float(rng.uniform(-1.0, 1.0))], max_step=0.01)]),
        sik.Level([]),
        sik.Level([sik.PostureTask(robot.random_configuration(rng), gain=0.5,
                                   max_step=0.01 if far else 1.0)]),
    ]


def _assert_same(a: sik.stack.Stack, b: sik.stack.Stack, tol: float) -> None:
    assert len(a.levels) == len(b.levels)
    for x, y, ex, ey in zip(a.levels, b.levels, a.errors, b.errors, strict=True):
        assert x.A.shape == y.A.shape and x.b.shape == y.b.shape
        if tol == 0.0:
            assert np.array_equal(x.A, y.A) and np.array_equal(ex, ey)
            # A clamped step's norm: NumPy's dot of three values, which a CPU's BLAS kernel
            # may sum with a fused multiply-add (here it sums them in order, as the core).
            assert np.abs(x.b - y.b).max(initial=0.0) <= 4e-16
        else:
            scale = max(1.0, float(np.abs(y.A).max(initial=0.0)))  # Jlog3 near a half turn
            assert np.abs(x.A - y.A).max(initial=0.0) <= tol * scale
            assert np.abs(x.b - y.b).max(initial=0.0) <= tol
            assert np.abs(ex - ey).max(initial=0.0) <= tol
        assert np.array_equal(np.broadcast_to(x.w, x.b.shape), np.broadcast_to(y.w, y.b.shape))
    assert [(e.task, e.level, e.row) for e in a.effectors] == [
        (e.task, e.level, e.row) for e in b.effectors]
    for e, f in zip(a.effectors, b.effectors, strict=True):
        assert np.abs(e.point - f.point).max() <= max(tol, 0.0)


@needs_core
@pytest.mark.parametrize("name", ["talos", "human22", "panda", "chain15"])
@pytest.mark.parametrize("far", [False, True])
def test_compiled_stack_equals_the_reference(name: str, far: bool) -> None:
    robot = sik.load_robot(name)
    rng = np.random.default_rng(len(name) + 7 * far)
    for _ in range(5):
        levels = _levels(robot, rng, far)
        q = robot.random_configuration(rng)
        # The same kinematics (compiled frame rows) on both sides: bit for bit.
        kin = robot.compute_kinematics(q, core="compiled")
        compiled = build_stack(levels, kin)
        _assert_same(compiled, reference_stack(levels, kin), 0.0)
        # Against the pure Python reference: to rounding.
        python = reference_stack(levels, robot.compute_kinematics(q, core="python"))
        _assert_same(build_stack(levels, robot.compute_kinematics(q, core="compiled")),
                     python, TOL)
    # The clamps were exercised: far targets ask steps at their bounds.
    if far:
        pose_b = compiled.levels[0].b[:3]
        assert np.isclose(np.linalg.norm(pose_b), levels[0].tasks[0].max_step)


@needs_core
def test_which_tasks_get_a_spec() -> None:
    robot = sik.load_robot("talos")
    own = sik.PositionTask("gripper_right_joint", [0.3, -0.3, 0.8])
    assert task_spec(own, robot) is not None
    assert task_spec(own, robot) is task_spec(own, robot)  # made once
    assert task_spec(_ShiftedPosition("gripper_right_joint", [0.3, -0.3, 0.8]), robot) is None
    assert task_spec(_Height(frame="gripper_right_joint"), robot) is None
    # An unknown frame, a posture of the wrong size: no spec, the reference's error.
    kin = robot.compute_kinematics(robot.q0, core="compiled")
    for task, error in ((sik.PositionTask("no such frame", [0, 0, 1]), FrameNotFound),
                        (sik.PostureTask(np.zeros(robot.nq + 1)), InvalidInput)):
        assert task_spec(task, robot) is None
        with pytest.raises(error):
            build_stack([sik.Level([task])], kin)
    # A moved target is a new task with its own spec; a pickled task carries none.
    moved = own.with_target([0.1, 0.2, 0.3])
    assert "_spec" not in moved.__dict__
    rows = build_stack([sik.Level([moved])], kin)
    assert np.allclose(rows.errors[0], kin.frame_placement("gripper_right_joint").translation
                       - np.array([0.1, 0.2, 0.3]), atol=1e-12)
    again = pickle.loads(pickle.dumps(own))
    assert "_spec" not in again.__dict__ and np.array_equal(again.target, own.target)
    assert task_spec(again, robot) is not None


@needs_core
def test_stack_rows_rejects_bad_rows() -> None:
    robot = sik.load_robot("chain15")
    kin = robot.compute_kinematics(robot.q0, core="compiled")
    data = kin.data
    ext = core.extension()
    args = (data.J, data.oMf, kin._com, kin._com_jacobian, kin.q)
    with pytest.raises(ValueError):  # rows of the wrong width
        ext.stack_rows([[(np.zeros((1, 3)), np.zeros(1), np.ones(1), np.zeros(1))]], *args)
    # A spec made for another robot: its frame's support has that robot's size.
    talos = sik.load_robot("talos")
    wrong = task_spec(sik.PositionTask("gripper_right_joint", [0, 0, 1]), talos)
    with pytest.raises(ValueError):
        ext.stack_rows([[wrong]], *args)
    with pytest.raises(ValueError):  # joint indices outside the robot
        ext.stack_rows([[task_spec(sik.JointTask(["arm_right_7_joint"], [0.0]), talos)]],
                       *args)


@needs_core
@pytest.mark.parametrize("name", ["talos", "panda", "human22"])
def test_compiled_joint_bounds_equal_the_reference(name: str) -> None:
    robot = sik.load_robot(name)
    limits = JointLimits.from_robot(robot, 0.05)
    rng = np.random.default_rng(3)
    for trial in range(50):
        q = robot.random_configuration(rng)
        if trial % 2:  # some joints beyond their limits, by up to 0.1
            j = rng.choice(limits.idx_q, size=3)
            q[j] += rng.choice([-1.0, 1.0], 3) * rng.uniform(0.5, 3.0, 3)
        lower, upper, n_out = limits.bounds_and_outside(q, 1e-6)
        ref_lower, ref_upper = limits.bounds(q)
        assert np.array_equal(lower, ref_lower) and np.array_equal(upper, ref_upper)
        assert n_out == len(limits.outside(q, 1e-6))
        assert limits.bounds_and_outside(q, 0.0)[2] == limits.outside_v(q).size
        assert all(np.array_equal(a, b) for a, b in zip(limits.bounds(q, "compiled"),
                                                        (ref_lower, ref_upper), strict=True))


@needs_core
def test_compiled_refinement_equals_the_reference() -> None:
    scene = get_scene("talos-reach")
    setup = scene.build()
    robot = setup.robot
    levels = setup.levels(0, setup.q0)
    limits = JointLimits.from_robot(robot, 0.05)
    rng = np.random.default_rng(5)
    for _ in range(10):
        q = robot.random_configuration(rng)
        dq = rng.uniform(-0.03, 0.03, robot.nv)
        q_next = robot.integrate(q, dq)
        out = {}
        for name in ("compiled", "python"):
            solver = HierarchySolver(core=name, qp_solver=("daqp", "proxsuite"))
            kin = robot.compute_kinematics(q, core=name)
            top = TopLevel.highest(levels, reference_stack(levels, kin))
            out[name] = Refiner(robot, limits, solver, 1e-6)(top, q_next, dq)
        assert np.abs(out["compiled"] - out["python"]).max() <= 1e-9
        # The feet were drifted by the step's second order, and the refinement removed it.
        assert not np.array_equal(out["compiled"], q_next)
    # A step whose miss is rounding leaves q' as it is.
    kin = robot.compute_kinematics(setup.q0, core="compiled")
    top = TopLevel.highest(levels, build_stack(levels, kin))
    solver = HierarchySolver(core="compiled")
    same = Refiner(robot, limits, solver, 1e-6)(top, setup.q0, np.zeros(robot.nv))
    assert same is setup.q0


def _refine_cases(setup, rng, n, outside=False):
    """(q_next, dq, top) of random steps from random configurations of ``setup``'s robot, some
    with joints pushed beyond their limits (``outside``)."""
    robot = setup.robot
    levels = setup.levels(0, setup.q0)
    limits = JointLimits.from_robot(robot, 0.05)
    for trial in range(n):
        q = robot.random_configuration(rng)
        dq = rng.uniform(-0.05, 0.05, robot.nv)
        q_next = robot.integrate(q, dq)
        if outside and trial % 2:
            j = rng.choice(limits.idx_q, size=3)
            q_next[j] += rng.choice([-1.0, 1.0], 3) * rng.uniform(0.5, 3.0, 3)
        kin = robot.compute_kinematics(q, core="compiled")
        yield q_next, dq, TopLevel.highest(levels, build_stack(levels, kin)), limits


@needs_core
@pytest.mark.parametrize("guarded", [False, True])
def test_one_call_refinement_equals_the_step_by_step_one(guarded: bool) -> None:
    """Refiner's compiled correction (refine_step: rows, bounds and solve in one call) gives
    the bits of its step-by-step path, guard rows and joints outside their limits included."""
    from smoothik.bench.cores import talos_table_wall_setup
    from smoothik.geometry import ObstacleBatch
    from smoothik.observers import ObserverSet
    from smoothik.stack import validate_obstacles

    setup = talos_table_wall_setup()
    robot = setup.robot
    pairs = (ObserverSet.from_observers(robot, tuple(setup.observers)),
             ObstacleBatch(validate_obstacles(setup.obstacles(0)), core="compiled")
             ) if guarded else None
    solver = HierarchySolver(core="compiled")
    rng = np.random.default_rng(11)
    solved = 0
    for q_next, dq, top, limits in _refine_cases(setup, rng, 24, outside=True):
        refiner = Refiner(robot, limits, solver, 1e-6)
        kin_next = robot.compute_kinematics(q_next, with_com=top.level.needs_com,
                                            validate=False, core="compiled")
        meant = top.error + top.jacobian @ dq
        delta = refiner._compiled(top, kin_next, meant, pairs)
        by_steps = refiner._step_by_step(top, kin_next, meant, pairs)
        # The guard rows in C++ (GuardAt), or handed to _guard where it declines.
        guard = guard_kernel(*pairs) if pairs is not None else None
        assert (guard is not None) == guarded
        with_guard = refiner._compiled(top, kin_next, meant, pairs, guard)
        assert delta is not False
        if delta is None:
            assert by_steps is q_next and with_guard is None
            continue
        solved += 1
        assert np.array_equal(robot.integrate(q_next, delta), by_steps)
        assert np.array_equal(with_guard, delta)
        assert np.array_equal(refiner(top, q_next, dq, pairs), by_steps)
        assert np.array_equal(refiner(top, q_next, dq, pairs, guard), by_steps)
    assert solved >= 20  # the random steps' second order is no rounding


@needs_core
def test_the_compiled_guard_rows_equal_the_reference() -> None:
    """GuardAt.rows (the refinement's guard rows at q' in one C++ call: the observers, the
    torso's capsule through coal among them, measured, then approach_rows) gives the arrays of
    Refiner._guard bit for bit, None where it gives None, and declines (False) where the
    correction's start point is not 0."""
    from smoothik.bench.cores import talos_table_wall_setup
    from smoothik.geometry import ObstacleBatch
    from smoothik.observers import ObserverSet
    from smoothik.stack import validate_obstacles

    setup = talos_table_wall_setup()
    robot = setup.robot
    pairs = (ObserverSet.from_observers(robot, tuple(setup.observers)),
             ObstacleBatch(validate_obstacles(setup.obstacles(0)), core="compiled"))
    guard = guard_kernel(*pairs)
    rng = np.random.default_rng(5)
    counts = {"rows": 0, "none": 0, "declined": 0}
    for q_next, _, _, limits in _refine_cases(setup, rng, 40, outside=True):
        kin = robot.compute_kinematics(q_next, validate=False, core="compiled")
        lower, upper, _ = limits.bounds_and_outside(q_next, 0.0)
        if rng.random() < 0.5:  # bounds that hold 0: the start point is 0
            lower, upper = np.minimum(lower, 0.0), np.maximum(upper, 0.0)
        got = guard.rows(kin.placements, kin.data.J, lower, upper)
        want = Refiner._guard(kin, pairs, lower, upper)
        if got is False:
            counts["declined"] += 1
            assert np.minimum(np.maximum(0.0, lower), upper).any()
            continue
        if want is None:
            counts["none"] += 1
            assert got is None
            continue
        counts["rows"] += 1
        for a, b in zip(got, (want.matrix, want.lower, want.upper), strict=True):
            assert np.array_equal(a, b)
    assert counts["rows"] >= 5 and counts["declined"] >= 1


@needs_core
def test_one_call_refinement_hands_a_failed_solve_to_the_python_path() -> None:
    """A level the compiled solve cannot finish (one dual iteration allowed) comes back as
    False, and the refinement then takes the Python chain's answer, as step by step."""
    setup = get_scene("talos-reach").build()
    robot = setup.robot
    solver = HierarchySolver(core="compiled", max_iter=1, qp_solver=("daqp", "proxsuite"))
    rng = np.random.default_rng(2)
    handed_back = 0
    for q_next, dq, top, limits in _refine_cases(setup, rng, 40):
        refiner = Refiner(robot, limits, solver, 1e-6)
        kin_next = robot.compute_kinematics(q_next, with_com=top.level.needs_com,
                                            validate=False, core="compiled")
        meant = top.error + top.jacobian @ (20.0 * dq)  # a miss the bounds cut
        if refiner._compiled(top, kin_next, meant, None) is not False:
            continue
        handed_back += 1
        fallbacks = solver.n_core_fallbacks
        by_steps = refiner._step_by_step(top, kin_next, meant, None)
        assert solver.n_core_fallbacks > fallbacks  # the Python chain solved it
        assert np.all(np.isfinite(by_steps))
    assert handed_back > 0


@needs_core
def test_a_task_with_rows_of_its_own_is_checked() -> None:
    """A task overriding compute_rows gets its shapes checked, with the reference's error."""
    from smoothik.errors import ShapeMismatch
    from smoothik.tasks.base import TaskRows

    @dataclass(frozen=True)
    class _Wide(_Height):
        def compute_rows(self, kin: sik.Kinematics) -> TaskRows:
            return TaskRows(np.zeros((1, kin.robot.nv + 1)), np.zeros(1), np.ones(1),
                            error=np.zeros(1))

    robot = sik.load_robot("chain15")
    kin = robot.compute_kinematics(robot.q0, core="compiled")
    with pytest.raises(ShapeMismatch):
        build_stack([sik.Level([_Wide(frame=robot.frame_names[-1])])], kin)


@needs_core
def test_a_level_of_specs_is_planned_once_and_reused() -> None:
    """A level whose tasks all have specs gives its items from a plan made once per level and
    robot: reused at every configuration, the stack still equals the reference there; a level
    with a task of its own is not planned; pickling drops the plan."""
    from smoothik.stack import _spec_plan, level_items

    robot = sik.load_robot("talos")
    rng = np.random.default_rng(2)
    levels = _levels(robot, rng, far=False)
    first = robot.compute_kinematics(robot.random_configuration(rng), core="compiled")
    items = [level_items(lv, first) for lv in levels]
    for _ in range(4):  # the same level objects, other configurations
        kin = robot.compute_kinematics(robot.random_configuration(rng), core="compiled")
        again = [level_items(lv, kin) for lv in levels]
        assert all(a is b for a, b in zip(items[:2], again[:2], strict=True))  # planned
        _assert_same(build_stack(levels, kin), reference_stack(levels, kin), 0.0)
    assert _spec_plan(levels[0], robot) is not None and _spec_plan(levels[1], robot) is not None
    assert _spec_plan(levels[2], robot) is None  # _Height, _ShiftedPosition: rows of their own
    # The effectors of a planned level, at its index in the stack.
    effectors: list = []
    level_items(levels[0], first, 3, effectors)
    assert [(task, k, row) for task, k, row, _ in effectors] == [
        (levels[0].tasks[0], 3, 0), (levels[0].tasks[1], 3, 6)]  # the pose's rows, then the point's
    # Pickled: without the plan (the compiled specs do not pickle), remade where used.
    copy = pickle.loads(pickle.dumps(levels[0]))
    assert "_plan" not in copy.__dict__ and copy.name == levels[0].name
    kin = robot.compute_kinematics(robot.random_configuration(rng), core="compiled")
    _assert_same(build_stack([copy], kin), reference_stack([copy], kin), 0.0)
    # Another robot: another plan.
    other = sik.load_robot("talos")
    assert _spec_plan(levels[0], other) is not _spec_plan(levels[0], robot)
