"""Random two-hand reaches on Talos and G1 with self-collision avoidance (issue 15).

For each of ``--scenes`` seeded random scenes: the feet fixed, the CoM over the feet, each hand
asked to a random point in a box in front of the torso (the two boxes overlap across the
centre line, so hands are often asked through the body or each other), posture; ``--updates``
updates from the robot's stance, in ``hard`` and ``progressive``.  Counts the scenes where a
self-collision pair went deeper than 1 mm and where a foot moved by more than 1 mm, and the
worst of each.  (A script, not part of ``smoothik check``.)

    PYTHONPATH=$PWD python benchmarks/self_collision_check.py --robot talos --scenes 500
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

import smoothik as sik
from smoothik.scenes.selfcollision import SELF_ZONE_M

ROBOTS = {
    "talos": (("left_sole_link", "right_sole_link"),
              ("gripper_left_base_link", "gripper_right_base_link"), "torso_2_link"),
    "g1": (("left_ankle_roll_link", "right_ankle_roll_link"),
           ("left_rubber_hand", "right_rubber_hand"), "torso_link"),
}
DEPTH_M = 1e-3


def stance(name: str, robot: sik.Robot) -> np.ndarray:
    if name == "g1":
        from smoothik.scenes.humanoids import g1_stance

        return g1_stance()
    return robot.q0.copy()


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--robot", choices=tuple(ROBOTS), default="talos")
    parser.add_argument("--scenes", type=int, default=500)
    parser.add_argument("--updates", type=int, default=30)
    parser.add_argument("--modes", default="hard,progressive")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    robot = sik.load_robot(args.robot)
    feet, hands, torso = ROBOTS[args.robot]
    q0 = stance(args.robot, robot)
    kin = robot.compute_kinematics(q0)
    foot_pose = [kin.frame_placement(f).copy() for f in feet]
    centre = 0.5 * (foot_pose[0].translation + foot_pose[1].translation)
    body = kin.frame_placement(torso).translation.copy()
    sc = sik.SelfCollision(sik.observers_from_collision(robot), zone=SELF_ZONE_M,
                           below_levels=1)
    print(f"{args.robot}: {len(sc.pairs_for(robot))} auto pairs, {args.scenes} scenes, "
          f"{args.updates} updates each")
    modes = args.modes.split(",")
    iks = {m: sik.IK(robot, mode=m, max_joint_step=0.05,
                     avoidance=sik.Avoidance(promoted_rows="normal"),
                     solver=sik.SolverOptions(qp_solver=("daqp", "proxsuite"))) for m in modes}
    deep = dict.fromkeys(modes, 0)
    slid = dict.fromkeys(modes, 0)
    worst = dict.fromkeys(modes, np.inf)
    worst_feet = dict.fromkeys(modes, 0.0)
    failed = dict.fromkeys(modes, 0)
    for s in range(args.scenes):
        rng = np.random.default_rng(s)
        # Left hand: anywhere from 0.15 m right of the centre line to 0.35 m left, and the
        # mirror for the right hand; 0.05–0.40 m in front of the torso, ±0.25 m in height.
        lt = body + [rng.uniform(0.05, 0.40), rng.uniform(-0.15, 0.35), rng.uniform(-0.25, 0.25)]
        rt = body + [rng.uniform(0.05, 0.40), rng.uniform(-0.35, 0.15), rng.uniform(-0.25, 0.25)]
        levels = [
            sik.Level([sik.FrameTask(feet[0], foot_pose[0], name="left foot"),
                       sik.FrameTask(feet[1], foot_pose[1], name="right foot")]),
            sik.Level([sik.CoMTask(centre, axes="xy")]),
            sik.Level([sik.PositionTask(hands[0], lt, max_step=0.02),
                       sik.PositionTask(hands[1], rt, max_step=0.02)]),
            sik.Level([sik.PostureTask(q0, gain=0.05)]),
        ]
        for m in modes:
            try:
                res = iks[m].solve(q0, levels, max_iterations=args.updates, self_collision=sc)
            except sik.errors.SmoothIKError:
                failed[m] += 1
                continue
            clearance = res.min_self_clearance
            end = robot.compute_kinematics(res.q)
            drift = max(float(np.linalg.norm(end.frame_placement(f).translation
                                             - p.translation)) for f, p in zip(feet, foot_pose,
                                                                                strict=True))
            deep[m] += clearance < -DEPTH_M
            slid[m] += drift > 1e-3
            worst[m] = min(worst[m], clearance)
            worst_feet[m] = max(worst_feet[m], drift)
        if (s + 1) % 50 == 0 or s + 1 == args.scenes:
            print(f"  {s + 1} scenes: " + "; ".join(
                f"{m} deeper than 1 mm {deep[m]}, worst {worst[m] * 1e3:+.2f} mm, feet > 1 mm "
                f"{slid[m]} (worst {worst_feet[m] * 1e3:.3f} mm), failed {failed[m]}"
                for m in modes), flush=True)


if __name__ == "__main__":
    main()
