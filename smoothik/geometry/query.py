"""Signed distances between an obstacle and any observer shape, by ``coal`` (docs/design.md §2).

Sphere observers use the closed forms of :mod:`smoothik.geometry.batch`; capsule and cylinder
observers use :class:`DistanceQuery` / :func:`shape_distance`, which call ``coal.distance``
with the obstacle first, so that the normal points from the obstacle toward the observer.

coal 3.0.3 conventions (verified in ``tests/test_geometry.py``)
----------------------------------------------------------------
``coal.distance(o1, T1, o2, T2, request, result)`` with ``request.enable_signed_distance``
(default ``True``) returns the signed distance, negative when the shapes overlap (the
penetration depth with a minus sign).  ``result.normal`` is a unit vector pointing from ``o1`` to
``o2``, in penetration too (it is then the direction that separates ``o2`` from ``o1``);
``getNearestPoint1()`` lies on ``o1``, ``getNearestPoint2()`` on ``o2`` and
``p2 = p1 + d · normal`` in both regimes.  Passing the obstacle first therefore gives the normal
of docs/design.md §2 directly.  Known limitations of coal 3.0.3, found by comparing with the
closed form:

* sphere vs cylinder, sphere centre *inside* the cylinder with a cap nearer than the side: coal
  reports the side-ward (radial) penetration, which is deeper than the true minimal one through
  the cap; :func:`~smoothik.geometry.point_distances` returns the true one (the closed form is
  the reference there);
* exactly degenerate placements (a sphere centre on a cylinder axis inside it): coal may return a
  zero normal; :class:`DistanceQuery` then falls back to the closed-form normal at the observer's
  centre;
* penetrations involving a cylinder with a tight EPA tolerance: at ``epa_tolerance`` 1e-9 or
  1e-8, EPA silently returns depths up to 0.23 m too deep for random overlapping
  capsule/cylinder pairs, or fails and returns ``-DBL_MAX`` with witness points near ``±1e307``
  (about 0.3 % of deep capsule–cylinder pairs).  From 1e-7 up, the depths agree with a
  support-function reference to its accuracy (1e-4 m).  :class:`DistanceQuery` therefore uses
  coal's default 1e-6 and, should a query still fail, retries with 1e-4, then raises
  :class:`~smoothik.errors.GeometryError` rather than return an absurd distance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import coal
import numpy as np
from numpy.typing import ArrayLike

from smoothik.errors import GeometryError, InvalidInput
from smoothik.geometry.base import FloatArray, Obstacle
from smoothik.geometry.batch import point_distances
from smoothik.geometry.checks import finite_scalar, readonly, rotation3, vector3
from smoothik.geometry.shapes import ObserverShape

EPA_RETRY_TOLERANCES = (1e-4,)
"""[m] coal's EPA tolerances tried, in turn, after a failed query."""

ABSURD_DISTANCE = -1e6
"""[m] a signed distance at or below this is a failed query, not a penetration: the primitives
here are at most metres across (coal returns -DBL_MAX when EPA fails)."""


@dataclass(frozen=True, slots=True)
class Proximity:
    """Signed distance between an obstacle and another shape (docs/design.md §2).

    Attributes:
        distance: signed distance [m], negative when penetrating.
        normal: (3,) unit normal from the obstacle toward the other shape.
        point_obstacle: (3,) witness point [m] on the obstacle (world frame).
        point_other: (3,) witness point [m] on the other shape (world frame);
            ``point_other ≈ point_obstacle + distance · normal``.
    """

    distance: float
    normal: FloatArray
    point_obstacle: FloatArray
    point_other: FloatArray


class DistanceQuery:
    """A reusable ``coal`` distance query (owns one request/result pair; not thread-safe).

    Args:
        gjk_tolerance: tolerance [m] of coal's GJK (separated shapes without a closed form in
            coal), ``> 0``.
        epa_tolerance: tolerance [m] of coal's EPA (overlapping shapes), ``> 0``.  Keep it
            ``>= 1e-7``: tighter, coal 3.0.3 gives wrong depths for cylinder pairs (see the
            module docstring).
    """

    def __init__(self, gjk_tolerance: float = 1e-9, epa_tolerance: float = 1e-6) -> None:
        self.request = coal.DistanceRequest()
        self.request.enable_signed_distance = True
        self.request.gjk_tolerance = finite_scalar(
            gjk_tolerance, "gjk_tolerance", minimum=0.0, strict=True
        )
        self.request.epa_tolerance = finite_scalar(
            epa_tolerance, "epa_tolerance", minimum=0.0, strict=True
        )
        self.result = coal.DistanceResult()
        # Looser EPA tolerances for the retries (see the module docstring: coal's EPA can fail
        # on deep penetrations at 1e-9 and return -DBL_MAX).
        self._retries = []
        for tol in EPA_RETRY_TOLERANCES:
            if tol > self.request.epa_tolerance:
                retry = coal.DistanceRequest()
                retry.enable_signed_distance = True
                retry.gjk_tolerance = self.request.gjk_tolerance
                retry.epa_tolerance = tol
                self._retries.append(retry)
        #: The EPA tolerances tried in turn [m] (the request's, then the retries').
        self.epa_tolerances: tuple[float, ...] = tuple(
            r.epa_tolerance for r in (self.request, *self._retries))

    def shape_distance(
        self,
        obstacle: Obstacle,
        shape: ObserverShape,
        rotation: ArrayLike,
        translation: ArrayLike,
    ) -> Proximity:
        """Signed distance from ``obstacle`` to ``shape`` placed by a link pose.

        Args:
            obstacle: world-frame obstacle (passed FIRST to ``coal.distance``).
            shape: observer primitive, coordinates in the link frame.
            rotation: (3, 3) link orientation in the world (orthonormal, to 1e-6).
            translation: (3,) link origin in the world [m].

        Returns:
            ``coal``'s signed distance [m], normal (obstacle → shape) and witness points [m].

        Raises:
            InvalidInput: a wrong obstacle, shape, rotation or translation.
            GeometryError: coal failed at every EPA tolerance tried.
        """
        if not isinstance(obstacle, Obstacle):
            raise InvalidInput("obstacle", obstacle, "a Sphere, Capsule, Cylinder or HalfSpace")
        if not isinstance(shape, ObserverShape):
            raise InvalidInput("shape", shape, "a Sphere, Capsule or Cylinder")
        return self.placed_distance(obstacle, shape, rotation3(rotation, "rotation"),
                                    vector3(translation, "translation"))

    def placed_distance(self, obstacle: Obstacle, shape: ObserverShape, R: FloatArray,
                        t: FloatArray) -> Proximity:
        """:meth:`shape_distance` without its validation, for the hot path: ``R`` a (3, 3)
        rotation and ``t`` a (3,) translation [m] already float64 (a frame's placement
        read from Pinocchio), ``obstacle`` and ``shape`` already checked.  The same answer.
        """
        return self.distance_at(obstacle, shape, self.placement_of(shape, R, t), R, t)

    @staticmethod
    def placement_of(shape: ObserverShape, R: FloatArray, t: FloatArray) -> coal.Transform3s:
        """coal's placement of ``shape`` on a link at rotation ``R`` (3, 3) and translation
        ``t`` (3,) [m]: made once per observer, for all the obstacles it is measured to."""
        Rl, tl = shape.coal_frame()
        # R Rl and R tl + t, each sum left to right: the compiled core composes the placement
        # with the same arithmetic (src/core/coal_shapes.cpp), where a matrix product's order
        # is BLAS's.
        rotation = R[:, 0:1] * Rl[0] + R[:, 1:2] * Rl[1] + R[:, 2:3] * Rl[2]
        return coal.Transform3s(rotation, R[:, 0] * tl[0] + R[:, 1] * tl[1] + R[:, 2] * tl[2] + t)

    def distance_at(self, obstacle: Obstacle, shape: ObserverShape,
                    tf_shape: coal.Transform3s, R: FloatArray, t: FloatArray) -> Proximity:
        """:meth:`placed_distance` with the shape's coal placement ``tf_shape`` already made
        (:meth:`placement_of` of ``R``, ``t``)."""
        g_obs, tf_obs = obstacle.to_coal()
        g_shape = shape.to_coal()[0]
        res = self.result
        tried: list[float] = []
        for request in (self.request, *self._retries):
            res.clear()
            d = float(coal.distance(g_obs, tf_obs, g_shape, tf_shape, request, res))
            p1 = res.getNearestPoint1()  # a new float64 array (eigenpy copies the point)
            tried.append(request.epa_tolerance)
            # A failed EPA gives -DBL_MAX and witness points ~1e307 (their sum overflows), or
            # NaN: retry looser.
            if d > ABSURD_DISTANCE and math.isfinite(d + p1[0] + p1[1] + p1[2]):
                break
        else:
            raise GeometryError(
                f"coal returned a distance of {d!r} m between {obstacle!r} and {shape!r} "
                f"(EPA tolerances tried: {', '.join(f'{t:g}' for t in tried)})"
            )
        normal = np.array(res.normal)  # a copy: res.normal is a view of the result's own
        nx, ny, nz = normal.tolist()
        norm = math.sqrt(nx * nx + ny * ny + nz * nz)  # left to right, as the compiled core
        if norm < 0.5:  # degenerate placement: coal gives no direction
            centre = R @ shape.center + t
            normal = np.array(point_distances(obstacle, centre).normal[0])
        elif norm != 1.0:
            normal /= norm
        return Proximity(d, readonly(normal), readonly(p1), readonly(res.getNearestPoint2()))


#: coal_parameters' kind codes (src/core/coal_shapes.cpp).
_COAL_KINDS = {"Sphere": 0, "Capsule": 1, "Cylinder": 2, "Halfspace": 3}


def coal_parameters(shape: Obstacle | ObserverShape) -> tuple[int, float, float, FloatArray,
                                                              FloatArray, FloatArray] | None:
    """What the compiled core needs to build the coal geometry ``shape.to_coal()`` queries:
    ``(kind, radius [m], half length [m], plane (4,), rotation (3, 3), translation (3,) [m])``,
    each read back from the coal objects (the very values coal holds), kind 0 sphere,
    1 capsule, 2 cylinder, 3 half-space (``plane`` its ``n`` and ``d``).  None for a geometry
    of another kind."""
    geometry, placement = shape.to_coal()
    kind = _COAL_KINDS.get(type(geometry).__name__)
    if kind is None:
        return None
    radius = float(getattr(geometry, "radius", 0.0))
    half_length = float(getattr(geometry, "halfLength", 0.0))
    plane = np.zeros(4)
    if kind == 3:
        plane[:3] = np.array(geometry.n, dtype=np.float64)
        plane[3] = float(geometry.d)
    return (kind, radius, half_length, plane,
            np.array(placement.getRotation(), dtype=np.float64),
            np.array(placement.getTranslation(), dtype=np.float64))


def packed_coal_parameters(shapes: Sequence[Obstacle | ObserverShape]
                           ) -> tuple[np.ndarray, ...] | None:
    """:func:`coal_parameters` of ``shapes`` as the compiled core reads them: kinds (M,),
    radius and half length (M, 2) [m], planes (M, 4), rotations (M, 3, 3) and translations
    (M, 3) [m], read-only; None when one of them is of a kind coal_parameters does not know."""
    params = [coal_parameters(s) for s in shapes]
    rows = [p for p in params if p is not None]
    if len(rows) != len(params):
        return None
    arrays = (np.array([p[0] for p in rows], dtype=np.int64).reshape(-1),
              np.array([[p[1], p[2]] for p in rows], dtype=np.float64).reshape(-1, 2),
              np.array([p[3] for p in rows], dtype=np.float64).reshape(-1, 4),
              np.array([p[4] for p in rows], dtype=np.float64).reshape(-1, 3, 3),
              np.array([p[5] for p in rows], dtype=np.float64).reshape(-1, 3))
    for a in arrays:
        a.setflags(write=False)
    return arrays


def shape_distance(
    obstacle: Obstacle, shape: ObserverShape, rotation: ArrayLike, translation: ArrayLike
) -> Proximity:
    """One-shot :meth:`DistanceQuery.shape_distance` (creates its own query)."""
    return DistanceQuery().shape_distance(obstacle, shape, rotation, translation)


__all__ = ["DistanceQuery", "Proximity", "coal_parameters", "packed_coal_parameters",
           "shape_distance"]
