"""``smoothik bench``: speed against the floor, against pink, and how cost grows.

Usage::

    smoothik bench [CASE ...] [--repeat N] [--steps N] [--json] [--out FILE]

Cases are in :mod:`smoothik.bench.cases` (``pick-a-book``, ``talos-4-levels``,
``talos-vs-pink``, ``scaling``); how times are taken in :mod:`smoothik.bench.measure`; the
floor in :mod:`smoothik.bench.runs`; the pink reference in :mod:`smoothik.bench.pink_ref`.
From Python::

    from smoothik.bench import BenchOptions, run_bench
    results = run_bench(["talos-4-levels"], BenchOptions(repeat=3))
    print(results[0].to_json()["floor_ratio"])

Times are per ``IK.step`` in µs: the median over repeats of each update (after warm-up, all
runs of a case interleaved in one process), then the median / p10 / p90 over the updates.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from smoothik.bench.cases import CASES, BenchOptions, CaseResult, SweepResult, Target
from smoothik.bench.measure import LineFit, NoProgress, Stats
from smoothik.bench.report import PlainProgress, RichProgress, print_tables, rich_available
from smoothik.errors import InvalidInput, UnknownName


def case_names() -> list[str]:
    """Names of the cases, in the order ``smoothik bench`` runs them."""
    return list(CASES)


def _check_names(names: Sequence[str]) -> list[str]:
    for name in names:
        if name not in CASES:
            raise UnknownName("case", name, tuple(CASES))
    return list(dict.fromkeys(names))  # each case once, in the order given


def _check_options(opts: BenchOptions) -> BenchOptions:
    if not (isinstance(opts.repeat, int) and opts.repeat >= 1):
        raise InvalidInput("repeat", opts.repeat, "an integer ≥ 1")
    if opts.steps is not None and not (isinstance(opts.steps, int) and opts.steps >= 1):
        raise InvalidInput("steps", opts.steps, "an integer ≥ 1")
    if not (isinstance(opts.warmup, int) and opts.warmup >= 0):
        raise InvalidInput("warmup", opts.warmup, "an integer ≥ 0")
    return opts


def run_bench(names: Sequence[str] | None = None, options: BenchOptions | None = None,
              progress: Any = None) -> list[CaseResult]:
    """Run the named cases (all when ``names`` is empty or None) and return their results.

    ``progress`` may have ``start(case, total)`` / ``advance(label)`` / ``stop()`` (as
    :class:`~smoothik.bench.report.RichProgress`); None shows nothing.  Raises
    :class:`~smoothik.errors.UnknownName` for an unknown case.
    """
    opts = _check_options(options if options is not None else BenchOptions())
    chosen = _check_names(names) if names else case_names()
    report = progress if progress is not None else NoProgress()
    results: list[CaseResult] = []
    for name in chosen:
        case = CASES[name]
        if hasattr(report, "start"):
            report.start(name, case.units(opts))
        results.extend(case.run(opts, report))
        if hasattr(report, "stop"):
            report.stop()
    return results


def jsonable(value: Any) -> Any:
    """``value`` with numpy scalars as Python numbers and non-finite floats as ``None``."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return [jsonable(v) for v in value.tolist()]
    if isinstance(value, np.integer | np.bool_):
        return value.item()
    if isinstance(value, float | np.floating):
        x = float(value)
        return x if math.isfinite(x) else None
    return value


def results_json(results: Sequence[CaseResult]) -> str:
    """The JSON document of ``--json``: a list with one object per case (and mode)."""
    return json.dumps(jsonable([r.to_json() for r in results]), indent=2, ensure_ascii=False,
                      allow_nan=False)


def main_bench(names: Sequence[str], *, repeat: int, steps: int | None, as_json: bool,
               out: str | None, stdout: TextIO | None = None,
               stderr: TextIO | None = None, cores: Sequence[str] | None = None) -> int:
    """``smoothik bench``: progress on stderr, tables on stdout (on stderr with ``--json``,
    stdout then holds only the JSON document); ``out`` also writes the JSON to a file."""
    stdout = sys.stdout if stdout is None else stdout
    stderr = sys.stderr if stderr is None else stderr
    options = _check_options(BenchOptions(repeat=repeat, steps=steps))
    if cores:  # the cores the `cores` case measures, each once, in the order given
        options = BenchOptions(repeat=repeat, steps=steps, cores=tuple(dict.fromkeys(cores)))
    chosen = _check_names(names) if names else case_names()
    fancy = rich_available()
    progress: Any = RichProgress() if fancy else PlainProgress(stderr)
    try:
        results = run_bench(chosen, options, progress)
    finally:
        if fancy:
            progress.close()
    print_tables(results, stderr if as_json else stdout, fancy)
    document = results_json(results)
    if as_json:
        print(document, file=stdout)
    if out:
        Path(out).write_text(document + "\n", encoding="utf-8")
    return 0


__all__ = [
    "CASES",
    "BenchOptions",
    "CaseResult",
    "LineFit",
    "Stats",
    "SweepResult",
    "Target",
    "case_names",
    "jsonable",
    "main_bench",
    "results_json",
    "run_bench",
]
