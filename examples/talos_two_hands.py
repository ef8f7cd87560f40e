#!/usr/bin/env python3
"""Talos reaches with both hands, feet fixed, over a table and up to a wall.

Levels, highest first: both feet fixed (1), the centre of mass over the feet (2), both hands
(3), the posture (4).  The right hand goes to a point 12 cm above a round table top, the left
one near a wall; spheres on the arms and hands and a capsule on the torso keep the body out of
both.  Without avoidance (``mode="none"``) the left hand goes into the wall.

    python examples/talos_two_hands.py [--steps N] [--view] [--record FILE.html]
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence

import numpy as np
from _common import Closest, Show, parse

import smoothik as sik

FEET = {"left foot": "left_sole_link", "right foot": "right_sole_link"}
RIGHT_GOAL, LEFT_GOAL = (0.55, -0.20, 0.82), (0.72, 0.22, 1.05)  # world, metres


def observers() -> list[sik.Observer]:
    """Spheres on both arms and hands, a capsule around the torso (metres, link frames)."""
    out = []
    for side in ("right", "left"):
        out += [sik.Observer(f"arm_{side}_4_link", sik.Sphere([0, 0, 0], 0.07),
                             name=f"{side} elbow"),
                sik.Observer(f"arm_{side}_5_link", sik.Sphere([0, 0, 0], 0.06),
                             name=f"{side} forearm"),
                sik.Observer(f"arm_{side}_7_link", sik.Sphere([0, 0, 0], 0.06),
                             name=f"{side} wrist"),
                sik.Observer(f"gripper_{side}_base_link", sik.Sphere([0, 0, -0.05], 0.05),
                             name=f"{side} hand")]
    out.append(sik.Observer("torso_2_link", sik.Capsule([0, 0, 0.05], [0, 0, 0.30], 0.15),
                            name="torso"))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    args = parse(__doc__.splitlines()[0], 200, argv)
    robot = sik.load_robot("talos")
    q0 = robot.q0.copy()  # half-sitting
    kin = robot.compute_kinematics(q0)
    feet = [sik.FrameTask(frame, kin.frame_placement(robot.frame_id(frame)).copy(), name=name)
            for name, frame in FEET.items()]
    centre = 0.5 * (feet[0].target.translation + feet[1].target.translation)
    hands = [sik.PositionTask("gripper_right_base_link", RIGHT_GOAL, gain=0.5, max_step=0.02,
                              name="right hand"),
             sik.PositionTask("gripper_left_base_link", LEFT_GOAL, gain=0.5, max_step=0.02,
                              name="left hand")]
    levels = [sik.Level(feet, name="feet fixed"),
              sik.Level(sik.CoMTask(centre, axes="xy", name="centre of mass"), name="balance"),
              sik.Level(hands, name="hands"),
              sik.Level(sik.PostureTask(q0, gain=0.05, name="posture"), name="posture")]
    table = sik.Cylinder([0.55, 0.0, 0.68], [0, 0, 1], radius=0.30, length=0.04, zone=0.05)
    wall = sik.HalfSpace([-1.0, 0.0, 0.0], -0.80, zone=0.05)  # the wall is x >= 0.80 m
    obstacles, names, watch = [table, wall], ["table", "wall"], observers()
    print("Talos: feet fixed > balance > both hands > posture; a table (top at 0.70 m) and a "
          "wall (x = 0.80 m)")
    show = Show(robot, args, "Talos, two hands, table and wall")
    for mode in ("none", "progressive"):
        # Promoted observers ask only their normal motion (see README: the feet stay fixed).
        ik = sik.IK(robot, mode=mode, max_joint_step=0.05,
                    avoidance=sik.Avoidance(promoted_rows="normal"))
        q, closest, times = q0.copy(), Closest(), []
        for _ in range(args.steps):
            t0 = time.perf_counter()
            result = ik.step(q, levels, obstacles, watch)
            times.append(time.perf_counter() - t0)
            closest.add(result)
            q = result.q
            if mode == "progressive":
                show(q, obstacles=obstacles, observers=watch, targets=levels, step=result)
        kin = robot.compute_kinematics(q)
        err = {t.name: float(np.linalg.norm(t.compute_error(kin)))
               for level in levels for t in level.tasks}
        feet = max(err["left foot"], err["right foot"])  # metres and radians, one norm
        print(f"  mode {mode:<11s} right hand {err['right hand'] * 1e3:5.1f} mm, left hand "
              f"{err['left hand'] * 1e3:5.1f} mm from their goals, feet within {feet:.0e} m, "
              f"closest {closest.line(watch, names)}, "
              f"update {np.median(times) * 1e3:.2f} ms (median of {args.steps})")
    show.finish()
    return 0


if __name__ == "__main__":
    sys.exit(main())
