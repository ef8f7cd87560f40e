"""How many pairs ``SelfCollision(observers_from_collision(robot), pairs="auto")`` checks.

Per robot: every pair of observers, then those left after each rule of the "auto" selection
(adjacent or same body, disabled in the SRDF, overlapping at the reference configuration),
and the smallest clearance at ``q0``.

    PYTHONPATH=$PWD python benchmarks/self_collision_pairs.py
"""

from __future__ import annotations

import itertools
import warnings

import smoothik as sik
from smoothik.errors import SmoothIKError
from smoothik.selfcollision import srdf_disabled_pairs, srdf_path

ROBOTS = ("talos", "g1", "ur5", "panda", "romeo", "icub")


def main() -> None:
    warnings.simplefilter("ignore")
    print(f"{'robot':7} {'observers':>9} {'all':>5} {'adjacent':>8} {'srdf':>5} "
          f"{'overlap q0':>10} {'auto':>5} {'min clearance q0 [mm]':>22}")
    for name in ROBOTS:
        try:
            robot = sik.load_robot(name)
            observers = sik.observers_from_collision(robot)
        except SmoothIKError as exc:
            print(f"{name:7} skipped: {exc}")
            continue
        model = robot.model
        joint = [model.frames[robot.frame_id(o.frame)].parentJoint for o in observers]
        srdf = srdf_path(robot)
        disabled = srdf_disabled_pairs(srdf) if srdf is not None else frozenset()
        n_all = n_adj = n_srdf = 0
        for i, j in itertools.combinations(range(len(observers)), 2):
            n_all += 1
            ji, jj = joint[i], joint[j]
            if ji == jj or model.parents[ji] == jj or model.parents[jj] == ji:
                n_adj += 1
            elif frozenset((observers[i].frame, observers[j].frame)) in disabled:
                n_srdf += 1
        sc = sik.SelfCollision(observers)
        auto = sc.pairs_for(robot)
        overlap = n_all - n_adj - n_srdf - len(auto)
        clearance = sc.distances(robot, robot.q0).min_clearance
        print(f"{name:7} {len(observers):9d} {n_all:5d} {n_adj:8d} {n_srdf:5d} {overlap:10d} "
              f"{len(auto):5d} {clearance * 1e3:22.1f}")


if __name__ == "__main__":
    main()
