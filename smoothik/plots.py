"""Plots of a scene run: observer clearances and level errors over the updates (extra ``viz``).

* :func:`plot_clearance`: the clearance of each observer (smallest signed distance to any
  obstacle) over the updates [m], with the zone thickness ``D`` and the obstacles' surface
  (0) marked;
* :func:`plot_level_errors`: the error of each user level over the updates [m or rad], log
  scale;
* :func:`runs_figure`: both, one column per run (e.g. the three avoidance modes side by side);
* :func:`scene_figure` / :func:`save_scene_plots`: the figure of ``smoothik run SCENE --plot``
  (for the chain scenes, the three modes side by side).

matplotlib is imported only when a plot is drawn, so that ``import smoothik.plots`` works
without the extra; drawing without it raises :class:`~smoothik.errors.MissingExtra`.  Figures
are :class:`matplotlib.figure.Figure` objects made without pyplot (no GUI backend needed).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from smoothik.errors import MissingExtra
from smoothik.scenes.base import SceneRun
from smoothik.timeline import Timeline, timeline
from smoothik.two_pass import MODES

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: Observers labelled in the clearance legend (the closest ones; the others are drawn thin).
LABELLED_OBSERVERS = 6
#: Upper limit of the clearance axis, in zone thicknesses (observers farther are cut off).
CLEARANCE_TOP_IN_ZONES = 3.0


def require_matplotlib(feature: str = "smoothik.plots") -> None:
    """Raise :class:`~smoothik.errors.MissingExtra` unless matplotlib can be imported."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise MissingExtra(feature, "matplotlib") from None


def _new_figure(width_in: float, height_in: float) -> Figure:
    require_matplotlib()
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in), layout="constrained")


def is_chain_scene(name: str) -> bool:
    """True for the chain case studies, whose plots show the three modes side by side."""
    return name.startswith("chain")


def plot_clearance(ax: Axes, tl: Timeline, *, title: str = "") -> None:
    """Clearance of each observer over the updates [m] on ``ax``.

    The closest :data:`LABELLED_OBSERVERS` observers are labelled; the zone thickness ``D`` of
    the obstacles is a dashed line, their surface (clearance 0) a solid one.
    """
    updates = np.arange(tl.clearance.shape[0])
    finite = np.where(np.isfinite(tl.clearance), tl.clearance, np.nan)
    if finite.size == 0 or np.all(np.isnan(finite)):
        ax.text(0.5, 0.5, "no observer or no obstacle", ha="center", va="center",
                transform=ax.transAxes)
    else:
        closest = np.argsort(np.nanmin(finite, axis=0))
        labelled = set(closest[:LABELLED_OBSERVERS].tolist())
        for i in closest[::-1]:  # the closest drawn last, on top
            if i in labelled:
                ax.plot(updates, finite[:, i], lw=1.4, label=tl.observer_names[i])
            else:
                ax.plot(updates, finite[:, i], lw=0.6, color="0.7")
        top_zone = max(tl.zones) if tl.zones else 0.1
        low = min(float(np.nanmin(finite)), 0.0)
        ax.set_ylim(low - 0.1 * top_zone, CLEARANCE_TOP_IN_ZONES * top_zone)
    for zone in tl.zones:
        ax.axhline(zone, color="tab:orange", ls="--", lw=1.2, label=f"zone D = {zone:.2f} m")
    ax.axhline(0.0, color="black", lw=1.2, label="obstacle surface")
    ax.set_xlabel("update")
    ax.set_ylabel("observer clearance [m]")
    ax.set_title(title or f"{tl.scene} ({tl.mode}): clearance")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="x-small", loc="best")


def plot_level_errors(ax: Axes, tl: Timeline, *, title: str = "") -> None:
    """Error of each user level over the updates [m or rad], log scale, on ``ax``."""
    updates = np.arange(tl.level_errors.shape[0])
    for k, name in enumerate(tl.level_names):
        # Log scale: exact zeros (a level solved to machine precision) shown at 1e-9.
        ax.semilogy(updates, np.maximum(tl.level_errors[:, k], 1e-9), lw=1.4,
                    label=f"{k + 1}: {name}")
    ax.set_xlabel("update")
    ax.set_ylabel("level error [m or rad]")
    ax.set_title(title or f"{tl.scene} ({tl.mode}): task error per level")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="x-small", loc="upper right")


def runs_figure(runs: Sequence[SceneRun], timelines: Sequence[Timeline] | None = None
                ) -> Figure:
    """One column per run: clearance (top) and level errors (bottom).

    Args:
        runs: the runs, e.g. one scene in the three avoidance modes.
        timelines: their timelines when already computed (else computed here).
    """
    tls = list(timelines) if timelines is not None else [timeline(r) for r in runs]
    fig = _new_figure(5.2 * len(runs), 7.0)
    axes = fig.subplots(2, len(runs), squeeze=False, sharex="col")
    for col, (run, tl) in enumerate(zip(runs, tls, strict=True)):
        clearance = run.min_clearance
        shown = f"{clearance * 1e3:+.1f} mm" if np.isfinite(clearance) else "n/a"
        plot_clearance(axes[0, col], tl, title=f"{run.scene}, mode {run.mode}\n"
                       f"min clearance {shown}")
        axes[0, col].set_xlabel("")
        plot_level_errors(axes[1, col], tl, title="task error per level")
    return fig


def scene_runs(run: SceneRun, **run_options: Any) -> list[SceneRun]:
    """The runs a scene's figure shows: for a chain scene the three modes (``run`` reused for
    its own mode, the others run with the same steps and observer motion), else ``run``."""
    if not is_chain_scene(run.scene):
        return [run]
    from smoothik.scenes import run_scene

    runs = []
    for mode in MODES:
        if mode == run.mode:
            runs.append(run)
        else:
            runs.append(run_scene(run.scene, mode=mode, steps=run.steps,
                                  observer_motion=run.observer_motion, **run_options))
    return runs


def scene_figure(run: SceneRun) -> Figure:
    """The figure of ``smoothik run SCENE --plot`` for ``run`` (see :func:`scene_runs`)."""
    return runs_figure(scene_runs(run))


def save_scene_plots(run: SceneRun, path: str | os.PathLike[str], *, dpi: int = 110) -> Figure:
    """Write :func:`scene_figure` of ``run`` to ``path`` (format from the suffix: png, svg,
    pdf) and return the figure."""
    fig = scene_figure(run)
    fig.savefig(os.fspath(path), dpi=dpi)
    return fig


__all__ = [
    "plot_clearance",
    "plot_level_errors",
    "require_matplotlib",
    "runs_figure",
    "save_scene_plots",
    "scene_figure",
    "scene_runs",
]
