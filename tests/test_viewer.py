"""``sik.viz.Viewer`` in a user's own loop: frames recorded, observer states, saved page, live
server (extra viz; no browser: tests/test_viz_browser.py opens the pages)."""

from __future__ import annotations

import numpy as np
import pytest
from vizdeps import need

import smoothik as sik
from smoothik.errors import InvalidInput
from smoothik.scenes import run_scene
from smoothik.timeline import HARD, OBSERVER_STATES, PROMOTED, timeline

pytestmark = pytest.mark.viz


@pytest.fixture(scope="module")
def meshcat():
    return need("meshcat")


def _loop(chain15, viewer, steps=40, mode="progressive"):
    ik = sik.IK(chain15, mode=mode, max_joint_step=0.05)
    tip = sik.PositionTask("tip", [0.15, 0.30, 0.0], gain=0.5, max_step=0.02)
    posture = sik.Level(sik.PostureTask(np.zeros(chain15.nq), gain=0.05))
    ball = sik.Sphere([0.42, 0.636, 0.0], radius=0.15, zone=0.20)
    observers = [sik.Observer(f"link_{k}", sik.Sphere([0.05, 0, 0], 0.04)) for k in range(1, 16)]
    q = np.full(chain15.nq, 0.08)
    results = []
    for t in range(steps):
        tip = tip.with_target([0.15, 0.30 + 0.001 * t, 0.0])
        result = ik.step(q, [sik.Level(tip), posture], [ball], observers)
        q = result.q
        viewer.show(q, obstacles=[ball], observers=observers, targets=[tip], step=result)
        results.append(result)
    return results, observers, ball


def test_show_records_one_frame_per_call_with_the_observer_states(meshcat, chain15):
    viewer = sik.viz.Viewer(chain15, live=False)
    results, observers, ball = _loop(chain15, viewer)
    assert len(viewer.frames) == 40
    for frame, result in zip(viewer.frames, results, strict=True):
        np.testing.assert_array_equal(frame.q, result.q)
        promoted = {id(p.observer) for p in result.promoted}
        for i, obs in enumerate(observers):
            if OBSERVER_STATES[frame.states[i]] == "hard":
                continue
            assert (frame.states[i] == PROMOTED) == (id(obs) in promoted)
        (kind, pose), = frame.targets
        assert kind == "point"
    # The moving target is recorded where it was asked at each frame.
    np.testing.assert_allclose(viewer.frames[-1].targets[0][1][:3, 3], [0.15, 0.339, 0.0])
    assert any(PROMOTED in f.states for f in viewer.frames)


def test_states_of_a_scene_run_shown_frame_by_frame_are_the_timelines(meshcat):
    run = run_scene("chain-sphere", mode="none", steps=120)  # penetrates: hard states
    tl = timeline(run)
    viewer = sik.viz.Viewer(run.setup.robot, live=False)
    for t, q in enumerate(run.trajectory):
        viewer.show(q, obstacles=run.setup.obstacles(t), observers=run.setup.observers)
    states = np.array([f.states for f in viewer.frames])
    np.testing.assert_array_equal(states, tl.states)
    assert (states == HARD).any()
    np.testing.assert_allclose([f.clearance for f in viewer.frames], run.clearance, atol=1e-12)


def test_saved_page_is_the_self_contained_page_of_record(meshcat, chain15, tmp_path):
    viewer = sik.viz.Viewer(chain15, live=False, title="my loop")
    _loop(chain15, viewer, steps=10)
    path = viewer.save(tmp_path / "run.html")
    html = path.read_text()
    assert "new MeshCat.Viewer" in html and 'id="smoothik-legend"' in html
    assert "<b>my loop</b>, 10 frames" in html
    lowered = html.lower()
    assert "<script src" not in lowered and "<link" not in lowered
    commands = html.split("new MeshCat.Viewer", 1)[1]
    assert commands.count("fetch(") == commands.count('fetch("data:')


def test_scene_html_goes_through_the_viewer(meshcat):
    from smoothik.viz import Viewer, scene_html

    run = run_scene("chain-sphere", steps=5)
    viewer = Viewer.replay(run)
    assert len(viewer.frames) == 6
    title = f"<b>{run.scene}</b>, mode {run.mode}, {run.steps} updates"
    from smoothik.viz.scene import framing

    a, b = scene_html(run), viewer.html(fr=framing(run), title=title)
    # meshcat gives every object a fresh uuid: the same page, up to those (same length).
    assert len(a) == len(b)
    legend = a[a.index('<div id="smoothik-legend"'):]
    assert legend == b[b.index('<div id="smoothik-legend"'):] and title in legend


def test_bad_inputs_are_refused(meshcat, chain15):
    viewer = sik.viz.Viewer(chain15, live=False)
    with pytest.raises(InvalidInput, match="frames"):
        viewer.html()
    obs = [sik.Observer("link_1", sik.Sphere([0, 0, 0], 0.05))]
    viewer.show(chain15.q0, observers=obs)
    with pytest.raises(InvalidInput, match="observers"):
        viewer.show(chain15.q0, observers=[sik.Observer("link_2", sik.Sphere([0, 0, 0], 0.05))])
    with pytest.raises(InvalidInput, match="obstacles"):
        viewer.show(chain15.q0, observers=obs, obstacles=[sik.Sphere([1, 1, 0], 0.1)])
    with pytest.raises(InvalidInput, match="q"):
        viewer.show(np.zeros(3), observers=obs)
    with pytest.raises(InvalidInput, match="live"):
        viewer.play()


def test_live_viewer_updates_and_stops_its_server(meshcat, chain15):
    with sik.viz.Viewer(chain15) as viewer:
        server = viewer.visualizer.window.server_proc
        assert server is not None and server.poll() is None
        assert viewer.url is not None and viewer.url.startswith("http://127.0.0.1:")
        _loop(chain15, viewer, steps=5)
        assert len(viewer.frames) == 5
        viewer.play()  # the frames shown, as one animation
    assert server.poll() is not None  # stopped on leaving the block


def test_a_live_viewer_let_go_is_collected(meshcat, chain15):
    """Nothing but the caller holds a live viewer (the exit hook holds its visualizer only):
    let go, it is collected with its frames; its server runs until closed."""
    import gc
    import weakref

    from smoothik.viz import close_viewer

    viewer = sik.viz.Viewer(chain15)
    viewer.show(chain15.q0)
    vis = viewer.visualizer
    alive = weakref.ref(viewer)
    del viewer
    gc.collect()
    assert alive() is None
    server = vis.window.server_proc
    assert server.poll() is None  # still serving the page `vis` shows
    close_viewer(vis)
    assert server.poll() is not None


class _RecordingVis:
    """A stand-in for a meshcat visualizer: records the transforms and properties sent."""

    window = None

    def __init__(self, path: str = "", calls: list | None = None,
                 props: list | None = None) -> None:
        self.path = path
        self.calls: list = [] if calls is None else calls
        self.props: list = [] if props is None else props

    def __getitem__(self, key: str) -> _RecordingVis:
        return _RecordingVis(f"{self.path}/{key}", self.calls, self.props)

    def set_object(self, *args, **kwargs) -> None:
        pass

    def set_transform(self, matrix=None) -> None:
        self.calls.append((self.path, None if matrix is None else np.array(matrix)))

    def set_property(self, *args) -> None:
        self.props.append((self.path, *args))

    def set_animation(self, *args, **kwargs) -> None:
        pass

    def delete(self) -> None:
        pass


@pytest.mark.parametrize("scene", ["chain-sphere", "chain-moving-sphere"])
def test_live_frames_after_a_replay_move_observers_and_obstacles_from_the_live_frame(
        meshcat, scene):
    """After ``Viewer.replay``, a live ``show`` froze the observers (their frames were never
    resolved) and shifted obstacles from the replay's first frame, not from where they were
    drawn live."""
    run = run_scene(scene, steps=30)
    viewer = sik.viz.Viewer.replay(run, live=False)
    vis = _RecordingVis()
    viewer._vis = vis
    observers = tuple(run.setup.observers)
    last = len(run.trajectory) - 1
    obstacles = run.setup.obstacles(last)
    q = run.trajectory[-1]
    viewer.show(q, obstacles=obstacles, observers=observers)  # drawn live here
    vis.calls.clear()
    viewer.show(q + 0.05, obstacles=obstacles, observers=observers)  # obstacles not moved
    moved = [path for path, _ in vis.calls if "/observers/" in path]
    assert len(moved) == len(observers)
    shifts = [m[:3, 3] for path, m in vis.calls if "/obstacles/" in path]
    assert shifts and all(np.allclose(s, 0.0, atol=1e-12) for s in shifts)


def test_targets_may_come_and_go_between_shows(meshcat, chain15):
    """A later show() with more targets draws the new ones (live and in the saved page), one
    with fewer hides the rest: nothing beyond the first show's count is dropped."""
    viewer = sik.viz.Viewer(chain15, live=False)
    vis = _RecordingVis()
    viewer._vis = vis
    viewer.show(chain15.q0)  # drawn live here, without a target
    point = np.array([0.1, 0.2, 0.3])
    viewer.show(chain15.q0, targets=[point])
    placed = [m for path, m in vis.calls if path.endswith("/targets/0")]
    assert placed and np.allclose(placed[-1][:3, 3], point)
    shown = [p[1:3] for p in vis.props if p[0].endswith("smoothik/targets/0")]
    assert shown == [("visible", True)]
    vis.calls.clear()
    viewer.show(chain15.q0)  # the target gone: hidden, not moved
    assert not [path for path, _ in vis.calls if "/targets/" in path]
    assert vis.props[-1][0].endswith("smoothik/targets/0")
    assert vis.props[-1][1:3] == ("visible", False)
    # The saved page draws it too: longer than the page of the same frames without it.
    plain = sik.viz.Viewer(chain15, live=False)
    for _ in range(3):
        plain.show(chain15.q0)
    assert len(viewer.html()) > len(plain.html())


def test_show_colours_self_colliding_observers(meshcat, chain15):
    """Observers of self-collision pairs: amber in a pair's zone, violet when the update
    promoted their pair, red when they are in each other."""
    from smoothik.timeline import FREE, ZONE

    obs = [sik.Observer(f"link_{k}", sik.Capsule([0, 0, 0], [0.1, 0, 0], 0.02), name=f"c{k}")
           for k in range(1, 16)]
    obs.append(sik.Observer("base", sik.Sphere([0.6, 0.5, 0.0], 0.15), name="post"))
    sc = sik.SelfCollision(obs, zone=0.05)
    levels = [sik.Level([sik.PositionTask("tip", [0.6, 0.5, 0.0], max_step=0.02)])]
    for mode, allowed in (("none", {FREE, ZONE, HARD}), ("progressive", {FREE, ZONE, PROMOTED})):
        viewer = sik.viz.Viewer(chain15, live=False)
        ik = sik.IK(chain15, mode=mode, max_joint_step=0.1)
        q = np.full(chain15.nq, 0.05)
        for _ in range(60):
            step = ik.step(q, levels, self_collision=sc)
            q = step.q
            frame = viewer.show(q, observers=obs, step=step, self_collision=sc)
            state = sc.distances(chain15, q)
            for i, o in enumerate(obs):
                d = min((dist for pair, dist in zip(state.pairs, state.distances, strict=True)
                         if o.name in pair), default=np.inf)
                promoted = any(o.name in p.pair for p in step.self_promoted)
                if d < -1e-4:
                    expected = HARD
                elif promoted:
                    expected = PROMOTED
                else:
                    expected = ZONE if d < sc.zone else FREE
                assert frame.states[i] == expected, (mode, o.name)
        seen = {int(s) for f in viewer.frames for s in f.states}
        assert seen <= allowed, (mode, seen)
        assert ({ZONE, HARD} <= seen) if mode == "none" else (PROMOTED in seen), (mode, seen)
