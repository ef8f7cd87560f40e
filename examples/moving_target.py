#!/usr/bin/env python3
"""A UR5 follows a target moving on a circle, live, past a small ball on the circle.

Each update moves the target with ``with_target`` and steps once: the whole control loop is
three lines.  Where the circle goes through the ball, the tool goes around it (progressive
avoidance) and catches up after.

    python examples/moving_target.py [--steps N] [--view] [--record FILE.html]
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence

import numpy as np
from _common import Closest, Show, parse

import smoothik as sik

RADIUS_M, PERIOD = 0.12, 200  # the circle: radius, updates per lap


def main(argv: Sequence[str] | None = None) -> int:
    args = parse(__doc__.splitlines()[0], 2 * PERIOD, argv)
    robot = sik.load_robot("ur5")
    q = np.array([0.0, -1.2, 1.6, -1.9, -1.57, 0.0])  # elbow up, tool pointing down [rad]
    start = robot.compute_kinematics(q).frame_placement(robot.frame_id("tool0")).translation
    centre = start - [0.0, RADIUS_M, 0.0]

    def circle(t: float) -> np.ndarray:
        a = 2.0 * np.pi * t / PERIOD
        return centre + RADIUS_M * np.array([0.0, np.cos(a), np.sin(a)])

    ball = sik.Sphere(circle(PERIOD / 2), 0.04, zone=0.05)
    watch = [sik.Observer("tool0", sik.Sphere([0, 0, 0], 0.03), name="tool"),
             sik.Observer("wrist_3_link", sik.Sphere([0, 0, 0], 0.05), name="wrist")]
    tool = sik.PositionTask("tool0", circle(0), gain=0.8, max_step=0.02, name="tool")
    posture = sik.Level(sik.PostureTask(q, gain=0.05, name="posture"))
    ik = sik.IK(robot, mode="progressive", max_joint_step=0.1)
    print(f"UR5: the tool follows a circle of radius {RADIUS_M * 100:.0f} cm "
          f"({PERIOD} updates per lap) through a ball of radius {ball.radius * 100:.0f} cm")
    show = Show(robot, args, "UR5 following a moving target")
    errors, closest, times = [], Closest(), []
    for t in range(args.steps):
        t0 = time.perf_counter()
        tool = tool.with_target(circle(t + 1))                  # the loop: move the target,
        result = ik.step(q, [sik.Level(tool), posture], [ball], watch)  # step once,
        q = result.q                                            # and go on from there
        times.append(time.perf_counter() - t0)
        closest.add(result)
        errors.append(float(np.linalg.norm(tool.compute_error(robot.compute_kinematics(q)))))
        show(q, obstacles=[ball], observers=watch, targets=[tool], step=result)
    late = np.array(errors[len(errors) // 2:])  # after the start-up
    print(f"  tracking error {np.median(late) * 1e3:.2f} mm (median), {late.max() * 1e3:.1f} mm "
          f"(largest, where the circle crosses the ball) over the last {late.size} updates")
    print(f"  closest {closest.line(watch, ['ball'])}; update (target moved + step) "
          f"{np.median(times) * 1e3:.2f} ms (median of {args.steps})")
    show.finish()
    return 0


if __name__ == "__main__":
    sys.exit(main())
