"""The frame tasks' rows by the compiled core (smoothik._core.frame_rows) against the reference.

The reference builds them with NumPy and Pinocchio's Python API (getFrameJacobian in
LOCAL_WORLD_ALIGNED, log3, Jlog3); the compiled core from ``data.J`` and the frame's placement
in one call.  The same maths, not the same operations: they agree to rounding, and the compiled
Jacobians are checked against finite differences of the errors on their own.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import smoothik as sik
from smoothik import core
from smoothik.scenes import get_scene
from smoothik.tasks.frame import OrientationTask

needs_core = pytest.mark.skipif(not core.available(), reason="compiled core not built")
TOL = 1e-11  # [m], [rad]; [m or rad per unit of Δq] for Jacobians


def _tasks(robot: sik.Robot, rng: np.random.Generator, angle: float) -> list[sik.Task]:
    """A pose, an orientation and a point's position task on random frames, their rotation
    targets ``angle`` away from the frames' current orientation (set by the caller's kin)."""
    frames = [robot.frame_names[int(i)] for i in rng.integers(1, robot.model.nframes, 3)]
    axis = rng.standard_normal(3)
    turn = pin.exp3(angle * axis / np.linalg.norm(axis))
    target = pin.SE3(turn, rng.uniform(-1.0, 1.0, 3))
    return [sik.FrameTask(frames[0], target),
            sik.OrientationTask(frames[1], turn),
            sik.PositionTask(frames[2], rng.uniform(-1.0, 1.0, 3),
                             local_point=rng.uniform(-0.1, 0.1, 3))]


@needs_core
@pytest.mark.parametrize("name", ["talos", "chain15", "human22"])
@pytest.mark.parametrize("angle", [0.0, 1e-7, 0.4, 2.5, np.pi - 1e-2, np.pi - 1e-5])
def test_compiled_rows_equal_the_reference(name: str, angle: float) -> None:
    robot = sik.load_robot(name)
    rng = np.random.default_rng(int(angle * 1e3) + len(name))
    for _ in range(10):
        q = robot.random_configuration(rng)
        ref_kin = robot.compute_kinematics(q, core="python")
        tasks = _tasks(robot, rng, angle)
        reference = [t.error_and_jacobian(ref_kin) for t in tasks]
        kin = robot.compute_kinematics(q, core="compiled")
        for task, (e_ref, J_ref) in zip(tasks, reference, strict=True):
            e, J = task.error_and_jacobian(kin)
            assert e.shape == e_ref.shape and J.shape == J_ref.shape
            assert np.abs(e - e_ref).max() <= TOL, task.name
            # Jlog3 grows as 1/(π − θ) near a half turn: rounding with it.
            scale = max(1.0, float(np.abs(J_ref).max()))
            assert np.abs(J - J_ref).max() <= TOL * scale, task.name
            # And what the tasks' own compute_error says (the reference of every core).
            assert np.abs(e - task.compute_error(kin)).max() <= TOL


@needs_core
@pytest.mark.parametrize("name", ["talos", "human22"])
def test_compiled_jacobians_match_finite_differences(name: str) -> None:
    robot = sik.load_robot(name)
    rng = np.random.default_rng(7)
    step = 1e-6
    for _ in range(5):
        q = robot.random_configuration(rng)
        tasks = _tasks(robot, rng, 0.8)
        kin = robot.compute_kinematics(q, core="compiled")
        rows = [t.error_and_jacobian(kin) for t in tasks]
        direction = rng.standard_normal(robot.nv)
        direction /= np.linalg.norm(direction)
        ahead = robot.compute_kinematics(robot.integrate(q, step * direction), core="compiled")
        after = [t.error_and_jacobian(ahead)[0] for t in tasks]
        back = robot.compute_kinematics(robot.integrate(q, -step * direction), core="compiled")
        before = [t.error_and_jacobian(back)[0] for t in tasks]
        for (_, J), e_plus, e_minus in zip(rows, after, before, strict=True):
            fd = (e_plus - e_minus) / (2.0 * step)
            assert np.abs(fd - J @ direction).max() <= 1e-6


@needs_core
def test_a_subclass_overriding_compute_error_keeps_its_own_rows() -> None:
    class Halved(OrientationTask):
        def compute_error(self, kin: sik.Kinematics) -> np.ndarray:
            return 0.5 * super().compute_error(kin)

    robot = sik.load_robot("chain15")
    kin = robot.compute_kinematics(robot.q0, core="compiled")
    frame = robot.frame_names[-1]
    task = Halved(frame, pin.exp3(np.array([0.0, 0.0, 0.3])))
    e, _ = task.error_and_jacobian(kin)
    assert np.allclose(e, 0.5 * OrientationTask(frame, task.target_rotation).compute_error(kin))


@needs_core
def test_both_cores_build_the_same_first_problem() -> None:
    scene = get_scene("talos-reach")
    setup = scene.build()
    q = setup.q0.copy()
    problems = {}
    for name in ("python", "compiled"):
        ik = sik.IK(setup.robot, mode="progressive",
                    **{**setup.ik_options, "solver": sik.SolverOptions(core=name)})
        problems[name] = ik.build_problem(q, setup.levels(5, q))
    for ref, got in zip(problems["python"].levels, problems["compiled"].levels, strict=True):
        assert np.abs(got.A - ref.A).max() <= TOL and np.abs(got.b - ref.b).max() <= TOL


@needs_core
def test_frame_rows_rejects_bad_shapes() -> None:
    ext = core.extension()
    J, s, R, t = np.zeros((6, 4)), np.ones(4), np.eye(3), np.zeros(3)
    with pytest.raises(ValueError):
        ext.frame_rows(np.zeros((5, 4)), s, R, t, t, R, t, 0)
    with pytest.raises(ValueError):
        ext.frame_rows(J, np.ones(3), R, t, t, R, t, 0)
    with pytest.raises(ValueError):
        ext.frame_rows(J, s, np.eye(2), t, t, R, t, 0)
    with pytest.raises(ValueError):
        ext.frame_rows(J, s, R, t, t, R, t, 3)
    e, A = ext.frame_rows(J, s, R, t, t, R, t, 0)
    assert e.shape == (6,) and A.shape == (6, 4) and not A.any()


def test_kinematics_take_only_known_core_names() -> None:
    robot = sik.load_robot("chain15")
    with pytest.raises(sik.errors.UnknownName):
        robot.compute_kinematics(robot.q0, core="fast")
    assert robot.compute_kinematics(robot.q0).core == "python"
