"""Observers from a robot's collision model (issue 15).

:func:`observers_from_collision` reads the ``<collision>`` elements of the robot's URDF
(through ``pinocchio.buildGeomFromUrdf``, meshes found through example-robot-data's package
dirs) and puts one primitive on every link that has collision geometry, named after the link:

* a link whose only geometry is a URDF sphere or capsule keeps it as it is (a capsule becomes
  its minimal bounding sphere when ``shape="sphere"``); a cylinder is bounded tightly, by the
  smaller of the capsule along its axis and the fitted capsule, or by its minimal sphere (a
  cylinder kept as it is would need a coal query per pair, spheres and capsules have closed
  forms);
* anything else — meshes (coal BVH models), boxes, several geometries on one link — is bounded
  by a fitted capsule or sphere that contains every vertex (mesh vertices, box corners, and
  polytopes circumscribing the round primitives), then grown by ``margin``.

The fits (:func:`fit_capsule`, :func:`fit_sphere`) work on the convex hull's vertices.  The
sphere is the minimum enclosing ball (a convex programme, solved with SLSQP from a
Bădoiu–Clarkson start); the capsule takes each principal axis of the hull in turn, the
minimum enclosing circle of the projection across it, then the shortest segment whose end caps
still contain every point, and keeps the smallest volume.  Whatever the optimiser returns,
the final radius is the exact maximum over the points, so containment never depends on its
convergence.
"""

from __future__ import annotations

import math
import os
import sys
import weakref
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from smoothik.errors import InvalidInput, LinkWithoutGeometry, NoCollisionGeometry, UnknownName
from smoothik.geometry import Capsule, Cylinder, ObserverShape, Sphere
from smoothik.observers import Observer

if TYPE_CHECKING:
    from smoothik.robot import Robot

#: Shapes :func:`observers_from_collision` fits.
FIT_SHAPES = ("capsule", "sphere")

# Facets of the polygon circumscribing a cylinder's cap circles, and points of the polytope
# circumscribing a sphere: the fit then contains the round primitive exactly (the polytope
# contains it), at the cost of a slightly larger shape (1/cos(π/32) − 1 = 0.5 % of the radius).
_CIRCLE_SIDES = 32
_SPHERE_POINTS = 200


# -- loading ---------------------------------------------------------------------------------


def package_dirs(urdf: str | os.PathLike[str] | None = None) -> list[str]:
    """Directories where ``package://`` mesh paths are looked up.

    The URDF's folder and its parent, then example-robot-data's ``share`` folder (the one
    holding ``example-robot-data/``), then ``<site-packages>/cmeel.prefix/share``.
    """
    dirs: list[str] = []
    if urdf is not None:
        path = Path(urdf).resolve()
        dirs += [str(path.parent), str(path.parent.parent)]
        # A URDF inside example-robot-data: the folder above "example-robot-data".
        for parent in path.parents:
            if parent.name == "example-robot-data":
                dirs.append(str(parent.parent))
                break
    try:
        import example_robot_data as erd

        robots = Path(erd.getModelPath(os.path.join("talos_data", "robots",
                                                    "talos_reduced.urdf"))).resolve()
        # .../share/example-robot-data/robots → .../share
        dirs.append(str(robots.parent.parent))
    except (ImportError, OSError, ValueError):  # pragma: no cover - a dependency
        pass
    for site in sys.path:
        share = Path(site) / "cmeel.prefix" / "share"
        if share.is_dir():
            dirs.append(str(share))
    seen: list[str] = []
    for d in dirs:
        if d not in seen:
            seen.append(d)
    return seen


_LOADED: weakref.WeakKeyDictionary[Robot, pin.GeometryModel] = weakref.WeakKeyDictionary()


def load_collision_model(robot: Robot) -> pin.GeometryModel:
    """The collision :class:`pinocchio.GeometryModel` of ``robot`` (from its URDF).

    Loaded once per robot (meshes are slow to read), kept as long as the robot lives; a cache
    outside the :class:`~smoothik.Robot` keeps robots picklable for the worker processes.

    Raises:
        NoCollisionGeometry: the robot has no URDF or its URDF has no ``<collision>`` element.
    """
    cached = _LOADED.get(robot)
    if cached is not None:
        return cached
    source = getattr(robot, "source", "")
    try:
        if source == "generated" and robot.name.startswith("chain") and robot.name[5:].isdigit():
            from smoothik.models import chain_urdf

            geom = pin.buildGeomFromUrdfString(robot.model, chain_urdf(int(robot.name[5:])),
                                               pin.GeometryType.COLLISION)
        elif source and Path(source).is_file():
            geom = pin.buildGeomFromUrdf(robot.model, source, pin.GeometryType.COLLISION,
                                         package_dirs=package_dirs(source))
        else:
            raise NoCollisionGeometry(robot.name, "it was not loaded from a URDF file")
    except (RuntimeError, ValueError) as exc:
        raise NoCollisionGeometry(robot.name, f"its collision model does not load ({exc})") from exc
    if geom.ngeoms == 0:
        raise NoCollisionGeometry(robot.name, f"its URDF {source} has no <collision> element")
    _LOADED[robot] = geom
    return geom


# -- per-link geometry -----------------------------------------------------------------------


@dataclass(frozen=True)
class LinkGeometry:
    """The collision geometry of one link, in the link's frame.

    Attributes:
        link: the link (body frame) name.
        points: (M, 3) points [m] whose convex hull contains all of the link's collision
            geometry (mesh vertices, box corners, circumscribing polytopes of round shapes).
        mesh_vertices: (V, 3) the mesh vertices alone [m] (empty without a mesh).
        primitive: the link's geometry as an observer shape when it is a single URDF sphere,
            capsule or cylinder, else None.
        kinds: coal class name of each geometry on the link.
    """

    link: str
    points: np.ndarray
    mesh_vertices: np.ndarray
    primitive: ObserverShape | None
    kinds: tuple[str, ...]


def _fibonacci_sphere(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    phi = np.arccos(1.0 - 2.0 * i / n)
    theta = math.pi * (1.0 + 5.0**0.5) * i
    return np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], 1)


def _unit_sphere_cover() -> np.ndarray:
    """Vertices of a polytope that contains the unit ball (its inradius is exactly 1)."""
    from scipy.spatial import ConvexHull

    pts = _fibonacci_sphere(_SPHERE_POINTS)
    hull = ConvexHull(pts)
    # Facet planes n·x + off = 0 with outward unit n: the inradius is min(−off).
    inradius = float(np.min(-hull.equations[:, 3]))
    return pts / inradius


_UNIT_SPHERE_COVER: np.ndarray | None = None


def _sphere_cover(centre: np.ndarray, radius: float) -> np.ndarray:
    global _UNIT_SPHERE_COVER
    if _UNIT_SPHERE_COVER is None:
        _UNIT_SPHERE_COVER = _unit_sphere_cover()
    return centre + radius * _UNIT_SPHERE_COVER


def _disc_cover(radius: float, z: float) -> np.ndarray:
    """Polygon in the plane z circumscribing the circle of ``radius`` about the z axis."""
    a = 2.0 * math.pi * np.arange(_CIRCLE_SIDES) / _CIRCLE_SIDES
    r = radius / math.cos(math.pi / _CIRCLE_SIDES)
    return np.stack([r * np.cos(a), r * np.sin(a), np.full_like(a, z)], axis=1)


def _transform(M: pin.SE3, pts: np.ndarray) -> np.ndarray:
    return pts @ M.rotation.T + M.translation


def _geometry_points(geometry: object, M: pin.SE3) -> tuple[np.ndarray, bool]:
    """Points bounding one coal geometry, in the link frame; and whether it is a mesh."""
    import coal

    if isinstance(geometry, coal.Sphere):
        return _sphere_cover(M.translation, float(geometry.radius)), False
    if isinstance(geometry, coal.Capsule):
        h = float(geometry.halfLength)
        ends = np.array([[0.0, 0.0, -h], [0.0, 0.0, h]])
        r = float(geometry.radius)
        pts = np.vstack([_sphere_cover(e, r) for e in ends])
        return _transform(M, pts), False
    if isinstance(geometry, coal.Cylinder):
        h, r = float(geometry.halfLength), float(geometry.radius)
        return _transform(M, np.vstack([_disc_cover(r, -h), _disc_cover(r, h)])), False
    if isinstance(geometry, coal.Box):
        half = np.asarray(geometry.halfSide, dtype=float)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)],
                           dtype=float) * half
        return _transform(M, corners), False
    if hasattr(geometry, "vertices"):
        # Pinocchio applies the URDF's mesh scale when it loads the mesh (meshScale is kept for
        # the viewers): the vertices are already scaled (checked on Talos' mirrored legs in
        # tests/test_collision.py).
        verts = np.asarray(geometry.vertices(), dtype=float).reshape(-1, 3)
        return _transform(M, verts), True
    raise InvalidInput("collision geometry", type(geometry).__name__,
                       "a sphere, capsule, cylinder, box or mesh")


def _as_primitive(geometry: object, M: pin.SE3) -> ObserverShape | None:
    import coal

    if isinstance(geometry, coal.Sphere):
        return Sphere(M.translation, float(geometry.radius))
    axis = M.rotation[:, 2]
    if isinstance(geometry, coal.Capsule):
        h = float(geometry.halfLength)
        return Capsule(M.translation - h * axis, M.translation + h * axis, float(geometry.radius))
    if isinstance(geometry, coal.Cylinder):
        return Cylinder(M.translation, axis, float(geometry.radius),
                        2.0 * float(geometry.halfLength))
    return None


def link_geometries(robot: Robot) -> dict[str, LinkGeometry]:
    """The collision geometry of every link that has some, in each link's frame.

    Geometry placements in Pinocchio are relative to the parent *joint*; they are brought to
    the link's body frame (``frame.placement⁻¹ · geometry.placement``), the frame an
    :class:`~smoothik.Observer` is fixed to.

    Raises:
        NoCollisionGeometry: see :func:`load_collision_model`.
    """
    geom = robot.collision_model()
    model = robot.model
    grouped: dict[str, list[tuple[object, pin.SE3]]] = {}
    for go in geom.geometryObjects:
        frame = model.frames[int(go.parentFrame)]
        local = frame.placement.inverse() * go.placement
        grouped.setdefault(frame.name, []).append((go.geometry, local))
    out: dict[str, LinkGeometry] = {}
    for link, items in grouped.items():
        pts, mesh = [], []
        for g, M in items:
            p, is_mesh = _geometry_points(g, M)
            pts.append(p)
            if is_mesh:
                mesh.append(p)
        primitive = _as_primitive(*items[0]) if len(items) == 1 else None
        out[link] = LinkGeometry(
            link, np.vstack(pts), np.vstack(mesh) if mesh else np.zeros((0, 3)), primitive,
            tuple(type(g).__name__ for g, _ in items))
    return out


# -- fits ------------------------------------------------------------------------------------


def _hull_vertices(points: np.ndarray) -> np.ndarray:
    """The convex hull's vertices (the fits depend on them only); all points if flat."""
    from scipy.spatial import ConvexHull, QhullError

    if len(points) <= points.shape[1] + 1:
        return points
    try:
        return points[ConvexHull(points).vertices]
    except (QhullError, ValueError):
        return points


def _min_ball(points: np.ndarray) -> np.ndarray:
    """Centre of (nearly) the minimum enclosing ball of points in any dimension."""
    from scipy.optimize import minimize

    c = points.mean(axis=0)
    # Bădoiu–Clarkson: a start within a few per cent of the optimum.
    for k in range(1, 200):
        far = points[np.argmax(np.einsum("ij,ij->i", points - c, points - c))]
        c = c + (far - c) / (k + 1)
    r2 = float(np.max(np.einsum("ij,ij->i", points - c, points - c)))
    scale = max(r2, 1e-12)
    dim = points.shape[1]

    # min s  s.t.  s − |p − c|² ≥ 0 (convex: a concave function above zero), scaled to O(1).
    def cons(x: np.ndarray) -> np.ndarray:
        d = points - x[:dim]
        return (x[dim] - np.einsum("ij,ij->i", d, d)) / scale

    def cons_jac(x: np.ndarray) -> np.ndarray:
        J = np.empty((len(points), dim + 1))
        J[:, :dim] = 2.0 * (points - x[:dim]) / scale
        J[:, dim] = 1.0 / scale
        return J

    res = minimize(lambda x: x[dim] / scale, np.append(c, r2),
                   jac=lambda x: np.eye(dim + 1)[dim] / scale, method="SLSQP",
                   constraints=[{"type": "ineq", "fun": cons, "jac": cons_jac}],
                   options={"maxiter": 200, "ftol": 1e-12})
    if res.x is not None and np.all(np.isfinite(res.x)):
        cand = np.asarray(res.x[:dim])
        # Keep whichever centre gives the smaller exact radius.
        if np.max(np.sum((points - cand) ** 2, axis=1)) < r2:
            return cand
    return c


def _circle2(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    c = 0.5 * (a + b)
    return c, float(np.linalg.norm(a - c))


def _circle3(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, float]:
    """The circle through three points (the widest two-point circle if they are collinear)."""
    ab, ac = b - a, c - a
    den = 2.0 * (ab[0] * ac[1] - ab[1] * ac[0])
    if abs(den) < 1e-18:
        return max((_circle2(a, b), _circle2(a, c), _circle2(b, c)), key=lambda t: t[1])
    sb, sc = ab @ ab, ac @ ac
    centre = a + np.array([ac[1] * sb - ab[1] * sc, ab[0] * sc - ac[0] * sb]) / den
    return centre, float(np.linalg.norm(a - centre))


def _min_circle(points: np.ndarray) -> np.ndarray:
    """Centre of the minimum enclosing circle of 2-D points (Welzl's incremental algorithm,
    in a fixed pseudo-random order so that fits repeat exactly)."""
    pts = points[np.random.default_rng(0).permutation(len(points))]
    eps = 1e-12
    c, r = pts[0], 0.0
    for i in range(1, len(pts)):
        if np.linalg.norm(pts[i] - c) <= r + eps:
            continue
        c, r = pts[i], 0.0
        for j in range(i):
            if np.linalg.norm(pts[j] - c) <= r + eps:
                continue
            c, r = _circle2(pts[i], pts[j])
            for k in range(j):
                if np.linalg.norm(pts[k] - c) > r + eps:
                    c, r = _circle3(pts[i], pts[j], pts[k])
    return np.asarray(c, dtype=float)


def _points(points: object) -> np.ndarray:
    try:
        arr = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInput("points", points, "an (M, 3) array of numbers") from None
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] == 0 or not np.all(np.isfinite(arr)):
        raise InvalidInput("points", points, "a non-empty (M, 3) array of finite numbers")
    return arr


def fit_sphere(points: object, margin: float = 0.0) -> Sphere:
    """A sphere containing every point (near-minimum enclosing ball), radius grown by margin.

    Args:
        points: (M, 3) points [m].
        margin: added to the radius [m], ``>= 0``.
    """
    pts = _hull_vertices(_points(points))
    c = _min_ball(pts)
    r = float(np.sqrt(np.max(np.sum((pts - c) ** 2, axis=1))))
    return Sphere(c, r + margin)


def _capsule_along(pts: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """The smallest capsule with this axis direction that contains the points."""
    u = axis / np.linalg.norm(axis)
    e1 = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    plane = np.stack([pts @ e1, pts @ e2], axis=1)
    centre2 = _min_circle(_hull_vertices(plane))
    t = pts @ u
    rho = np.linalg.norm(plane - centre2, axis=1)
    R = float(np.max(rho))
    # A point beyond an end of the segment lies in that end's hemisphere iff its axial
    # distance past the end is at most √(R² − ρ²): the shortest segment follows.
    slack = np.sqrt(np.maximum(R * R - rho * rho, 0.0))
    hi = float(np.max(t - slack))
    lo = float(np.min(t + slack))
    if hi < lo:  # every point fits in one ball of radius R about the axis
        lo = hi = 0.5 * (lo + hi)
    base = centre2[0] * e1 + centre2[1] * e2
    return base + lo * u, base + hi * u, R


def capsule_volume(radius: float, length: float) -> float:
    """Volume [m³] of a capsule of this radius and segment length [m]."""
    return math.pi * radius**2 * length + 4.0 / 3.0 * math.pi * radius**3


def shape_volume(shape: ObserverShape) -> float:
    """Volume [m³] of a sphere, capsule or cylinder."""
    if isinstance(shape, Sphere):
        return 4.0 / 3.0 * math.pi * shape.radius**3
    if isinstance(shape, Capsule):
        return capsule_volume(shape.radius, float(np.linalg.norm(shape.b - shape.a)))
    return math.pi * shape.radius**2 * shape.length


def fit_capsule(points: object, margin: float = 0.0) -> Capsule:
    """A capsule containing every point, radius grown by margin.

    Tries each principal axis of the hull's vertices and keeps the smallest volume; along an
    axis, the radius is that of the minimum enclosing circle of the points projected across
    it and the segment the shortest whose end caps contain every point.

    Args:
        points: (M, 3) points [m].
        margin: added to the radius [m], ``>= 0``.
    """
    pts = _hull_vertices(_points(points))
    centred = pts - pts.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    axes = list(vt) + [np.array(a, dtype=float) for a in np.eye(3)]

    def volume(fit: tuple[np.ndarray, np.ndarray, float]) -> float:
        return capsule_volume(fit[2], float(np.linalg.norm(fit[1] - fit[0])))

    fits = [(_capsule_along(pts, axis), axis) for axis in axes]
    (best, axis) = min(fits, key=lambda f: volume(f[0]))
    best_volume = volume(best)
    # Pattern search on the axis direction from the best principal axis: tilts of δ about two
    # perpendicular directions, δ halved when none helps (down to about 0.06°).
    e1 = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    delta = 0.1
    while delta > 1e-3:
        e2 = np.cross(axis, e1)
        improved = False
        for step in (e1, -e1, e2, -e2):
            trial = axis + math.tan(delta) * step
            trial /= np.linalg.norm(trial)
            fit = _capsule_along(pts, trial)
            v = volume(fit)
            if v < best_volume * (1.0 - 1e-9):
                best, best_volume, axis, improved = fit, v, trial, True
                e1 = np.cross(axis, e2)
                e1 /= np.linalg.norm(e1)
                break
        if not improved:
            delta *= 0.5
    a, b, R = best
    return Capsule(a, b, R + margin)


# -- observers -------------------------------------------------------------------------------


def _grown(shape: ObserverShape, margin: float) -> ObserverShape:
    if margin == 0.0:
        return shape
    if isinstance(shape, Sphere):
        return Sphere(shape.center, shape.radius + margin)
    if isinstance(shape, Capsule):
        return Capsule(shape.a, shape.b, shape.radius + margin)
    raise InvalidInput("shape", shape, "a sphere or capsule to grow")


def _link_shape(geom: LinkGeometry, shape: str, margin: float) -> ObserverShape:
    prim = geom.primitive
    if isinstance(prim, Cylinder) and shape == "capsule":
        # Bounded by a capsule rather than kept: pairs of spheres and capsules have closed-form
        # distances (self-collision, obstacles), a cylinder needs a coal query per pair.
        along = Capsule(prim.center - 0.5 * prim.length * prim.axis,
                        prim.center + 0.5 * prim.length * prim.axis, prim.radius)
        fitted = fit_capsule(geom.points)
        best = along if shape_volume(along) <= shape_volume(fitted) else fitted
        return _grown(best, margin)
    if prim is not None:
        if isinstance(prim, Sphere) or shape == "capsule":
            return _grown(prim, margin)
        if isinstance(prim, Capsule):  # its minimal ball: about the midpoint
            half = 0.5 * float(np.linalg.norm(prim.b - prim.a))
            return Sphere(0.5 * (prim.a + prim.b), half + prim.radius + margin)
        # A cylinder's minimal ball: about its centre, through the rims.
        return Sphere(prim.center, math.hypot(prim.radius, 0.5 * prim.length) + margin)
    if shape == "capsule":
        return fit_capsule(geom.points, margin)
    return fit_sphere(geom.points, margin)


def observers_from_collision(
    robot: Robot,
    shape: str = "capsule",
    *,
    links: Sequence[str] | None = None,
    margin: float = 0.0,
) -> list[Observer]:
    """One observer per link with collision geometry, named after the link.

    Args:
        robot: a robot loaded from a URDF with ``<collision>`` elements.
        shape: ``"capsule"`` or ``"sphere"``: the shape fitted to meshes, boxes, cylinders and
            links with several geometries.  A single URDF sphere or capsule is kept as it is
            (with ``"sphere"``, a capsule becomes its minimal bounding sphere).
        links: only these links (default: every link with collision geometry), in this order.
        margin: grows every shape [m] (radius; a cylinder also by ``margin`` at each end).

    Returns:
        The observers, in the collision model's order (or that of ``links``).

    Raises:
        NoCollisionGeometry: the robot has no collision model.
        UnknownName: ``shape`` is not one of :data:`FIT_SHAPES`.
        FrameNotFound: a name in ``links`` has no collision geometry (close names listed).
        InvalidInput: a negative or non-finite margin.
    """
    if shape not in FIT_SHAPES:
        raise UnknownName("shape", shape, FIT_SHAPES)
    if not isinstance(margin, (int, float)) or not math.isfinite(margin) or margin < 0.0:
        raise InvalidInput("margin", margin, "a finite length >= 0 [m]")
    geoms = link_geometries(robot)
    if links is None:
        names = list(geoms)
    else:
        if isinstance(links, str):
            raise InvalidInput("links", links, "a sequence of link names, not one string")
        names = list(links)
        for name in names:
            if name not in geoms:
                raise LinkWithoutGeometry(str(name), tuple(geoms))
    return [Observer(name, _link_shape(geoms[name], shape, float(margin)), name=name)
            for name in names]


__all__ = [
    "FIT_SHAPES",
    "LinkGeometry",
    "capsule_volume",
    "fit_capsule",
    "fit_sphere",
    "link_geometries",
    "load_collision_model",
    "observers_from_collision",
    "package_dirs",
    "shape_volume",
]
