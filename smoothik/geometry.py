"""Obstacle and observer primitives, and their signed distances (docs/design.md §2).

Primitives
----------
Obstacles are :class:`Sphere`, :class:`Capsule` (a segment with a radius; radius 0 is a bare
segment), :class:`Cylinder` (solid, finite) and :class:`HalfSpace` (the paper's "half-plane",
the set ``{x : normal·x ≤ offset}``).  Each carries ``zone``, the thickness ``D`` [m] of its
smooth collision zone (docs/design.md §3).  Observers are spheres, capsules and cylinders whose
coordinates are expressed in a link frame (their ``zone`` is unused).  Every length is in metres.
Shapes are frozen; an obstacle is moved by building a moved copy (:meth:`Sphere.translated`,
:func:`moving`).

Distances
---------
Every distance is *signed*: ``d > 0`` is a clearance, ``d < 0`` a penetration depth.  The unit
normal ``n`` points FROM the obstacle TOWARD the other body, i.e. it is the direction that pushes
the other body out, also when it penetrates.

* :func:`point_distances` is a closed form, vectorised over points, for the four obstacle types.
  Sphere observers use it on the hot path (``point_distances(obstacle, centres).distance −
  radius``, see :func:`sphere_distances`): for a convex obstacle, the signed distance of a ball of
  radius ``r`` is exactly the signed distance of its centre minus ``r``, with the same normal.
* :func:`shape_distance` / :class:`DistanceQuery` call ``coal.distance`` (obstacle first) for any
  observer shape.

coal 3.0.3 conventions (verified in ``tests/test_geometry.py``)
---------------------------------------------------------------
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
  the cap; :func:`point_distances` returns the true one (the closed form is the reference there);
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
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TypeAlias

import coal
import numpy as np
from numpy.typing import ArrayLike, NDArray

from smoothik.errors import GeometryError, InvalidInput

if TYPE_CHECKING:  # typing.Self is Python >= 3.11; the project supports 3.10
    from typing_extensions import Self

FloatArray: TypeAlias = NDArray[np.float64]

_MIN_SEGMENT_LENGTH = 1e-12  # [m] shorter segments are points (1/length² would overflow)
_MIN_DIRECTION_NORM = 1e-12  # [m] a normal/axis shorter than this is rejected as zero
_ROTATION_TOL = 1e-6
_EPA_RETRY_TOLERANCES = (1e-4,)  # [m] coal's EPA tolerances tried after a failed query
# [m] a signed distance at or below this is a failed query, not a penetration: coal's primitives
# here are at most metres across (it returns -DBL_MAX when EPA fails).
_ABSURD_DISTANCE = -1e6


# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------


def _readonly(arr: FloatArray) -> FloatArray:
    arr.setflags(write=False)
    return arr


def _vec3(value: Any, name: str) -> FloatArray:
    """A finite float64 3-vector (a fresh read-only copy), else :class:`InvalidInput`."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInput(name, value, "a vector of 3 finite numbers [m]") from None
    if arr.shape != (3,):
        raise InvalidInput(name, value, "a vector of 3 finite numbers [m]")
    if not np.isfinite(arr).all():
        raise InvalidInput(name, value, "finite values (no NaN or inf)")
    return _readonly(arr)


def _unit3(value: Any, name: str) -> FloatArray:
    arr = np.array(_vec3(value, name))
    norm = float(np.linalg.norm(arr))
    if norm < _MIN_DIRECTION_NORM:
        raise InvalidInput(name, value, "a non-zero direction vector")
    return _readonly(arr / norm)


def _scalar(
    value: Any, name: str, *, minimum: float | None, strict: bool = False, unit: str = "m"
) -> float:
    if minimum is None:
        expected = f"a finite number [{unit}]"
    else:
        expected = f"a finite number {'>' if strict else '>='} {minimum:g} [{unit}]"
    if isinstance(value, bool):
        raise InvalidInput(name, value, expected)
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidInput(name, value, expected) from None
    if not np.isfinite(x):
        raise InvalidInput(name, value, expected)
    if minimum is not None and (x <= minimum if strict else x < minimum):
        raise InvalidInput(name, value, expected)
    return x


def _points(value: Any, name: str = "points") -> FloatArray:
    """An ``(N, 3)`` finite float64 array (no copy when already one); a ``(3,)`` is one point."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInput(name, value, "an (N, 3) array of finite positions [m]") from None
    if arr.ndim == 1 and arr.shape == (3,):
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InvalidInput(name, value, "an (N, 3) array of finite positions [m]")
    if not np.isfinite(arr).all():
        raise InvalidInput(name, value, "finite values (no NaN or inf)")
    return arr


def _rotation(value: Any, name: str) -> FloatArray:
    try:
        R = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInput(name, value, "a 3×3 rotation matrix") from None
    if R.shape != (3, 3) or not np.isfinite(R).all():
        raise InvalidInput(name, value, "a finite 3×3 rotation matrix")
    if np.abs(R.T @ R - np.eye(3)).max() > _ROTATION_TOL or np.linalg.det(R) < 0:
        raise InvalidInput(name, value, "an orthonormal matrix with determinant +1")
    return R


def _perpendicular(u: FloatArray) -> FloatArray:
    """A deterministic unit vector perpendicular to the unit vector ``u``.

    The world axis least aligned with ``u`` (first one on ties), made orthogonal to ``u``.
    """
    e = np.zeros(3)
    e[int(np.argmin(np.abs(u)))] = 1.0
    p = e - float(e @ u) * u
    return _readonly(p / np.linalg.norm(p))


def _rotation_z_to(u: FloatArray) -> FloatArray:
    """The rotation taking the local z axis onto the unit vector ``u`` (Rodrigues, minimal)."""
    c = float(u[2])
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    v = np.array([-u[1], u[0], 0.0])  # z × u
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + K + (K @ K) / (1.0 + c)


_X_AXIS = _readonly(np.array([1.0, 0.0, 0.0]))  # fallback normal at a sphere's centre


class _ValueEquality:
    """Equality and hash by type and field values (fields may be numpy arrays)."""

    def _key(self) -> tuple[Any, ...]:
        raise NotImplementedError

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self):
            return NotImplemented
        mine, theirs = self._key(), other._key()
        return all(np.array_equal(a, b) for a, b in zip(mine, theirs, strict=True))

    def __hash__(self) -> int:
        parts = tuple(np.asarray(v, dtype=np.float64).tobytes() for v in self._key())
        return hash((type(self).__name__, parts))


# --------------------------------------------------------------------------------------------
# primitives
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Sphere(_ValueEquality):
    """A solid sphere (docs/design.md §2).

    Parameters
    ----------
    center : array_like, shape (3,)
        Centre [m] (world frame for an obstacle, link frame for an observer).
    radius : float
        Radius [m], ``>= 0`` (0 is a point).
    zone : float
        Thickness ``D`` [m] of the smooth collision zone, ``> 0`` (obstacles only).
    """

    center: FloatArray
    radius: float
    zone: float = 0.05
    _coal: tuple[Any, Any] = field(init=False, repr=False, compare=False)

    if TYPE_CHECKING:  # the generated __init__, typed for callers (accepts array-likes)

        def __init__(self, center: ArrayLike, radius: float, zone: float = 0.05) -> None: ...

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec3(self.center, "Sphere.center"))
        object.__setattr__(
            self, "radius", _scalar(self.radius, "Sphere.radius", minimum=0.0, strict=False)
        )
        object.__setattr__(
            self, "zone", _scalar(self.zone, "Sphere.zone", minimum=0.0, strict=True)
        )
        geom = coal.Sphere(self.radius)
        object.__setattr__(self, "_coal", (geom, coal.Transform3s(np.eye(3), self.center)))

    def _key(self) -> tuple[Any, ...]:
        return (self.center, self.radius, self.zone)

    def translated(self, offset: ArrayLike) -> Self:
        """A copy moved by ``offset`` [m]."""
        v = _vec3(offset, "offset")
        return type(self)(self.center + v, self.radius, self.zone)

    def to_coal(self) -> tuple[coal.CollisionGeometry, coal.Transform3s]:
        """The cached ``coal`` geometry and its placement (shared: do not mutate)."""
        return self._coal


@dataclass(frozen=True, eq=False)
class Capsule(_ValueEquality):
    """The set of points within ``radius`` of the segment ``a → b`` (docs/design.md §2).

    Parameters
    ----------
    a, b : array_like, shape (3,)
        Segment end points [m]; ``a == b`` is allowed (the capsule is then a sphere).
    radius : float
        Radius [m], ``>= 0``; 0 is a bare line segment (its distance is then never negative).
    zone : float
        Thickness ``D`` [m] of the smooth collision zone, ``> 0`` (obstacles only).
    """

    a: FloatArray
    b: FloatArray
    radius: float
    zone: float = 0.05
    _coal: tuple[Any, Any] = field(init=False, repr=False, compare=False)
    _axis: FloatArray = field(init=False, repr=False, compare=False)
    _length2: float = field(init=False, repr=False, compare=False)
    _perp: FloatArray = field(init=False, repr=False, compare=False)

    if TYPE_CHECKING:  # the generated __init__, typed for callers (accepts array-likes)

        def __init__(
            self, a: ArrayLike, b: ArrayLike, radius: float, zone: float = 0.05
        ) -> None: ...

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", _vec3(self.a, "Capsule.a"))
        object.__setattr__(self, "b", _vec3(self.b, "Capsule.b"))
        object.__setattr__(
            self, "radius", _scalar(self.radius, "Capsule.radius", minimum=0.0, strict=False)
        )
        object.__setattr__(
            self, "zone", _scalar(self.zone, "Capsule.zone", minimum=0.0, strict=True)
        )
        ab = self.b - self.a
        length = float(np.linalg.norm(ab))
        if length < _MIN_SEGMENT_LENGTH:
            length = 0.0  # a (numerically) zero-length segment is a point: the capsule a sphere
        unit = ab / length if length > 0.0 else np.array([0.0, 0.0, 1.0])
        object.__setattr__(self, "_axis", _readonly(ab))
        object.__setattr__(self, "_length2", length * length)
        object.__setattr__(self, "_perp", _perpendicular(unit) if length > 0.0 else _X_AXIS)
        geom = coal.Capsule(self.radius, length)
        tf = coal.Transform3s(_rotation_z_to(unit), 0.5 * (self.a + self.b))
        object.__setattr__(self, "_coal", (geom, tf))

    def _key(self) -> tuple[Any, ...]:
        return (self.a, self.b, self.radius, self.zone)

    def translated(self, offset: ArrayLike) -> Self:
        """A copy moved by ``offset`` [m]."""
        v = _vec3(offset, "offset")
        return type(self)(self.a + v, self.b + v, self.radius, self.zone)

    def to_coal(self) -> tuple[coal.CollisionGeometry, coal.Transform3s]:
        """The cached ``coal.Capsule`` (local z, full length ``|b − a|``) and its placement."""
        return self._coal


@dataclass(frozen=True, eq=False)
class Cylinder(_ValueEquality):
    """A solid finite cylinder (docs/design.md §2).

    Parameters
    ----------
    center : array_like, shape (3,)
        Centre of the axis segment [m].
    axis : array_like, shape (3,)
        Axis direction (normalised on construction; must be non-zero).
    radius : float
        Radius [m], ``>= 0``.
    length : float
        Full length [m] along ``axis``, ``> 0``.
    zone : float
        Thickness ``D`` [m] of the smooth collision zone, ``> 0`` (obstacles only).
    """

    center: FloatArray
    axis: FloatArray
    radius: float
    length: float
    zone: float = 0.05
    _coal: tuple[Any, Any] = field(init=False, repr=False, compare=False)
    _perp: FloatArray = field(init=False, repr=False, compare=False)

    if TYPE_CHECKING:  # the generated __init__, typed for callers (accepts array-likes)

        def __init__(
            self,
            center: ArrayLike,
            axis: ArrayLike,
            radius: float,
            length: float,
            zone: float = 0.05,
        ) -> None: ...

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", _vec3(self.center, "Cylinder.center"))
        object.__setattr__(self, "axis", _unit3(self.axis, "Cylinder.axis"))
        object.__setattr__(
            self, "radius", _scalar(self.radius, "Cylinder.radius", minimum=0.0, strict=False)
        )
        object.__setattr__(
            self, "length", _scalar(self.length, "Cylinder.length", minimum=0.0, strict=True)
        )
        object.__setattr__(
            self, "zone", _scalar(self.zone, "Cylinder.zone", minimum=0.0, strict=True)
        )
        object.__setattr__(self, "_perp", _perpendicular(self.axis))
        geom = coal.Cylinder(self.radius, self.length)
        tf = coal.Transform3s(_rotation_z_to(self.axis), self.center)
        object.__setattr__(self, "_coal", (geom, tf))

    def _key(self) -> tuple[Any, ...]:
        return (self.center, self.axis, self.radius, self.length, self.zone)

    def translated(self, offset: ArrayLike) -> Self:
        """A copy moved by ``offset`` [m]."""
        v = _vec3(offset, "offset")
        return type(self)(self.center + v, self.axis, self.radius, self.length, self.zone)

    def to_coal(self) -> tuple[coal.CollisionGeometry, coal.Transform3s]:
        """The cached ``coal.Cylinder`` (local z, full length) and its placement."""
        return self._coal


@dataclass(frozen=True, eq=False)
class HalfSpace(_ValueEquality):
    """The obstacle ``{x : normal·x ≤ offset}`` (the paper's half-plane, docs/design.md §2).

    Parameters
    ----------
    normal : array_like, shape (3,)
        Outward normal (normalised on construction; ``offset`` is *not* rescaled, it is the
        signed distance [m] of the boundary plane from the origin along the unit normal).
    offset : float
        Plane offset [m].
    zone : float
        Thickness ``D`` [m] of the smooth collision zone, ``> 0``.
    """

    normal: FloatArray
    offset: float
    zone: float = 0.05
    _coal: tuple[Any, Any] = field(init=False, repr=False, compare=False)

    if TYPE_CHECKING:  # the generated __init__, typed for callers (accepts array-likes)

        def __init__(self, normal: ArrayLike, offset: float, zone: float = 0.05) -> None: ...

    def __post_init__(self) -> None:
        object.__setattr__(self, "normal", _unit3(self.normal, "HalfSpace.normal"))
        object.__setattr__(
            self,
            "offset",
            _scalar(self.offset, "HalfSpace.offset", minimum=None),
        )
        object.__setattr__(
            self, "zone", _scalar(self.zone, "HalfSpace.zone", minimum=0.0, strict=True)
        )
        geom = coal.Halfspace(np.array(self.normal), self.offset)
        object.__setattr__(self, "_coal", (geom, coal.Transform3s()))

    def _key(self) -> tuple[Any, ...]:
        return (self.normal, self.offset, self.zone)

    def translated(self, offset: ArrayLike) -> Self:
        """A copy moved by ``offset`` [m]: ``{x : n·(x − offset) ≤ self.offset}``."""
        v = _vec3(offset, "offset")
        return type(self)(self.normal, self.offset + float(self.normal @ v), self.zone)

    def to_coal(self) -> tuple[coal.CollisionGeometry, coal.Transform3s]:
        """The cached ``coal.Halfspace(n, d)`` (``n·x ≤ d``) and the identity placement."""
        return self._coal


Obstacle: TypeAlias = Sphere | Capsule | Cylinder | HalfSpace
"""Any obstacle primitive (world frame)."""

ObserverShape: TypeAlias = Sphere | Capsule | Cylinder
"""Any observer primitive (link frame; ``zone`` unused)."""

_OBSTACLE_TYPES = (Sphere, Capsule, Cylinder, HalfSpace)
_OBSERVER_TYPES = (Sphere, Capsule, Cylinder)


@dataclass(frozen=True)
class MovingObstacle:
    """An obstacle translated along a trajectory (docs/design.md §2: obstacles can move).

    ``trajectory(t)`` is the translation [m] of ``shape`` at time ``t`` [s].
    """

    shape: Obstacle
    trajectory: Callable[[float], ArrayLike]

    def __post_init__(self) -> None:
        if not isinstance(self.shape, _OBSTACLE_TYPES):
            raise InvalidInput("shape", self.shape, "a Sphere, Capsule, Cylinder or HalfSpace")
        if not callable(self.trajectory):
            raise InvalidInput("trajectory", self.trajectory, "a callable t [s] -> offset [m]")

    def at(self, t: float) -> Obstacle:
        """The obstacle at time ``t`` [s]: ``shape.translated(trajectory(t))``."""
        t = _scalar(t, "t", minimum=None, unit="s")
        offset = self.trajectory(t)
        return self.shape.translated(_vec3(offset, "trajectory(t)"))


def moving(shape: Obstacle, trajectory: Callable[[float], ArrayLike]) -> MovingObstacle:
    """Attach a trajectory ``t [s] -> translation [m]`` to an obstacle."""
    return MovingObstacle(shape, trajectory)


def obstacle_displacement(before: Obstacle, after: Obstacle) -> FloatArray:
    """Translation [m] from ``before`` to ``after``, the same obstacle moved.

    Read off a reference point (centre, capsule end ``a``); for a half-space only the part
    along its normal is defined, and returned.  Raises :class:`InvalidInput` when the two are
    not the same kind of obstacle.
    """
    if type(before) is not type(after):
        raise InvalidInput("after", after, f"the same kind of obstacle as {before!r}")
    if isinstance(before, HalfSpace):
        assert isinstance(after, HalfSpace)
        return (after.offset - before.offset) * before.normal
    if isinstance(before, Capsule):
        assert isinstance(after, Capsule)
        return np.asarray(after.a - before.a, dtype=np.float64)
    return np.asarray(after.center - before.center, dtype=np.float64)  # type: ignore[union-attr]


# --------------------------------------------------------------------------------------------
# closed-form point distances
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class PointProximity:
    """Signed distances of points to one obstacle (docs/design.md §2).

    Attributes
    ----------
    distance : ndarray, shape (N,)
        Signed distance [m], negative inside the obstacle.
    normal : ndarray, shape (N, 3)
        Unit normal from the obstacle toward the point (outward, also inside).
    closest : ndarray, shape (N, 3)
        Nearest point [m] on the obstacle's surface: ``points − distance · normal``.
    """

    distance: FloatArray
    normal: FloatArray
    closest: FloatArray


def _unit_rows(v: FloatArray, fallback: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Row norms of ``v`` (N, 3) and the rows normalised (``fallback`` where a row is zero)."""
    r = np.hypot(np.hypot(v[:, 0], v[:, 1]), v[:, 2])
    if r.min(initial=np.inf) > 0.0:
        return r, v / r[:, None]
    ok = r > 0.0
    u = np.where(ok[:, None], v / np.where(ok, r, 1.0)[:, None], fallback)
    return r, u


# Each kernel returns (distance (N,), normal (N, 3)) for points (N, 3), without validation.


def _sphere_points(s: Sphere, p: FloatArray) -> tuple[FloatArray, FloatArray]:
    r, n = _unit_rows(p - s.center, _X_AXIS)
    return r - s.radius, n


def _capsule_points(c: Capsule, p: FloatArray) -> tuple[FloatArray, FloatArray]:
    w = p - c.a
    if c._length2 > 0.0:
        t = np.minimum(np.maximum((w @ c._axis) * (1.0 / c._length2), 0.0), 1.0)
        w = w - t[:, None] * c._axis  # point minus its projection on the segment
    r, n = _unit_rows(w, c._perp)
    return r - c.radius, n


def _cylinder_points(c: Cylinder, p: FloatArray) -> tuple[FloatArray, FloatArray]:
    u = c.axis
    w = p - c.center
    z = w @ u
    rho, ur = _unit_rows(w - z[:, None] * u, c._perp)
    e_r = rho - c.radius
    e_z = np.abs(z) - 0.5 * c.length
    cap = np.where(z >= 0.0, 1.0, -1.0)[:, None] * u  # outward normal of the nearer cap
    d = np.maximum(e_r, e_z)
    n = np.where((e_r >= e_z)[:, None], ur, cap)  # the side wins ties (as coal does)
    edge = np.minimum(e_r, e_z) > 0.0  # outside both the side and the cap planes
    if edge.any():
        d_edge = np.hypot(e_r, e_z)
        n_edge = (e_r[:, None] * ur + e_z[:, None] * cap) / np.where(edge, d_edge, 1.0)[:, None]
        d = np.where(edge, d_edge, d)
        n = np.where(edge[:, None], n_edge, n)
    return d, n


def _halfspace_points(h: HalfSpace, p: FloatArray) -> tuple[FloatArray, FloatArray]:
    d = p @ h.normal - h.offset
    return d, np.broadcast_to(h.normal, p.shape)


_Kernel: TypeAlias = Callable[[Any, FloatArray], tuple[FloatArray, FloatArray]]

_KERNELS: dict[type, _Kernel] = {
    Sphere: _sphere_points,
    Capsule: _capsule_points,
    Cylinder: _cylinder_points,
    HalfSpace: _halfspace_points,
}


def _kernel(obstacle: Any) -> _Kernel:
    try:
        return _KERNELS[type(obstacle)]
    except KeyError:
        raise InvalidInput(
            "obstacle",
            obstacle,
            "a Sphere, Capsule, Cylinder or HalfSpace (use .at(t) for a MovingObstacle)",
        ) from None


def point_distances(obstacle: Obstacle, points: ArrayLike) -> PointProximity:
    """Closed-form signed distances of points to an obstacle (docs/design.md §2).

    Vectorised over the points (no Python loop).  Inside the obstacle the distance is negative
    and the normal still points outward (the direction that pushes the point out):

    * sphere: ``|p − c| − R``; at the centre the normal is ``+x``;
    * capsule: distance to the segment minus ``R``; on the segment the normal is a fixed
      perpendicular of the axis (``+x`` when ``a == b``); with ``R = 0`` the distance is ``≥ 0``;
    * cylinder: with radial excess ``e_r = ρ − R`` and axial excess ``e_z = |z| − L/2``, the
      distance is ``hypot(e_r, e_z)`` when both are positive (edge region), else
      ``max(e_r, e_z)`` (inside: the nearer of side and caps; the side wins ties); on the axis
      the radial direction is a fixed perpendicular of the axis;
    * half-space: ``n·p − offset``.

    Parameters
    ----------
    obstacle : Obstacle
        The obstacle (world frame).
    points : array_like, shape (N, 3) or (3,)
        Positions [m] (world frame).

    Returns
    -------
    PointProximity
        ``distance`` (N,) [m], ``normal`` (N, 3), ``closest`` (N, 3) [m].
    """
    kernel = _kernel(obstacle)
    p = _points(points)
    d, n = kernel(obstacle, p)
    n = np.array(n)  # a fresh writable (N, 3) array (the half-space kernel broadcasts)
    return PointProximity(d, n, p - d[:, None] * n)


def sphere_distances(
    obstacles: Sequence[Obstacle], centres: ArrayLike, radii: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Signed distances and normals of N spheres against K obstacles (hot path, docs/design.md §2).

    For a convex obstacle the signed distance of a ball is that of its centre minus its radius,
    with the same normal, so this is exact (``tests/test_geometry.py`` checks it against
    ``coal`` to 1e-9).  Loops over obstacles only, vectorised over spheres.

    Parameters
    ----------
    obstacles : sequence of Obstacle, length K
    centres : array_like, shape (N, 3)
        Sphere centres [m] (world frame).
    radii : array_like, shape (N,) or scalar
        Sphere radii [m], ``>= 0``.

    Returns
    -------
    distance : ndarray, shape (N, K)
        Signed distances [m].
    normal : ndarray, shape (N, K, 3)
        Unit normals from each obstacle toward each sphere.
    """
    p = _points(centres, "centres")
    n_points = p.shape[0]
    try:
        r = np.broadcast_to(np.asarray(radii, dtype=np.float64), (n_points,))
    except (TypeError, ValueError):
        raise InvalidInput("radii", radii, f"{n_points} finite radii >= 0 [m]") from None
    if not (np.isfinite(r).all() and (r >= 0.0).all()):
        raise InvalidInput("radii", radii, f"{n_points} finite radii >= 0 [m]")
    kernels = [_kernel(o) for o in obstacles]
    dist = np.empty((n_points, len(kernels)))
    normal = np.empty((n_points, len(kernels), 3))
    for k, (kernel, obstacle) in enumerate(zip(kernels, obstacles, strict=True)):
        dist[:, k], normal[:, k, :] = kernel(obstacle, p)
    dist -= r[:, None]
    return dist, normal


class ObstacleBatch:
    """Obstacles packed by type for batched distance queries (the per-update hot path).

    Built once per update from the update's obstacles; :meth:`sphere_distances` then costs a
    fixed number of numpy calls per obstacle *type*, whatever the number of obstacles — no
    Python loop over observer–obstacle pairs.  Results are in the order of ``obstacles``.
    """

    __slots__ = ("obstacles", "zones", "_groups")

    def __init__(self, obstacles: Sequence[Obstacle]) -> None:
        self.obstacles = tuple(obstacles)
        for o in self.obstacles:
            _kernel(o)  # validates the type
        self.zones = np.array([o.zone for o in self.obstacles], dtype=np.float64)
        self.zones.setflags(write=False)  # shared by every update that reuses the batch
        groups: list[tuple[np.ndarray, Callable[..., tuple[FloatArray, FloatArray]], tuple]] = []
        for kind, packer in _PACKERS.items():
            idx = [k for k, o in enumerate(self.obstacles) if type(o) is kind]
            if idx:
                batch_kernel, params = packer([self.obstacles[k] for k in idx])
                groups.append((np.array(idx), batch_kernel, params))
        self._groups = groups

    def __len__(self) -> int:
        return len(self.obstacles)

    def sphere_distances(self, centres: FloatArray, radii: FloatArray | float = 0.0
                         ) -> tuple[FloatArray, FloatArray]:
        """Signed distances (N, K) [m] and unit normals (N, K, 3) of N balls (no validation:
        ``centres`` is a finite (N, 3) array, ``radii`` ≥ 0)."""
        n_points = centres.shape[0]
        dist = np.empty((n_points, len(self.obstacles)))
        normal = np.empty((n_points, len(self.obstacles), 3))
        for idx, batch_kernel, params in self._groups:
            d, nrm = batch_kernel(centres, *params)
            dist[:, idx] = d
            normal[:, idx] = nrm
        dist -= np.asarray(radii, dtype=np.float64).reshape(-1, 1) if np.ndim(radii) else radii
        return dist, normal


def _unit_last(v: FloatArray, fallback: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Norms over the last axis of ``v`` (N, K, 3) and the normalised vectors (``fallback``
    (K, 3) where a vector is zero)."""
    r = np.sqrt(np.einsum("nki,nki->nk", v, v))
    if r.min(initial=np.inf) > 0.0:
        return r, v / r[..., None]
    ok = r > 0.0
    u = np.where(ok[..., None], v / np.where(ok, r, 1.0)[..., None], fallback[None])
    return r, u


def _pack_spheres(items: list[Sphere]) -> tuple[Callable[..., Any], tuple]:
    centre = np.array([s.center for s in items])
    radius = np.array([s.radius for s in items])
    fallback = np.broadcast_to(_X_AXIS, centre.shape)
    return _batch_spheres, (centre, radius, fallback)


def _batch_spheres(p: FloatArray, centre: FloatArray, radius: FloatArray,
                   fallback: FloatArray) -> tuple[FloatArray, FloatArray]:
    r, n = _unit_last(p[:, None, :] - centre[None], fallback)
    return r - radius, n


def _pack_capsules(items: list[Capsule]) -> tuple[Callable[..., Any], tuple]:
    a = np.array([c.a for c in items])
    axis = np.array([c._axis for c in items])
    inv_len2 = np.array([1.0 / c._length2 if c._length2 > 0.0 else 0.0 for c in items])
    radius = np.array([c.radius for c in items])
    perp = np.array([c._perp for c in items])
    return _batch_capsules, (a, axis, inv_len2, radius, perp)


def _batch_capsules(p: FloatArray, a: FloatArray, axis: FloatArray, inv_len2: FloatArray,
                    radius: FloatArray, perp: FloatArray) -> tuple[FloatArray, FloatArray]:
    w = p[:, None, :] - a[None]
    t = np.clip(np.einsum("nki,ki->nk", w, axis) * inv_len2, 0.0, 1.0)
    w -= t[..., None] * axis[None]  # point minus its projection on the segment
    r, n = _unit_last(w, perp)
    return r - radius, n


def _pack_cylinders(items: list[Cylinder]) -> tuple[Callable[..., Any], tuple]:
    centre = np.array([c.center for c in items])
    axis = np.array([c.axis for c in items])
    radius = np.array([c.radius for c in items])
    half = np.array([0.5 * c.length for c in items])
    perp = np.array([c._perp for c in items])
    return _batch_cylinders, (centre, axis, radius, half, perp)


def _batch_cylinders(p: FloatArray, centre: FloatArray, axis: FloatArray, radius: FloatArray,
                     half: FloatArray, perp: FloatArray) -> tuple[FloatArray, FloatArray]:
    # Same branches as the single-obstacle kernel ``_cylinder_points``.
    w = p[:, None, :] - centre[None]
    z = np.einsum("nki,ki->nk", w, axis)
    rho, ur = _unit_last(w - z[..., None] * axis[None], perp)
    e_r = rho - radius
    e_z = np.abs(z) - half
    cap = np.where(z >= 0.0, 1.0, -1.0)[..., None] * axis[None]
    d = np.maximum(e_r, e_z)
    n = np.where((e_r >= e_z)[..., None], ur, cap)
    edge = np.minimum(e_r, e_z) > 0.0
    if edge.any():
        d_edge = np.hypot(e_r, e_z)
        n_edge = (e_r[..., None] * ur + e_z[..., None] * cap) / np.where(edge, d_edge,
                                                                         1.0)[..., None]
        d = np.where(edge, d_edge, d)
        n = np.where(edge[..., None], n_edge, n)
    return d, n


def _pack_halfspaces(items: list[HalfSpace]) -> tuple[Callable[..., Any], tuple]:
    normal = np.array([h.normal for h in items])
    offset = np.array([h.offset for h in items])
    return _batch_halfspaces, (normal, offset)


def _batch_halfspaces(p: FloatArray, normal: FloatArray,
                      offset: FloatArray) -> tuple[FloatArray, FloatArray]:
    return p @ normal.T - offset, np.broadcast_to(normal[None], (p.shape[0],) + normal.shape)


_PACKERS: dict[type, Callable[[Any], tuple[Callable[..., Any], tuple]]] = {
    Sphere: _pack_spheres,
    Capsule: _pack_capsules,
    Cylinder: _pack_cylinders,
    HalfSpace: _pack_halfspaces,
}


# --------------------------------------------------------------------------------------------
# coal distances
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Proximity:
    """Signed distance between an obstacle and another shape (docs/design.md §2).

    Attributes
    ----------
    distance : float
        Signed distance [m], negative when penetrating.
    normal : ndarray, shape (3,)
        Unit normal from the obstacle toward the other shape.
    point_obstacle, point_other : ndarray, shape (3,)
        Witness points [m] on the obstacle and on the other shape (world frame);
        ``point_other ≈ point_obstacle + distance · normal``.
    """

    distance: float
    normal: FloatArray
    point_obstacle: FloatArray
    point_other: FloatArray


def _shape_centre(shape: ObserverShape) -> FloatArray:
    if isinstance(shape, Capsule):
        return 0.5 * (shape.a + shape.b)
    return shape.center


class DistanceQuery:
    """A reusable ``coal`` distance query (owns one request/result pair; not thread-safe).

    Parameters
    ----------
    gjk_tolerance : float
        Tolerance [m] of coal's GJK (separated shapes without a closed form in coal).
    epa_tolerance : float
        Tolerance [m] of coal's EPA (overlapping shapes).  Keep it ``>= 1e-7``: tighter, coal
        3.0.3 gives wrong depths for cylinder pairs (see the module docstring).
    """

    def __init__(self, gjk_tolerance: float = 1e-9, epa_tolerance: float = 1e-6) -> None:
        self.request = coal.DistanceRequest()
        self.request.enable_signed_distance = True
        self.request.gjk_tolerance = _scalar(
            gjk_tolerance, "gjk_tolerance", minimum=0.0, strict=True
        )
        self.request.epa_tolerance = _scalar(
            epa_tolerance, "epa_tolerance", minimum=0.0, strict=True
        )
        self.result = coal.DistanceResult()
        # Looser EPA tolerances for the retries (see the module docstring: coal's EPA can fail
        # on deep penetrations at 1e-9 and return -DBL_MAX).
        self._retries = []
        for tol in _EPA_RETRY_TOLERANCES:
            if tol > self.request.epa_tolerance:
                retry = coal.DistanceRequest()
                retry.enable_signed_distance = True
                retry.gjk_tolerance = self.request.gjk_tolerance
                retry.epa_tolerance = tol
                self._retries.append(retry)

    def shape_distance(
        self,
        obstacle: Obstacle,
        shape: ObserverShape,
        rotation: ArrayLike,
        translation: ArrayLike,
    ) -> Proximity:
        """Signed distance from ``obstacle`` to ``shape`` placed by a link pose (docs/design.md §2).

        Parameters
        ----------
        obstacle : Obstacle
            World-frame obstacle (passed FIRST to ``coal.distance``).
        shape : ObserverShape
            Observer primitive, coordinates in the link frame.
        rotation : array_like, shape (3, 3)
            Link orientation in the world (orthonormal, to 1e-6).
        translation : array_like, shape (3,)
            Link origin in the world [m].

        Returns
        -------
        Proximity
            ``coal``'s signed distance [m], normal (obstacle → shape) and witness points [m].
        """
        if not isinstance(obstacle, _OBSTACLE_TYPES):
            raise InvalidInput("obstacle", obstacle, "a Sphere, Capsule, Cylinder or HalfSpace")
        if not isinstance(shape, _OBSERVER_TYPES):
            raise InvalidInput("shape", shape, "a Sphere, Capsule or Cylinder")
        R = _rotation(rotation, "rotation")
        t = _vec3(translation, "translation")
        g_obs, tf_obs = obstacle.to_coal()
        g_shape, tf_local = shape.to_coal()
        tf_shape = coal.Transform3s(R @ tf_local.getRotation(), R @ tf_local.getTranslation() + t)
        res = self.result
        tried: list[float] = []
        for request in (self.request, *self._retries):
            res.clear()
            d = float(coal.distance(g_obs, tf_obs, g_shape, tf_shape, request, res))
            p1 = np.array(res.getNearestPoint1(), dtype=np.float64)
            tried.append(request.epa_tolerance)
            # A failed EPA gives -DBL_MAX and witness points ~1e307 (their sum overflows), or
            # NaN: retry looser.
            if d > _ABSURD_DISTANCE and math.isfinite(d + float(p1.sum())):
                break
        else:
            raise GeometryError(
                f"coal returned a distance of {d!r} m between {obstacle!r} and {shape!r} "
                f"(EPA tolerances tried: {', '.join(f'{t:g}' for t in tried)})"
            )
        normal = np.array(res.normal, dtype=np.float64)
        norm = float(np.linalg.norm(normal))
        if norm < 0.5:  # degenerate placement: coal gives no direction
            centre = R @ _shape_centre(shape) + t
            normal = np.array(point_distances(obstacle, centre).normal[0])
        elif norm != 1.0:
            normal /= norm
        p2 = np.array(res.getNearestPoint2(), dtype=np.float64)
        return Proximity(d, _readonly(normal), _readonly(p1), _readonly(p2))

def shape_distance(
    obstacle: Obstacle, shape: ObserverShape, rotation: ArrayLike, translation: ArrayLike
) -> Proximity:
    """One-shot :meth:`DistanceQuery.shape_distance` (creates its own query; docs/design.md §2)."""
    return DistanceQuery().shape_distance(obstacle, shape, rotation, translation)


__all__ = [
    "Capsule",
    "Cylinder",
    "DistanceQuery",
    "ObstacleBatch",
    "HalfSpace",
    "MovingObstacle",
    "Obstacle",
    "ObserverShape",
    "PointProximity",
    "Proximity",
    "Sphere",
    "moving",
    "obstacle_displacement",
    "point_distances",
    "shape_distance",
    "sphere_distances",
]
