"""Obstacle and observer primitives, and their signed distances (docs/design.md §2).

Every length is in metres; every distance is signed (``d < 0`` is a penetration depth) and its
unit normal points FROM the obstacle TOWARD the other body.  The package reads in this order:

* :mod:`~smoothik.geometry.base`: the obstacle contract, :class:`Obstacle` (distance kernel,
  batch packing, coal shape, motion, zone thickness);
* :mod:`~smoothik.geometry.shapes`: :class:`Sphere`, :class:`Capsule`, :class:`Cylinder`,
  :class:`HalfSpace`, each implementing the contract;
* :mod:`~smoothik.geometry.batch`: :class:`ObstacleBatch`, the kernels of K obstacles at once
  for N points or balls (the hot path), and :func:`point_distances` / :func:`sphere_distances`,
  the same kernels on a batch made for the call;
* :mod:`~smoothik.geometry.query`: :class:`DistanceQuery` / :func:`shape_distance`, coal's
  distances for capsule and cylinder observers, and coal's conventions and limitations;
* :mod:`~smoothik.geometry.motion`: :class:`MovingObstacle`, :func:`moving`,
  :func:`obstacle_displacement`;
* :mod:`~smoothik.geometry.checks`: the input checks, shared with :mod:`smoothik.correction`.
"""

from __future__ import annotations

import coal  # noqa: F401 - tests patch ``smoothik.geometry.coal.distance``

from smoothik.geometry.base import FloatArray, Obstacle
from smoothik.geometry.batch import (
    ObstacleBatch,
    PointProximity,
    SphereProximities,
    point_distances,
    sphere_distances,
)
from smoothik.geometry.motion import MovingObstacle, moving, obstacle_displacement
from smoothik.geometry.query import DistanceQuery, Proximity, shape_distance
from smoothik.geometry.shapes import Capsule, Cylinder, HalfSpace, ObserverShape, Sphere

__all__ = [
    "Capsule",
    "Cylinder",
    "DistanceQuery",
    "FloatArray",
    "HalfSpace",
    "MovingObstacle",
    "ObserverShape",
    "Obstacle",
    "ObstacleBatch",
    "PointProximity",
    "Proximity",
    "Sphere",
    "SphereProximities",
    "moving",
    "obstacle_displacement",
    "point_distances",
    "shape_distance",
    "sphere_distances",
]
