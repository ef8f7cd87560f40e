"""Humanoid scenes: the paper's "pick a book" (section 4.3) on the 22-DoF human we ship.

A person stands with back and heels against a wall and tries to pick a book on the floor in
front of the feet.  Priorities as in the paper's Table 1: collision avoidance (promoted
observers) 1 > feet fixed on the ground 2 > centre of mass over the feet 3 > reach the book 4,
and the posture lowest.  Without avoidance the hand reaches the book but the body passes through
the wall; with it, the body stays out of the wall and — as for a real person — the book is not
reached.
"""

from __future__ import annotations

import numpy as np

from smoothik.geometry import Capsule, Cylinder, HalfSpace, Sphere
from smoothik.observers import Observer
from smoothik.options import Avoidance
from smoothik.robot import load_robot
from smoothik.scenes.base import Scene, SceneRun, SceneSetup, register
from smoothik.tasks import CoMTask, FrameTask, Level, PositionTask, PostureTask

#: Gap between the back of the heels and the wall [m] (standing "against" it).
WALL_GAP_M = 0.01
#: Thickness D of the wall's smooth collision zone [m].
WALL_ZONE_M = 0.05
#: The book, on the floor in front of the right foot (world, metres).
BOOK_POSITION = (0.40, -0.12, 0.05)


def back_observers() -> list[Observer]:
    """Three spheres on the back (buttocks, between the shoulder blades, back of the head) and
    one on each heel, in their frames' coordinates; each sphere's surface lies on the body's
    posterior surface."""
    return [
        Observer("pelvis", Sphere([-0.03, 0.0, -0.08], 0.07), name="buttocks"),
        Observer("upper_back", Sphere([0.06, 0.0, 0.0], 0.06), name="upper back"),
        Observer("head", Sphere([0.0, 0.0, 0.0], 0.10), name="head"),
        Observer("left_heel", Sphere([0.03, 0.0, 0.03], 0.03), name="left heel"),
        Observer("right_heel", Sphere([0.03, 0.0, 0.03], 0.03), name="right heel"),
    ]


def _hand_to_book(run: SceneRun) -> float:
    return run.final_errors["reach book"]


def _feet_drift(run: SceneRun) -> float:
    return max(max(e["left foot"], e["right foot"]) for e in run.errors)


#: Why pick-a-book ends short of the book with avoidance on, and how to see the contrary.
PICK_A_BOOK_NOTE = (
    "This is the paper's expected outcome (§4.3): the wall (observers promoted above every "
    "level), the feet and the balance rank above the reach, and a person with back and heels "
    "on a wall cannot pick a book from the floor: bending forward needs the hips to go back, "
    "into the wall. To see the contrary, run `smoothik run pick-a-book --mode none`: the hand "
    "gets to the book and the body goes through the wall."
)


def pick_a_book_setup(book: tuple[float, float, float] = BOOK_POSITION,
                      wall_gap: float = WALL_GAP_M, zone: float = WALL_ZONE_M) -> SceneSetup:
    """The human22 model, heels ``wall_gap`` metres in front of a wall, reaching ``book``."""
    robot = load_robot("human22")
    q0 = robot.q0.copy()
    kin = robot.compute_kinematics(q0)
    left = kin.frame_placement(robot.frame_id("left_sole")).copy()
    right = kin.frame_placement(robot.frame_id("right_sole")).copy()
    heel_x = kin.frame_placement(robot.frame_id("left_heel")).translation[0]
    toe_x = kin.frame_placement(robot.frame_id("left_toe")).translation[0]
    # The wall is the half-space x ≤ heel_x − gap (normal +x points out of it, into the room).
    wall = HalfSpace([1.0, 0.0, 0.0], heel_x - wall_gap, zone=zone)
    support_centre = np.array([0.5 * (heel_x + toe_x), 0.0, 0.0])
    levels = [
        Level([FrameTask("left_sole", left, name="left foot"),
               FrameTask("right_sole", right, name="right foot")], name="feet fixed"),
        Level([CoMTask(support_centre, axes="xy", name="centre of mass")], name="balance"),
        Level([PositionTask("right_hand", book, name="reach book", gain=0.5, max_step=0.02)],
              name="reach"),
        Level([PostureTask(q0, gain=0.02, name="posture")], name="posture"),
    ]
    return SceneSetup(robot=robot, q0=q0, levels=lambda i, q: levels,
                      obstacles=lambda i: (wall,), observers=back_observers(),
                      # Promoted observers ask only their normal motion: asking pass 1's
                      # tangential motion too, above the feet, made the feet slide 3-4 mm.
                      ik_options={"max_joint_step": 0.05,
                                  "avoidance": Avoidance(promoted_rows="normal")},
                      goal_task="reach book", obstacle_names=("wall",),
                      unreached_note=PICK_A_BOOK_NOTE,
                      metrics={"hand_to_book_m": _hand_to_book, "feet_drift_m": _feet_drift})


register(Scene("pick-a-book", "A person with back and heels against a wall tries to pick a "
               "book on the floor (paper §4.3, 22 DoF).", "human22", 200, pick_a_book_setup))

__all__ = ["BOOK_POSITION", "back_observers", "human22_observers", "pick_a_book_setup", "Sphere",
           "talos_observers"]


# -- the same machinery on example-robot-data humanoids ------------------------------------------


def _whole_body_reach(robot_name: str, q0: np.ndarray | None, feet: tuple[str, str], hand: str,
                      hand_target: np.ndarray, observers: list[Observer],
                      obstacles: tuple, max_joint_step: float = 0.05,
                      obstacle_names: tuple[str, ...] = (),
                      unreached_note: str = "") -> SceneSetup:
    """Feet fixed (1), CoM over the feet (2), ``hand`` to ``hand_target`` (3), posture (4),
    with observers on arms and torso and the given obstacles."""
    robot = load_robot(robot_name)
    q0 = robot.q0.copy() if q0 is None else q0
    kin = robot.compute_kinematics(q0)
    left = kin.frame_placement(robot.frame_id(feet[0])).copy()
    right = kin.frame_placement(robot.frame_id(feet[1])).copy()
    centre = 0.5 * (left.translation + right.translation)
    levels = [
        Level([FrameTask(feet[0], left, name="left foot"),
               FrameTask(feet[1], right, name="right foot")], name="feet fixed"),
        Level([CoMTask(centre, axes="xy", name="centre of mass")], name="balance"),
        Level([PositionTask(hand, hand_target, name="reach", gain=0.5, max_step=0.02)],
              name="reach"),
        Level([PostureTask(q0, gain=0.05, name="posture")], name="posture"),
    ]
    return SceneSetup(robot=robot, q0=q0, levels=lambda i, q: levels,
                      obstacles=lambda i: obstacles, observers=observers,
                      # Normal rows for promoted observers, as in pick-a-book: position rows
                      # pin pass 1's tangential motion above the feet (measured on G1: feet
                      # 2-17 cm off during the run with them, 1.7 µm without).
                      ik_options={"max_joint_step": max_joint_step,
                                  "avoidance": Avoidance(promoted_rows="normal")},
                      goal_task="reach", obstacle_names=obstacle_names,
                      unreached_note=unreached_note,
                      metrics={"feet_drift_m": _feet_drift})


def talos_wall_reach_setup() -> SceneSetup:
    """Talos reaches for a point behind a wall in front of it, past a ball and a pole; the
    target, inside the wall, is pushed onto the wall's surface (docs/design.md §3, hard
    collision)."""
    obstacles = (
        HalfSpace([-1.0, 0.0, 0.0], -0.60, zone=0.05),  # wall: x ≥ 0.60
        Sphere([0.35, -0.30, 0.95], 0.07, zone=0.05),  # a ball on the way
        Capsule([0.30, 0.05, 0.6], [0.30, 0.05, 1.6], 0.04, zone=0.05),  # a pole
        # A round table top under the hand, top face at z = 0.62 (a half-space z ≤ 0.62 would
        # hold the whole robot below it, feet included).
        Cylinder([0.50, -0.30, 0.595], [0.0, 0.0, 1.0], 0.20, 0.05, zone=0.05),
    )
    return _whole_body_reach("talos", None, ("left_sole_link", "right_sole_link"),
                             "gripper_right_base_link", np.array([0.75, -0.30, 1.00]),
                             talos_observers(), obstacles,
                             obstacle_names=("wall", "ball", "pole", "table"),
                             unreached_note=(
                                 "Expected: the target is 0.15 m behind the wall; it is pushed "
                                 "onto the wall's surface and the hand stops at the wall's zone. "
                                 "`--mode none` puts the hand through the wall."))


def talos_observers() -> list[Observer]:
    """Observers on Talos: spheres on both arms (elbows, wrists), the right hand, and a capsule
    around the torso (radii in metres, coordinates in the links' frames)."""
    arm = [("arm_right_4_link", 0.07), ("arm_right_5_link", 0.06), ("arm_right_7_link", 0.06),
           ("arm_left_4_link", 0.07), ("arm_left_7_link", 0.06)]
    observers = [Observer(frame, Sphere([0.0, 0.0, 0.0], r), name=frame) for frame, r in arm]
    observers += [
        Observer("gripper_right_base_link", Sphere([0.0, 0.0, -0.05], 0.05), name="right hand"),
        Observer("torso_2_link", Capsule([0.0, 0.0, 0.05], [0.0, 0.0, 0.30], 0.15),
                 name="torso"),
    ]
    return observers


def human22_observers() -> list[Observer]:
    """Observers on the whole human22 body: :func:`back_observers` plus one sphere at the middle
    of each thigh, shank, upper arm and forearm and one on each hand.  The limb links of
    human22 hang along their local −z axis from the proximal joint (thigh and shank 0.43 m,
    upper arm 0.33 m, forearm and hand 0.31 m at the reference posture); radii in metres."""
    limbs = [("thigh", -0.21, 0.07), ("shank", -0.21, 0.05), ("upper_arm", -0.16, 0.05),
             ("forearm", -0.14, 0.04), ("hand", 0.0, 0.04)]
    observers = back_observers()
    for side in ("left", "right"):
        for link, z, radius in limbs:
            frame = f"{side}_{link}"
            observers.append(Observer(frame, Sphere([0.0, 0.0, z], radius), name=frame))
    return observers


def g1_stance(robot_name: str = "g1") -> np.ndarray:
    """A G1 stance: slightly bent legs, feet on z = 0."""
    robot = load_robot(robot_name)
    q = robot.q0.copy()
    for side in ("left", "right"):
        for joint, angle in (("hip_pitch", -0.2), ("knee", 0.4), ("ankle_pitch", -0.2)):
            q[robot.model.joints[robot.joint_id(f"{side}_{joint}_joint")].idx_q] = angle
    for side, sign in (("left", 1.0), ("right", -1.0)):
        q[robot.model.joints[robot.joint_id(f"{side}_elbow_joint")].idx_q] = 0.8
        q[robot.model.joints[robot.joint_id(f"{side}_shoulder_roll_joint")].idx_q] = 0.2 * sign
    kin = robot.compute_kinematics(q)
    q[2] -= kin.frame_placement(robot.frame_id("left_ankle_roll_link")).translation[2] - 0.04
    return q


def g1_obstacles_setup() -> SceneSetup:
    """Unitree G1 reaches over a table for a point between a ball and a pole."""
    q0 = g1_stance()
    obstacles = (
        Cylinder([0.40, -0.15, 0.525], [0.0, 0.0, 1.0], 0.15, 0.05, zone=0.04),  # table, top z 0.55
        Sphere([0.30, -0.12, 0.72], 0.06, zone=0.04),
        Capsule([0.38, -0.32, 0.55], [0.38, -0.32, 1.2], 0.03, zone=0.04),  # a pole
    )
    frames = [("right_elbow_link", 0.05), ("right_wrist_roll_link", 0.04),
              ("right_wrist_yaw_link", 0.04), ("left_elbow_link", 0.05),
              ("left_wrist_yaw_link", 0.04)]
    observers = [Observer(frame, Sphere([0.0, 0.0, 0.0], r), name=frame) for frame, r in frames]
    observers.append(Observer("torso_link", Sphere([0.0, 0.0, 0.2], 0.12), name="torso"))
    return _whole_body_reach("g1", q0, ("left_ankle_roll_link", "right_ankle_roll_link"),
                             "right_wrist_yaw_link", np.array([0.42, -0.15, 0.62]), observers,
                             obstacles, obstacle_names=("table", "ball", "pole"))


register(Scene("talos-wall-reach", "Talos reaches for a point behind a wall, past a ball and a "
               "pole, feet fixed (observers on arms and torso).", "talos", 150,
               talos_wall_reach_setup))
register(Scene("g1-obstacles", "Unitree G1 reaches over a table between a ball and a pole, "
               "feet fixed (observers on arms and torso).", "g1", 150, g1_obstacles_setup))
