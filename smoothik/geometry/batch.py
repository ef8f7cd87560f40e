"""Closed-form distances of points and balls to obstacles, batched (docs/design.md §2).

Every distance is *signed*: ``d > 0`` is a clearance, ``d < 0`` a penetration depth.  The unit
normal ``n`` points FROM the obstacle TOWARD the other body, i.e. it is the direction that pushes
the other body out, also when it penetrates.

:class:`ObstacleBatch` packs obstacles by kind once and evaluates each kind's
:meth:`~smoothik.geometry.base.Obstacle.kernel` on all of them at once: the per-update hot path
of the sphere observers.  :func:`point_distances` and :func:`sphere_distances` are the same
kernels on a batch built for the call (a single obstacle is a batch of one).  For a convex
obstacle the signed distance of a ball of radius ``r`` is that of its centre minus ``r``, with
the same normal, so this is exact.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from smoothik.errors import InvalidInput
from smoothik.geometry.base import FloatArray, Obstacle, Packed, check_obstacle
from smoothik.geometry.checks import points3, readonly

_Kernel = Callable[[FloatArray, Packed], tuple[FloatArray, FloatArray]]


@dataclass(frozen=True, slots=True)
class PointProximity:
    """Signed distances of points to one obstacle (docs/design.md §2).

    Attributes:
        distance: (N,) signed distances [m], negative inside the obstacle.
        normal: (N, 3) unit normals from the obstacle toward the points (outward, also inside).
        closest: (N, 3) nearest points [m] on the obstacle's surface:
            ``points − distance · normal``.
    """

    distance: FloatArray
    normal: FloatArray
    closest: FloatArray


@dataclass(frozen=True, slots=True)
class SphereProximities:
    """Signed distances, normals and witness points of N balls to K obstacles.

    Attributes:
        distance: (N, K) signed distances [m] of the balls, negative when penetrating.
        normal: (N, K, 3) unit normals from each obstacle toward each ball.
        point_obstacle: (N, K, 3) witness points [m] on the obstacles' surfaces,
            ``centre − (distance + radius) · normal``.
        point_sphere: (N, K, 3) witness points [m] on the balls' surfaces,
            ``centre − radius · normal`` (``point_obstacle + distance · normal``).
    """

    distance: FloatArray
    normal: FloatArray
    point_obstacle: FloatArray
    point_sphere: FloatArray


class ObstacleBatch:
    """Obstacles packed by kind for batched distance queries (the per-update hot path).

    Built once per update from the update's obstacles; :meth:`sphere_distances` then costs a
    fixed number of numpy calls per obstacle *kind*, whatever the number of obstacles, with no
    Python loop over observer–obstacle pairs.  Results are in the order of ``obstacles``.

    Args:
        obstacles: the world-frame obstacles, any mix of kinds.
        core: ``"compiled"`` evaluates them in one call into the compiled core
            (:class:`smoothik._core.ObstacleKernel`: the same closed forms, their sums in
            the same order, so the NumPy kernels' values, bit for bit on this kind of
            machine), ``"python"`` (the default) with the NumPy kernels; a resolved core name
            (:mod:`smoothik.core`).

    Attributes:
        obstacles: the obstacles, as a tuple.
        zones: (K,) zone thicknesses ``D`` [m] (read-only).

    Raises:
        InvalidInput: an item is not an :class:`~smoothik.geometry.base.Obstacle` (a
            :class:`~smoothik.geometry.MovingObstacle` must be resolved with ``.at(t)``).
    """

    __slots__ = ("obstacles", "zones", "_groups", "_single", "_native", "_native_coal")

    def __init__(self, obstacles: Sequence[Obstacle], core: str = "python") -> None:
        self.obstacles = tuple(obstacles)
        members: dict[type[Obstacle], list[int]] = {}
        for k, o in enumerate(self.obstacles):
            members.setdefault(type(check_obstacle(o)), []).append(k)
        self.zones = readonly(np.array([o.zone for o in self.obstacles], dtype=np.float64))
        groups: list[tuple[slice | NDArray[np.intp], _Kernel, Packed]] = []
        for kind, idx in members.items():
            # A contiguous run of columns is written through a slice (no fancy-index scatter).
            cols: slice | NDArray[np.intp] = (
                slice(idx[0], idx[-1] + 1) if idx[-1] - idx[0] + 1 == len(idx)
                else np.array(idx, dtype=np.intp)
            )
            groups.append((cols, kind.kernel, kind.pack([self.obstacles[k] for k in idx])))
        self._groups = tuple(groups)
        # One kind only: the kernel's own arrays are the result (no copy into a fresh one).
        self._single = (groups[0][1], groups[0][2]) if len(groups) == 1 else None
        self._native = _native_kernel(self.obstacles) if core == "compiled" else None
        self._native_coal: Any = False  # built on first use (capsule and cylinder observers)

    @property
    def native_kernel(self) -> Any:
        """The compiled core's :class:`smoothik._core.ObstacleKernel` of these obstacles, or
        None (the NumPy kernels run)."""
        return self._native

    @property
    def native_coal(self) -> Any:
        """The compiled core's :class:`smoothik._core.CoalObstacles` of these obstacles (coal
        geometries measured against capsule and cylinder observers in C++, the reference's
        values bit for bit), built on first use; None on the Python core or for a kind
        defined elsewhere."""
        if self._native_coal is False:
            self._native_coal = (_native_coal(self.obstacles) if self._native is not None
                                 else None)
        return self._native_coal

    @property
    def core(self) -> str:
        """Which core the update runs on these obstacles, ``"compiled"`` or ``"python"``: the
        kernels of :meth:`sphere_distances`, and the corrections against them
        (:func:`smoothik.correction.correct_on`)."""
        return "python" if self._native is None else "compiled"

    def __len__(self) -> int:
        return len(self.obstacles)

    def sphere_distances(
        self, centres: FloatArray, radii: FloatArray | float = 0.0
    ) -> tuple[FloatArray, FloatArray]:
        """Signed distances and outward normals of N balls to the K obstacles.

        No validation (hot path): the caller passes finite values.

        Args:
            centres: (N, 3) ball centres [m], world frame.
            radii: (N,) or scalar ball radii [m], ``>= 0`` (0: points).

        Returns:
            ``distance`` (N, K) [m] and ``normal`` (N, K, 3), both fresh writable arrays.
        """
        if self._native is not None:
            return self._native.distances(centres, radii)
        if self._single is not None:
            kernel, packed = self._single
            dist, normal = kernel(centres, packed)
            if not normal.flags.writeable:  # a broadcast view (half-spaces)
                normal = normal.copy()
        else:
            n_points = centres.shape[0]
            dist = np.empty((n_points, len(self.obstacles)))
            normal = np.empty((n_points, len(self.obstacles), 3))
            for cols, kernel, packed in self._groups:
                dist[:, cols], normal[:, cols] = kernel(centres, packed)
        dist -= np.asarray(radii, dtype=np.float64).reshape(-1, 1) if np.ndim(radii) else radii
        return dist, normal

    def sphere_proximities(
        self, centres: FloatArray, radii: FloatArray | float = 0.0
    ) -> SphereProximities:
        """:meth:`sphere_distances` with the witness points (no validation either).

        Args:
            centres: (N, 3) ball centres [m], world frame.
            radii: (N,) or scalar ball radii [m], ``>= 0``.

        Returns:
            The distances [m], normals and witness points [m] of every ball–obstacle pair.
        """
        dist, normal = self.sphere_distances(centres, radii)
        r = np.asarray(radii, dtype=np.float64).reshape(-1, 1, 1) if np.ndim(radii) else radii
        on_sphere = centres[:, None, :] - r * normal
        return SphereProximities(dist, normal, on_sphere - dist[..., None] * normal, on_sphere)


def _native_kernel(obstacles: tuple[Obstacle, ...]) -> Any:
    """The compiled core's kernel of ``obstacles`` (their packed values, as each kind's
    ``pack``; layout in src/core/obstacles.cpp), or None without the extension or for a kind
    defined elsewhere.  Its results equal the NumPy kernels' (bit for bit on this kind of
    machine: the products are summed in the order NumPy's einsum sums them)."""
    from smoothik import core as _core_switch
    from smoothik.geometry.shapes import Capsule, Cylinder, HalfSpace, Sphere

    ext = _core_switch.extension()
    if ext is None:
        return None
    kinds = np.zeros(len(obstacles), dtype=np.int64)
    params = np.zeros((len(obstacles), 11))
    order: tuple[int, ...]
    for k, o in enumerate(obstacles):
        packed = [np.asarray(v, dtype=np.float64) for v in type(o).pack([o])]
        if isinstance(o, Sphere):
            kinds[k], order = 0, (0, 1, 2)  # centre, radius, fallback normal
        elif isinstance(o, Capsule):
            kinds[k], order = 1, (0, 1, 2, 3, 4)  # a, axis, 1/|axis|², radius, perp
        elif isinstance(o, Cylinder):
            kinds[k], order = 2, (0, 1, 2, 3, 4)  # centre, axis, radius, half length, perp
        elif isinstance(o, HalfSpace):
            kinds[k], order = 3, (0, 1)  # normal, offset
        else:  # a kind defined elsewhere: the NumPy kernels
            return None
        params[k, :sum(packed[i][0].size for i in order)] = np.concatenate(
            [packed[i][0].reshape(-1) for i in order])
    return ext.ObstacleKernel(kinds, params)


def _native_coal(obstacles: tuple[Obstacle, ...]) -> Any:
    """The compiled core's coal geometries of ``obstacles`` (:func:`packed_coal_parameters`),
    or None for a kind coal_parameters does not know."""
    from smoothik import core as _core_switch
    from smoothik.geometry.query import packed_coal_parameters

    packed = packed_coal_parameters(obstacles)
    return None if packed is None else _core_switch.extension().CoalObstacles(*packed)


def point_distances(obstacle: Obstacle, points: ArrayLike) -> PointProximity:
    """Closed-form signed distances of points to one obstacle (docs/design.md §2).

    The obstacle's kernel on a batch of one, :meth:`~smoothik.geometry.base.Obstacle.packed`
    (the closed forms are listed in :mod:`smoothik.geometry.shapes`).  Inside the obstacle the
    distance is negative and the normal still points outward.

    Args:
        obstacle: the obstacle (world frame).
        points: (N, 3) or (3,) positions [m], world frame.

    Returns:
        ``distance`` (N,) [m], ``normal`` (N, 3) and ``closest`` (N, 3) [m].

    Raises:
        InvalidInput: ``obstacle`` is not an obstacle, or ``points`` not finite (N, 3).
    """
    o = check_obstacle(obstacle)
    p = points3(points)
    d, n = type(o).kernel(p, o.packed())
    d, n = d[:, 0], np.array(n[:, 0])  # a fresh writable normal (a broadcast for half-spaces)
    return PointProximity(d, n, p - d[:, None] * n)


def sphere_distances(
    obstacles: Sequence[Obstacle], centres: ArrayLike, radii: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """Signed distances and normals of N balls to K obstacles, with validation.

    :meth:`ObstacleBatch.sphere_distances` on a batch built for the call.

    Args:
        obstacles: K world-frame obstacles.
        centres: (N, 3) ball centres [m], world frame.
        radii: (N,) or scalar ball radii [m], ``>= 0``.

    Returns:
        ``distance`` (N, K) [m] and ``normal`` (N, K, 3), unit, from each obstacle toward
        each ball.

    Raises:
        InvalidInput: non-finite or ill-shaped centres, radii < 0, or a non-obstacle.
    """
    p = points3(centres, "centres")
    n_points = p.shape[0]
    try:
        r = np.broadcast_to(np.asarray(radii, dtype=np.float64), (n_points,))
    except (TypeError, ValueError):
        raise InvalidInput("radii", radii, f"{n_points} finite radii >= 0 [m]") from None
    if not (np.isfinite(r).all() and (r >= 0.0).all()):
        raise InvalidInput("radii", radii, f"{n_points} finite radii >= 0 [m]")
    return ObstacleBatch(obstacles).sphere_distances(p, r)


__all__ = [
    "ObstacleBatch",
    "PointProximity",
    "SphereProximities",
    "point_distances",
    "sphere_distances",
]
