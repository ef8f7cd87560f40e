"""3-D viewer of scene runs, in meshcat (extra ``viz``).

* :func:`scene_html` / :func:`record`: a self-contained animation (meshcat's static HTML:
  three.js and the scene embedded, no server, no network) that opens in any browser —
  ``smoothik run SCENE --record FILE.html``;
* :func:`view`: the same scene in a live meshcat server on this machine, whose URL is
  printed — ``smoothik run SCENE --view``;
* :func:`notebook_view`: the recorded animation inline in a Jupyter notebook;
* :class:`Viewer`: the same drawing for any loop — ``viewer.show(q, ...)`` updates a live
  scene, ``viewer.save("run.html")`` writes the frames shown as the page ``--record`` writes
  (the functions above go through it).

The robot is drawn from its URDF's visual geometry (Pinocchio's ``MeshcatVisualizer``), every
obstacle with its smooth zone as a translucent shell, the observers coloured by their state at
each update (free, in a zone, hard-colliding, promoted; see :mod:`smoothik.timeline`) and the
task targets; see :mod:`smoothik.viz.scene`.  meshcat is imported only when something is
drawn: without it these functions raise :class:`~smoothik.errors.MissingExtra`.
"""

from __future__ import annotations

import contextlib
import os
import time
from pathlib import Path
from typing import Any

from smoothik.scenes.base import SceneRun
from smoothik.timeline import Timeline
from smoothik.viz.scene import DEFAULT_FPS, Framing
from smoothik.viz.viewer import Viewer


def scene_html(run: SceneRun, *, tl: Timeline | None = None, fps: float = DEFAULT_FPS,
               fr: Framing | None = None, legend: bool = True) -> str:
    """meshcat's static HTML of ``run``: the scene and its animation in one page.

    Args:
        run: a scene run.
        tl: its timeline when already computed (else computed here, replaying the promotions).
        fps: playback speed [updates per second].
        fr: framing (centre, camera) of the scene; default :func:`~smoothik.viz.scene.framing`.
        legend: add a small legend (scene, mode, observer colours) over the 3-D view.
    """
    from smoothik.viz.scene import framing, run_title

    viewer = Viewer.replay(run, tl=tl, fps=fps)
    return viewer.html(fr=framing(run) if fr is None else fr, legend=legend,
                       title=run_title(run))


def record(run: SceneRun, path: str | os.PathLike[str], **options: Any) -> Path:
    """Write :func:`scene_html` of ``run`` to ``path`` (options as there); returns the path."""
    from smoothik.viz.scene import ensure_parent

    out = ensure_parent(path)
    out.write_text(scene_html(run, **options), encoding="utf-8")
    return out


def view(run: SceneRun, *, tl: Timeline | None = None, fps: float = DEFAULT_FPS,
         block: bool = True, zmq_url: str | None = None) -> Any:
    """Show ``run`` in a live meshcat viewer and return the ``meshcat.Visualizer``.

    Starts ``meshcat-server`` on this machine (ports from 6000 for ZeroMQ and 7000 for the web
    page) unless ``zmq_url`` names a running one; the page plays the run when it opens (replay
    it with meshcat's *Animations* controls).  Its address is ``visualizer.url()``.  With
    ``block`` the call waits until Ctrl-C; the server stops when this process exits.  The
    drawing is :class:`Viewer`'s (:meth:`Viewer.replay`).
    """
    vis = Viewer.replay(run, tl=tl, live=True, zmq_url=zmq_url, fps=fps).visualizer
    if block:
        print(f"viewer: {vis.url()} (Ctrl-C to stop)", flush=True)
        wait_for_interrupt()
        close_viewer(vis)
    return vis


def close_viewer(vis: Any, timeout_s: float = 5.0) -> None:
    """Close a live viewer's connection and stop the ``meshcat-server`` it started.

    Explicit, not left to interpreter exit: a process killed there would leave the server
    holding its ports, and an open ZeroMQ socket (linger −1) can block the context's
    termination.
    """
    window = vis.window
    socket = getattr(window, "zmq_socket", None)
    if socket is not None:
        socket.close(linger=0)
    server = getattr(window, "server_proc", None)
    if server is not None and server.poll() is None:
        server.terminate()
        try:
            server.wait(timeout=timeout_s)
        except Exception:  # noqa: BLE001 - subprocess.TimeoutExpired: kill it
            server.kill()
            server.wait(timeout=timeout_s)


def wait_for_interrupt() -> None:
    """Sleep until Ctrl-C (SIGINT), which is not propagated."""
    with contextlib.suppress(KeyboardInterrupt):
        while True:
            time.sleep(1.0)


def notebook_view(run: SceneRun | Viewer, *, height: int = 420, **options: Any) -> Any:
    """The recorded animation inline in a notebook (an ``IPython.display.HTML`` iframe whose
    page is :func:`scene_html` of a run, or :meth:`Viewer.html` of a viewer: it needs no
    server, and stays in the saved notebook)."""
    from html import escape

    from IPython.display import HTML

    page = run.html(**options) if isinstance(run, Viewer) else scene_html(run, **options)
    return HTML(
        f'<div style="width:100%;height:{height}px"><iframe srcdoc="{escape(page, quote=True)}" '
        'style="width:100%;height:100%;border:none"></iframe></div>'
    )


__all__ = ["DEFAULT_FPS", "Viewer", "close_viewer", "notebook_view", "record", "scene_html", "view",
           "wait_for_interrupt"]
