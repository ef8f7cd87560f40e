"""A viewer for any loop: show each configuration live, save what was shown as one page.

::

    viewer = sik.viz.Viewer(robot)            # starts meshcat-server, prints nothing
    print(viewer.url)                         # open it in a browser
    for t in range(200):
        hand = hand.with_target(path(t))
        result = ik.step(q, [feet, sik.Level(hand), posture], obstacles, observers)
        q = result.q
        viewer.show(q, obstacles=obstacles, observers=observers, targets=[hand], step=result)
    viewer.save("run.html")                   # the frames shown, as ``--record`` writes them
    viewer.close()

``Viewer(robot, live=False)`` draws nothing live and only keeps the frames (headless runs,
tests, notebooks); :meth:`Viewer.save` and :meth:`Viewer.html` work either way.  Scene runs
(``smoothik run --view / --record``) go through this class too (:meth:`Viewer.replay`).

Observers are coloured as in the recorded scenes (:mod:`smoothik.timeline`): green free, amber
inside a smooth zone, red inside an obstacle (deeper than
:data:`~smoothik.timeline.HARD_TOLERANCE_M`), violet when the ``step`` shown promoted them.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import sys
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from smoothik.errors import InvalidInput
from smoothik.geometry import Obstacle, ObstacleBatch
from smoothik.observers import Observer, ObserverSet, observe
from smoothik.robot import Robot
from smoothik.selfcollision import SelfCollision
from smoothik.stack import validate_obstacles
from smoothik.timeline import FREE, HARD, HARD_TOLERANCE_M, OBSERVER_STATES, PROMOTED, ZONE
from smoothik.two_pass import StepResult
from smoothik.viz.scene import (
    DEFAULT_FPS,
    Frame,
    Framing,
    draw_frames,
    draw_scene,
    framing_of,
    legend_box,
    obstacle_shift,
    require_meshcat,
    target_poses,
)

if TYPE_CHECKING:
    from smoothik.scenes.base import SceneRun
    from smoothik.timeline import Timeline


def _same(a: Sequence[object], b: Sequence[object]) -> bool:
    """The very same objects, in order (observers are compared by identity, as IK does)."""
    return len(a) == len(b) and all(x is y for x, y in zip(a, b, strict=True))


@contextlib.contextmanager
def _stdout_to_stderr() -> Iterator[None]:
    with contextlib.redirect_stdout(sys.stderr):  # meshcat prints its banner on stdout
        yield


class Viewer:
    """A meshcat view of a robot that any loop updates with :meth:`show`.

    Args:
        robot: the robot drawn (its URDF's visual geometry).
        live: start (or connect to) a meshcat server and update its scene at every
            :meth:`show`; ``False`` only records the frames.
        zmq_url: a running ``meshcat-server`` to use instead of starting one.
        fps: playback speed of the saved page and of :meth:`play` [frames per second].
        title: the first words of the saved page's legend.

    Raises:
        MissingExtra: without meshcat (``pip install -e ".[viz]"``).
    """

    def __init__(self, robot: Robot, *, live: bool = True, zmq_url: str | None = None,
                 fps: float = DEFAULT_FPS, title: str = "smoothik") -> None:
        require_meshcat("smoothik.viz.Viewer")
        if not isinstance(robot, Robot):
            raise InvalidInput("robot", robot, "a smoothik.Robot (see smoothik.load_robot)")
        if not (np.isfinite(fps) and fps > 0):
            raise InvalidInput("fps", fps, "a positive number of frames per second")
        self.robot = robot
        self.fps = float(fps)
        self.title = title
        self.frames: list[Frame] = []
        self.observers: tuple[Observer, ...] = ()
        self._oset: ObserverSet | None = None
        self._vis: Any = None
        self._drawing: Any = None
        self._frame_ids: list[int] = []
        # Index of the frame the live scene was drawn from: later frames move relative to it
        # (after a replay, the replayed frames come before it).
        self._live_base = 0
        # Target markers drawn live so far (a later frame may bring more).
        self._targets_drawn = 0
        if live:
            import meshcat

            from smoothik.viz import close_viewer

            with _stdout_to_stderr():
                self._vis = meshcat.Visualizer(zmq_url=zmq_url)
            # A loop that ends without close() (an exception, sys.exit) must not leave the
            # server it started holding its ports.  The exit hook holds the visualizer, not
            # this viewer: a viewer let go is collected with its frames (its server, which
            # `visualizer` may still be serving, runs until close() or exit).
            atexit.register(close_viewer, self._vis)

    # -- live ----------------------------------------------------------------------------------
    @property
    def visualizer(self) -> Any:
        """The live ``meshcat.Visualizer`` (None when ``live=False``)."""
        return self._vis

    @property
    def url(self) -> str | None:
        """Address of the live page (None when ``live=False``)."""
        return None if self._vis is None else str(self._vis.url())

    def show(self, q: np.ndarray, *, obstacles: Sequence[Obstacle] | Obstacle = (),
             observers: Sequence[Observer] = (), targets: Iterable[Any] = (),
             step: StepResult | None = None,
             self_collision: SelfCollision | None = None) -> Frame:
        """Show the robot at ``q`` and keep the frame for :meth:`save`.

        Args:
            q: the configuration (size nq).
            obstacles: the obstacles now (they may move between calls; their number may not
                change).
            observers: the observers, coloured by their state at ``q`` (the same ones at
                every call).
            targets: what to mark: levels or tasks (their position, pose and centre-of-mass
                targets), ``pinocchio.SE3`` poses or world points [m]; they may move, and a
                call may mark more or fewer than the one before (a target keeps the marker
                kind of the first call that had it).
            step: the update that led to ``q``: the observers it promoted are shown violet.
            self_collision: self-collision pairs whose observers (matched by name) are
                coloured as for obstacles: amber inside a pair's zone, red deeper than
                0.1 mm into each other, violet in a pair ``step`` promoted.

        Returns:
            The :class:`~smoothik.viz.scene.Frame` recorded.
        """
        q = self.robot.validate_q(q).copy()
        items = validate_obstacles(obstacles)
        observers = tuple(observers)
        if self.frames and not _same(observers, self.observers):
            raise InvalidInput("observers", observers, "the observers of the first show()")
        if self.frames and len(items) != len(self.frames[0].obstacles):
            raise InvalidInput("obstacles", f"{len(items)} obstacles",
                               f"the {len(self.frames[0].obstacles)} of the first show() "
                               "(they may move)")
        states, clearance = self._states(q, items, observers, step)
        if self_collision is not None:
            _self_states(states, self.robot, q, observers, step, self_collision)
        frame = Frame(q, items, states, tuple(target_poses(targets)), clearance)
        self._record(frame, observers)
        return frame

    def _states(self, q: np.ndarray, obstacles: tuple[Obstacle, ...],
                observers: tuple[Observer, ...], step: StepResult | None
                ) -> tuple[np.ndarray, float]:
        if self._oset is None or not _same(self._oset.observers, observers):
            self._oset = ObserverSet.from_observers(self.robot, observers)
        states = np.full(len(observers), FREE, dtype=np.int8)
        if not (observers and obstacles):
            return states, float("inf")
        distances = observe(self._oset, self.robot.compute_kinematics(q, with_com=False),
                            ObstacleBatch(obstacles)).distances
        zones = np.array([o.zone for o in obstacles])
        # The order of smoothik.timeline: zone, then promoted, then hard wins.
        states[np.any(distances < zones[None, :], axis=1)] = ZONE
        if step is not None and step.promoted:
            index = {id(o): i for i, o in enumerate(observers)}
            ids = [index[id(p.observer)] for p in step.promoted if id(p.observer) in index]
            states[ids] = PROMOTED
        nearest = distances.min(axis=1)
        states[nearest < -HARD_TOLERANCE_M] = HARD
        return states, float(nearest.min())

    def _record(self, frame: Frame, observers: tuple[Observer, ...]) -> None:
        first = not self.frames
        self.frames.append(frame)
        if first:
            self.observers = observers
            self._frame_ids = [self.robot.frame_id(o.frame) for o in observers]
        if self._vis is None:
            return
        if self._drawing is None:  # the first frame drawn live (also after a replay)
            fr = framing_of(self.robot, [frame.q], frame.obstacles)
            from smoothik.viz.scene import _set_view

            _set_view(self._vis, fr)
            self._drawing = draw_scene(self._vis["smoothik"], self.robot, observers, frame, fr)
            self._targets_drawn = len(frame.targets)
            self._live_base = len(self.frames) - 1
            self._frame_ids = [self.robot.frame_id(o.frame) for o in observers]
            return
        self._update_live(frame)

    def _update_live(self, frame: Frame) -> None:
        from smoothik.viz.scene import _translation

        root = self._vis["smoothik"]
        self._drawing.display(frame.q)
        before = self.frames[-2]
        kin = self.robot.compute_kinematics(frame.q, with_com=False)
        for i, fid in enumerate(self._frame_ids):
            root[f"observers/{i}"].set_transform(kin.data.oMf[fid].homogeneous)
            if frame.states[i] != before.states[i]:
                for state in OBSERVER_STATES:
                    root[f"observers/{i}/{state}"].set_property(
                        "visible", OBSERVER_STATES[frame.states[i]] == state)
        live = self.frames[self._live_base:]  # shifts are from the frame drawn live
        t = len(live) - 1
        for j in range(len(frame.obstacles)):
            root[f"obstacles/{j}"].set_transform(_translation(obstacle_shift(live, t, j)))
        if len(frame.targets) > self._targets_drawn:  # new targets: their markers first
            from smoothik.viz.scene import _draw_targets

            _draw_targets(root, frame.targets[self._targets_drawn:], self._targets_drawn)
            self._targets_drawn = len(frame.targets)
        for k, (_, pose) in enumerate(frame.targets):
            root[f"targets/{k}"].set_transform(pose)
        for k in range(self._targets_drawn):  # those of this frame shown, the others hidden
            if (k < len(frame.targets)) != (k < len(before.targets)):
                root[f"targets/{k}"].set_property("visible", k < len(frame.targets))

    def play(self, *, fr: Framing | None = None) -> None:
        """Load the animation of every frame shown so far into the live viewer (it plays at
        once; meshcat's *Animations* controls replay it)."""
        if self._vis is None:
            raise InvalidInput("live", False, "a live viewer (Viewer(robot, live=True))")
        if self.frames:
            draw_frames(self._vis, self.robot, self.observers, self.frames, fps=self.fps,
                        fr=fr)

    def close(self) -> None:
        """Close the live connection and stop the ``meshcat-server`` this viewer started."""
        if self._vis is not None:
            from smoothik.viz import close_viewer

            close_viewer(self._vis)

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- saved page ----------------------------------------------------------------------------
    def html(self, *, fr: Framing | None = None, legend: bool = True,
             title: str | None = None) -> str:
        """meshcat's static HTML of the frames shown so far: the scene and its animation in
        one self-contained page (the one ``smoothik run --record`` writes)."""
        if not self.frames:
            raise InvalidInput("frames", 0, "at least one show() before saving")
        import meshcat

        from smoothik.viz.offline import OfflineWindow

        vis = meshcat.Visualizer(window=OfflineWindow())
        draw_frames(vis, self.robot, self.observers, self.frames, fps=self.fps, fr=fr)
        page = str(vis.static_html())
        if legend:
            zones = sorted({float(o.zone) for f in self.frames for o in f.obstacles})
            clearance = min(f.clearance for f in self.frames)
            text = title if title is not None else (
                f"<b>{self.title}</b>, {len(self.frames)} frames")
            head, sep, tail = page.rpartition("</body>")
            page = head + legend_box(text, clearance, zones, bool(self.observers)) + sep + tail
        return page

    def save(self, path: str | os.PathLike[str], **options: Any) -> Path:
        """Write :meth:`html` (options as there) to ``path``; returns the path."""
        from smoothik.viz.scene import ensure_parent

        out = ensure_parent(path)
        out.write_text(self.html(**options), encoding="utf-8")
        return out

    # -- scene runs ----------------------------------------------------------------------------
    @classmethod
    def replay(cls, run: SceneRun, *, tl: Timeline | None = None, live: bool = False,
               **options: Any) -> Viewer:
        """A viewer holding every configuration of a scene run, its observers coloured by the
        run's timeline (promotions as the run recorded them)."""
        from smoothik.timeline import shown_observers, timeline
        from smoothik.viz.scene import framing, run_frames

        tl = timeline(run) if tl is None else tl
        viewer = cls(run.setup.robot, live=live, **options)
        viewer.frames = run_frames(run, tl)
        # The scene's observers and those of its self-collision pairs, as the frames colour.
        viewer.observers = shown_observers(run, tl)[0]
        if live:  # the whole run at once, as one animation (no frame-by-frame traffic)
            viewer.play(fr=framing(run))
        return viewer


def _self_states(states: np.ndarray, robot: Robot, q: np.ndarray,
                 observers: tuple[Observer, ...], step: StepResult | None,
                 sc: SelfCollision) -> None:
    """Raise the observers' states (in place) by their self-collision pairs at ``q``, in the
    order of the obstacles': zone, then promoted, then hard wins."""
    index = {o.name: i for i, o in enumerate(observers)}
    state = sc.distances(robot, q)
    zone = np.zeros(len(observers), dtype=bool)
    hard = np.zeros(len(observers), dtype=bool)
    for (a, b), d in zip(state.pairs, state.distances, strict=True):
        for name in (a, b):
            if name in index:
                zone[index[name]] |= bool(d < sc.zone)
                hard[index[name]] |= bool(d < -HARD_TOLERANCE_M)
    states[zone & (states == FREE)] = ZONE
    if step is not None:
        for p in step.self_promoted:
            for name in p.pair:
                if name in index and states[index[name]] != HARD:
                    states[index[name]] = PROMOTED
    states[hard] = HARD
