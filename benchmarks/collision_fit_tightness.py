"""How tight the observers of ``observers_from_collision`` are (issue 15).

For every robot and fitted shape: the summed volume of the fitted shapes of the links whose
collision geometry is meshes only, against the summed volume of those meshes' convex hulls
(scipy.spatial.ConvexHull), and the worst and median per-link ratio.  A ratio of 1 would be a
shape as small as the hull; every fitted shape contains every vertex.

    PYTHONPATH=$PWD python benchmarks/collision_fit_tightness.py
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.spatial import ConvexHull

import smoothik as sik
from smoothik.collision import link_geometries, observers_from_collision, shape_volume
from smoothik.errors import SmoothIKError

ROBOTS = ("talos", "g1", "ur5", "panda", "romeo", "icub")


def main() -> None:
    warnings.simplefilter("ignore")
    print(f"{'robot':7} {'shape':8} {'links':>5} {'mesh links':>10} {'total ratio':>11} "
          f"{'median':>7} {'worst':>7}")
    for name in ROBOTS:
        try:
            robot = sik.load_robot(name)
            geoms = link_geometries(robot)
        except SmoothIKError as exc:
            print(f"{name:7} skipped: {exc}")
            continue
        for shape in ("capsule", "sphere"):
            observers = observers_from_collision(robot, shape)
            fitted = hull = 0.0
            ratios = []
            for obs in observers:
                g = geoms[obs.name]
                if len(g.mesh_vertices) != len(g.points):  # not meshes only
                    continue
                h = ConvexHull(g.mesh_vertices).volume
                v = shape_volume(obs.shape)
                fitted += v
                hull += h
                ratios.append(v / h)
            print(f"{name:7} {shape:8} {len(observers):5d} {len(ratios):10d} "
                  f"{fitted / hull:11.2f} {np.median(ratios):7.2f} {max(ratios):7.2f}")


if __name__ == "__main__":
    main()
