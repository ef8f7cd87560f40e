"""Task Jacobians against finite differences of their errors, at random configurations
within limits, integrating on the configuration manifold (floating base included)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from smoothik import (
    CoMTask,
    FrameTask,
    JointTask,
    Level,
    OrientationTask,
    PositionTask,
    PostureTask,
    Robot,
)
from smoothik.errors import FrameNotFound, InvalidInput, JointNotFound

FRAMES = {"talos": "gripper_right_base_link", "ur5": "tool0", "chain15": "tip"}


def _tasks(robot: Robot, rng: np.random.Generator) -> list:
    frame = FRAMES[robot.name]
    rot = pin.utils.rpyToMatrix(*rng.uniform(-np.pi, np.pi, 3))
    return [
        PositionTask(frame, rng.normal(size=3), local_point=rng.normal(scale=0.1, size=3)),
        OrientationTask(frame, rot),
        FrameTask(frame, pin.SE3(rot, rng.normal(size=3))),
        CoMTask(rng.normal(size=3)),
        CoMTask(rng.normal(size=3), axes="xy"),
        PostureTask(robot.random_configuration(rng)),
        JointTask([robot.joint_names[-1]], [0.3]),
    ]


def _numeric_jacobian(robot: Robot, task, q: np.ndarray, h: float = 1e-6) -> np.ndarray:
    # Central differences along each tangent direction: q ⊕ (±h e_i).
    cols = []
    for i in range(robot.nv):
        v = np.zeros(robot.nv)
        v[i] = h
        e_plus = task.compute_error(robot.compute_kinematics(robot.integrate(q, v)))
        e_minus = task.compute_error(robot.compute_kinematics(robot.integrate(q, -v)))
        cols.append((e_plus - e_minus) / (2 * h))
    return np.array(cols).T


@pytest.mark.parametrize("robot_name", ["talos", "ur5", "chain15"])
def test_task_jacobians_match_finite_differences(robot_name, request, rng):
    robot = request.getfixturevalue(robot_name)
    for _ in range(3):
        q = robot.random_configuration(rng, margin=0.05)
        for task in _tasks(robot, rng):
            kin = robot.compute_kinematics(q)
            J = task.compute_jacobian(kin).copy()
            J_num = _numeric_jacobian(robot, task, q)
            assert J.shape == J_num.shape
            err = np.abs(J - J_num).max()
            assert err < 1e-6, f"{robot_name} {task.name}: |J - J_fd| = {err:.2e}"


def test_asked_step_is_gain_times_error_clamped(talos):
    kin = talos.compute_kinematics(talos.q0)
    here = kin.frame_placement(talos.frame_id("gripper_right_base_link")).translation
    near = PositionTask("gripper_right_base_link", here + [0.01, 0, 0], gain=0.5)
    far = PositionTask("gripper_right_base_link", here + [1.0, 0, 0], max_step=0.03)
    assert np.allclose(near.compute_rows(kin).b, [0.005, 0, 0])
    b_far = far.compute_rows(kin).b
    assert np.isclose(np.linalg.norm(b_far), 0.03) and b_far[0] > 0


def test_posture_excludes_the_floating_base(talos):
    rows = PostureTask(talos.q0).compute_rows(talos.compute_kinematics(talos.q0))
    assert rows.A.shape == (talos.nv - 6, talos.nv)
    assert np.all(rows.A[:, :6] == 0)


def test_per_row_weights(talos):
    t = FrameTask("left_sole_link", pin.SE3.Identity(), weight=[1, 1, 1, 0.1, 0.1, 0.1])
    rows = t.compute_rows(talos.compute_kinematics(talos.q0))
    assert np.allclose(rows.w, [1, 1, 1, 0.1, 0.1, 0.1])


@pytest.mark.parametrize("make, match", [
    (lambda: PositionTask("tip", [np.nan, 0, 0]), "target"),
    (lambda: PositionTask("tip", [0, 0]), "target"),
    (lambda: PositionTask("tip", [0, 0, 0], gain=0.0), "gain"),
    (lambda: PositionTask("tip", [0, 0, 0], gain=1.5), "gain"),
    (lambda: PositionTask("tip", [0, 0, 0], weight=-1.0), "weight"),
    (lambda: PositionTask("tip", [0, 0, 0], weight=[1.0, 2.0]), "weight"),
    (lambda: PositionTask("tip", [0, 0, 0], max_step=0.0), "max_step"),
    (lambda: OrientationTask("tip", np.ones((3, 3))), "target_rotation"),
    (lambda: OrientationTask("tip", -np.eye(3)), "target_rotation"),
    (lambda: FrameTask("tip", np.eye(4)), "target"),
    (lambda: CoMTask([0, 0, 0], axes="xz"), "axes"),
    (lambda: JointTask([], []), "joints"),
    (lambda: JointTask(["a", "b"], [0.0]), "values"),
    (lambda: Level(["not a task"]), "tasks"),
])
def test_bad_task_arguments_raise_clear_errors(make, match):
    with pytest.raises(InvalidInput, match=match):
        make()


def test_unknown_frame_lists_close_names(chain15):
    task = PositionTask("tipp", [0, 0, 0])
    with pytest.raises(FrameNotFound, match="did you mean 'tip'"):
        task.compute_error(chain15.compute_kinematics(chain15.q0))


def test_unknown_joint(chain15):
    task = JointTask(["joint_99"], [0.0])
    with pytest.raises(JointNotFound, match=r"joint .joint_99. not found in the model \(\d+ joi"):
        task.compute_error(chain15.compute_kinematics(chain15.q0))


def test_posture_reference_of_wrong_size(chain15):
    with pytest.raises(InvalidInput, match="q_ref"):
        PostureTask(np.zeros(3)).compute_error(chain15.compute_kinematics(chain15.q0))


@pytest.mark.parametrize("robot_name", ["talos", "chain15"])
def test_error_and_jacobian_is_the_error_and_the_jacobian(robot_name, request, rng):
    """What compute_rows reads (fused for pose and orientation tasks): the same arrays as
    compute_error and compute_jacobian, bit for bit."""
    robot = request.getfixturevalue(robot_name)
    kin = robot.compute_kinematics(robot.random_configuration(rng))
    for task in _tasks(robot, rng):
        error, jacobian = task.error_and_jacobian(kin)
        np.testing.assert_array_equal(error, task.compute_error(kin))
        np.testing.assert_array_equal(jacobian, task.compute_jacobian(kin))


class _HalfPose(FrameTask):
    """A user's pose task that halves its error (and so its Jacobian)."""

    def compute_error(self, kin):
        return 0.5 * super().compute_error(kin)

    def compute_jacobian(self, kin):
        return 0.5 * super().compute_jacobian(kin)


def test_a_subclass_overriding_the_error_is_what_its_rows_read(chain15, rng):
    target = pin.SE3(pin.utils.rpyToMatrix(0.1, 0.2, 0.3), np.array([0.2, 0.1, 0.0]))
    kin = chain15.compute_kinematics(chain15.random_configuration(rng))
    half, full = _HalfPose("tip", target), FrameTask("tip", target)
    rows, ref = half.compute_rows(kin), full.compute_rows(kin)
    np.testing.assert_allclose(rows.error, 0.5 * ref.error, rtol=0, atol=1e-15)
    np.testing.assert_allclose(rows.A, 0.5 * ref.A, rtol=0, atol=1e-15)
