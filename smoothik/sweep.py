"""The safety sweep of ``smoothik check`` on many workers, resumable from a results file.

:func:`run_sweep` runs the scenes of :func:`smoothik.check.run_check` (or, with
``kind="self-collision"``, of :func:`smoothik.check.run_self_check`) on a pool of
:mod:`smoothik.parallel` (worker processes, Ray, or this process), one scene per item, and adds
the per-scene counts up in scene order: the report is the serial run's, with the same counters
bit for bit (every count is a sum of integers, the worst clearance a minimum, the largest feet
error a maximum, the incidents the first ``MAX_INCIDENTS`` in scene, mode and update order;
only the times differ).  That holds because scene ``i`` of seed ``S`` depends only on
``S`` and ``i`` and is computed the same way in any process.

With ``out``, each scene's result is appended to a JSONL file as soon as it is known: the first
line holds the file format, the smoothik version that wrote it and the arguments (seed, first,
scenes, updates, modes, and ``"sweep": "self-collision"`` for that sweep), each following line
one scene.  A rerun with the same arguments reads
the file and computes only the scenes missing from it (a line cut short by a kill is dropped);
a file of other arguments, or written by another smoothik version (or by one that did not
record its version), is refused (:class:`~smoothik.errors.SweepFileMismatch`): its scenes and
this run's would be added up into one report from two versions of the code.  The worker count
and the backend may differ between runs: they do not change the results.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from smoothik.check import (
    DEFAULT_UPDATES,
    MAX_INCIDENTS,
    SWEEPS,
    CheckReport,
    Incident,
    SelfCheckReport,
)
from smoothik.errors import InvalidInput, SweepFileMismatch, UnknownName
from smoothik.parallel import ProgressBar, WorkerLoss, dispatch, make_pool
from smoothik.two_pass import MODES

#: Version of the JSONL layout (in the header line).
FILE_FORMAT = 1


@dataclass(frozen=True)
class SceneJob:
    """One item of the sweep: scene ``index`` of ``seed`` in ``modes``, ``updates`` each, of
    the sweep ``kind`` (a name of :data:`smoothik.check.SWEEPS`)."""

    seed: int
    index: int
    updates: int
    modes: tuple[str, ...]
    kind: str = "obstacles"


def _incident_json(inc: Incident) -> dict[str, Any]:
    out = dict(vars(inc))
    out["value"] = inc.value if math.isfinite(inc.value) else None
    return out


def _incident(data: dict[str, Any]) -> Incident:
    value = data.get("value")
    return Incident(int(data["seed"]), int(data["scene"]), str(data["robot"]), str(data["mode"]),
                    int(data["update"]), str(data["kind"]), str(data["detail"]),
                    float("nan") if value is None else float(value))


def check_scene(job: SceneJob) -> dict[str, Any]:
    """Run one scene in every mode of ``job``; its JSON-ready record (one line of the file).

    Floats go through JSON unchanged (Python writes the shortest repr that reads back to the
    same double), so a record read from the file adds up exactly as the fresh one.
    """
    kind = SWEEPS[job.kind]
    scene = kind.draw(job.seed, job.index)
    modes: dict[str, Any] = {}
    incidents: list[Incident] = []
    for mode in job.modes:
        tally = kind.tally(mode)
        found = kind.checks(scene, mode, job.updates, tally)
        modes[mode] = tally.as_row()
        incidents.extend(found)
    # The report keeps the first MAX_INCIDENTS over all scenes: no scene needs more.
    return {"scene": job.index, "robot": scene.robot, "modes": modes,
            "incidents": [_incident_json(i) for i in incidents[:MAX_INCIDENTS]]}


def report_from_records(seed: int, first: int, scenes: int, updates: int,
                        modes: Sequence[str], records: dict[int, dict[str, Any]],
                        seconds: float, kind: str = "obstacles"
                        ) -> CheckReport | SelfCheckReport:
    """Add per-scene records up as the serial sweep does (scene order): integer counts
    summed, the worst clearance a minimum, the largest feet error a maximum.

    ``seconds`` is the report's wall time; each mode's ``seconds`` is the sum of its scenes'
    times (on whichever worker ran them).
    """
    sweep = SWEEPS[kind]
    missing = [i for i in range(first, first + scenes) if i not in records]
    if missing:
        raise InvalidInput("records", f"{len(missing)} scenes missing, e.g. {missing[:5]}",
                           "one record per scene")
    robots = {name: 0 for name in sweep.robots}
    tallies = {m: sweep.tally(m) for m in modes}
    incidents: list[Incident] = []
    for index in range(first, first + scenes):
        record = records[index]
        robots[record["robot"]] += 1
        for mode in modes:
            tallies[mode].add_row(record["modes"][mode])
        room = MAX_INCIDENTS - len(incidents)
        if room > 0:
            incidents.extend(_incident(d) for d in record["incidents"][:room])
    return sweep.report(seed, first, scenes, updates, robots, [tallies[m] for m in modes],
                        incidents, seconds)


class SweepFile:
    """The JSONL results file of one sweep (see the module docstring).

    Args:
        path: the file; created with its header line when missing or empty.
        header: the sweep's arguments; an existing file must have been written with the same.

    Attributes:
        records: scene index → record, read from the file (resumed scenes).
    """

    def __init__(self, path: str | os.PathLike[str], header: dict[str, Any]) -> None:
        from smoothik import __version__  # here: the package is initialised by now

        self.path = Path(path)
        self.header = {"smoothik_check": FILE_FORMAT, "smoothik_version": __version__,
                       **header}
        self.records: dict[int, dict[str, Any]] = {}
        if self.path.exists() and self.path.stat().st_size > 0:
            self._read()
            self._stream: IO[str] = self.path.open("a", encoding="utf-8")
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._stream = self.path.open("w", encoding="utf-8")
            self._write(self.header)

    def _read(self) -> None:
        raw = self.path.read_bytes()
        lines = raw.split(b"\n")
        try:
            found = json.loads(lines[0])
        except ValueError:
            found = None
        if not isinstance(found, dict) or "smoothik_check" not in found:
            raise SweepFileMismatch(str(self.path), "it is not a results file of smoothik "
                                    "check (its first line is not a sweep header)")
        version = self.header["smoothik_version"]
        if found.get("smoothik_version") != version:
            there = (f"smoothik {found['smoothik_version']}" if "smoothik_version" in found
                     else "a smoothik that did not record its version")
            raise SweepFileMismatch(str(self.path), f"it was written by {there} and this is "
                                    f"smoothik {version}: the two versions' scenes would be "
                                    "added up into one report; resume it with the version "
                                    "that wrote it, or choose another --out")
        if found != self.header:
            diff = ", ".join(f"{k} {found.get(k)!r} there, {v!r} here"
                             for k, v in self.header.items() if found.get(k) != v)
            raise SweepFileMismatch(str(self.path), f"it was written with other arguments "
                                    f"({diff}); rerun with its arguments to resume it, or "
                                    "choose another --out")
        good = len(lines[0]) + 1
        for number, line in enumerate(lines[1:], start=2):
            if not line.strip():
                good += len(line) + 1
                continue
            try:
                record = json.loads(line)
                index = int(record["scene"])
            except (ValueError, KeyError, TypeError) as exc:
                if number == len(lines):  # the last line, cut short by a kill: drop it
                    break
                raise SweepFileMismatch(str(self.path), f"line {number} is not a scene "
                                        f"record ({exc})") from exc
            if number == len(lines):  # complete JSON but no newline: rewrite it whole
                break
            lo, hi = self.header["first"], self.header["first"] + self.header["scenes"]
            if not lo <= index < hi:
                raise SweepFileMismatch(str(self.path), f"line {number} holds scene {index}, "
                                        f"outside {lo}..{hi - 1}")
            self.records.setdefault(index, record)
            good += len(line) + 1
        if good < len(raw):
            with self.path.open("r+b") as f:  # cut the partial line before appending
                f.truncate(good)

    def _write(self, obj: dict[str, Any]) -> None:
        # One write and a flush per line: a kill leaves at most the line being written.
        self._stream.write(json.dumps(obj, allow_nan=False) + "\n")
        self._stream.flush()

    def append(self, record: dict[str, Any]) -> None:
        self._write(record)

    def close(self) -> None:
        self._stream.close()


@dataclass(frozen=True)
class SweepRun:
    """The outcome of :func:`run_sweep`.

    Attributes:
        report: the sweep's report (the serial run's counters).
        computed: scene indices computed by this run, in scene order.
        resumed: scene indices read from the results file.
        losses: workers that died (their scenes were rerun).
        backend, workers: what ran the scenes.
    """

    report: CheckReport | SelfCheckReport
    computed: tuple[int, ...]
    resumed: tuple[int, ...]
    losses: tuple[WorkerLoss, ...]
    backend: str
    workers: int


def run_sweep(scenes: int, seed: int = 0, *, updates: int = DEFAULT_UPDATES, first: int = 0,
              modes: Sequence[str] = MODES, backend: str = "process", workers: int | None = None,
              address: str | None = None, pool: Any = None, out: str | os.PathLike[str] |
              None = None, progress: Callable[[int, int], None] | None = None,
              on_lost: Callable[[WorkerLoss], None] | None = None,
              kind: str = "obstacles") -> SweepRun:
    """:func:`smoothik.check.run_check` (or :func:`~smoothik.check.run_self_check`) on a pool:
    the same report, scenes run in parallel.

    Args:
        scenes: number of random scenes, as :func:`~smoothik.check.run_check`.
        seed: the sweep's seed (scene ``i`` is drawn from ``(seed, i)``).
        updates: updates per scene and mode.
        first: index of the first scene.
        modes: the modes run on every scene.
        backend: ``"serial"``, ``"process"`` or ``"ray"`` (ignored when ``pool`` is given).
        workers: worker processes or Ray actors (default: the CPU count).
        address: Ray only: an existing cluster; None starts a local one.
        pool: a :mod:`smoothik.parallel` pool to use (left open); else one is made and closed.
        out: JSONL results file: written as scenes finish, resumed when it exists.
        progress: ``progress(done, total)`` after each scene (resumed ones count as done).
        on_lost: called with each :class:`~smoothik.parallel.WorkerLoss`.
        kind: the sweep, a name of :data:`smoothik.check.SWEEPS`: ``"obstacles"`` or
            ``"self-collision"`` (random Talos and G1 two-hand scenes).

    Returns:
        The :class:`SweepRun`.
    """
    if kind not in SWEEPS:
        raise UnknownName("kind", kind, tuple(SWEEPS))
    for name, value, low in (("scenes", scenes, 1), ("updates", updates, 1), ("first", first, 0),
                             ("seed", seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise InvalidInput(name, value, f"an integer >= {low}")
    modes = tuple(modes)
    for mode in modes:
        if mode not in MODES:
            raise UnknownName("mode", mode, MODES)
    t0 = time.perf_counter()
    header: dict[str, Any] = {"seed": seed, "first": first, "scenes": scenes,
                              "updates": updates, "modes": list(modes)}
    if kind != "obstacles":  # the obstacle sweep's files stay as they were
        header["sweep"] = kind
    store = SweepFile(out, header) if out is not None else None
    records: dict[int, dict[str, Any]] = dict(store.records) if store is not None else {}
    resumed = tuple(sorted(records))
    todo = [i for i in range(first, first + scenes) if i not in records]
    computed: list[int] = []
    own = pool is None
    try:
        if own and todo:
            pool = make_pool(backend, workers, address)
        if progress is not None:
            progress(len(records), scenes)

        def done(key: Any, record: dict[str, Any]) -> None:
            records[int(key)] = record
            computed.append(int(key))
            if store is not None:
                store.append(record)
            if progress is not None:
                progress(len(records), scenes)

        losses: list[WorkerLoss] = []
        if todo:
            losses = dispatch(pool, ((i, SceneJob(seed, i, updates, modes, kind)) for i in todo),
                              check_scene, on_result=done, on_lost=on_lost)
    finally:
        if store is not None:
            store.close()
        if own and pool is not None:
            pool.close()
    report = report_from_records(seed, first, scenes, updates, modes, records,
                                 time.perf_counter() - t0, kind)
    ran_on = pool.kind if pool is not None else backend
    size = pool.size if pool is not None else 0
    return SweepRun(report, tuple(sorted(computed)), resumed, tuple(losses), ran_on, size)


def main_sweep(args: Any) -> int:
    """``smoothik check`` with ``--workers``, ``--ray`` or ``--out``: exit code 0 without
    failure, 1 with failed checks."""
    import sys

    ray = getattr(args, "ray", None)
    backend = "ray" if ray is not None else ("process" if args.workers is not None else "serial")
    address = None if ray in (None, "local") else ray
    bar: ProgressBar | None = None
    show = bool(args.progress) or sys.stderr.isatty()

    def progress(done: int, total: int) -> None:
        nonlocal bar
        if not show:
            return
        if bar is None:
            bar = ProgressBar(total, "scenes", done)
        else:
            bar.advance(done - bar.done)

    def lost(loss: WorkerLoss) -> None:
        message = f"check: {loss.describe()}"
        if bar is not None:
            bar.note(message)
        else:
            print(message, file=sys.stderr, flush=True)

    try:
        run = run_sweep(args.scenes, args.seed, updates=args.updates, first=args.first,
                        backend=backend, workers=args.workers, address=address, out=args.out,
                        progress=progress, on_lost=lost,
                        kind="self-collision" if getattr(args, "self_collision", False)
                        else "obstacles")
    finally:
        if bar is not None:
            bar.close()
    if args.out is not None and run.resumed:
        print(f"check: {len(run.resumed)} scenes read from {args.out}, {len(run.computed)} "
              "computed", file=sys.stderr, flush=True)
    report = run.report
    print(json.dumps(report.as_dict(), indent=2) if args.json else report.text())
    return 0 if report.ok else 1


__all__ = [
    "FILE_FORMAT",
    "SceneJob",
    "SweepFile",
    "SweepRun",
    "check_scene",
    "main_sweep",
    "report_from_records",
    "run_sweep",
]
