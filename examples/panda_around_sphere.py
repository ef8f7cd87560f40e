#!/usr/bin/env python3
"""Panda reaches past a sphere: the hand goes around it instead of through it.

Levels: the hand's position (1), then its orientation and the posture (2).  A ball of
radius 8 cm with a 15 cm smooth zone sits on the straight path from the start to the goal;
five sphere observers on the hand, wrist, forearm and elbow keep the arm out of it.  The same
run without avoidance (``mode="none"``) goes straight through.

    python examples/panda_around_sphere.py [--steps N] [--view] [--record FILE.html]
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence

import numpy as np
from _common import Closest, Show, parse

import smoothik as sik

HAND = "panda_hand_tcp"
GOAL = (0.30, 0.45, 0.35)  # world, metres


def main(argv: Sequence[str] | None = None) -> int:
    args = parse(__doc__.splitlines()[0], 300, argv)
    robot = sik.load_robot("panda")
    q0 = robot.q0.copy()  # the "ready" pose
    start = robot.compute_kinematics(q0).frame_placement(robot.frame_id(HAND))
    levels = [
        sik.Level(sik.PositionTask(HAND, GOAL, gain=0.5, max_step=0.01, name="reach")),
        sik.Level([sik.OrientationTask(HAND, start.rotation, gain=0.5, weight=0.1,
                                       name="hand orientation"),
                   sik.PostureTask(q0, gain=0.05, name="posture")]),
    ]
    ball = sik.Sphere([0.32, 0.22, 0.42], radius=0.08, zone=0.15)
    observers = [
        sik.Observer(HAND, sik.Sphere([0, 0, 0], 0.03), name="fingertips"),
        sik.Observer("panda_hand", sik.Sphere([0, 0, 0], 0.06), name="hand"),
        sik.Observer("panda_link7", sik.Sphere([0, 0, 0], 0.06), name="wrist"),
        sik.Observer("panda_link5", sik.Sphere([0, 0, 0], 0.07), name="forearm"),
        sik.Observer("panda_link4", sik.Sphere([0, 0, 0], 0.07), name="elbow"),
    ]
    print(f"Panda: hand from {np.round(start.translation, 3)} m to {GOAL} m, a ball of "
          f"radius {ball.radius * 100:.0f} cm (zone {ball.zone * 100:.0f} cm) in the way")
    show = Show(robot, args, "Panda around a sphere")
    for mode in ("none", "progressive"):
        ik = sik.IK(robot, mode=mode, max_joint_step=0.05)
        q, closest, times = q0.copy(), Closest(), []
        for _ in range(args.steps):
            t0 = time.perf_counter()
            result = ik.step(q, levels, [ball], observers)
            times.append(time.perf_counter() - t0)
            closest.add(result)
            q = result.q
            if mode == "progressive":
                show(q, obstacles=[ball], observers=observers, targets=levels, step=result)
        error = levels[0].tasks[0].compute_error(robot.compute_kinematics(q))
        print(f"  mode {mode:<11s} hand {np.linalg.norm(error) * 1e3:6.1f} mm from the goal, "
              f"closest {closest.line(observers, ['ball'])}, "
              f"update {np.median(times) * 1e3:.2f} ms (median of {args.steps})")
    show.finish()
    return 0


if __name__ == "__main__":
    sys.exit(main())
