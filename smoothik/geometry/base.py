"""The obstacle contract: what every obstacle primitive declares (docs/design.md §2).

An obstacle is a frozen, world-frame convex set with a smooth collision zone of thickness
``zone`` [m].  Every primitive (:mod:`smoothik.geometry.shapes`) derives from :class:`Obstacle`
and declares:

* its **distance kernel**, :meth:`Obstacle.kernel`: the signed distances [m] and outward unit
  normals of N points to K obstacles of its kind at once, from their packed parameters;
* its **batch packing**, :meth:`Obstacle.pack`: the parameters of K obstacles of its kind as a
  tuple of arrays, built once per :class:`~smoothik.geometry.ObstacleBatch`;
* its **coal shape**, :meth:`Obstacle.coal_shape` (cached by :meth:`Obstacle.to_coal`), for
  observers that are not spheres;
* how it moves: :meth:`Obstacle.translated` and :meth:`Obstacle.displacement_to`.

Only the batched kernel exists: a single obstacle is a batch of one.  For a convex obstacle the
signed distance of a ball of radius ``r`` centred at ``p`` is that of ``p`` minus ``r``, with the
same normal; its witness points are ``p − (d + r)·n`` on the obstacle and ``p − r·n`` on the
ball (``d`` the ball's distance), so one point kernel serves every sphere observer.
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, TypeAlias

import coal
import numpy as np
from numpy.typing import ArrayLike, NDArray

from smoothik.errors import InvalidInput

if TYPE_CHECKING:  # typing.Self is Python >= 3.11; the project supports 3.10
    from typing_extensions import Self

FloatArray: TypeAlias = NDArray[np.float64]

Packed: TypeAlias = tuple[FloatArray, ...]
"""The parameters of K obstacles of one kind, as :meth:`Obstacle.pack` lays them out."""

OBSTACLE_EXPECTED = "a Sphere, Capsule, Cylinder or HalfSpace (use .at(t) for a MovingObstacle)"


class Obstacle(abc.ABC):
    """A world-frame obstacle primitive (docs/design.md §2).

    Subclasses are frozen dataclasses.  Equality and hashing compare the type and the values
    of the dataclass fields that take part in comparison (numpy arrays by value).

    Attributes:
        zone: thickness ``D`` [m] of the smooth collision zone, ``> 0`` (docs/design.md §3).
    """

    zone: float

    @classmethod
    @abc.abstractmethod
    def pack(cls, items: Sequence[Self]) -> Packed:
        """The parameters of ``items`` (K obstacles of this kind) for :meth:`kernel`.

        Args:
            items: obstacles of exactly this class.

        Returns:
            A tuple of arrays whose first axis has length K.
        """

    @staticmethod
    @abc.abstractmethod
    def kernel(points: FloatArray, packed: Packed) -> tuple[FloatArray, FloatArray]:
        """Signed distances and outward normals of N points to K packed obstacles.

        No validation: the hot path calls it once per update and obstacle kind.

        Args:
            points: (N, 3) finite positions [m], world frame.
            packed: what :meth:`pack` returned for the K obstacles.

        Returns:
            ``distance`` (N, K) [m], negative inside, a fresh array; ``normal`` (N, K, 3), unit,
            from the obstacle toward the point (outward also inside), a fresh array or a
            read-only broadcast view.
        """

    @abc.abstractmethod
    def translated(self, offset: ArrayLike) -> Self:
        """A copy of this obstacle moved by ``offset`` [m] (a 3-vector, world frame)."""

    @abc.abstractmethod
    def displacement_to(self, moved: Self) -> FloatArray:
        """The translation [m] that takes this obstacle to ``moved`` (the same one, moved).

        Only the part that changes the obstacle is defined (for a half-space, the part along
        its normal).
        """

    @abc.abstractmethod
    def coal_shape(self) -> tuple[coal.CollisionGeometry, coal.Transform3s]:
        """A new ``coal`` geometry of this shape and its placement.

        The placement is in the world for an obstacle, in the link frame for an observer.
        Callers use :meth:`to_coal`, which builds it once.
        """

    def to_coal(self) -> tuple[coal.CollisionGeometry, coal.Transform3s]:
        """:meth:`coal_shape`, built on first use and cached (shared: do not mutate)."""
        try:
            cached: tuple[coal.CollisionGeometry, coal.Transform3s] = self.__dict__["_coal_cache"]
            return cached
        except KeyError:
            built = self.coal_shape()
            object.__setattr__(self, "_coal_cache", built)  # the shapes are frozen
            return built

    def coal_frame(self) -> tuple[FloatArray, FloatArray]:
        """The rotation (3, 3) and translation (3,) [m] of :meth:`to_coal`'s placement as
        read-only arrays, built on first use and cached (the hot path places an observer's
        shape with them at every query)."""
        try:
            cached: tuple[FloatArray, FloatArray] = self.__dict__["_coal_frame_cache"]
            return cached
        except KeyError:
            tf = self.to_coal()[1]
            rotation = np.array(tf.getRotation(), dtype=np.float64)
            translation = np.array(tf.getTranslation(), dtype=np.float64)
            rotation.setflags(write=False)
            translation.setflags(write=False)
            object.__setattr__(self, "_coal_frame_cache", (rotation, translation))
            return rotation, translation

    def packed(self) -> Packed:
        """``pack([self])``, built on first use and cached: this obstacle as a batch of one."""
        try:
            cached: Packed = self.__dict__["_packed_cache"]
            return cached
        except KeyError:
            built = type(self).pack([self])
            object.__setattr__(self, "_packed_cache", built)  # the shapes are frozen
            return built

    def _compared(self) -> tuple[Any, ...]:
        return tuple(
            getattr(self, f.name)
            for f in dataclasses.fields(self)  # type: ignore[arg-type]
            if f.compare
        )

    def __eq__(self, other: object) -> bool:
        if type(other) is not type(self) or not isinstance(other, Obstacle):
            return NotImplemented
        return all(
            np.array_equal(a, b) for a, b in zip(self._compared(), other._compared(), strict=True)
        )

    def __hash__(self) -> int:
        parts = tuple(np.asarray(v, dtype=np.float64).tobytes() for v in self._compared())
        return hash((type(self).__name__, parts))


def check_obstacle(value: object, name: str = "obstacle") -> Obstacle:
    """``value`` if it is an :class:`Obstacle`, else :class:`~smoothik.errors.InvalidInput`."""
    if not isinstance(value, Obstacle):
        raise InvalidInput(name, value, OBSTACLE_EXPECTED)
    return value


def unit_last(v: FloatArray, fallback: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Norms over the last axis of ``v`` (N, K, 3) and the normalised vectors.

    Args:
        v: (N, K, 3) vectors.
        fallback: (K, 3) unit vectors used where a vector of ``v`` is exactly zero.

    Returns:
        The (N, K) norms and the (N, K, 3) unit vectors.
    """
    r = np.sqrt(np.einsum("nki,nki->nk", v, v))
    if r.min(initial=np.inf) > 0.0:
        return r, v / r[..., None]
    ok = r > 0.0
    u = np.where(ok[..., None], v / np.where(ok, r, 1.0)[..., None], fallback[None])
    return r, u


__all__ = ["OBSTACLE_EXPECTED", "Obstacle", "Packed", "check_obstacle", "unit_last"]
