"""Observers: primitives on the links that watch the obstacles (docs/design.md §4.3).

An :class:`Observer` is a sphere, capsule or cylinder fixed in a frame of the robot.  Each
update, :func:`observe` measures every observer–obstacle pair at ``q`` and
:func:`observer_motion` finds the displacement that the first solution ``Δθ₁`` induces on each
pair's *anchor* (the point of the observer that faces the obstacle) — either through the
anchor's Jacobian (``"jacobian"``: cheap, for few observers) or exactly, from the kinematics of
a copy at ``q ⊕ Δθ₁`` (``"exact"``: for long chains with an observer on every segment).

Sphere observers — the common case — take a vectorised closed form; capsules and cylinders go
through coal, one query per pair.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from smoothik.errors import InvalidInput, UnknownName
from smoothik.geometry import (
    DistanceQuery,
    ObserverShape,
    ObstacleBatch,
    Sphere,
)
from smoothik.geometry.query import packed_coal_parameters
from smoothik.records import frozen_record
from smoothik.robot import Kinematics, Robot, homogeneous_of

OBSERVER_MOTIONS = ("jacobian", "exact")

# Levi-Civita symbol: cross(a, b)_i = ε_ijk a_j b_k (one einsum, several times faster than
# np.cross on these small arrays).
_LEVI_CIVITA = np.zeros((3, 3, 3))
_LEVI_CIVITA[0, 1, 2] = _LEVI_CIVITA[1, 2, 0] = _LEVI_CIVITA[2, 0, 1] = 1.0
_LEVI_CIVITA[0, 2, 1] = _LEVI_CIVITA[2, 1, 0] = _LEVI_CIVITA[1, 0, 2] = -1.0


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a × b`` along the last axis, broadcasting the others."""
    return np.einsum("ijk,...j,...k->...i", _LEVI_CIVITA, a, b)


@dataclass(frozen=True)
class Observer:
    """A primitive attached to a frame, checked against every obstacle.

    Args:
        frame: name of the frame the shape is fixed to.
        shape: a :class:`~smoothik.Sphere`, :class:`~smoothik.Capsule` or
            :class:`~smoothik.Cylinder` in the frame's coordinates [m]; its ``zone`` is unused.
        name: label in results (default: ``"<frame>:<shape kind>"``).
    """

    frame: str
    shape: ObserverShape
    name: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.shape, ObserverShape):
            raise InvalidInput("shape", self.shape, "a Sphere, Capsule or Cylinder")
        if not isinstance(self.frame, str) or not self.frame:
            raise InvalidInput("frame", self.frame, "a frame name")
        if not self.name:
            object.__setattr__(self, "name", f"{self.frame}:{type(self.shape).__name__.lower()}")


@dataclass(frozen=True)
class ObserverSet:
    """Observers resolved against a robot once (frame indices, sphere arrays).

    Built by :meth:`from_observers`; reused across updates while the observers do not change.
    """

    observers: tuple[Observer, ...]
    frame_ids: np.ndarray  # (N,)
    sphere_index: np.ndarray  # indices of sphere observers
    other_index: np.ndarray  # indices of capsule / cylinder observers
    sphere_centres_local: np.ndarray  # (Ns, 3)
    radii: np.ndarray  # (N,) sphere radius; 0 for other shapes (anchors are on the surface)
    query: DistanceQuery = field(compare=False, repr=False)
    # (N, nv) 1 where the velocity coordinate moves the observer's frame (its joint's support),
    # else 0: masks the world joint Jacobian into each frame's.
    support: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), compare=False,
                                repr=False)
    is_sphere: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool),
                                  compare=False, repr=False)  # (N,) bool
    # The distinct frames, and per observer the index of its frame among them: observers often
    # share a link, and reading a placement out of Pinocchio is a Python call per frame.
    unique_frame_ids: tuple[int, ...] = field(default=(), compare=False, repr=False)
    frame_slot: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int),
                                   compare=False, repr=False)  # (N,)
    # The capsule / cylinder observers as the compiled core's coal queries read them
    # (:meth:`smoothik._core.CoalObstacles.observe_shapes`): their frames (M,), kinds (M,),
    # radius and half length (M, 2) [m], coal frames in their links (M, 3, 3), (M, 3) [m].
    coal_shapes: tuple[np.ndarray, ...] = field(default=(), compare=False, repr=False)

    @classmethod
    def from_observers(cls, robot: Robot, observers: Sequence[Observer]) -> ObserverSet:
        obs = tuple(observers)
        for o in obs:
            if not isinstance(o, Observer):
                raise InvalidInput("observers", o, "smoothik.Observer objects")
        fids = np.array([robot.frame_id(o.frame) for o in obs], dtype=int)
        sph = np.array([i for i, o in enumerate(obs) if isinstance(o.shape, Sphere)], dtype=int)
        oth = np.array([i for i, o in enumerate(obs) if not isinstance(o.shape, Sphere)], dtype=int)
        centres = np.array([obs[i].shape.center for i in sph]).reshape(-1, 3)
        radii = np.array([o.shape.radius if isinstance(o.shape, Sphere) else 0.0 for o in obs])
        support = np.zeros((len(obs), robot.nv))
        for i, fid in enumerate(fids):
            support[i] = robot.frame_support(int(fid))
        is_sphere = np.zeros(len(obs), dtype=bool)
        is_sphere[sph] = True
        unique, slot = np.unique(fids, return_inverse=True)
        return cls(obs, fids, sph, oth, centres, radii, DistanceQuery(), support, is_sphere,
                   tuple(int(f) for f in unique), slot.reshape(-1).astype(int),
                   _coal_shapes(obs, fids, oth))

    def __len__(self) -> int:
        return len(self.observers)


@dataclass(frozen=True)
class ObserverState:
    """Every observer–obstacle pair at one configuration.

    Attributes:
        anchors: (N, K, 3) world anchor points [m] (sphere centres; for other shapes the
            witness point on the observer's surface).
        local_anchors: (N, K, 3) the same points in their frame's coordinates.
        distances: (N, K) signed distances observer–obstacle [m] (negative: penetration).
        normals: (N, K, 3) unit normals from the obstacle toward the observer.
    """

    anchors: np.ndarray
    local_anchors: np.ndarray
    distances: np.ndarray
    normals: np.ndarray

    def min_clearance(self) -> float:
        """Smallest signed observer–obstacle distance [m] (inf when nothing to measure)."""
        return float(self.distances.min()) if self.distances.size else float("inf")


def _placements(oset: ObserverSet, oMf: object) -> tuple[np.ndarray, np.ndarray]:
    """Rotations (N, 3, 3) and positions (N, 3) of the observers' frames in ``oMf`` (a
    placement view or ``data.oMf``, :func:`smoothik.robot.homogeneous_of`)."""
    if not len(oset.frame_ids):
        return np.empty((0, 3, 3)), np.empty((0, 3))
    # One 4×4 homogeneous matrix per distinct frame (one conversion each), spread and sliced.
    homogeneous = homogeneous_of(oMf, oset.unique_frame_ids)[oset.frame_slot]
    return homogeneous[:, :3, :3], homogeneous[:, :3, 3]


def _coal_shapes(observers: tuple[Observer, ...], frame_ids: np.ndarray,
                 others: np.ndarray) -> tuple[np.ndarray, ...]:
    """:attr:`ObserverSet.coal_shapes` of the observers ``others`` (capsules, cylinders)."""
    packed = packed_coal_parameters([observers[int(i)].shape for i in others])
    if packed is None:  # an observer shape of another kind: coal from Python
        return ()
    kinds, sizes, _, rotations, translations = packed
    frames = np.array(frame_ids[others], dtype=np.int64).reshape(-1)
    frames.setflags(write=False)
    return frames, kinds, sizes, rotations, translations


def _measure(
    oset: ObserverSet, obstacles: ObstacleBatch, R: np.ndarray, p: np.ndarray
) -> ObserverState:
    """Distances of every pair for frame rotations ``R`` (N,3,3) and positions ``p`` (N,3)."""
    n, k = len(oset), len(obstacles)
    anchors = np.empty((n, k, 3))
    local = np.empty((n, k, 3))
    dist = np.empty((n, k))
    normals = np.empty((n, k, 3))
    s = oset.sphere_index
    if s.size:
        centres = p[s] + np.einsum("nij,nj->ni", R[s], oset.sphere_centres_local)
        d, nrm = obstacles.sphere_distances(centres, oset.radii[s])
        dist[s] = d
        normals[s] = nrm
        anchors[s] = centres[:, None, :]
        local[s] = oset.sphere_centres_local[:, None, :]
    for i in oset.other_index:
        _measure_shape(oset, obstacles, int(i), R[i], p[i], anchors, local, dist, normals)
    return ObserverState(anchors, local, dist, normals)


def _measure_shape(oset: ObserverSet, obstacles: ObstacleBatch, i: int, R: np.ndarray,
                   p: np.ndarray, anchors: np.ndarray, local: np.ndarray, dist: np.ndarray,
                   normals: np.ndarray) -> None:
    """Row ``i`` of the pairs' arrays: observer ``i`` (not a sphere) placed by ``R``, ``p``
    against every obstacle, through coal."""
    shape = oset.observers[i].shape
    query = oset.query
    placement = query.placement_of(shape, R, p)  # one for all the obstacles
    for j, obstacle in enumerate(obstacles.obstacles):
        # Trusted: the placements come from Pinocchio, the shapes were checked.
        prox = query.distance_at(obstacle, shape, placement, R, p)
        dist[i, j] = prox.distance
        normals[i, j] = prox.normal
        anchors[i, j] = prox.point_other
        w = prox.point_other - p
        local[i, j] = R[0] * w[0] + R[1] * w[1] + R[2] * w[2]  # Rᵀ w, left to right


def _measure_native(oset: ObserverSet, obstacles: ObstacleBatch, oMf: object) -> ObserverState:
    """:func:`_measure` of the frames' placements in ``oMf`` by the compiled core: the sphere
    observers in one call (:meth:`smoothik._core.ObstacleKernel.observe_spheres`, NumPy's
    arithmetic), the other shapes in another, through coal's C++ library
    (:meth:`smoothik._core.CoalObstacles.observe_shapes`, the reference's arithmetic), any
    it hands back as :func:`_measure` does."""
    s = oset.sphere_index
    native = obstacles.native_kernel
    others = oset.other_index
    if not others.size:
        anchors, local, dist, normals = native.observe_spheres(
            oMf, oset.frame_ids[s], oset.sphere_centres_local, oset.radii[s])
        return frozen_record(ObserverState, {"anchors": anchors, "local_anchors": local,
                                             "distances": dist, "normals": normals})
    # Spheres and other shapes: the spheres in their rows of the whole set's arrays, the
    # others through coal, as the reference measures them, on their own frames' placements
    # (sliced as _placements slices them: the same arithmetic).
    anchors, local, dist, normals = native.observe_spheres(
        oMf, oset.frame_ids[s], oset.sphere_centres_local, oset.radii[s], s, len(oset))
    coal_obstacles = obstacles.native_coal if oset.coal_shapes else None
    if coal_obstacles is not None:
        query = oset.query
        left = coal_obstacles.observe_shapes(
            oMf, *oset.coal_shapes, others, query.request.gjk_tolerance,
            query.epa_tolerances, anchors, local, dist, normals)
        if not left:
            return frozen_record(ObserverState, {"anchors": anchors, "local_anchors": local,
                                                 "distances": dist, "normals": normals})
        # No normal from coal, or a failed query: the reference's own handling.
        others = others[left]
    for i, h in zip(others, homogeneous_of(oMf, oset.frame_ids[others]), strict=True):
        _measure_shape(oset, obstacles, int(i), h[:3, :3], h[:3, 3], anchors, local, dist,
                       normals)
    return ObserverState(anchors, local, dist, normals)


def placements(oset: ObserverSet, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
    """Rotations (N, 3, 3) and positions (N, 3) [m] of the observers' frames at ``kin``."""
    return _placements(oset, kin.placements)


def observe(oset: ObserverSet, kin: Kinematics, obstacles: ObstacleBatch,
            at: tuple[np.ndarray, np.ndarray] | None = None) -> ObserverState:
    """Every observer–obstacle pair at the configuration of ``kin`` (``at``: the frames'
    :func:`placements` there, when already read)."""
    if not len(oset) or not len(obstacles):
        return _no_pairs(len(oset), len(obstacles))
    if at is None and obstacles.native_kernel is not None:
        return _measure_native(oset, obstacles, kin.placements)
    R, p = _placements(oset, kin.placements) if at is None else at
    return _measure(oset, obstacles, R, p)


def _no_pairs(n: int, k: int) -> ObserverState:
    """The state of ``n`` observers and ``k`` obstacles when one of them is 0: no pair."""
    return ObserverState(np.empty((n, k, 3)), np.empty((n, k, 3)), np.empty((n, k)),
                         np.empty((n, k, 3)))


def observe_at(oset: ObserverSet, robot: Robot, q: np.ndarray,
               obstacles: ObstacleBatch) -> ObserverState:
    """Every observer–obstacle pair at ``q``, from forward kinematics on the robot's look-ahead
    data (no Jacobians; the update's own kinematics are untouched)."""
    if obstacles.native_kernel is not None and len(oset) and len(obstacles):
        return _measure_native(oset, obstacles, robot.placements_at(q, "compiled"))
    R, p = _placements(oset, robot.frame_placements_at(q))
    return _measure(oset, obstacles, R, p)


@dataclass(frozen=True)
class ObserverMotion:
    """Displacement of every pair's anchor under ``Δθ`` and where it would end.

    Attributes:
        displacement: (N, K, 3) anchor displacement [m] (world axes).
        end_distances: (N, K) signed distance at the end of the displacement [m].
        end_normals: (N, K, 3) unit normals there (obstacle → observer).
    """

    displacement: np.ndarray
    end_distances: np.ndarray
    end_normals: np.ndarray


def anchor_jacobian(
    kin: Kinematics, oset: ObserverSet, i: int, local_anchor: np.ndarray
) -> np.ndarray:
    """(3, nv) Jacobian of the world position of observer ``i``'s anchor."""
    return kin.point_jacobian(int(oset.frame_ids[i]), local_anchor)


def observer_motion(
    oset: ObserverSet,
    kin: Kinematics,
    state: ObserverState,
    obstacles: ObstacleBatch,
    dq: np.ndarray,
    how: str,
) -> ObserverMotion:
    """Displacement induced by ``dq`` on each anchor, by Jacobian or exactly
    (docs/design.md §4.3)."""
    if how == "jacobian":
        # World twist [v₀; ω] of every observer's frame at once (data.J, world axes at the
        # origin, masked by each frame's support), then each anchor's v₀ + ω × a.
        twists = (oset.support * dq) @ kin.data.J.T  # (N, 6)
        disp = twists[:, None, :3] + cross(twists[:, None, 3:], state.anchors)
        end_d, end_n = _end_by_translation(oset, state, obstacles, disp)
        return ObserverMotion(disp, end_d, end_n)
    if how == "exact":
        R, p = _placements(oset, kin.robot.placements_at(kin.robot.integrate(kin.q, dq),
                                                         kin.core))
        moved = p[:, None, :] + np.einsum("nij,nkj->nki", R, state.local_anchors)
        disp = moved - state.anchors
        end = _measure(oset, obstacles, R, p)
        # Spheres: the exact end state; other shapes: the same pair re-measured at the new pose.
        return ObserverMotion(disp, end.distances, end.normals)
    raise UnknownName("observer_motion", how, OBSERVER_MOTIONS)


def _end_by_translation(
    oset: ObserverSet, state: ObserverState, obstacles: ObstacleBatch, disp: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    end_d = np.empty_like(state.distances)
    end_n = np.empty_like(state.normals)
    s = oset.sphere_index
    if s.size:
        d, nrm = obstacles.sphere_distances(state.anchors[s, 0] + disp[s, 0], oset.radii[s])
        end_d[s] = d
        end_n[s] = nrm
    o = oset.other_index
    if o.size:
        # First-order prediction for capsules/cylinders (the anchor translates, normal kept).
        end_d[o] = state.distances[o] + np.einsum("nkj,nkj->nk", state.normals[o], disp[o])
        end_n[o] = state.normals[o]
    return end_d, end_n
