"""Make the screenshots of the README's "See it" section: ``docs/<scene>.png`` per scene.

Each scene runs in its default mode; its recorded animation (``smoothik run SCENE --record``)
is opened in headless Chromium (Debian's ``chromium`` and ``chromium-driver``), paused at one
update and photographed.  The page must load without a JavaScript error and without any
network request.  Run from the repository root, with the ``docs`` extra installed::

    python docs/make_screenshots.py            # every scene
    python docs/make_screenshots.py pick-a-book
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

from smoothik.scenes import run_scene, scene_names
from smoothik.timeline import timeline
from smoothik.viz import record
from smoothik.viz.browser import check_page, image_stats, seek_script
from smoothik.viz.scene import DEFAULT_FPS

DOCS = Path(__file__).resolve().parent
#: Scenes shown at their closest approach rather than at their last update.
AT_CLOSEST = {"chain-moving-sphere"}


def screenshot(scene: str, folder: Path) -> Path:
    """Write ``DOCS/<scene>.png``; raises if the page has errors or requests anything."""
    run = run_scene(scene)
    tl = timeline(run)
    update = int(np.argmin(run.clearance)) if scene in AT_CLOSEST else run.steps
    page = record(run, folder / f"{scene}.html", tl=tl)
    report = check_page(page, width=960, height=600, script=seek_script(update, DEFAULT_FPS))
    if report.errors or report.remote_requests():
        raise RuntimeError(f"{scene}: errors {report.errors}, requests "
                           f"{report.remote_requests()}")
    stats = image_stats(report.screenshot)
    if stats.blank:
        raise RuntimeError(f"{scene}: blank screenshot ({stats})")
    out = DOCS / f"{scene}.png"
    out.write_bytes(report.screenshot)
    print(f"{out.relative_to(DOCS.parent)}: update {update}/{run.steps}, mode {run.mode}, "
          f"min clearance {run.min_clearance * 1e3:+.1f} mm, {stats.colours} colours")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenes", nargs="*", default=scene_names())
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        for scene in args.scenes:
            screenshot(scene, Path(tmp))
    return 0


if __name__ == "__main__":
    sys.exit(main())
