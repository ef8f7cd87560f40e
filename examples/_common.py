"""What the examples share: their command line, the optional viewer, the figures they print.

Not part of smoothik: each example is a plain script on the public API (``sik.load_robot``,
tasks, ``sik.Level``, obstacles, ``sik.Observer``, ``sik.IK``, ``sik.viz.Viewer``); this file
only keeps ``--steps``, ``--view`` and ``--record`` the same in all of them.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

import smoothik as sik


def parse(description: str, steps: int, argv: Sequence[str] | None) -> argparse.Namespace:
    """``--steps N`` (default ``steps``), ``--view`` (live meshcat), ``--record FILE.html``."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--steps", type=int, default=steps,
                        help=f"number of updates (default {steps})")
    parser.add_argument("--view", action="store_true",
                        help="watch the loop live in meshcat (extra viz), then Ctrl-C")
    parser.add_argument("--record", metavar="FILE.html", default=None,
                        help="write the run as a self-contained page (extra viz)")
    args = parser.parse_args(argv)
    if args.steps < 1:
        parser.error("--steps must be at least 1")
    return args


class Show:
    """The viewer of an example's loop, or nothing when neither ``--view`` nor ``--record``.

    Live, the loop is paced to ``fps`` updates per second, so that it can be watched.
    """

    def __init__(self, robot: sik.Robot, args: argparse.Namespace, title: str,
                 fps: float = 30.0) -> None:
        self.args = args
        self.viewer = None
        self.period = 1.0 / fps
        self.last = 0.0
        if args.view or args.record:
            self.viewer = sik.viz.Viewer(robot, live=args.view, title=title, fps=fps)
            if args.view:
                # A plain `kill` ends the script through sys.exit, so the viewer still stops
                # the meshcat server it started (Viewer closes at exit).
                signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
                print(f"viewer: {self.viewer.url} (open it now; the loop starts in 3 s)",
                      flush=True)
                time.sleep(3.0)

    def __call__(self, q: np.ndarray, **what: Any) -> None:
        if self.viewer is None:
            return
        self.viewer.show(q, **what)
        if self.args.view:
            wait = self.period - (time.perf_counter() - self.last)
            if wait > 0:
                time.sleep(wait)
            self.last = time.perf_counter()

    def finish(self) -> None:
        """Write ``--record``; with ``--view``, load the run as an animation and wait."""
        if self.viewer is None:
            return
        if self.args.record:
            print(f"recorded to {self.viewer.save(self.args.record)}")
        if self.args.view:
            self.viewer.play()
            print(f"viewer: {self.viewer.url} (the run replays from meshcat's Animations "
                  "menu; Ctrl-C to stop)", flush=True)
            sik.viz.wait_for_interrupt()
        self.viewer.close()


def mm(x: float) -> str:
    """A length in millimetres, signed."""
    return f"{x * 1e3:+.1f} mm"


class Closest:
    """The smallest distance of each observer to each obstacle over a loop [m], from the
    ``observer_distances`` of every :class:`~smoothik.StepResult` (at the configuration each
    update started from)."""

    def __init__(self) -> None:
        self.pairs: np.ndarray | None = None

    def add(self, result: sik.StepResult) -> None:
        d = result.observer_distances
        self.pairs = d.copy() if self.pairs is None else np.minimum(self.pairs, d)

    def line(self, observers: Sequence[sik.Observer], obstacle_names: Sequence[str]) -> str:
        """``+12.3 mm (hand to the ball)``: the closest pair and its distance."""
        if self.pairs is None or not self.pairs.size:
            return "no observer or no obstacle"
        i, k = np.unravel_index(int(np.argmin(self.pairs)), self.pairs.shape)
        where = "inside" if self.pairs[i, k] < 0 else "to"
        return (f"{mm(float(self.pairs[i, k]))} ({observers[i].name} {where} the "
                f"{obstacle_names[k]})")
