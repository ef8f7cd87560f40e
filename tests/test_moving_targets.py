"""Targets that move: ``with_target`` on every task type, and a loop that moves them.

``with_target`` keeps everything but the target (name, weight, gain, step bounds), validates
the new target like the constructor does, and leaves the original task unchanged.  A 200-update
Talos loop whose targets move at every update gives, bit for bit, the configurations of the
same loop with every level rebuilt from its constructors (the bench's ``moving-targets`` case
times the two; no timing is asserted here).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

import smoothik as sik
from smoothik.bench.moving import LoopRunner, TalosTargets
from smoothik.errors import InvalidInput

ROT = pin.utils.rpyToMatrix(0.1, -0.2, 0.3)


def _cases(robot):
    joint = robot.joint_names[-1]
    return [
        (sik.PositionTask("tip", [0.1, 0.2, 0.0], local_point=[0.01, 0, 0], weight=2.0,
                          gain=0.3, max_step=0.01, name="hand"), [0.3, 0.1, 0.0], "target",
         [0.0, np.nan, 0.0]),
        (sik.OrientationTask("tip", np.eye(3), gain=0.4, max_step=0.1, name="o"), ROT,
         "target_rotation", -np.eye(3)),
        (sik.FrameTask("tip", pin.SE3.Identity(), weight=[1, 1, 1, 0.1, 0.1, 0.1], gain=0.2,
                       max_step=0.03, max_rotation_step=0.2, name="pose"),
         pin.SE3(ROT, np.array([0.2, 0.1, 0.0])), "target", np.eye(4)),
        (sik.CoMTask([0.0, 0.0, 0.0], axes="xy", gain=0.5, max_step=0.02, name="balance"),
         [0.1, -0.1, 0.3], "target", [0.0, 0.0]),
        (sik.PostureTask(np.zeros(robot.nq), gain=0.05, max_step=0.1, name="rest"),
         np.full(robot.nq, 0.1), "q_ref", [np.inf] * robot.nq),
        (sik.JointTask([joint], [0.2], gain=0.7, max_step=0.05, name="last joint"), [0.4],
         "values", [0.1, 0.2]),
    ]


def _same_target(a, b) -> bool:
    if isinstance(a, pin.SE3):
        return bool(np.array_equal(a.homogeneous, b.homogeneous))
    return bool(np.array_equal(np.asarray(a), np.asarray(b)))


@pytest.mark.parametrize("k", range(6), ids=["position", "orientation", "frame", "com",
                                             "posture", "joint"])
def test_with_target_keeps_the_task_and_replaces_the_target(k, chain15):
    task, new_target, field, bad = _cases(chain15)[k]
    moved = task.with_target(new_target)
    assert type(moved) is type(task) and moved is not task
    assert _same_target(getattr(moved, field), new_target)
    for name in ("name", "gain", "max_step"):
        assert getattr(moved, name) == getattr(task, name)
    np.testing.assert_array_equal(moved.weight, task.weight)
    # The same task as one built with the new target: the same rows at any configuration.
    built = type(task)(**{**{f.name: getattr(task, f.name) for f in dataclasses.fields(task)},
                          field: new_target})
    kin = chain15.compute_kinematics(np.full(chain15.nq, 0.1))
    a, b = moved.compute_rows(kin), built.compute_rows(kin)
    np.testing.assert_array_equal(a.A, b.A)
    np.testing.assert_array_equal(a.b, b.b)
    np.testing.assert_array_equal(a.w, b.w)
    # The original is untouched, and a bad target is refused like in the constructor.
    assert not _same_target(getattr(task, field), new_target)
    with pytest.raises(InvalidInput, match=field):
        task.with_target(bad)


def test_a_moved_target_is_a_private_copy(chain15):
    target = np.array([0.1, 0.2, 0.0])
    moved = sik.PositionTask("tip", [0, 0, 0]).with_target(target)
    target[0] = 9.0
    assert moved.target[0] == 0.1
    pose = pin.SE3(ROT, np.zeros(3))
    frame = sik.FrameTask("tip", pin.SE3.Identity()).with_target(pose)
    pose.translation = np.ones(3)
    assert np.array_equal(frame.target.translation, np.zeros(3))


@pytest.mark.parametrize("bad", [np.diag([1.0, 1.0, -1.0]), np.full((3, 3), np.nan),
                                 np.eye(3) * 1.01, np.zeros((2, 3))])
def test_rotations_are_checked(bad):
    with pytest.raises(InvalidInput, match="target_rotation"):
        sik.OrientationTask("tip", np.eye(3)).with_target(bad)


def test_three_line_loop_moves_a_target(chain15):
    ik = sik.IK(chain15, mode="none", max_joint_step=0.05)
    tip = sik.PositionTask("tip", [1.0, 0.5, 0.0], gain=0.5, max_step=0.02)
    posture = sik.Level(sik.PostureTask(np.zeros(chain15.nq), gain=0.05))
    q = np.full(chain15.nq, 0.08)
    for t in range(150):
        tip = tip.with_target([1.0, 0.5 + 0.2 * np.sin(t / 20), 0.0])
        q = ik.step(q, [sik.Level(tip), posture]).q
    kin = chain15.compute_kinematics(q)
    # The tip follows its target (2 cm per update at most, the target moves 1 cm per update).
    assert np.linalg.norm(tip.compute_error(kin)) < 0.02


def test_200_updates_with_moving_targets_give_the_answers_of_rebuilt_levels(talos):
    loop = TalosTargets(talos)
    moved, rebuilt = LoopRunner(loop, "moved", 200), LoopRunner(loop, "rebuilt", 200)
    moved()
    rebuilt()
    assert len(moved.trajectory) == 201
    for q_m, q_r in zip(moved.trajectory, rebuilt.trajectory, strict=True):
        np.testing.assert_array_equal(q_m, q_r)
    # And the loop really follows: feet fixed, both hands within 1 cm of their moving targets.
    q = moved.trajectory[-1]
    kin = talos.compute_kinematics(q)
    errors = {t.name: float(np.linalg.norm(t.compute_error(kin)))
              for level in loop.levels(200, "rebuilt") for t in level.tasks}
    assert errors["left foot"] < 1e-6 and errors["right foot"] < 1e-6
    assert errors["right hand"] < 0.01 and errors["left hand"] < 0.02
    # The targets moved: the hand went round a 6 cm circle (12 cm across).
    hand = [talos.compute_kinematics(q).frame_placement(talos.frame_id("gripper_right_base_link"))
            .translation.copy() for q in moved.trajectory[100:]]
    assert np.ptp(np.array(hand)[:, 1]) > 0.10


@dataclasses.dataclass(frozen=True)
class _OffsetTarget(sik.PositionTask):
    """A user's task that derives state from its target in its own ``__post_init__``."""

    offset: float = 0.1
    lifted: np.ndarray | None = dataclasses.field(default=None, init=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.offset < 0:
            raise InvalidInput("offset", self.offset, "a height >= 0 [m]")
        object.__setattr__(self, "lifted", self.target + [0.0, 0.0, self.offset])


def test_with_target_on_a_user_subclass_runs_its_post_init() -> None:
    task = _OffsetTarget("tip", [0.1, 0.2, 0.0], offset=0.1, name="lifted tip", gain=0.5)
    moved = task.with_target([0.3, 0.0, 0.2])
    assert type(moved) is _OffsetTarget
    # Derived from the new target, not carried over from the old one.
    np.testing.assert_array_equal(moved.lifted, np.array([0.3, 0.0, 0.2]) + [0.0, 0.0, 0.1])
    assert (moved.name, moved.gain, moved.offset) == ("lifted tip", 0.5, 0.1)
    with pytest.raises(InvalidInput, match="target"):
        task.with_target([np.nan, 0.0, 0.0])
