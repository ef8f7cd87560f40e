"""Measurement primitives of ``smoothik bench``: timed runs, robust statistics, line fits.

A *runner* replays one deterministic run (the same updates from the same start every time)
and returns the wall time of each update [s].  :func:`interleave` warms every runner up, then
alternates them repeat by repeat in one process, so that a slow phase of a noisy machine hits
all of them alike and their ratios stay stable.  :func:`update_stats` turns the
``(repeats, updates)`` times into the figures reported: the median over repeats of each
update, then the median and the 10th / 90th percentiles of those over the updates [µs].
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

#: One deterministic run → wall time of each of its updates [s], shape (updates,).
Runner = Callable[[], np.ndarray]


class Progress(Protocol):
    """What :func:`interleave` reports to: one unit per finished run."""

    def advance(self, label: str) -> None:
        """One run finished; ``label`` names what runs now."""


class NoProgress:
    """A :class:`Progress` that shows nothing (library use, tests)."""

    def advance(self, label: str) -> None:
        """Ignore the report."""


@dataclass(frozen=True)
class Stats:
    """Robust summary of per-update wall times [µs]."""

    median: float
    p10: float
    p90: float

    @classmethod
    def of(cls, samples_us: np.ndarray) -> Stats:
        """Median and 10th / 90th percentiles of ``samples_us`` [µs]."""
        s = np.asarray(samples_us, dtype=float).ravel()
        return cls(float(np.median(s)), float(np.percentile(s, 10)), float(np.percentile(s, 90)))

    def to_json(self) -> dict[str, float]:
        """``{"median", "p10", "p90"}`` in µs."""
        return {"median": self.median, "p10": self.p10, "p90": self.p90}


def per_update_us(times_s: np.ndarray) -> np.ndarray:
    """``(repeats, updates)`` seconds → median over repeats of each update [µs]."""
    t = np.atleast_2d(np.asarray(times_s, dtype=float))
    return np.median(t, axis=0) * 1e6


def update_stats(times_s: np.ndarray) -> Stats:
    """:class:`Stats` over the updates of the per-update medians over repeats [µs]."""
    return Stats.of(per_update_us(times_s))


def interleave(
    runners: Mapping[str, Runner],
    repeat: int,
    *,
    warmup: int = 1,
    progress: Progress | None = None,
) -> dict[str, np.ndarray]:
    """Run every runner ``warmup`` times untimed, then ``repeat`` times each, alternating.

    The order is reversed on every other repeat (A B C, C B A, ...) so that a drift of the
    machine's speed does not favour the runner that comes first.  Returns, per runner, its
    ``(repeat, updates)`` wall times [s].
    """
    if repeat < 1:
        raise ValueError("repeat must be >= 1")
    report = progress if progress is not None else NoProgress()
    names = list(runners)
    for _ in range(warmup):
        for name in names:
            runners[name]()
            report.advance(name)
    samples: dict[str, list[np.ndarray]] = {name: [] for name in names}
    for r in range(repeat):
        for name in names if r % 2 == 0 else reversed(names):
            samples[name].append(np.asarray(runners[name](), dtype=float))
            report.advance(name)
    return {name: np.vstack(rows) for name, rows in samples.items()}


def runs_needed(n_runners: int, repeat: int, warmup: int = 1) -> int:
    """Number of progress units :func:`interleave` reports for these arguments."""
    return n_runners * (repeat + warmup)


@dataclass(frozen=True)
class LineFit:
    """Least-squares line ``y ≈ intercept + slope · x`` and how well it fits.

    Attributes:
        slope: µs per unit of ``x`` (per observer–obstacle pair, per level, per DoF).
        intercept: µs at ``x = 0``.
        r2: coefficient of determination (1 for a perfect line; ``nan`` with fewer than 3
            points or a constant ``y``).
        max_rel_residual: largest ``|y − fit| / y`` over the points.
    """

    slope: float
    intercept: float
    r2: float
    max_rel_residual: float

    def to_json(self) -> dict[str, float | None]:
        """The fit's fields, ``None`` for a non-finite R²."""
        return {
            "slope_us": self.slope,
            "intercept_us": self.intercept,
            "r2": self.r2 if np.isfinite(self.r2) else None,
            "max_rel_residual": self.max_rel_residual,
        }


def fit_line(x: Sequence[float] | np.ndarray, y: Sequence[float] | np.ndarray) -> LineFit:
    """Least-squares line through the points ``(x, y)`` (at least two distinct ``x``)."""
    xa = np.asarray(x, dtype=float)
    ya = np.asarray(y, dtype=float)
    if xa.size < 2 or np.ptp(xa) == 0.0:
        raise ValueError("a line fit needs at least two distinct x")
    design = np.column_stack([np.ones_like(xa), xa])
    (intercept, slope), *_ = np.linalg.lstsq(design, ya, rcond=None)
    resid = ya - (intercept + slope * xa)
    ss_tot = float(np.sum((ya - ya.mean()) ** 2))
    r2 = 1.0 - float(np.sum(resid**2)) / ss_tot if xa.size >= 3 and ss_tot > 0 else float("nan")
    rel = float(np.max(np.abs(resid) / np.maximum(np.abs(ya), 1e-300)))
    return LineFit(float(slope), float(intercept), r2, rel)


@dataclass(frozen=True)
class PlaneFit:
    """Least-squares ``y ≈ intercept + slope · x + per_qp · n_qp``: a sweep's slope with the
    cost of the level QPs that go to proxsuite separated out (their number changes along some
    sweeps as more bounds become active).

    Attributes:
        slope: µs per unit of ``x`` at a fixed number of QPs.
        per_qp: µs per level QP solved per update.
        intercept: µs.
        r2: coefficient of determination.
    """

    slope: float
    per_qp: float
    intercept: float
    r2: float

    def to_json(self) -> dict[str, float | None]:
        return {"slope_us": self.slope, "per_qp_us": self.per_qp,
                "intercept_us": self.intercept,
                "r2": self.r2 if np.isfinite(self.r2) else None}


def fit_plane(x: Sequence[float] | np.ndarray, n_qp: Sequence[float] | np.ndarray,
              y: Sequence[float] | np.ndarray) -> PlaneFit | None:
    """:class:`PlaneFit` through the points, or None when ``n_qp`` barely varies (< 0.5) or
    there are fewer than 4 points."""
    xa, qa, ya = (np.asarray(v, dtype=float) for v in (x, n_qp, y))
    if xa.size < 4 or np.ptp(qa) < 0.5:
        return None
    design = np.column_stack([np.ones_like(xa), xa, qa])
    coef, *_ = np.linalg.lstsq(design, ya, rcond=None)
    resid = ya - design @ coef
    ss_tot = float(np.sum((ya - ya.mean()) ** 2))
    r2 = 1.0 - float(np.sum(resid**2)) / ss_tot if ss_tot > 0 else float("nan")
    return PlaneFit(float(coef[1]), float(coef[2]), float(coef[0]), r2)
