"""Self-collision scenes (issue 15): each hand asked across the body, feet fixed.

``talos-self-collision`` and ``g1-self-collision``: feet fixed (1), centre of mass over the
feet (2), the left hand to a point right of the torso and the right hand to a point left of it
(3), posture (4); the observers are :func:`~smoothik.observers_from_collision`'s capsules,
checked against each other with ``SelfCollision(pairs="auto")``.  Without avoidance the arms
go through the torso or through each other; with it they stop at the body's zone.
"""

from __future__ import annotations

import warnings

import numpy as np

from smoothik.collision import observers_from_collision
from smoothik.options import Avoidance, SolverOptions
from smoothik.robot import Robot, load_robot
from smoothik.scenes.base import Scene, SceneRun, SceneSetup, register
from smoothik.selfcollision import SelfCollision
from smoothik.tasks import CoMTask, FrameTask, Level, PositionTask, PostureTask

#: Thickness of the smooth zone around every pair [m].
SELF_ZONE_M = 0.04


def _feet_drift(run: SceneRun) -> float:
    return max(max(e["left foot"], e["right foot"]) for e in run.errors)


def _crossed_hands_setup(robot: Robot, q0: np.ndarray, feet: tuple[str, str],
                         hands: tuple[str, str], torso: str,
                         across: tuple[float, float, float]) -> SceneSetup:
    """Both hands asked across the body: the left hand to ``torso + (x, −y, z)``, the right
    hand to ``torso + (x, +y, z)`` for ``across = (x, y, z)`` [m] in world axes."""
    kin = robot.compute_kinematics(q0)
    left = kin.frame_placement(feet[0]).copy()
    right = kin.frame_placement(feet[1]).copy()
    centre = 0.5 * (left.translation + right.translation)
    body = kin.frame_placement(torso).translation.copy()
    x, y, z = across
    left_target = body + np.array([x, -y, z])
    right_target = body + np.array([x, y, z])
    levels = [
        Level([FrameTask(feet[0], left, name="left foot"),
               FrameTask(feet[1], right, name="right foot")], name="feet fixed"),
        Level([CoMTask(centre, axes="xy", name="centre of mass")], name="balance"),
        Level([PositionTask(hands[0], left_target, name="left hand", max_step=0.02),
               PositionTask(hands[1], right_target, name="right hand", max_step=0.02)],
              name="reach across"),
        Level([PostureTask(q0, gain=0.05, name="posture")], name="posture"),
    ]
    with warnings.catch_warnings():
        # Pinocchio's notes on mesh loading are not the user's concern here.
        warnings.simplefilter("ignore", UserWarning)
        observers = observers_from_collision(robot)
    sc = SelfCollision(observers, zone=SELF_ZONE_M, below_levels=1)
    return SceneSetup(
        robot=robot, q0=q0, levels=lambda i, q: levels,
        # Normal rows for the promoted pairs, as in the other feet-fixed scenes: position rows
        # pin pass 1's tangential motion above the feet.
        ik_options={"max_joint_step": 0.05, "avoidance": Avoidance(promoted_rows="normal"),
                    "solver": SolverOptions(qp_solver=("daqp", "proxsuite"))},
        goal_task="left hand",
        metrics={"feet_drift_m": _feet_drift},
        unreached_note=("Expected: each target is inside the body; the hands stop at the "
                        "body's zone. `--mode none` puts the arms through the torso."),
        self_collision=sc,
    )


def talos_self_collision_setup() -> SceneSetup:
    """Talos from ``half_sitting``, hands asked 15 cm across the torso's centre line."""
    robot = load_robot("talos")
    return _crossed_hands_setup(robot, robot.q0.copy(), ("left_sole_link", "right_sole_link"),
                                ("gripper_left_base_link", "gripper_right_base_link"),
                                "torso_2_link", (0.05, 0.15, 0.0))


def g1_self_collision_setup() -> SceneSetup:
    """G1 from its stance, hands asked 10 cm across the torso's centre line."""
    from smoothik.scenes.humanoids import g1_stance

    robot = load_robot("g1")
    return _crossed_hands_setup(robot, g1_stance(), ("left_ankle_roll_link",
                                                     "right_ankle_roll_link"),
                                ("left_rubber_hand", "right_rubber_hand"), "torso_link",
                                (0.08, 0.10, 0.15))


register(Scene("talos-self-collision", "Talos, feet fixed, each hand asked to the other side "
               "of its torso (self-collision pairs from the collision model).", "talos", 120,
               talos_self_collision_setup))
register(Scene("g1-self-collision", "Unitree G1, feet fixed, each hand asked to the other side "
               "of its torso (self-collision pairs from the collision model).", "g1", 120,
               g1_self_collision_setup))
