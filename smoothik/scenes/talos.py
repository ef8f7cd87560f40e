"""Talos scenes (example-robot-data): a whole-body reach with the feet fixed."""

from __future__ import annotations

import numpy as np

from smoothik.robot import load_robot
from smoothik.scenes.base import Scene, SceneSetup, register
from smoothik.tasks import CoMTask, FrameTask, Level, PositionTask, PostureTask

LEFT_FOOT, RIGHT_FOOT, RIGHT_HAND = "left_sole_link", "right_sole_link", "gripper_right_base_link"


def talos_reach_setup(hand_offset: tuple[float, float, float] = (0.25, -0.10, 0.15)) -> SceneSetup:
    """Talos from ``half_sitting``: feet fixed (1), CoM over the feet (2), right hand to a
    point ``hand_offset`` metres from where it starts (3), posture (4)."""
    robot = load_robot("talos")
    q0 = robot.q0.copy()
    kin = robot.compute_kinematics(q0)
    left = kin.frame_placement(robot.frame_id(LEFT_FOOT)).copy()
    right = kin.frame_placement(robot.frame_id(RIGHT_FOOT)).copy()
    support_centre = 0.5 * (left.translation + right.translation)
    hand0 = kin.frame_placement(robot.frame_id(RIGHT_HAND)).translation.copy()
    hand_target = hand0 + np.asarray(hand_offset)
    levels = [
        Level(
            [
                FrameTask(LEFT_FOOT, left, name="left foot"),
                FrameTask(RIGHT_FOOT, right, name="right foot"),
            ],
            name="feet fixed",
        ),
        Level([CoMTask(support_centre, axes="xy", name="centre of mass")], name="balance"),
        Level(
            [PositionTask(RIGHT_HAND, hand_target, name="right hand", gain=0.5, max_step=0.02)],
            name="reach",
        ),
        Level([PostureTask(q0, gain=0.1, name="posture")], name="posture"),
    ]
    return SceneSetup(
        robot=robot,
        q0=q0,
        levels=lambda i, q: levels,
        ik_options={"max_joint_step": 0.1},
        goal_task="right hand",
    )


register(
    Scene(
        "talos-reach",
        "Talos reaches a point with its right hand, feet fixed, CoM over "
        "the feet, posture lowest (no obstacles).",
        "talos",
        60,
        talos_reach_setup,
        default_mode="none",
    )
)
