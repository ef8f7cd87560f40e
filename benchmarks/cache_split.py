"""Where an update's time goes beyond its instruction count: callgrind's cache and branch model.

This machine has no hardware counters (``perf stat`` reports them unsupported), and the
instruction counts of callgrind leave out what an update's time is largely made of: misses of
the instruction cache and mispredicted branches, most of them in the Python interpreter and in
NumPy.  This script runs the three compiled-core bench cases under
``valgrind --tool=callgrind --cache-sim=yes --branch-sim=yes`` twice (the run's updates once
and three times, so that the difference is the updates without the start-up), and prints, per
update and per component (the Python interpreter, NumPy, smoothik's compiled core, libc's
malloc and memory functions, Pinocchio with Boost.Python and eigenpy, coal, the rest):

* ``Ir`` instructions, ``I1mr`` first-level instruction-cache misses, ``D1mr`` / ``D1mw``
  data-cache read / write misses, ``Bcm`` / ``Bim`` mispredicted conditional / indirect
  branches (valgrind's simple predictors: they miss more than a modern CPU's, the indirect ones
  of the interpreter's dispatch most);
* ``est. cycles``: a rough model, ``Ir / 3 + 12 I1mr + 10 (D1mr + D1mw) + 15 (Bcm + Bim)``,
  and each component's share of it.  The weights are typical latencies (an L2 hit, a pipeline
  flush), not measurements of this machine: read the shares, not the totals.

Needs valgrind; about four minutes a case on this 2-core machine.

Run: ``PYTHONPATH=. python benchmarks/cache_split.py [pick-a-book] [talos-4-levels]
[talos-table-wall]``.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

EVENTS = ("Ir", "I1mr", "D1mr", "D1mw", "Bcm", "Bim")
WEIGHTS = {"Ir": 1 / 3, "I1mr": 12.0, "D1mr": 10.0, "D1mw": 10.0, "Bcm": 15.0, "Bim": 15.0}
CASES = {"pick-a-book": 200, "talos-4-levels": 100, "talos-table-wall": 100}
# (component, pattern on the object file, or on the source file when callgrind names none)
COMPONENTS = (
    # Inlined code without an object name: Eigen's, the compiler's intrinsics and the C++
    # library's headers are the compiled core's (the only C++ of ours built on this machine).
    ("smoothik._core", r"_core\.|/src/core/|eigen3/|nanobind/|/usr/lib/gcc/|/usr/include/c\+\+/"),
    ("NumPy", r"_multiarray_umath|numpy"),
    ("Python interpreter", r"libpython|Python-3|/Python/|/Objects/|/Include/"),
    ("libc malloc & mem*", r"libc\.so|malloc|memset|memmove|memcpy|ld-linux"),
    ("Pinocchio, Boost.Python, eigenpy", r"pinocchio|boost|eigenpy"),
    ("coal", r"coal"),
)


def child(case: str, repeats: int) -> None:
    """Run ``case``'s updates ``repeats`` times (what valgrind measures)."""
    from smoothik.bench.cores import talos_table_wall_setup
    from smoothik.bench.runs import SceneRunner
    from smoothik.scenes import get_scene

    if case == "pick-a-book":
        runner = SceneRunner(get_scene("pick-a-book").build(), "progressive", CASES[case])
    elif case == "talos-4-levels":
        scene = get_scene("talos-reach")
        runner = SceneRunner(scene.build(), scene.default_mode, CASES[case])
    else:
        runner = SceneRunner(talos_table_wall_setup(), "progressive", CASES[case])
    for _ in range(repeats):
        runner()


def counts(out_file: Path) -> dict[str, dict[str, int]]:
    """Events per component of one callgrind output (``callgrind_annotate``'s functions)."""
    text = subprocess.run(
        ["callgrind_annotate", "--auto=no", "--threshold=100", "--show=" + ",".join(EVENTS),
         str(out_file)], capture_output=True, text=True, check=True).stdout
    totals: dict[str, dict[str, int]] = {}
    field = r"(?:([\d,]+)(?:\s+\(\s*[\d.]+%\))?|\.)"  # "1,234 (0.5%)", "0" or "."
    line_re = re.compile(r"^\s*" + r"\s+".join([field] * len(EVENTS))
                         + r"\s+(\S.*?:.*?)(?: \[(.*)\])?$")
    for line in text.splitlines():
        m = line_re.match(line)
        if not m:
            continue
        values = [int(v.replace(",", "")) if v else 0 for v in m.groups()[:len(EVENTS)]]
        function, obj = m.group(len(EVENTS) + 1), m.group(len(EVENTS) + 2)
        where = obj or function.split(":", 1)[0]
        name = next((c for c, pat in COMPONENTS if re.search(pat, where)), "other")
        bucket = totals.setdefault(name, dict.fromkeys(EVENTS, 0))
        for event, value in zip(EVENTS, values, strict=True):
            bucket[event] += value
    return totals


def measure(case: str, workdir: Path) -> dict[str, dict[str, float]]:
    """Per-update events of ``case`` per component: (3 runs − 1 run) / (2 × updates)."""
    runs = {}
    for repeats in (1, 3):
        out = workdir / f"{case}.{repeats}.out"
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
        subprocess.run(
            ["valgrind", "--tool=callgrind", "--cache-sim=yes", "--branch-sim=yes",
             f"--callgrind-out-file={out}", sys.executable, __file__, "--child", case,
             str(repeats)], env=env, check=True, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL)
        runs[repeats] = counts(out)
    n = 2 * CASES[case]
    per: dict[str, dict[str, float]] = {}
    for name in {*runs[1], *runs[3]}:
        after, before = runs[3].get(name, {}), runs[1].get(name, {})
        per[name] = {e: (after.get(e, 0) - before.get(e, 0)) / n for e in EVENTS}
    return per


def report(case: str, per: dict[str, dict[str, float]]) -> None:
    cycles = {name: sum(WEIGHTS[e] * v for e, v in ev.items()) for name, ev in per.items()}
    total = sum(cycles.values())
    ir_total = sum(ev["Ir"] for ev in per.values())
    print(f"\n{case}: per update")
    print(f"  {'component':34s}" + "".join(f"{e:>9s}" for e in EVENTS)
          + f"{'est. cycles':>13s}{'share':>7s}{'Ir share':>9s}")
    for name in sorted(per, key=lambda k: -cycles[k]):
        if abs(cycles[name]) < 1e-3 * total:  # a component the updates do not run (coal)
            continue
        ev = per[name]
        print(f"  {name:34s}" + "".join(f"{ev[e]:9.0f}" for e in EVENTS)
              + f"{cycles[name]:13.0f}{cycles[name] / total:7.0%}{ev['Ir'] / ir_total:9.0%}")
    sums = {e: sum(ev[e] for ev in per.values()) for e in EVENTS}
    print(f"  {'total':34s}" + "".join(f"{sums[e]:9.0f}" for e in EVENTS) + f"{total:13.0f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cases", nargs="*", metavar="CASE", help=", ".join(CASES) + " (all)")
    parser.add_argument("--child", nargs=2, metavar=("CASE", "REPEATS"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child[0], int(args.child[1]))
        return
    unknown = [case for case in args.cases if case not in CASES]
    if unknown:
        parser.error(f"unknown case {unknown[0]!r}: one of {', '.join(CASES)}")
    if shutil.which("valgrind") is None or shutil.which("callgrind_annotate") is None:
        sys.exit("cache_split.py needs valgrind (valgrind --tool=callgrind, callgrind_annotate)")
    with tempfile.TemporaryDirectory() as tmp:
        for case in args.cases or list(CASES):
            report(case, measure(case, Path(tmp)))


if __name__ == "__main__":
    main()
