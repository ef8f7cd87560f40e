"""What ``smoothik bench`` shows: progress while it runs, tables at the end.

rich (the ``bench`` extra) draws them when it is installed; without it the same content is
printed as plain text, so that the command also works on a ``.[test]`` install.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any, TextIO

from smoothik.bench.cases import CaseResult


def rich_available() -> bool:
    """True when rich can be imported."""
    try:
        import rich  # noqa: F401
    except ImportError:
        return False
    return True


class PlainProgress:
    """One line per finished case on ``stream`` (the fallback without rich)."""

    def __init__(self, stream: TextIO = sys.stderr) -> None:
        self.stream = stream
        self.case = ""
        self.done = 0
        self.total = 0

    def start(self, case: str, total: int) -> None:
        self.case, self.done, self.total = case, 0, total
        print(f"bench {case}: {total} runs ...", file=self.stream, flush=True)

    def advance(self, label: str) -> None:
        self.done += 1

    def stop(self) -> None:
        print(f"bench {self.case}: done", file=self.stream, flush=True)


class RichProgress:
    """A rich progress bar per case, on stderr (stdout stays clean for ``--json``)."""

    def __init__(self) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
        )

        self._progress = Progress(TextColumn("{task.description}"), BarColumn(),
                                  MofNCompleteColumn(), TimeElapsedColumn(),
                                  console=Console(stderr=True), transient=False)
        self._task: Any = None
        self._case = ""

    def start(self, case: str, total: int) -> None:
        self._case = case
        if self._task is None:
            self._progress.start()
        self._task = self._progress.add_task(f"{case}", total=total)

    def advance(self, label: str) -> None:
        self._progress.update(self._task, advance=1, description=f"{self._case} · {label}")

    def stop(self) -> None:
        self._progress.update(self._task, description=self._case)

    def close(self) -> None:
        if self._task is not None:
            self._progress.stop()


def _comparison(r: CaseResult) -> str:
    f = r.fields
    if r.case == "talos-4-levels":
        return f"floor {f['floor_us']:.0f} µs → floor_ratio {f['floor_ratio']:.2f}"
    if r.case == "talos-vs-pink":
        if not f.get("pink_ratio"):
            return f.get("skipped", "pink not run")
        return ", ".join(f"pink {s} {f['pink_us'][s]['median']:.0f} µs → ratio {ratio:.2f}"
                         for s, ratio in f["pink_ratio"].items())
    if r.case == "moving-targets":
        w = f["ways_us"]
        return (f"fixed {w['fixed']['median']:.0f} µs, retargeted {w['retargeted']['median']:.0f}"
                f" µs → {f['retargeted_over_fixed']:.3f}×; moved vs rebuilt "
                f"{f['moved_over_rebuilt']:.3f}×; same answers: {f['same_answers']}")
    if r.case == "scaling":
        s = f["slopes_us"]
        return (f"{s['per_pair_observers_sweep']:.2f} / {s['per_pair_obstacles_sweep']:.2f} µs"
                f" per pair, {s['per_level']:.0f} µs per level, {s['per_dof']:.1f} µs per DoF")
    if r.case == "sweep-throughput":
        rates = ", ".join(f"{k} ×{v:.2f}" for k, v in f["speedup_vs_serial"].items())
        starts = ", ".join(f"{k} {v:.1f} s" for k, v in f["startup_s"].items())
        used = ", ".join(f"{k} {v:.2f}" for k, v in f["cores_used"].items())
        return (f"serial {f['scenes_per_s']['serial']:.2f} scenes/s; {rates}; start-up "
                f"{starts}; cores used {used}; counters identical: {f['identical_counters']}")
    if "stages_us" in f:
        st = f["stages_us"]
        keys = [k for k in ("pass1", "observers", "pass2", "integrate") if k in st]
        return ", ".join(f"{k} {st[k]:.0f}" for k in keys) + " µs (stage medians)"
    return ""


def _rows(results: Sequence[CaseResult]) -> list[list[str]]:
    return [[r.case, r.mode, r.robot, str(r.nv), str(r.levels), str(r.observers),
             str(r.obstacles), f"{r.update_us.median:.0f}", f"{r.update_us.p10:.0f}",
             f"{r.update_us.p90:.0f}", _comparison(r)] for r in results]


_HEAD = ["case", "mode", "robot", "nv", "levels", "obs", "obst", "median µs", "p10", "p90",
         "comparison"]


def _sweep_rows(results: Sequence[CaseResult]) -> list[list[str]]:
    rows = []
    for r in results:
        for name, sw in r.fields.get("sweeps", {}).items():
            fit = sw["fit"]
            r2 = "n/a" if fit["r2"] is None else f"{fit['r2']:.3f}"
            pts = " ".join(f"{v}:{m:.0f}" for v, m in zip(sw["values"], sw["median_us"],
                                                             strict=True))
            plane = sw.get("fit_with_qp")
            if plane is not None:
                pts += (f" | at fixed QPs: {plane['slope_us']:.1f} {sw['slope_unit']}, "
                        f"{plane['per_qp_us']:.0f} µs per QP")
            rows.append([name, f"{fit['slope_us']:.2f} {sw['slope_unit']}",
                         f"{fit['intercept_us']:.0f}", r2, f"{fit['max_rel_residual']:.2f}",
                         "yes" if sw["linear"] else "no", pts])
    return rows


_SWEEP_HEAD = ["sweep", "slope", "intercept µs", "R²", "max rel. resid.", "linear",
               "value:median µs"]


def _target_rows(results: Sequence[CaseResult]) -> list[list[str]]:
    return [[t.name, f"{t.measured:.3g} {t.unit}", f"≤ {t.limit:g} {t.unit}",
             "met" if t.met else "MISSED"] for r in results for t in r.targets]


_TARGET_HEAD = ["target", "measured", "limit", "verdict"]


def print_tables(results: Sequence[CaseResult], stream: TextIO, use_rich: bool) -> None:
    """The results table, the sweeps table and the targets table."""
    tables = [("smoothik bench: update time per IK.step", _HEAD, _rows(results)),
              ("scaling sweeps (least-squares lines)", _SWEEP_HEAD, _sweep_rows(results)),
              ("targets (measured, not asserted)", _TARGET_HEAD, _target_rows(results))]
    if use_rich:
        from rich.console import Console
        from rich.table import Table

        # Wide enough for the comparison column when the output is a file or a pipe.
        console = Console(file=stream, width=None if stream.isatty() else 180)
        for title, head, rows in tables:
            if not rows:
                continue
            table = Table(title=title)
            for h in head:
                table.add_column(h, overflow="fold")
            for row in rows:
                table.add_row(*row)
            console.print(table)
        return
    for title, head, rows in tables:
        if not rows:
            continue
        widths = [max(len(h), *(len(row[i]) for row in rows)) for i, h in enumerate(head)]
        print(title, file=stream)
        print("  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True)), file=stream)
        for row in rows:
            print("  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)), file=stream)
        print(file=stream)
