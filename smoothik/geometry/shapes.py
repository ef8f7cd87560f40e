"""The obstacle and observer primitives (docs/design.md §2).

:class:`Sphere`, :class:`Capsule` (a segment with a radius; radius 0 is a bare segment),
:class:`Cylinder` (solid, finite) and :class:`HalfSpace` (the paper's "half-plane", the set
``{x : normal·x ≤ offset}``) are obstacles: each implements the contract of
:class:`~smoothik.geometry.base.Obstacle` (distance kernel, batch packing, coal shape, motion).
Spheres, capsules and cylinders are also observer shapes, with coordinates in a link frame
(their ``zone`` is then unused).  Every length is in metres.  Shapes are frozen; an obstacle is
moved by building a moved copy (:meth:`Obstacle.translated`).

The kernels' closed forms, for a point ``p`` (inside, the distance is negative and the normal
still points outward, the direction that pushes the point out):

* sphere: ``|p − c| − R``; at the centre the normal is ``+x``;
* capsule: distance to the segment minus ``R``; on the segment the normal is a fixed
  perpendicular of the axis (``+x`` when ``a == b``); with ``R = 0`` the distance is ``≥ 0``;
* cylinder: with radial excess ``e_r = ρ − R`` and axial excess ``e_z = |z| − L/2``, the
  distance is ``hypot(e_r, e_z)`` when both are positive (edge region), else ``max(e_r, e_z)``
  (inside: the nearer of side and caps; the side wins ties, as coal does); on the axis the
  radial direction is a fixed perpendicular of the axis;
* half-space: ``n·p − offset``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, TypeAlias

import coal
import numpy as np
from numpy.typing import ArrayLike

from smoothik.geometry.base import FloatArray, Obstacle, Packed, unit_last
from smoothik.geometry.checks import finite_scalar, readonly, unit_vector3, vector3

if TYPE_CHECKING:  # typing.Self is Python >= 3.11; the project supports 3.10
    from typing_extensions import Self

MIN_SEGMENT_LENGTH = 1e-12
"""[m] a capsule segment shorter than this is a point (1/length² would overflow)."""

_X_AXIS = readonly(np.array([1.0, 0.0, 0.0]))  # fallback normal at a sphere's centre


def _perpendicular(u: FloatArray) -> FloatArray:
    """A deterministic unit vector perpendicular to the unit vector ``u``.

    The world axis least aligned with ``u`` (first one on ties), made orthogonal to ``u``.
    """
    e = np.zeros(3)
    e[int(np.argmin(np.abs(u)))] = 1.0
    p = e - float(e @ u) * u
    return readonly(p / np.linalg.norm(p))


def _rotation_z_to(u: FloatArray) -> FloatArray:
    """The rotation taking the local z axis onto the unit vector ``u`` (Rodrigues, minimal)."""
    c = float(u[2])
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    v = np.array([-u[1], u[0], 0.0])  # z × u
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + K + (K @ K) / (1.0 + c)


def _zone(value: Any, owner: str) -> float:
    return finite_scalar(value, f"{owner}.zone", minimum=0.0, strict=True)


def _radius(value: Any, owner: str) -> float:
    return finite_scalar(value, f"{owner}.radius", minimum=0.0, strict=False)


@dataclass(frozen=True, eq=False)
class Sphere(Obstacle):
    """A solid sphere (docs/design.md §2).

    Args:
        center: centre [m], shape (3,) (world frame for an obstacle, link frame for an
            observer).
        radius: radius [m], ``>= 0`` (0 is a point).
        zone: thickness ``D`` [m] of the smooth collision zone, ``> 0`` (obstacles only).
    """

    center: FloatArray
    radius: float
    zone: float = 0.05

    if TYPE_CHECKING:  # the generated __init__, typed for callers (accepts array-likes)

        def __init__(self, center: ArrayLike, radius: float, zone: float = 0.05) -> None: ...

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", vector3(self.center, "Sphere.center"))
        object.__setattr__(self, "radius", _radius(self.radius, "Sphere"))
        object.__setattr__(self, "zone", _zone(self.zone, "Sphere"))

    @classmethod
    def pack(cls, items: Sequence[Self]) -> Packed:
        """Centres (K, 3) [m], radii (K,) [m] and the fallback normals (K, 3)."""
        centre = np.array([s.center for s in items])
        radius = np.array([s.radius for s in items])
        return centre, radius, np.broadcast_to(_X_AXIS, centre.shape)

    @staticmethod
    def kernel(points: FloatArray, packed: Packed) -> tuple[FloatArray, FloatArray]:
        """``|p − c| − R`` and ``(p − c)/|p − c|`` (``+x`` at the centre).

        See :meth:`Obstacle.kernel`.
        """
        centre, radius, fallback = packed
        r, n = unit_last(points[:, None, :] - centre[None], fallback)
        return r - radius, n

    def translated(self, offset: ArrayLike) -> Self:
        """A copy moved by ``offset`` [m]."""
        v = vector3(offset, "offset")
        return type(self)(self.center + v, self.radius, self.zone)

    def displacement_to(self, moved: Self) -> FloatArray:
        """``moved.center − center`` [m]."""
        return np.asarray(moved.center - self.center, dtype=np.float64)

    def coal_shape(self) -> tuple[coal.CollisionGeometry, coal.Transform3s]:
        """A ``coal.Sphere`` placed at the centre."""
        return coal.Sphere(self.radius), coal.Transform3s(np.eye(3), self.center)


@dataclass(frozen=True, eq=False)
class Capsule(Obstacle):
    """The set of points within ``radius`` of the segment ``a → b`` (docs/design.md §2).

    Args:
        a: first end point [m], shape (3,).
        b: second end point [m], shape (3,); ``a == b`` is allowed (a sphere).
        radius: radius [m], ``>= 0``; 0 is a bare segment (its distance is never negative).
        zone: thickness ``D`` [m] of the smooth collision zone, ``> 0`` (obstacles only).
    """

    a: FloatArray
    b: FloatArray
    radius: float
    zone: float = 0.05
    _axis: FloatArray = field(init=False, repr=False, compare=False)
    _length2: float = field(init=False, repr=False, compare=False)
    _perp: FloatArray = field(init=False, repr=False, compare=False)

    if TYPE_CHECKING:  # the generated __init__, typed for callers (accepts array-likes)

        def __init__(
            self, a: ArrayLike, b: ArrayLike, radius: float, zone: float = 0.05
        ) -> None: ...

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", vector3(self.a, "Capsule.a"))
        object.__setattr__(self, "b", vector3(self.b, "Capsule.b"))
        object.__setattr__(self, "radius", _radius(self.radius, "Capsule"))
        object.__setattr__(self, "zone", _zone(self.zone, "Capsule"))
        ab, length, unit = self._segment()
        object.__setattr__(self, "_axis", readonly(ab))
        object.__setattr__(self, "_length2", length * length)
        object.__setattr__(self, "_perp", _perpendicular(unit) if length > 0.0 else _X_AXIS)

    def _segment(self) -> tuple[FloatArray, float, FloatArray]:
        """``b − a`` [m], its length [m] (0 below :data:`MIN_SEGMENT_LENGTH`) and its unit
        direction (``+z`` for a point)."""
        ab = self.b - self.a
        length = float(np.linalg.norm(ab))
        if length < MIN_SEGMENT_LENGTH:
            length = 0.0  # a (numerically) zero-length segment is a point: the capsule a sphere
        return ab, length, ab / length if length > 0.0 else np.array([0.0, 0.0, 1.0])

    @property
    def center(self) -> FloatArray:
        """The segment's midpoint ``(a + b)/2`` [m] (a new array)."""
        return 0.5 * (self.a + self.b)

    @classmethod
    def pack(cls, items: Sequence[Self]) -> Packed:
        """Ends ``a`` (K, 3) [m], axes ``b − a`` (K, 3) [m], ``1/|b − a|²`` (K,) [1/m²] (0 for
        a point), radii (K,) [m] and the fallback normals (K, 3)."""
        a = np.array([c.a for c in items])
        axis = np.array([c._axis for c in items])
        inv_len2 = np.array([1.0 / c._length2 if c._length2 > 0.0 else 0.0 for c in items])
        radius = np.array([c.radius for c in items])
        perp = np.array([c._perp for c in items])
        return a, axis, inv_len2, radius, perp

    @staticmethod
    def kernel(points: FloatArray, packed: Packed) -> tuple[FloatArray, FloatArray]:
        """Distance to the segment minus ``R``; see :meth:`Obstacle.kernel`."""
        a, axis, inv_len2, radius, perp = packed
        w = points[:, None, :] - a[None]
        t = np.clip(np.einsum("nki,ki->nk", w, axis) * inv_len2, 0.0, 1.0)
        w -= t[..., None] * axis[None]  # point minus its projection on the segment
        r, n = unit_last(w, perp)
        return r - radius, n

    def translated(self, offset: ArrayLike) -> Self:
        """A copy moved by ``offset`` [m]."""
        v = vector3(offset, "offset")
        return type(self)(self.a + v, self.b + v, self.radius, self.zone)

    def displacement_to(self, moved: Self) -> FloatArray:
        """``moved.a − a`` [m]."""
        return np.asarray(moved.a - self.a, dtype=np.float64)

    def coal_shape(self) -> tuple[coal.CollisionGeometry, coal.Transform3s]:
        """A ``coal.Capsule`` (local z, full length ``|b − a|``) placed at the midpoint."""
        _, length, unit = self._segment()
        return (coal.Capsule(self.radius, length),
                coal.Transform3s(_rotation_z_to(unit), 0.5 * (self.a + self.b)))


@dataclass(frozen=True, eq=False)
class Cylinder(Obstacle):
    """A solid finite cylinder (docs/design.md §2).

    Args:
        center: centre of the axis segment [m], shape (3,).
        axis: axis direction, shape (3,) (normalised on construction; must be non-zero).
        radius: radius [m], ``>= 0``.
        length: full length [m] along ``axis``, ``> 0``.
        zone: thickness ``D`` [m] of the smooth collision zone, ``> 0`` (obstacles only).
    """

    center: FloatArray
    axis: FloatArray
    radius: float
    length: float
    zone: float = 0.05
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
        object.__setattr__(self, "center", vector3(self.center, "Cylinder.center"))
        object.__setattr__(self, "axis", unit_vector3(self.axis, "Cylinder.axis"))
        object.__setattr__(self, "radius", _radius(self.radius, "Cylinder"))
        object.__setattr__(
            self, "length", finite_scalar(self.length, "Cylinder.length", minimum=0.0, strict=True)
        )
        object.__setattr__(self, "zone", _zone(self.zone, "Cylinder"))
        object.__setattr__(self, "_perp", _perpendicular(self.axis))

    @classmethod
    def pack(cls, items: Sequence[Self]) -> Packed:
        """Centres (K, 3) [m], unit axes (K, 3), radii (K,) [m], half lengths (K,) [m] and
        the fallback radial directions (K, 3)."""
        centre = np.array([c.center for c in items])
        axis = np.array([c.axis for c in items])
        radius = np.array([c.radius for c in items])
        half = np.array([0.5 * c.length for c in items])
        perp = np.array([c._perp for c in items])
        return centre, axis, radius, half, perp

    @staticmethod
    def kernel(points: FloatArray, packed: Packed) -> tuple[FloatArray, FloatArray]:
        """Side, cap or edge distance (module docstring); see :meth:`Obstacle.kernel`."""
        centre, axis, radius, half, perp = packed
        w = points[:, None, :] - centre[None]
        z = np.einsum("nki,ki->nk", w, axis)
        rho, ur = unit_last(w - z[..., None] * axis[None], perp)
        e_r = rho - radius
        e_z = np.abs(z) - half
        cap = np.where(z >= 0.0, 1.0, -1.0)[..., None] * axis[None]  # the nearer cap's normal
        d = np.maximum(e_r, e_z)
        n = np.where((e_r >= e_z)[..., None], ur, cap)  # the side wins ties (as coal does)
        edge = np.minimum(e_r, e_z) > 0.0  # outside both the side and the cap planes
        if edge.any():
            d_edge = np.hypot(e_r, e_z)
            n_edge = (e_r[..., None] * ur + e_z[..., None] * cap) / np.where(
                edge, d_edge, 1.0)[..., None]
            d = np.where(edge, d_edge, d)
            n = np.where(edge[..., None], n_edge, n)
        return d, n

    def translated(self, offset: ArrayLike) -> Self:
        """A copy moved by ``offset`` [m]."""
        v = vector3(offset, "offset")
        return type(self)(self.center + v, self.axis, self.radius, self.length, self.zone)

    def displacement_to(self, moved: Self) -> FloatArray:
        """``moved.center − center`` [m]."""
        return np.asarray(moved.center - self.center, dtype=np.float64)

    def coal_shape(self) -> tuple[coal.CollisionGeometry, coal.Transform3s]:
        """A ``coal.Cylinder`` (local z, full length) placed at the centre along the axis."""
        return (coal.Cylinder(self.radius, self.length),
                coal.Transform3s(_rotation_z_to(self.axis), self.center))


@dataclass(frozen=True, eq=False)
class HalfSpace(Obstacle):
    """The obstacle ``{x : normal·x ≤ offset}`` (the paper's half-plane, docs/design.md §2).

    Args:
        normal: outward normal, shape (3,) (normalised on construction; ``offset`` is *not*
            rescaled, it is the signed distance [m] of the boundary plane from the origin
            along the unit normal).
        offset: plane offset [m].
        zone: thickness ``D`` [m] of the smooth collision zone, ``> 0``.
    """

    normal: FloatArray
    offset: float
    zone: float = 0.05

    if TYPE_CHECKING:  # the generated __init__, typed for callers (accepts array-likes)

        def __init__(self, normal: ArrayLike, offset: float, zone: float = 0.05) -> None: ...

    def __post_init__(self) -> None:
        object.__setattr__(self, "normal", unit_vector3(self.normal, "HalfSpace.normal"))
        object.__setattr__(
            self, "offset", finite_scalar(self.offset, "HalfSpace.offset", minimum=None)
        )
        object.__setattr__(self, "zone", _zone(self.zone, "HalfSpace"))

    @classmethod
    def pack(cls, items: Sequence[Self]) -> Packed:
        """Unit normals (K, 3) and offsets (K,) [m]."""
        return np.array([h.normal for h in items]), np.array([h.offset for h in items])

    @staticmethod
    def kernel(points: FloatArray, packed: Packed) -> tuple[FloatArray, FloatArray]:
        """``n·p − offset`` and ``n`` (a broadcast view); see :meth:`Obstacle.kernel`.

        The dot products by einsum, as the other kinds' (a matrix product would sum them
        in whatever order the BLAS kernel picks for the sizes, which the compiled core's
        kernel, src/core/obstacles.cpp, could not repeat bit for bit).
        """
        normal, offset = packed
        return (np.einsum("ni,ki->nk", points, normal) - offset,
                np.broadcast_to(normal[None], (points.shape[0],) + normal.shape))

    def translated(self, offset: ArrayLike) -> Self:
        """A copy moved by ``offset`` [m]: ``{x : n·(x − offset) ≤ self.offset}``."""
        v = vector3(offset, "offset")
        return type(self)(self.normal, self.offset + float(self.normal @ v), self.zone)

    def displacement_to(self, moved: Self) -> FloatArray:
        """``(moved.offset − offset)·normal`` [m]: the motion along the normal, the only
        part that changes a half-space."""
        return (moved.offset - self.offset) * self.normal

    def coal_shape(self) -> tuple[coal.CollisionGeometry, coal.Transform3s]:
        """A ``coal.Halfspace(n, d)`` (``n·x ≤ d``) and the identity placement."""
        return coal.Halfspace(np.array(self.normal), self.offset), coal.Transform3s()


ObserverShape: TypeAlias = Sphere | Capsule | Cylinder
"""Any observer primitive (link frame; ``zone`` unused).  Usable with ``isinstance``."""


__all__ = ["MIN_SEGMENT_LENGTH", "Capsule", "Cylinder", "HalfSpace", "ObserverShape", "Sphere"]
