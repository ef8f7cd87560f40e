"""The ``--plot``, ``--record`` and ``--view`` outputs of ``smoothik run``.

Kept out of :mod:`smoothik.cli` so that the command line imports neither matplotlib nor
meshcat: :func:`require_extras` checks, before the scene runs, that what was asked can be
drawn (else :class:`~smoothik.errors.MissingExtra`, exit code 2 with one line), and
:func:`show_run` writes the outputs once it has run.
"""

from __future__ import annotations

import os
from typing import TextIO

from smoothik.scenes.base import SceneRun


def require_extras(*, plot: str | None, record: str | None, view: bool) -> None:
    """Raise :class:`~smoothik.errors.MissingExtra` if an asked output lacks its packages."""
    if plot:
        from smoothik.plots import require_matplotlib

        require_matplotlib("--plot")
    if record or view:
        from smoothik.viz.scene import require_meshcat

        require_meshcat("--view" if view else "--record")


def show_run(run: SceneRun, *, plot: str | os.PathLike[str] | None,
             record: str | os.PathLike[str] | None, view: bool, out: TextIO) -> None:
    """Write the plots and the recorded animation, then play the run in a live viewer.

    Args:
        run: the scene run.
        plot: path of the plots' image (png, svg or pdf), or None.
        record: path of the self-contained HTML animation, or None.
        view: start a meshcat viewer, print its URL on ``out`` and wait for Ctrl-C.
        out: where the notes (files written, URL) are printed.
    """
    if not (plot or record or view):
        return
    from smoothik.timeline import timeline

    tl = timeline(run)
    if plot:
        from smoothik.plots import runs_figure, scene_runs

        runs = scene_runs(run)
        timelines = [tl if r is run else timeline(r) for r in runs]
        runs_figure(runs, timelines).savefig(os.fspath(plot), dpi=110)
        print(f"plots written to {plot}", file=out)
    if record:
        from smoothik.viz import record as record_html

        path = record_html(run, record, tl=tl)
        print(f"animation written to {path} (open it in a browser)", file=out)
    if view:
        from smoothik.viz import close_viewer, wait_for_interrupt
        from smoothik.viz import view as live_view

        vis = live_view(run, tl=tl, block=False)
        print(f"viewer: {vis.url()} (plays when the page opens; Ctrl-C to stop)", file=out,
              flush=True)
        wait_for_interrupt()
        close_viewer(vis)
