"""Bench case ``sweep-throughput``: scenes per second of the safety sweep against the worker
count, on local processes and on Ray, and what starting each costs.

The same ``THROUGHPUT_SCENES`` random scenes (``smoothik check``'s, seed 0, ``--steps``
updates per scene and mode) are run in this process (serial), on 1 and 2 worker processes and,
with the ``ray`` extra, on 1 and 2 actors of a local Ray cluster.  Pools are started (timed:
``startup_s``) and warmed up (every worker loads its robots) before the timed runs; the serial
and process runs are interleaved repeat by repeat, the Ray runs follow on their own cluster
(one cluster per actor count: a local cluster has as many CPUs as actors).  Each figure is the
median over ``repeat`` runs; ``cores_used`` is the CPU time of the processes that ran the
scenes over the wall time (below the worker count when other work shares the cores, which
then caps the speed-up whatever the workers do).  Every run's counters are compared with the
serial run's (``identical_counters``).  The target (2 workers ≥ 1.7 × serial throughput)
is reported, not asserted: it needs two idle cores.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from smoothik.bench.cases import BenchOptions, CaseResult, Target
from smoothik.bench.measure import Progress, Stats
from smoothik.two_pass import MODES

THROUGHPUT_SCENES = 16
THROUGHPUT_UPDATES = 10
THROUGHPUT_SEED = 0
WORKER_COUNTS = (1, 2)
#: Throughput of 2 workers over serial asked by the scale-out issue (on 2 idle cores).
SPEEDUP_TARGET = 1.7


def ray_available() -> bool:
    import importlib.util

    return importlib.util.find_spec("ray") is not None


def throughput_units(opts: BenchOptions) -> int:
    configs = 1 + len(WORKER_COUNTS) * (2 if ray_available() else 1)
    return configs * (opts.repeat + opts.warmup)


def _counters(report: Any) -> Any:
    def strip(o: Any) -> Any:
        if isinstance(o, dict):
            return {k: strip(v) for k, v in o.items() if k not in ("seconds", "seconds_per_scene")}
        if isinstance(o, list):
            return [strip(v) for v in o]
        return o

    return strip(report.as_dict())


def run_throughput(opts: BenchOptions, progress: Progress) -> list[CaseResult]:
    """Run the case (see the module docstring)."""
    from smoothik.parallel import ProcessPool, RayPool, SerialPool
    from smoothik.sweep import run_sweep

    updates = opts.steps_or(THROUGHPUT_UPDATES)
    scenes = THROUGHPUT_SCENES
    times: dict[str, list[float]] = {}
    # CPU seconds of the process(es) that ran the scenes per wall second: how many cores a run
    # really got (on a machine shared with other work, fewer than its workers).
    cores: dict[str, list[float]] = {}
    startup: dict[str, float] = {}
    reference: Any = None
    identical = True

    def timed(label: str, pool: Any, warm: bool) -> None:
        nonlocal reference, identical
        c0 = sum(pool.call_each(time.process_time))
        t0 = time.perf_counter()
        run = run_sweep(scenes, THROUGHPUT_SEED, updates=updates, pool=pool)
        elapsed = time.perf_counter() - t0
        cpu = sum(pool.call_each(time.process_time)) - c0
        counters = _counters(run.report)
        if reference is None:
            reference = counters
        identical = identical and counters == reference
        if not warm:
            times.setdefault(label, []).append(elapsed)
            cores.setdefault(label, []).append(cpu / elapsed)
        progress.advance(label)

    pools: dict[str, Any] = {"serial": SerialPool()}
    try:
        for n in WORKER_COUNTS:
            t0 = time.perf_counter()
            pools[f"process-{n}"] = ProcessPool(n)
            startup[f"process-{n}"] = time.perf_counter() - t0
        for _ in range(opts.warmup):
            for label, pool in pools.items():
                timed(label, pool, warm=True)
        for _ in range(opts.repeat):
            for label, pool in pools.items():
                timed(label, pool, warm=False)
    finally:
        for pool in pools.values():
            pool.close()
    if ray_available():
        for n in WORKER_COUNTS:
            ray_pool = RayPool(n)
            try:
                startup[f"ray-{n}"] = ray_pool.startup_seconds
                for _ in range(opts.warmup):
                    timed(f"ray-{n}", ray_pool, warm=True)
                for _ in range(opts.repeat):
                    timed(f"ray-{n}", ray_pool, warm=False)
            finally:
                ray_pool.close()
    median = {k: float(np.median(v)) for k, v in times.items()}
    per_second = {k: scenes / t for k, t in median.items()}
    speedup = {k: per_second[k] / per_second["serial"] for k in per_second if k != "serial"}
    serial_us = np.asarray(times["serial"]) / (scenes * updates * len(MODES)) * 1e6
    fields: dict[str, Any] = {
        "scenes": scenes, "updates_per_scene": updates, "seed": THROUGHPUT_SEED,
        "scenes_per_s": per_second, "speedup_vs_serial": speedup, "median_s": median,
        "startup_s": startup, "identical_counters": identical,
        "cores_used": {k: float(np.median(v)) for k, v in cores.items()},
        # Scenes per CPU second: what the workers do with the cores they get (≈ serial's when
        # the parallel machinery costs nothing; then N idle cores give N × serial).
        "scenes_per_cpu_s": {k: per_second[k] / float(np.median(cores[k])) for k in per_second},
        "ray": "run" if ray_available() else "skipped: the ray extra is not installed",
    }
    # Target.met is "measured ≤ limit": a time ratio, 2 workers' time over serial's.
    targets = [Target(f"2 processes' time ÷ serial time (throughput ≥ {SPEEDUP_TARGET}× "
                      "serial)", 1.0 / speedup["process-2"], 1.0 / SPEEDUP_TARGET, "×")]
    if "ray-2" in speedup:
        targets.append(Target(f"2 Ray actors' time ÷ serial time (throughput ≥ "
                              f"{SPEEDUP_TARGET}× serial)", 1.0 / speedup["ray-2"],
                              1.0 / SPEEDUP_TARGET, "×"))
    return [CaseResult("sweep-throughput", "chain15/talos/human22", 0, 0, 0, 0, "all",
                       Stats.of(serial_us), fields, tuple(targets))]


__all__ = ["SPEEDUP_TARGET", "THROUGHPUT_SCENES", "WORKER_COUNTS", "run_throughput",
           "throughput_units"]
