"""The recorded animation and the live viewer in a real headless Chromium (Debian's package).

The page must load without a JavaScript error, request nothing outside itself (the recorded
file) or this machine (the live viewer), and draw the scene: the screenshot is not blank and
shows the observers' colours.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from vizdeps import need, need_chromium

pytestmark = pytest.mark.viz

need("meshcat")
need("selenium")
need("PIL")

from smoothik.scenes import run_scene  # noqa: E402
from smoothik.viz import record  # noqa: E402
from smoothik.viz.browser import check_page, image_stats, seek_script  # noqa: E402
from smoothik.viz.scene import DEFAULT_FPS  # noqa: E402

# Short runs: what is checked is the page, not the outcome of the scene.
SCENES = [("chain-sphere", 60), ("pick-a-book", 30), ("talos-wall-reach", 8)]


def _pixels_of(png: bytes, channel: int, margin: int = 50) -> int:
    """How many pixels have ``channel`` (0 red, 1 green, 2 blue) above both others by
    ``margin``."""
    import io

    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    others = [c for c in range(3) if c != channel]
    return int(np.sum((img[..., channel] > img[..., others[0]] + margin)
                      & (img[..., channel] > img[..., others[1]] + margin)))


@pytest.fixture(scope="module")
def chromium():
    return need_chromium()


@pytest.mark.parametrize(("scene", "steps"), SCENES)
def test_recorded_animation_loads_offline_and_draws_the_scene(scene, steps, tmp_path, chromium):
    run = run_scene(scene, steps=steps)
    path = record(run, tmp_path / f"{scene}.html")
    report = check_page(path, script=seek_script(steps, DEFAULT_FPS))
    assert report.errors == ()
    assert report.remote_requests() == ()  # three.js and the scene are all in the file
    stats = image_stats(report.screenshot)
    assert not stats.blank, stats
    assert _pixels_of(report.screenshot, 1) > 30  # green: the free observers are drawn
    (tmp_path / f"{scene}.png").write_bytes(report.screenshot)


def test_live_viewer_prints_its_url_and_serves_the_scene(chromium):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "smoothik.cli", "run", "chain-sphere", "--steps", "20", "--view"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        # A shell without job control starts background jobs with SIGINT ignored, and Python
        # then installs no KeyboardInterrupt handler: the viewer would never see our Ctrl-C
        # (CI launched in the background hung here).  Give the child the default disposition.
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        url = None
        deadline = time.monotonic() + 120
        assert proc.stdout is not None
        while url is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            if line.startswith("viewer: "):
                url = line.split()[1]
        assert url is not None and url.startswith("http://127.0.0.1:"), proc.stderr.read()
        report = check_page(url)
        errors = [e for e in report.errors if "favicon.ico" not in e]  # meshcat serves none
        assert errors == []
        assert report.remote_requests(allowed_hosts=("127.0.0.1", "localhost")) == ()
        assert not image_stats(report.screenshot).blank
        assert _pixels_of(report.screenshot, 1) > 30
    finally:
        proc.send_signal(signal.SIGINT)  # Ctrl-C: the CLI exits 0 and meshcat's server stops
        try:
            code = proc.wait(timeout=90)  # generous: CI machines may be loaded
        except subprocess.TimeoutExpired:
            proc.kill()
            raise
    assert code == 0


def test_page_saved_by_a_loops_viewer_loads_offline_and_draws(tmp_path, chromium):
    import smoothik as sik

    robot = sik.load_robot("ur5")
    ik = sik.IK(robot, mode="progressive", max_joint_step=0.05)
    kin = robot.compute_kinematics(robot.q0)
    start = kin.frame_placement(robot.frame_id("tool0")).translation.copy()
    ball = sik.Sphere(start + [0.15, 0.0, 0.0], 0.05, zone=0.05)
    observers = [sik.Observer("tool0", sik.Sphere([0, 0, 0], 0.04))]
    viewer = sik.viz.Viewer(robot, live=False, title="ur5 loop")
    q = robot.q0.copy()
    steps = 20
    for t in range(steps):
        target = sik.PositionTask("tool0", start + [0.3 * t / steps, 0.0, 0.0], max_step=0.02)
        result = ik.step(q, [sik.Level(target)], [ball], observers)
        q = result.q
        viewer.show(q, obstacles=[ball], observers=observers, targets=[target], step=result)
    path = viewer.save(tmp_path / "loop.html")
    report = check_page(path, script=seek_script(steps - 1, DEFAULT_FPS))
    assert report.errors == ()
    assert report.remote_requests() == ()
    assert not image_stats(report.screenshot).blank
