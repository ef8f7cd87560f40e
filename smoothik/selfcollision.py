"""Self-collision: pairs of observers on the same body, with smooth zones (issue 15).

A :class:`SelfCollision` holds observers (typically from
:func:`~smoothik.observers_from_collision`), the thickness ``zone`` [m] of the smooth zone
around every pair, and which pairs are checked.  With ``pairs="auto"`` (resolved per robot by
:meth:`SelfCollision.pairs_for`) every pair of observers is checked except pairs

* on the same rigid body or on adjacent bodies of the kinematic tree (a joint between them),
* that already overlap at the robot's reference configuration ``q0`` (built that way),
* that the robot's SRDF disables (``<disable_collisions>``), where example-robot-data ships one.

:meth:`SelfCollision.measure` gives every pair's signed distance ``d`` (``< 0``: penetration
depth), the unit normal ``n`` from observer A toward observer B and the witness points on each
surface; spheres and capsules by closed form (segment–segment closest points, vectorised),
pairs with a cylinder through coal.  :meth:`SelfCollision.relative_jacobians` gives
``J_a − J_b`` (3 × nv) of the witness points fixed in their links: the velocity of A's witness
relative to B's, so that ``Δd ≈ −nᵀ (J_a − J_b) Δq`` to first order.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
import weakref
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from smoothik import core as _core_switch
from smoothik.errors import InvalidInput, InvalidPair, ObserverNotFound
from smoothik.geometry import Capsule, Cylinder, DistanceQuery, Sphere
from smoothik.observers import Observer
from smoothik.problem import LevelRows, LinearInequalities
from smoothik.robot import Kinematics, Robot, homogeneous_of


def srdf_path(robot: Robot) -> Path | None:
    """The SRDF example-robot-data ships for ``robot``, when it was loaded by that name."""
    try:
        import example_robot_data as erd
    except ImportError:  # pragma: no cover - a dependency
        return None
    loader = erd.ROBOTS.get(robot.name)
    if loader is None or not loader.srdf_filename:
        return None
    rel = os.path.join(loader.path, loader.urdf_subpath, loader.urdf_filename)
    root = Path(loader.model_path or erd.getModelPath(rel))
    # Only the robot of that name loaded from that very URDF, not a file of the same name.
    if Path(robot.source).resolve() != (root / rel).resolve():
        return None
    path = root / loader.path / loader.srdf_subpath / loader.srdf_filename
    return path if path.is_file() else None


def srdf_disabled_pairs(path: str | os.PathLike[str]) -> frozenset[frozenset[str]]:
    """The link pairs of an SRDF's ``<disable_collisions link1=... link2=...>`` elements."""
    try:
        root = ET.parse(os.fspath(path)).getroot()
    except (ET.ParseError, OSError) as exc:
        raise InvalidInput("srdf", os.fspath(path), f"a readable SRDF file ({exc})") from exc
    return frozenset(
        frozenset((e.get("link1", ""), e.get("link2", "")))
        for e in root.iter("disable_collisions")
    )


@dataclass(frozen=True)
class SelfDistances:
    """Every checked pair at one configuration (world frame, metres).

    Attributes:
        pairs: ``(name_a, name_b)`` of each pair (observer names).
        distances: (P,) signed distances [m] (< 0: penetration depth).
        normals: (P, 3) unit normals from A toward B (the direction that separates B from A).
        witness_a: (P, 3) world point of A nearest to B [m] (deepest, in penetration).
        witness_b: (P, 3) world point of B nearest to A [m]; ``witness_b − witness_a = d n``.
        local_a: (P, 3) ``witness_a`` in A's link frame [m].
        local_b: (P, 3) ``witness_b`` in B's link frame [m].
    """

    pairs: tuple[tuple[str, str], ...]
    distances: np.ndarray
    normals: np.ndarray
    witness_a: np.ndarray
    witness_b: np.ndarray
    local_a: np.ndarray
    local_b: np.ndarray

    @property
    def min_clearance(self) -> float:
        """The smallest distance [m] (``inf`` without pairs)."""
        return float(self.distances.min()) if self.distances.size else math.inf


@dataclass(frozen=True)
class _Kernel:
    """Index arrays of one robot's pairs, built once, so that an update gathers what it needs
    with a few flat ``take`` calls instead of fancy indexing (and no per-call index building).

    The arithmetic is the reference's (:func:`closest_segment_points` and the Jacobians of the
    witness points), operation for operation on arrays of the same layout: the results are
    the same bit for bit, which the progressive self-collision scenes need (their level
    problems are ill-posed and amplify a last-bit difference into another trajectory).
    """

    frames: tuple[int, ...]  # (N,) observer frame ids, as Python ints for oMf's indexing
    seg_a: np.ndarray  # (N, 3) local segment starts (a sphere's centre) [m]
    seg_b: np.ndarray  # (N, 3) local segment ends [m]
    closed: np.ndarray  # (C,) pair indices solved by the closed form (sphere/capsule pairs)
    all_closed: bool
    take_ends: np.ndarray  # (2C, 6) flat indices into the (N, 6) world [start, end]: A, B
    take_rot: np.ndarray  # (2P, 3, 3) flat indices into H (N, 4, 4): A's rotations, B's
    take_pos: np.ndarray  # (2P, 3) flat indices into H: A's frame origins, B's
    take_twist_rows: np.ndarray  # (6, 2P) flat indices into the (N, 6) frame twists, A then B
    support_ab: np.ndarray  # (2P, nv) the A then B observers' supports
    ra: np.ndarray  # (C,) radii
    rb: np.ndarray
    # Closed-pair positions whose A (B) segment is shorter than a nanometre, from the shapes
    # (the world lengths are the same to rounding, far from the 1e-9 m threshold either way).
    point_a: np.ndarray
    point_b_only: np.ndarray  # B a point, A not

    @classmethod
    def build(cls, frame_ids: np.ndarray, support: np.ndarray, ia: np.ndarray,
              ib: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray, radius: np.ndarray,
              closed_mask: np.ndarray) -> _Kernel:
        closed = np.flatnonzero(closed_mask)
        ends = 6 * np.arange(len(frame_ids))[:, None] + np.arange(6)  # (N, 6)
        rot = (16 * np.arange(len(frame_ids))[:, None, None] + 4 * np.arange(3)[:, None]
               + np.arange(3))  # (N, 3, 3): H[n, i, j] at 16 n + 4 i + j
        pos = 16 * np.arange(len(frame_ids))[:, None] + 4 * np.arange(3) + 3  # (N, 3)
        axis = seg_b - seg_a
        tiny = np.einsum("ij,ij->i", axis, axis) <= 1e-18
        ta, tb = tiny[ia[closed]], tiny[ib[closed]]
        intp = np.intp
        return cls(
            tuple(int(f) for f in frame_ids), seg_a, seg_b, closed, bool(closed_mask.all()),
            ends[np.concatenate((ia[closed], ib[closed]))].astype(intp),
            rot[np.concatenate((ia, ib))].astype(intp), pos[np.concatenate((ia, ib))].astype(intp),
            ends[np.concatenate((ia, ib))].T.astype(intp),
            support[np.concatenate((ia, ib))], radius[ia[closed]], radius[ib[closed]],
            np.flatnonzero(ta), np.flatnonzero(tb & ~ta))


@dataclass(frozen=True)
class _Resolved:
    """A :class:`SelfCollision` bound to one robot: frame indices, pair indices, arrays."""

    frame_ids: np.ndarray  # (N,)
    support: np.ndarray  # (N, nv) 1 where a velocity coordinate moves the observer's frame
    ia: np.ndarray  # (P,) observer index of A
    ib: np.ndarray  # (P,) observer index of B
    seg_a: np.ndarray  # (N, 3) local segment start (sphere: centre)
    seg_b: np.ndarray  # (N, 3) local segment end
    radius: np.ndarray  # (N,)
    closed: np.ndarray  # (P,) bool: both sphere/capsule (closed form), else coal
    pairs: tuple[tuple[str, str], ...]
    kernel: _Kernel = field(init=False, repr=False, compare=False)
    #: The compiled kernel (``smoothik._core.SelfKernel``) of these pairs, when the extension
    #: is installed and every pair has the closed form (pairs with a cylinder go to coal).
    native: Any = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        k = _Kernel.build(self.frame_ids, self.support, self.ia, self.ib, self.seg_a,
                          self.seg_b, self.radius, self.closed)
        object.__setattr__(self, "kernel", k)
        ext = _core_switch.extension()
        native = None
        if ext is not None and len(self.ia) and k.all_closed:
            point_a = np.zeros(len(self.ia), dtype=bool)
            point_a[k.point_a] = True
            point_b_only = np.zeros(len(self.ia), dtype=bool)
            point_b_only[k.point_b_only] = True
            native = ext.SelfKernel(self.seg_a, self.seg_b, self.ia.tolist(), self.ib.tolist(),
                                    k.ra, k.rb, point_a.tolist(), point_b_only.tolist(),
                                    np.ascontiguousarray(self.support, dtype=float))
        object.__setattr__(self, "native", native)

    def compiled(self, core: str) -> Any:
        """The compiled kernel when ``core`` (resolved) is ``"compiled"`` and there is one."""
        return self.native if core == "compiled" else None

    @property
    def frame_list(self) -> list[int]:
        return list(self.kernel.frames)


def _segments(obs: Sequence[Observer]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    a = np.zeros((len(obs), 3))
    b = np.zeros((len(obs), 3))
    r = np.zeros(len(obs))
    for i, o in enumerate(obs):
        s = o.shape
        if isinstance(s, Sphere):
            a[i] = b[i] = s.center
            r[i] = s.radius
        elif isinstance(s, Capsule):
            a[i], b[i], r[i] = s.a, s.b, s.radius
        else:  # a cylinder: its axis, for the coal query's fallbacks only
            a[i] = s.center - 0.5 * s.length * s.axis
            b[i] = s.center + 0.5 * s.length * s.axis
            r[i] = s.radius
    return a, b, r


def closest_segment_points(
    p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Closest points of segments ``p1 q1`` and ``p2 q2``, vectorised over the leading axis.

    Degenerate segments (points) are allowed.  Returns the points on the first and on the
    second segments, each (P, 3).
    """
    d1 = q1 - p1
    d2 = q2 - p2
    r = p1 - p2
    a = np.einsum("ij,ij->i", d1, d1)
    e = np.einsum("ij,ij->i", d2, d2)
    f = np.einsum("ij,ij->i", d2, r)
    c = np.einsum("ij,ij->i", d1, r)
    b = np.einsum("ij,ij->i", d1, d2)
    eps = 1e-18
    small_a = a <= eps
    small_e = e <= eps
    safe_a = np.where(small_a, 1.0, a)
    safe_e = np.where(small_e, 1.0, e)
    denom = a * e - b * b
    # General case: s from the unclamped solution (0 when parallel), then t, then re-clamp s.
    s = np.where(denom > eps * np.maximum(a * e, eps), (b * f - c * e) / np.where(
        denom > 0, denom, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    t = (b * s + f) / safe_e
    s = np.where(t < 0.0, np.clip(-c / safe_a, 0.0, 1.0),
                 np.where(t > 1.0, np.clip((b - c) / safe_a, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    # First segment a point: s = 0, t from f; second a point: t = 0, s from c.
    t = np.where(small_a, np.clip(f / safe_e, 0.0, 1.0), t)
    s = np.where(small_a, 0.0, s)
    s = np.where(small_e & ~small_a, np.clip(-c / safe_a, 0.0, 1.0), s)
    t = np.where(small_e, 0.0, t)
    return p1 + s[:, None] * d1, p2 + t[:, None] * d2


def _fallback_normals(d1: np.ndarray, d2: np.ndarray) -> np.ndarray:
    """A unit direction across two axes that meet (normal of their plane, else any
    perpendicular): the closed form has no direction when the axes intersect."""
    n = np.cross(d1, d2)
    norm = np.linalg.norm(n, axis=1)
    out = np.tile([0.0, 0.0, 1.0], (len(d1), 1))
    ok = norm > 1e-12
    out[ok] = n[ok] / norm[ok, None]
    # Parallel axes (or one of them a point): any direction perpendicular to the other axis.
    axis = np.where((np.linalg.norm(d1, axis=1) > 1e-12)[:, None], d1, d2)
    for i in np.flatnonzero(~ok & (np.linalg.norm(axis, axis=1) > 1e-12)):
        u = axis[i] / np.linalg.norm(axis[i])
        v = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
        out[i] = v / np.linalg.norm(v)
    return out


def _homogeneous(oMf: Any, frames: tuple[int, ...]) -> np.ndarray:
    """(N, 4, 4) placements of ``frames`` in ``oMf`` (a placement view or Pinocchio's vector
    of SE3, :func:`smoothik.robot.homogeneous_of`)."""
    return homogeneous_of(oMf, frames, bulk=True)


def _closed_form(k: _Kernel, H: np.ndarray, full: bool
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The closed-form pairs at placements ``H`` (N, 4, 4): distances (C,) and, when
    ``full``, the normals and both witnesses (C, 3) each.

    :func:`closest_segment_points` and the witnesses as :meth:`SelfCollision.measure`
    always computed them, bit for bit: the same operations on arrays of the same layout
    (einsum's sums depend on it), with the degenerate branches applied to the pairs that
    have a point instead of to every pair.
    """
    R = H[:, :3, :3]
    t = H[:, :3, 3]
    # Segment ends in the world, once per observer, then gathered per pair.
    ends = np.concatenate((np.einsum("nij,nj->ni", R, k.seg_a) + t,
                           np.einsum("nij,nj->ni", R, k.seg_b) + t), axis=1)
    g = ends.take(k.take_ends)  # (2C, 6): the A rows, then the B rows
    C = len(g) // 2
    axes = g[:, 3:] - g[:, :3]  # each row as the reference's q − p
    p1, p2 = g[:C, :3], g[C:, :3]
    d1, d2 = axes[:C], axes[C:]
    r = p1 - p2
    squares = np.einsum("ij,ij->i", axes, axes)  # row by row: a, then e
    a, e = squares[:C], squares[C:]
    f = np.einsum("ij,ij->i", d2, r)
    c = np.einsum("ij,ij->i", d1, r)
    b = np.einsum("ij,ij->i", d1, d2)
    eps = 1e-18
    safe_a = np.where(a <= eps, 1.0, a)
    safe_e = np.where(e <= eps, 1.0, e)
    ae = a * e
    denom = ae - b * b
    # General case: s from the unclamped solution (0 when parallel), then t, then re-clamp s.
    s = np.divide(b * f - c * e, denom, out=np.zeros(len(a)),
                  where=denom > eps * np.maximum(ae, eps))
    _clip01(s)
    t = (b * s + f) / safe_e
    below = t < 0.0
    # t clamped to an end: s from that end, −c / a at t = 0, (b − c) / a at t = 1.
    s_end = _clip01((np.where(below, 0.0, b) - c) / safe_a)
    s = np.where(below | (t > 1.0), s_end, s)
    _clip01(t)
    if k.point_a.size:  # first segment a point: s = 0, t from f (0 when both are points)
        i = k.point_a
        t[i] = np.where(e[i] <= eps, 0.0, _clip01(f[i] / safe_e[i]))
        s[i] = 0.0
    if k.point_b_only.size:  # second segment a point: t = 0, s from c
        i = k.point_b_only
        s[i] = _clip01(-c[i] / safe_a[i])
        t[i] = 0.0
    ca = p1 + s[:, None] * d1
    cb = p2 + t[:, None] * d2
    gap = cb - ca
    axis_d = np.sqrt(np.add.reduce(gap * gap, axis=1))  # np.linalg.norm's own arithmetic
    dist = axis_d - k.ra - k.rb
    if not full:
        return dist, gap, ca, cb
    ok = axis_d > 1e-12
    if ok.all():
        n = gap / axis_d[:, None]
    else:  # axes that meet: no direction from the closest points
        n = gap / np.where(ok, axis_d, 1.0)[:, None]
        n[~ok] = _fallback_normals(d1[~ok], d2[~ok])
    return dist, n, ca + k.ra[:, None] * n, cb - k.rb[:, None] * n


def _clip01(x: np.ndarray) -> np.ndarray:
    """``x`` clipped to [0, 1] in place (what ``np.clip`` gives, in two ufunc calls)."""
    np.maximum(x, 0.0, out=x)
    return np.minimum(x, 1.0, out=x)


def _world_shape(shape: Any, R: np.ndarray, t: np.ndarray) -> Sphere | Capsule | Cylinder:
    if isinstance(shape, Sphere):
        return Sphere(R @ shape.center + t, shape.radius)
    if isinstance(shape, Capsule):
        return Capsule(R @ shape.a + t, R @ shape.b + t, shape.radius)
    return Cylinder(R @ shape.center + t, R @ shape.axis, shape.radius, shape.length)


@dataclass(frozen=True)
class SelfCollision:
    """Observers checked against each other, each pair with a smooth zone (issue 15).

    Args:
        observers: the observers (unique names), e.g. ``sik.observers_from_collision(robot)``.
        zone: thickness ``D`` [m] of the smooth zone around every pair, ``> 0``.
        pairs: ``"auto"`` (see the module docstring; resolved per robot by
            :meth:`pairs_for`) or a sequence of ``(name_a, name_b)`` observer names.
        below_levels: where the promoted pairs go in the second pass: 0 (the paper) above
            every user level; ``k`` below the user's ``k`` highest levels (e.g. 1 below "feet
            fixed", which pairs of the two legs would otherwise pull).  The guard's
            non-penetration rows hold whatever the level.

    Raises:
        InvalidInput: no observer, duplicate observer names, ``zone <= 0``, malformed pairs.
        ObserverNotFound: a pair names an observer that is not given (close names listed).
        InvalidPair: a pair of an observer with itself.
    """

    observers: tuple[Observer, ...]
    zone: float = field(default=0.05, kw_only=True)
    pairs: str | tuple[tuple[str, str], ...] = field(default="auto", kw_only=True)
    below_levels: int = field(default=0, kw_only=True)
    _bound: weakref.WeakKeyDictionary[Robot, _Resolved] = field(
        default_factory=weakref.WeakKeyDictionary, init=False, repr=False, compare=False)
    _query: DistanceQuery = field(default_factory=DistanceQuery, init=False, repr=False,
                                  compare=False)

    if TYPE_CHECKING:  # the generated __init__, typed for callers (accepts any sequence)

        def __init__(self, observers: Sequence[Observer], *, zone: float = 0.05,
                     pairs: str | Sequence[tuple[str, str]] = "auto",
                     below_levels: int = 0) -> None: ...

    def __post_init__(self) -> None:
        obs = tuple(self.observers) if not isinstance(self.observers, Observer) else ()
        if not obs:
            raise InvalidInput("observers", self.observers,
                               "at least one smoothik.Observer (a sequence of them)")
        for o in obs:
            if not isinstance(o, Observer):
                raise InvalidInput("observers", o, "smoothik.Observer objects")
        names = [o.name for o in obs]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise InvalidInput("observers", dup, "observers with distinct names")
        object.__setattr__(self, "observers", obs)
        zone = self.zone
        if isinstance(zone, bool) or not isinstance(zone, (int, float, np.floating)) \
                or not math.isfinite(zone) or zone <= 0.0:
            raise InvalidInput("zone", zone, "a finite thickness > 0 [m]")
        object.__setattr__(self, "zone", float(zone))
        k = self.below_levels
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
            raise InvalidInput("below_levels", k, "an integer >= 0 (user levels above the pairs)")
        if isinstance(self.pairs, str):
            if self.pairs != "auto":
                raise InvalidInput("pairs", self.pairs, '"auto" or a list of (name_a, name_b)')
            return
        checked: list[tuple[str, str]] = []
        for pair in self.pairs:
            if isinstance(pair, str) or len(pair) != 2 \
                    or not all(isinstance(n, str) for n in pair):
                raise InvalidInput("pairs", pair, "a (name_a, name_b) pair of observer names")
            for n in pair:
                if n not in names:
                    raise ObserverNotFound(n, names)
            if pair[0] == pair[1]:
                raise InvalidPair(pair, "a pair of an observer with itself")
            checked.append((pair[0], pair[1]))
        object.__setattr__(self, "pairs", tuple(checked))

    def __reduce__(self) -> tuple[Any, ...]:
        # Pickled without its per-robot cache and coal query (neither pickles; both rebuild).
        return (_rebuild_self_collision,
                (self.observers, self.zone, self.pairs, self.below_levels))

    # -- binding to a robot ------------------------------------------------------------------
    def _resolve(self, robot: Robot) -> _Resolved:
        cached = self._bound.get(robot)
        if cached is not None:
            return cached
        obs = self.observers
        fids = np.array([robot.frame_id(o.frame) for o in obs], dtype=int)
        support = np.zeros((len(obs), robot.nv))
        for i, fid in enumerate(fids):
            support[i] = robot.frame_support(int(fid))
        seg_a, seg_b, radius = _segments(obs)
        index = {o.name: i for i, o in enumerate(obs)}
        if isinstance(self.pairs, str):
            chosen = self._auto_pairs(robot, fids)
        else:
            chosen = [(index[a], index[b]) for a, b in self.pairs]
        ia = np.array([p[0] for p in chosen], dtype=int)
        ib = np.array([p[1] for p in chosen], dtype=int)
        round_ = np.array([not isinstance(o.shape, Cylinder) for o in obs], dtype=bool)
        resolved = _Resolved(fids, support, ia, ib, seg_a, seg_b, radius,
                             round_[ia] & round_[ib] if len(ia) else np.zeros(0, dtype=bool),
                             tuple((obs[i].name, obs[j].name) for i, j in chosen))
        self._bound[robot] = resolved
        return resolved

    def _auto_pairs(self, robot: Robot, fids: np.ndarray) -> list[tuple[int, int]]:
        model = robot.model
        joints = [int(model.frames[int(f)].parentJoint) for f in fids]
        srdf = srdf_path(robot)
        disabled = srdf_disabled_pairs(srdf) if srdf is not None else frozenset()
        candidates = []
        for i, j in itertools.combinations(range(len(self.observers)), 2):
            ji, jj = joints[i], joints[j]
            # Same rigid body, or a joint between the two bodies: adjacent in the tree.
            if ji == jj or model.parents[ji] == jj or model.parents[jj] == ji:
                continue
            if frozenset((self.observers[i].frame, self.observers[j].frame)) in disabled:
                continue
            candidates.append((i, j))
        if not candidates:
            return []
        # Drop the pairs that already overlap at the reference configuration.
        probe = _Resolved(fids, np.zeros((len(fids), robot.nv)),
                          np.array([c[0] for c in candidates]),
                          np.array([c[1] for c in candidates]),
                          *_segments(self.observers),
                          np.array([not isinstance(self.observers[i].shape, Cylinder)
                                    and not isinstance(self.observers[j].shape, Cylinder)
                                    for i, j in candidates]),
                          tuple((self.observers[i].name, self.observers[j].name)
                                for i, j in candidates))
        d = self._measure(robot.frame_placements_at(robot.q0), probe).distances
        return [c for c, dist in zip(candidates, d, strict=True) if dist > 0.0]

    def pairs_for(self, robot: Robot) -> tuple[tuple[str, str], ...]:
        """The checked pairs ``(name_a, name_b)`` on this robot (``"auto"`` resolved).

        Raises:
            FrameNotFound: an observer's frame is not in the robot.
        """
        return self._resolve(robot).pairs

    # -- distances and Jacobians -------------------------------------------------------------
    def measure(self, kin: Kinematics, *, core: str | None = None) -> SelfDistances:
        """Every checked pair at the configuration of ``kin``.

        Args:
            kin: the kinematics at the configuration.
            core: ``"compiled"`` (the default) or ``"python"``: which implementation of the
                closed form runs (the same arithmetic in the same order: the same results bit
                for bit on this kind of machine, to rounding on any; see
                :mod:`smoothik.core`).
        """
        return self._measure(kin.placements, self._resolve(kin.robot), _core_switch.resolve(core))

    def distances(self, robot: Robot, q: np.ndarray, *, core: str | None = None
                  ) -> SelfDistances:
        """Every checked pair at ``q``, from the robot's look-ahead data (``robot.data``, and
        so any :class:`~smoothik.Kinematics` view of it, is left untouched); ``core`` as for
        :meth:`measure`."""
        # Resolved first: resolving the auto pairs measures at the reference configuration on
        # the same look-ahead data, which would overwrite placements read before it.
        resolved = self._resolve(robot)
        core = _core_switch.resolve(core)
        return self._measure(robot.placements_at(robot.validate_q(q), core), resolved, core)

    def _measure(self, oMf: Any, res: _Resolved, core: str = "python") -> SelfDistances:
        """Every pair at placements ``oMf``: the closed form for spheres and capsules, coal
        for pairs with a cylinder; the compiled kernel when ``core`` says so and has one."""
        P = len(res.ia)
        k = res.kernel
        H = _homogeneous(oMf, k.frames)
        native = res.compiled(core)
        if native is not None:
            return SelfDistances(res.pairs, *native.measure(H))
        if k.all_closed:
            dist, normal, wa, wb = _closed_form(k, H, True)
        else:
            dist = np.empty(P)
            normal = np.empty((P, 3))
            wa = np.empty((P, 3))
            wb = np.empty((P, 3))
            if k.closed.size:
                c = k.closed
                dist[c], normal[c], wa[c], wb[c] = _closed_form(k, H, True)
            R = H[:, :3, :3]
            t = H[:, :3, 3]
            for m in np.flatnonzero(~res.closed):
                prox = self._coal_pair(int(res.ia[m]), int(res.ib[m]), R, t)
                dist[m] = prox.distance
                normal[m] = prox.normal
                wa[m] = prox.point_obstacle
                wb[m] = prox.point_other
        # The witnesses in their frames: Rᵀ (w − t), rotations and origins gathered per pair,
        # A's rows then B's.
        local = np.einsum("nji,nj->ni", H.take(k.take_rot),
                          np.concatenate((wa, wb)) - H.take(k.take_pos))
        return SelfDistances(res.pairs, dist, normal, wa, wb, local[:P], local[P:])

    def _distances_only(self, oMf: Any, res: _Resolved, core: str = "python") -> np.ndarray:
        """(P,) the distances of :meth:`_measure`, without normals or witnesses."""
        k = res.kernel
        H = _homogeneous(oMf, k.frames)
        native = res.compiled(core)
        if native is not None:
            return native.measure(H, False)[0]
        if k.all_closed:
            return _closed_form(k, H, False)[0]
        dist = np.empty(len(res.ia))
        if k.closed.size:
            dist[k.closed] = _closed_form(k, H, False)[0]
        R = H[:, :3, :3]
        t = H[:, :3, 3]
        for m in np.flatnonzero(~res.closed):
            dist[m] = self._coal_pair(int(res.ia[m]), int(res.ib[m]), R, t).distance
        return dist

    def _coal_pair(self, i: int, j: int, R: np.ndarray, t: np.ndarray) -> Any:
        a_world = _world_shape(self.observers[i].shape, R[i], t[i])
        return self._query.shape_distance(a_world, self.observers[j].shape, R[j], t[j])

    def relative_jacobians(self, kin: Kinematics, state: SelfDistances) -> np.ndarray:
        """(P, 3, nv) ``J_a − J_b`` of the witness points, fixed in their links.

        ``(J_a − J_b) Δq`` is the displacement [m] of A's witness relative to B's; the
        distance changes by ``−nᵀ (J_a − J_b) Δq`` to first order.
        """
        res = self._resolve(kin.robot)
        J = kin.data.J  # (6, nv) world twists of the joints (world axes, at the origin)
        return (_point_jacobians(J, state.witness_a, res.support[res.ia])
                - _point_jacobians(J, state.witness_b, res.support[res.ib]))


def _rebuild_self_collision(observers: tuple[Observer, ...], zone: float,
                            pairs: str | tuple[tuple[str, str], ...],
                            below_levels: int) -> SelfCollision:
    return SelfCollision(observers, zone=zone, pairs=pairs, below_levels=below_levels)


@dataclass(frozen=True)
class SelfPromotion:
    """A self-collision pair promoted to a relative-position effector for the second pass.

    Attributes:
        pair: ``(name_a, name_b)``.
        distance: signed distance now [m].
        end_distance: first-order distance at the end of pass 1's relative motion [m].
        state: ``"hard"`` (would end in penetration) or ``"zone"`` (inside the smooth zone).
        delta: displacement of A's witness relative to B's under pass 1's ``Δθ₁`` [m].
        corrected: the corrected relative displacement asked in the second pass [m].
        normal: unit normal from B toward A (the direction that separates A from B).
        jacobian: (3, nv) ``J_a − J_b`` of the witness points.
    """

    pair: tuple[str, str]
    distance: float
    end_distance: float
    state: str
    delta: np.ndarray
    corrected: np.ndarray
    normal: np.ndarray = field(repr=False)
    jacobian: np.ndarray = field(repr=False)


_PROMOTION_FIELDS = tuple(f.name for f in dataclasses.fields(SelfPromotion))


def _promotion(*values: Any) -> SelfPromotion:
    """A :class:`SelfPromotion` of ``values`` (its fields in order) without the frozen
    dataclass's ``__init__``, one ``object.__setattr__`` per field: it has nothing to check,
    and an update makes dozens."""
    promotion = object.__new__(SelfPromotion)
    promotion.__dict__.update(zip(_PROMOTION_FIELDS, values, strict=True))
    return promotion


class SelfPass:
    """One update's self-collision work (used by :meth:`smoothik.IK.step`).

    The paper's machinery on the relative motion of each pair's witness points: B plays the
    obstacle and A's witness the point, with the pair's zone ``D`` (docs/design.md §3 rules,
    pair by pair):

    * the guard's linearised non-penetration rows ``−nᵀ (J_a − J_b) Δq ≥ −max(d, 0)`` for the
      pairs closer than ``reach · D``;
    * :meth:`promotions`: under pass 1's ``Δθ₁`` the relative displacement ``Δ = (J_a − J_b)
      Δθ₁`` ends at ``d' = d − nᵀΔ``.  If ``d' < 0`` the end point is pushed onto the surface
      (``Δc = Δ + d' n``); if it approaches and ends in the zone (progressive mode), the part
      of its approach inside the zone is damped by the viscosity ``η(d', D)``;
    * :meth:`levels`: the promoted pairs as high-priority relative-position effectors
      ``(J_a − J_b) Δθ = Δc`` (or their normal row only), hard pairs in the level above.
    """

    def __init__(self, sc: SelfCollision, kin: Kinematics, reach: float = 2.0, *,
                 core: str | None = None) -> None:
        self.sc = sc
        self.kin = kin
        self.resolved = sc._resolve(kin.robot)
        self.core = _core_switch.resolve(core)
        # The compiled kernel or None (the NumPy reference then runs): the same arithmetic.
        self._native = self.resolved.compiled(self.core)
        self.state = sc._measure(kin.placements, self.resolved, self.core)
        self.reach = reach
        # (state, close pairs, their J_a − J_b) of the last guard_rows: promotions reuse it.
        self._close_jacobians: tuple[SelfDistances, np.ndarray, np.ndarray] | None = None

    def __len__(self) -> int:
        return len(self.state.pairs)

    def _jacobians(self, index: np.ndarray) -> np.ndarray:
        """(k, 3, nv) ``J_a − J_b`` of the pairs ``index`` (as :meth:`SelfCollision.
        relative_jacobians` computes them, both witnesses in one pass); the close pairs'
        are kept from :meth:`guard_rows` for :meth:`promotions`."""
        cached = self._close_jacobians
        if cached is not None and cached[0] is self.state:
            _, close, J = cached
            at = np.minimum(np.searchsorted(close, index), close.size - 1)
            kept = close[at] == index
            if kept.all():
                return J[at]
            if kept.any():  # the rest computed as below, each pair's rows on their own
                out = np.empty((index.size, 3, J.shape[2]))
                out[kept] = J[at[kept]]
                out[~kept] = self._jacobians_of(index[~kept])
                return out
        return self._jacobians_of(index)

    def _jacobians_of(self, index: np.ndarray) -> np.ndarray:
        """(k, 3, nv) ``J_a − J_b`` of the pairs ``index``, computed."""
        st, P, m = self.state, len(self), index.size
        if self._native is not None:
            return self._native.relative_jacobians(self.kin.data.J, st.witness_a, st.witness_b,
                                                   index.astype(np.int64, copy=False))
        cols = np.concatenate((index, P + index))
        points = np.concatenate((st.witness_a[index], st.witness_b[index]))
        jac = _point_jacobians_into(self.kin.data.J, points,
                                    self.resolved.kernel.support_ab[cols])
        return jac[:m] - jac[m:]

    def guard_rows(self) -> LinearInequalities | None:
        """The linearised non-penetration rows of the close pairs (None when none is close)."""
        close = np.flatnonzero(self.state.distances < self.reach * self.sc.zone)
        if not close.size:
            return None
        J = self._jacobians(close)
        self._close_jacobians = (self.state, close, J)
        rows = -np.einsum("pi,pin->pn", self.state.normals[close], J)
        return LinearInequalities.unchecked(rows, -np.maximum(self.state.distances[close], 0.0))

    def relative_motion(self, dq: np.ndarray) -> np.ndarray:
        """(P, 3) displacement of each A witness relative to its B witness under ``dq`` [m]."""
        k, st, P = self.resolved.kernel, self.state, len(self)
        # World twists of every observer's frame at once, then v₀ + ω × p at each witness:
        # both witnesses of every pair as (3, 2P) rows (the same products, element by element).
        tw = (self.resolved.support * dq) @ self.kin.data.J.T  # (N, 6)
        if self._native is not None:
            return self._native.relative_motion(tw, st.witness_a, st.witness_b)
        g = tw.take(k.take_twist_rows)  # (6, 2P): v₀ then ω, A then B
        w = np.concatenate((st.witness_a.T, st.witness_b.T), axis=1)  # contiguous rows
        vel = g[:3] + _cross_rows(g[3:], w)
        return np.ascontiguousarray((vel[:, :P] - vel[:, P:]).T)

    def promotions(self, dq: np.ndarray, law: Any, hard_only: bool,
                   skip: frozenset[tuple[str, str]] = frozenset()) -> list[SelfPromotion]:
        """The pairs pass 1's ``dq`` would take into their zone (or into each other)."""
        if not len(self):
            return []
        st, D = self.state, self.sc.zone
        delta = self.relative_motion(dq)
        m = -st.normals  # from B (the "obstacle") toward A (the point)
        dn = np.einsum("pi,pi->p", m, delta)  # < 0: approaching
        d0 = st.distances
        end = d0 + dn
        hard = end < 0.0
        picked = np.flatnonzero(hard if hard_only else hard | ((dn < 0.0) & (end < D)))
        if not picked.size:
            return []
        delta_p, m_p = delta[picked], m[picked]
        end_p, d0_p, dn_p = end[picked], d0[picked], dn[picked]
        h = hard[picked]
        # Along m, a hard pair's end is pushed onto the surface (by −d'); a zone pair's
        # approach inside the zone is damped by η(d', D), the part that brings A to the
        # zone's border kept.
        push = end_p.copy()
        z = ~h
        if z.any():
            eta = np.asarray(law(end_p[z], D), dtype=float)
            dn_z, d0_z = dn_p[z], d0_p[z]
            dn_out = np.where(d0_z < D, 0.0, np.maximum(dn_z, D - d0_z))
            push[z] = eta * (dn_z - dn_out)
        corrected = delta_p - push[:, None] * m_p
        J = self._jacobians(picked)
        out = []
        pairs = st.pairs
        for k, (idx, dist, end_k, is_hard) in enumerate(zip(
                picked.tolist(), d0_p.tolist(), end_p.tolist(), h.tolist(), strict=True)):
            pair = pairs[idx]
            if pair in skip:
                continue
            out.append(_promotion(pair, dist, end_k, "hard" if is_hard else "zone",
                                  delta_p[k], corrected[k], m_p[k], J[k]))
        return out

    @staticmethod
    def levels(promotions: Sequence[SelfPromotion], rows: str = "position"
               ) -> list[LevelRows]:
        """The promoted pairs' levels: the hard pairs, then the zone pairs, closest first."""
        hard = [p for p in promotions if p.state == "hard"]
        smooth = sorted((p for p in promotions if p.state != "hard"),
                        key=lambda p: p.end_distance)
        blocks = []
        for group in (hard, smooth):
            if not group:
                continue
            if rows == "normal":
                A = np.vstack([p.normal @ p.jacobian for p in group])
                b = np.array([p.normal @ p.corrected for p in group])
            else:
                A = np.vstack([p.jacobian for p in group])
                b = np.concatenate([p.corrected for p in group])
            blocks.append(LevelRows(A, b))
        return blocks

    def distances_at(self, q: np.ndarray) -> np.ndarray:
        """Every pair's distance at ``q`` (look-ahead data) [m]."""
        robot = self.kin.robot
        return self.sc._distances_only(robot.placements_at(q, self.core), self.resolved,
                                       self.core)


def _cross_rows(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(3, M) ``u × v`` of (3, M) rows: ``np.cross``'s products and differences, element by
    element (so its results, bit for bit)."""
    out = np.empty((3, u.shape[1]))
    np.subtract(u[1] * v[2], u[2] * v[1], out=out[0])
    np.subtract(u[2] * v[0], u[0] * v[2], out=out[1])
    np.subtract(u[0] * v[1], u[1] * v[0], out=out[2])
    return out


#: Row i of p × ω is p_j ω_k − p_k ω_j for (j, k) = (1, 2), (2, 0), (0, 1).
_J_OF_ROW = np.array([1, 2, 0])
_K_OF_ROW = np.array([2, 0, 1])


def _point_jacobians_into(J: np.ndarray, points: np.ndarray, support: np.ndarray
                          ) -> np.ndarray:
    """:func:`_point_jacobians` as five whole-array operations: the same products and
    differences element by element, so the same values, bit for bit."""
    Jv, Jw = J[:3], J[3:]
    cross = (points[:, _J_OF_ROW, None] * Jw[_K_OF_ROW]
             - points[:, _K_OF_ROW, None] * Jw[_J_OF_ROW])
    return (Jv - cross) * support[:, None, :]


def _point_jacobians(J: np.ndarray, points: np.ndarray, support: np.ndarray) -> np.ndarray:
    """(P, 3, nv) Jacobians of world points fixed in frames whose supports are given:
    ``v = v₀ + ω × p`` of the world twist ``[v₀; ω]`` (data.J), masked by each support."""
    Jv, Jw = J[:3], J[3:]
    # p × ω per row (so that ω × p = −(p × ω)).
    cross = np.stack([
        points[:, 1, None] * Jw[2] - points[:, 2, None] * Jw[1],
        points[:, 2, None] * Jw[0] - points[:, 0, None] * Jw[2],
        points[:, 0, None] * Jw[1] - points[:, 1, None] * Jw[0],
    ], axis=1)  # (P, 3, nv)
    return (Jv[None] - cross) * support[:, None, :]


__all__ = [
    "SelfCollision",
    "SelfDistances",
    "SelfPass",
    "SelfPromotion",
    "closest_segment_points",
    "srdf_disabled_pairs",
    "srdf_path",
]
