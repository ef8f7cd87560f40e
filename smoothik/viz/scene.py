"""Drawing a scene run in meshcat: robot, obstacles with their zones, observers, targets.

:func:`draw_run` fills a ``meshcat.Visualizer`` (live, or the offline recorder of
:mod:`smoothik.viz.offline`) with

* the robot's visual geometry (meshes from the URDF, through Pinocchio's
  ``MeshcatVisualizer``; the shipped ``chain15`` and ``human22`` have primitives only);
* every obstacle, opaque grey, with its smooth zone of thickness ``D`` as a translucent blue
  shell (a half-space is drawn as a square slab around the scene);
* every observer, coloured by its state at each update (:mod:`smoothik.timeline`): green free,
  amber inside a zone, red hard-colliding (inside an obstacle), violet promoted;
* the targets of the position, frame and centre-of-mass tasks (magenta markers);

and one meshcat animation over the run's updates (``fps`` updates per second): the robot's
links, the observers' placements and colours, moving obstacles and moving targets.  Lengths
are metres, in the world frame (z up).  The whole scene is shifted so that its centre is at the
origin, where meshcat's camera orbits.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike

from smoothik.errors import InvalidInput, MissingExtra
from smoothik.geometry import (
    Capsule,
    Cylinder,
    HalfSpace,
    ObserverShape,
    Obstacle,
    Sphere,
)
from smoothik.geometry.checks import vector3 as _vec3
from smoothik.observers import Observer
from smoothik.robot import Robot
from smoothik.scenes.base import SceneRun
from smoothik.tasks import CoMTask, FrameTask, Level, PositionTask, Task
from smoothik.timeline import OBSERVER_STATES, Timeline, shown_observers

#: Observer colour per state (0xRRGGBB), in the order of :data:`OBSERVER_STATES`.
STATE_COLOURS = {"free": 0x2CA02C, "zone": 0xFFB000, "hard": 0xD62728, "promoted": 0x9B59B6}
#: Words shown in the legend for each state.
STATE_LABELS = {"free": "free", "zone": "in a smooth zone", "hard": "hard-colliding (inside)",
                "promoted": "promoted (2nd pass)"}
OBSTACLE_COLOUR = 0x9A9A9A
ZONE_COLOUR = 0x3A7BD5
ZONE_OPACITY = 0.18
TARGET_COLOUR = 0xE020E0
#: Radius of a target marker [m].
TARGET_RADIUS_M = 0.025
#: Thickness of the slab drawn for the solid side of a half-space [m].
HALFSPACE_SLAB_M = 0.02
#: Default playback speed [updates per second].
DEFAULT_FPS = 30.0
#: Background gradient (top, bottom), RGB in [0, 1].
BACKGROUND = ((0.96, 0.96, 0.98), (0.78, 0.80, 0.84))


def require_meshcat(feature: str = "smoothik.viz") -> None:
    """Raise :class:`~smoothik.errors.MissingExtra` unless meshcat can be imported."""
    try:
        import meshcat  # noqa: F401
        import meshcat.geometry  # noqa: F401
    except ImportError:
        raise MissingExtra(feature, "meshcat") from None


@dataclass(frozen=True)
class Framing:
    """Where the scene is and where the camera looks from.

    Attributes:
        centre: world point put at the viewer's origin (the camera orbits around it) [m].
        extent: size of the scene (diagonal of the robot's bounding box over the run) [m].
        camera: camera position relative to ``centre``, world axes [m].
    """

    centre: np.ndarray
    extent: float
    camera: np.ndarray


def framing(run: SceneRun, camera_direction: Sequence[float] | None = None,
            distance: float | None = None) -> Framing:
    """Frame the robot over the whole run: centre and size of the bounding box of its frames.

    The camera looks from ``camera_direction`` (world axes; default: from above for a planar
    robot, from the right side, a little to the front and above otherwise) at ``distance``
    metres (default: 1.1 × the extent, at least 1 m), mirrored out of any half-space.
    """
    return framing_of(run.setup.robot, run.trajectory, run.setup.obstacles(0),
                      camera_direction, distance)


def framing_of(robot: Robot, trajectory: Sequence[np.ndarray], obstacles: Sequence[Obstacle],
               camera_direction: Sequence[float] | None = None,
               distance: float | None = None) -> Framing:
    """:func:`framing` of the configurations ``trajectory`` among ``obstacles``."""
    stride = max(1, len(trajectory) // 40)
    points: list[np.ndarray] = []
    for q in list(trajectory[::stride]) + [trajectory[-1]]:
        kin = robot.compute_kinematics(q, with_com=False)
        points.extend(kin.data.oMf[i].translation.copy() for i in range(robot.model.nframes))
    pts = np.array(points)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = 0.5 * (lo + hi)
    extent = max(float(np.linalg.norm(hi - lo)), 0.3)
    planar = hi[2] - lo[2] < 1e-6
    if camera_direction is None:
        camera_direction = (0.0, -0.3, 1.0) if planar else (0.45, -1.0, 0.3)
    direction = np.asarray(camera_direction, dtype=float)
    direction /= np.linalg.norm(direction)
    dist = max(1.1 * extent, 1.0) if distance is None else float(distance)
    for o in obstacles:
        # A camera inside a half-space (a wall) would see only the wall: mirror it out.
        if isinstance(o, HalfSpace) and float(o.normal @ (centre + dist * direction)) < o.offset:
            direction = direction - 2.0 * float(direction @ o.normal) * np.asarray(o.normal)
    return Framing(centre, extent, dist * direction)


# -- geometry helpers ------------------------------------------------------------------------


def _translation(p: ArrayLike) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = p
    return T


def _rotation_z_to(u: np.ndarray) -> np.ndarray:
    """A rotation taking the z axis onto the unit vector ``u``."""
    quat = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), np.asarray(u, dtype=float))
    return quat.toRotationMatrix()


#: three.js cylinders are along y: this rotation takes y onto z.
_Y_TO_Z = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def _pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def _material(colour: int, opacity: float = 1.0) -> Any:
    import meshcat.geometry as mg

    if opacity < 1.0:
        # depthWrite off: what is inside a translucent shell stays visible.
        return mg.MeshLambertMaterial(color=colour, opacity=opacity, transparent=True,
                                      depthWrite=False)
    return mg.MeshLambertMaterial(color=colour)


def _capsule(length: float, radius: float) -> Any:
    from pinocchio.visualize.meshcat_visualizer import createCapsule

    return createCapsule(length, max(radius, 1e-3))


def _shape_geometry(shape: ObserverShape | Obstacle, inflate: float = 0.0
                    ) -> tuple[Any, np.ndarray]:
    """meshcat geometry of a sphere, capsule or cylinder grown by ``inflate`` metres, and its
    pose in the shape's coordinates (4 × 4)."""
    import meshcat.geometry as mg

    if isinstance(shape, Sphere):
        return mg.Sphere(shape.radius + inflate), _translation(shape.center)
    if isinstance(shape, Capsule):
        axis = shape.b - shape.a
        length = float(np.linalg.norm(axis))
        R = _rotation_z_to(axis / length) if length > 0 else np.eye(3)
        return _capsule(length, shape.radius + inflate), _pose(R, 0.5 * (shape.a + shape.b))
    if isinstance(shape, Cylinder):
        R = _rotation_z_to(shape.axis) @ _Y_TO_Z
        geom = mg.Cylinder(shape.length + 2 * inflate, shape.radius + inflate)
        return geom, _pose(R, shape.center)
    raise TypeError(f"no drawing for {type(shape).__name__}")


def _halfspace_slabs(h: HalfSpace, centre: np.ndarray, side: float
                     ) -> list[tuple[Any, np.ndarray, int, float]]:
    """The solid slab and the zone slab of a half-space ``n·x ≤ offset``, as
    (geometry, pose, colour, opacity), square of ``side`` metres around ``centre``."""
    import meshcat.geometry as mg

    n = np.asarray(h.normal)
    foot = centre - (float(n @ centre) - h.offset) * n  # centre projected onto the surface
    R = _rotation_z_to(n)
    body = (mg.Box([side, side, HALFSPACE_SLAB_M]), _pose(R, foot - 0.5 * HALFSPACE_SLAB_M * n),
            OBSTACLE_COLOUR, 1.0)
    zone = (mg.Box([side, side, h.zone]), _pose(R, foot + 0.5 * h.zone * n), ZONE_COLOUR,
            ZONE_OPACITY)
    return [body, zone]


def _obstacle_reference(o: Obstacle) -> np.ndarray:
    """A point that moves with the obstacle (its translation between updates) [m]."""
    if isinstance(o, Sphere | Cylinder):
        return np.asarray(o.center)
    if isinstance(o, Capsule):
        return np.asarray(o.a)
    if isinstance(o, HalfSpace):
        return np.asarray(o.normal) * o.offset
    raise InvalidInput("obstacle", o, "a Sphere, Capsule, Cylinder or HalfSpace")


def _three_position_quaternion(T: np.ndarray) -> tuple[list[float], list[float]]:
    """Position and quaternion (x, y, z, w) that three.js's ``Matrix4.decompose`` finds for
    ``T`` (which may carry a scale, negative for a mirrored mesh): animation keys must agree
    with the scale decomposed from the static transform."""
    M = T[:3, :3]
    scale = np.linalg.norm(M, axis=0)
    if np.linalg.det(M) < 0:
        scale[0] = -scale[0]
    R = M / scale[None, :]
    quat = pin.Quaternion(R).coeffs()  # x, y, z, w
    return [float(v) for v in T[:3, 3]], [float(v) for v in quat]


# -- the robot -------------------------------------------------------------------------------


def visual_model(robot: Robot) -> pin.GeometryModel:
    """The robot's visual geometry from its URDF (meshes resolved from the URDF's folders and
    their parents, where example-robot-data's ``package://`` paths live)."""
    if robot.source == "generated" and robot.name.startswith("chain"):
        from smoothik.models import chain_urdf

        xml = chain_urdf(int(robot.name[5:]))
        return pin.buildGeomFromUrdfString(robot.model, xml, pin.GeometryType.VISUAL)
    urdf = Path(robot.source).resolve()
    dirs = [str(p) for p in urdf.parents][:8]
    return pin.buildGeomFromUrdf(robot.model, str(urdf), pin.GeometryType.VISUAL,
                                 package_dirs=dirs)


class _RobotDrawing:
    """The robot in meshcat through Pinocchio's ``MeshcatVisualizer``."""

    def __init__(self, root: Any, robot: Robot) -> None:
        from pinocchio.visualize import MeshcatVisualizer

        self.model = robot.model
        self.visual = visual_model(robot)
        self.viz = MeshcatVisualizer(robot.model, None, self.visual)
        self.viz.initViewer(viewer=root)
        self.viz.loadViewerModel(rootNodeName="robot")
        # Node names relative to ``root`` (the animation frames are views into it).
        self.nodes = [self.viz.getViewerNodeName(g, pin.GeometryType.VISUAL)
                      for g in self.visual.geometryObjects]

    def display(self, q: np.ndarray) -> None:
        self.viz.display(q)

    def key(self, frame: Any, q: np.ndarray) -> None:
        """Animation keys of every visual geometry at ``q``."""
        pin.forwardKinematics(self.model, self.viz.data, q)
        pin.updateGeometryPlacements(self.model, self.viz.data, self.visual, self.viz.visual_data)
        for k, (g, node) in enumerate(zip(self.visual.geometryObjects, self.nodes, strict=True)):
            T = self.viz.visual_data.oMg[k].homogeneous @ np.diag([*g.meshScale, 1.0])
            pos, quat = _three_position_quaternion(T)
            frame[node].set_property("position", "vector3", pos)
            frame[node].set_property("quaternion", "quaternion", quat)


# -- the scene -------------------------------------------------------------------------------


def _draw_obstacles(root: Any, obstacles: Sequence[Obstacle], centre: np.ndarray,
                    side: float) -> None:
    for j, o in enumerate(obstacles):
        node = root[f"obstacles/{j}"]
        parts: list[tuple[Any, np.ndarray, int, float]]
        if isinstance(o, HalfSpace):
            parts = _halfspace_slabs(o, centre, side)
        else:
            body, pose = _shape_geometry(o)
            zone, zone_pose = _shape_geometry(o, inflate=o.zone)
            parts = [(body, pose, OBSTACLE_COLOUR, 1.0), (zone, zone_pose, ZONE_COLOUR,
                                                           ZONE_OPACITY)]
        for name, (geom, pose, colour, opacity) in zip(("body", "zone"), parts, strict=True):
            node[name].set_object(geom, _material(colour, opacity))
            node[name].set_transform(pose)


def _draw_observers(root: Any, observers: Sequence[Observer], states: np.ndarray) -> None:
    for i, obs in enumerate(observers):
        geom, pose = _shape_geometry(obs.shape)
        for state in OBSERVER_STATES:
            node = root[f"observers/{i}/{state}"]
            node.set_object(geom, _material(STATE_COLOURS[state]))
            node.set_transform(pose)
            node.set_property("visible", OBSERVER_STATES[states[i]] == state)


def _targets(run: SceneRun, t: int) -> list[tuple[str, np.ndarray]]:
    """(kind, world pose 4 × 4) of every task target at configuration ``t``."""
    return target_poses(run.setup.levels(t, run.trajectory[t]))


def target_poses(targets: Iterable[Any]) -> list[tuple[str, np.ndarray]]:
    """(kind, world pose 4 × 4) of each target: levels and tasks give their position, frame
    and centre-of-mass targets (``"point"``, ``"frame"``, ``"ground"`` for a CoM kept over a
    point of the ground); a ``pinocchio.SE3`` is a frame, 3 numbers a point [m]."""
    out: list[tuple[str, np.ndarray]] = []
    for item in targets:
        if isinstance(item, Level):
            out.extend(target_poses(item.tasks))
        elif isinstance(item, PositionTask):
            out.append(("point", _translation(item.target)))
        elif isinstance(item, FrameTask):
            out.append(("frame", item.target.homogeneous))
        elif isinstance(item, CoMTask):
            p = np.array(item.target, dtype=float)
            if item.axes == "xy":
                p[2] = 0.0  # the CoM is kept over this point of the ground
            out.append(("ground" if item.axes == "xy" else "point", _translation(p)))
        elif isinstance(item, Task):
            continue  # joint-space tasks have nothing to draw
        elif isinstance(item, pin.SE3):
            out.append(("frame", item.homogeneous))
        else:
            out.append(("point", _translation(_vec3(item, "targets"))))
    return out


def _draw_targets(root: Any, targets: Sequence[tuple[str, np.ndarray]], start: int = 0) -> None:
    """Markers of ``targets``, numbered from ``start`` (a frame with more targets than the
    ones drawn adds its own)."""
    import meshcat.geometry as mg

    for k, (kind, pose) in enumerate(targets, start):
        node = root[f"targets/{k}"]
        if kind == "frame":
            node["marker"].set_object(mg.Box([0.06, 0.04, 0.01]), _material(TARGET_COLOUR, 0.6))
            node["axes"].set_object(mg.triad(0.08))
        elif kind == "ground":
            node["marker"].set_object(mg.Cylinder(0.004, 0.04), _material(TARGET_COLOUR, 0.8))
            node["marker"].set_transform(_pose(_Y_TO_Z, np.zeros(3)))
        else:
            node["marker"].set_object(mg.Sphere(TARGET_RADIUS_M), _material(TARGET_COLOUR, 0.8))
        node.set_transform(pose)


def _set_view(vis: Any, fr: Framing) -> None:
    """Background, grid at the ground under the shifted scene, camera around the origin."""
    top, bottom = BACKGROUND
    vis["/Background"].set_property("top_color", list(top))
    vis["/Background"].set_property("bottom_color", list(bottom))
    vis["/Axes"].set_property("visible", False)
    vis["/Grid"].set_transform(_translation(-fr.centre))
    x, y, z = fr.camera
    # The camera lives in meshcat's y-up "rotated" frame: world (x, y, z) is (x, z, −y) there.
    vis["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])


@dataclass(frozen=True)
class Frame:
    """What one shown configuration looks like.

    Attributes:
        q: the configuration.
        obstacles: the obstacles at that moment.
        states: (N,) observer state codes, indices into :data:`OBSERVER_STATES`.
        targets: (kind, world pose 4 × 4) of each target (see :func:`target_poses`).
        clearance: smallest observer–obstacle distance [m] (``inf`` when none).
    """

    q: np.ndarray
    obstacles: tuple[Obstacle, ...]
    states: np.ndarray
    targets: tuple[tuple[str, np.ndarray], ...]
    clearance: float


def run_frames(run: SceneRun, tl: Timeline) -> list[Frame]:
    """The frames of a scene run: its configurations with the timeline's observer states (those
    of :func:`~smoothik.timeline.shown_observers`: self-collision pairs colour theirs)."""
    _, states = shown_observers(run, tl)
    clearance = (tl.clearance.min(axis=1) if tl.clearance.shape[1]
                 else np.full(len(run.trajectory), np.inf))
    return [Frame(q, tl.obstacles[t], states[t], tuple(_targets(run, t)),
                  float(clearance[t])) for t, q in enumerate(run.trajectory)]


def draw_scene(root: Any, robot: Robot, observers: Sequence[Observer], frame: Frame,
               fr: Framing) -> _RobotDrawing:
    """Draw the robot at ``frame.q``, the obstacles, observers and targets of ``frame`` under
    ``root``, shifted by the framing; returns the robot's drawing (to move it later)."""
    root.set_transform(_translation(-fr.centre))
    drawing = _RobotDrawing(root, robot)
    drawing.display(frame.q)
    _draw_obstacles(root, frame.obstacles, fr.centre, max(1.2, fr.extent))
    _draw_observers(root, observers, frame.states)
    _draw_targets(root, frame.targets)
    return drawing


def moving_obstacles(frames: Sequence[Frame]) -> list[int]:
    """Indices of the obstacles of the first frame that move in some later frame."""
    ref0 = [_obstacle_reference(o) for o in frames[0].obstacles]
    return [j for j in range(len(ref0))
            if any(len(f.obstacles) == len(ref0)
                   and not np.allclose(_obstacle_reference(f.obstacles[j]), ref0[j])
                   for f in frames)]


def obstacle_shift(frames: Sequence[Frame], t: int, j: int) -> np.ndarray:
    """How far obstacle ``j`` moved from the first frame to frame ``t`` [m]."""
    return (_obstacle_reference(frames[t].obstacles[j])
            - _obstacle_reference(frames[0].obstacles[j]))


def draw_frames(vis: Any, robot: Robot, observers: Sequence[Observer], frames: Sequence[Frame],
                *, fps: float = DEFAULT_FPS, fr: Framing | None = None,
                play: bool = True) -> None:
    """Draw the first of ``frames`` in the meshcat visualizer ``vis`` and load an animation
    over all of them (``fps`` frames per second): robot, observers' placements and colours,
    moving obstacles, moving targets."""
    import meshcat.animation as ma

    fr = framing_of(robot, [f.q for f in frames], frames[0].obstacles) if fr is None else fr
    root = vis["smoothik"]
    _set_view(vis, fr)
    drawing = draw_scene(root, robot, observers, frames[0], fr)
    frame_ids = [robot.frame_id(o.frame) for o in observers]
    moving = moving_obstacles(frames)
    # Every target any frame has: drawn with the first frame that has it (its marker's kind
    # from there), shown in the frames that have it.
    targets0 = list(frames[0].targets)
    for f in frames:
        if len(f.targets) > len(targets0):
            _draw_targets(root, f.targets[len(targets0):], len(targets0))
            targets0.extend(f.targets[len(targets0):])
    anim = ma.Animation(default_framerate=fps)
    last = len(frames) - 1
    for t, f in enumerate(frames):
        with anim.at_frame(root, t) as key:
            drawing.key(key, f.q)
            kin = robot.compute_kinematics(f.q, with_com=False)
            for i, fid in enumerate(frame_ids):
                key[f"observers/{i}"].set_transform(kin.data.oMf[fid].homogeneous)
                if t in (0, last) or f.states[i] != frames[t - 1].states[i]:
                    for state in OBSERVER_STATES:
                        key[f"observers/{i}/{state}"].set_property(
                            "visible", "boolean", OBSERVER_STATES[f.states[i]] == state)
            for j in moving:
                key[f"obstacles/{j}"].set_transform(_translation(obstacle_shift(frames, t, j)))
            for k, (_, pose) in enumerate(f.targets):
                if t in (0, last) or not np.allclose(pose, targets0[k][1]):
                    key[f"targets/{k}"].set_transform(pose)
            for k in range(len(targets0)):
                shown = k < len(f.targets)
                if t in (0, last) or shown != (k < len(frames[t - 1].targets)):
                    key[f"targets/{k}"].set_property("visible", "boolean", shown)
    vis.set_animation(anim, play=play, repetitions=1)


def draw_run(vis: Any, run: SceneRun, tl: Timeline, *, fps: float = DEFAULT_FPS,
             fr: Framing | None = None, play: bool = True) -> None:
    """Draw ``run`` in the meshcat visualizer ``vis`` and load its animation.

    Args:
        vis: a ``meshcat.Visualizer``.
        run: the scene run.
        tl: its :class:`~smoothik.timeline.Timeline` (observer states per update).
        fps: playback speed [updates per second].
        fr: framing of the scene (default: :func:`framing` of the run).
        play: start playing the animation when the page opens.
    """
    draw_frames(vis, run.setup.robot, shown_observers(run, tl)[0], run_frames(run, tl),
                fps=fps, fr=framing(run) if fr is None else fr, play=play)


def legend_html(run: SceneRun, tl: Timeline) -> str:
    """A small HTML legend (scene, mode, colours of the observer states) for the page."""
    return legend_box(run_title(run), run.min_clearance, tl.zones,
                      bool(shown_observers(run, tl)[0]))


def run_title(run: SceneRun) -> str:
    """The legend's title of a scene run (HTML): scene, mode, updates, and the smallest self
    clearance when the scene has self-collision pairs."""
    title = f"<b>{run.scene}</b>, mode {run.mode}, {run.steps} updates"
    if run.setup.self_collision is not None and np.isfinite(run.min_self_clearance):
        title += f", min self clearance {run.min_self_clearance * 1e3:+.1f} mm"
    return title


def legend_box(title: str, min_clearance: float, zones: Sequence[float],
               observers: bool) -> str:
    """The legend's HTML: ``title`` (HTML), the smallest clearance [m], the colours of the
    observer states (when there are ``observers``) and the zone thicknesses [m]."""
    items = "".join(
        f'<span style="display:inline-block;width:0.9em;height:0.9em;margin:0 0.3em 0 0.8em;'
        f'background:#{STATE_COLOURS[s]:06x};border-radius:50%"></span>{STATE_LABELS[s]}'
        for s in OBSERVER_STATES
    )
    zone = (f'<span style="display:inline-block;width:0.9em;height:0.9em;margin:0 0.3em 0 0.8em;'
            f'background:#{ZONE_COLOUR:06x};opacity:0.5"></span>smooth zone '
            f'(D = {", ".join(f"{d:.2f}" for d in zones)} m)') if zones else ""
    clearance = (f"min clearance {min_clearance * 1e3:+.1f} mm"
                 if np.isfinite(min_clearance) else "no obstacle")
    return (
        '<div id="smoothik-legend" style="position:fixed;left:8px;bottom:8px;padding:6px 10px;'
        'background:rgba(255,255,255,0.85);font:13px sans-serif;border-radius:4px;'
        'pointer-events:none">'
        f"{title}, {clearance}"
        + (f"<br>observers:{items}{zone}" if observers else "") + "</div>"
    )


def ensure_parent(path: str | os.PathLike[str]) -> Path:
    """``path`` as a Path, with its folder created."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    return p
