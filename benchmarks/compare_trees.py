"""Update time of two source trees of smoothik, measured in one run (before/after a change).

Usage::

    python benchmarks/compare_trees.py BEFORE_TREE AFTER_TREE [--rounds 3] [CASE ...]

Each round runs ``smoothik bench CASE ... --repeat 1 --json`` once per tree (alternating, in
fresh processes with ``PYTHONPATH=<tree>``, each tree with its own compiled core built in
place), so both see the same machine load; the per-case median update times of all rounds
are then compared as ratios ``after / before`` (below 1: the change is faster). A tree made
with ``git worktree add`` needs its ``smoothik/_core*.so`` (build it, or copy it when
``src/core`` did not change).
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
from pathlib import Path


def _bench(tree: Path, cases: list[str]) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(tree), "SMOOTHIK_REQUIRE_CORE": "1"}
    out = subprocess.run([sys.executable, "-m", "smoothik.cli", "bench", *cases, "--repeat", "1",
                          "--json"], env=env, cwd=tree, capture_output=True, text=True,
                         check=True).stdout
    start = re.search(r"^\[", out, re.MULTILINE)  # the JSON list (after the table, if any)
    if start is None:
        raise RuntimeError(f"no JSON in the output of the bench of {tree}:\n{out}")
    # The core too, where a case measures several (``cores``): one row each.
    return {" ".join([row["case"], row["mode"]] + ([row["core"]] if "core" in row else [])):
            float(row["update_us"]["median"]) for row in json.loads(out[start.start():])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("before", type=Path)
    parser.add_argument("after", type=Path)
    parser.add_argument("cases", nargs="*", default=["pick-a-book", "talos-4-levels"])
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    runs: dict[str, dict[str, list[float]]] = {"before": {}, "after": {}}
    for r in range(args.rounds):
        for label in ("before", "after") if r % 2 == 0 else ("after", "before"):
            for case, us in _bench(getattr(args, label), args.cases).items():
                runs[label].setdefault(case, []).append(us)
        print(f"round {r + 1}/{args.rounds} done", file=sys.stderr)
    print(f"{'case':30s} {'before µs':>10s} {'after µs':>10s} {'after/before':>13s}")
    for case, before in runs["before"].items():
        b, a = statistics.median(before), statistics.median(runs["after"][case])
        print(f"{case:30s} {b:10.0f} {a:10.0f} {a / b:13.2f}")


if __name__ == "__main__":
    main()
