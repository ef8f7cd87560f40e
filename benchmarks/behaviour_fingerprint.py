"""Every scene in every mode, fingerprinted: to show that a change kept the behaviour.

    PYTHONPATH=<tree> python benchmarks/behaviour_fingerprint.py record OUT.json [--core C]
    python benchmarks/behaviour_fingerprint.py compare BEFORE.json AFTER.json [--tol 1e-9]

``record`` runs every registered scene in each mode (chain scenes with both observer
motions) and writes, per run, the final task errors, the smallest clearance (observers and
self-collision pairs), the clearance at each configuration, the observers promoted at each
update and the final configuration, at full precision. ``compare`` prints every run whose
figures differ by more than ``--tol`` and the largest difference (exit code 1 when any
does). Record the tree before a change (``git worktree add``, with its compiled core built
or copied) and after, with the same core.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import warnings
from typing import Any


def record(out: str, core: str) -> None:
    os.environ["SMOOTHIK_CORE"] = core
    warnings.simplefilter("ignore")
    from smoothik.scenes import get_scene, run_scene, scene_names

    runs: dict[str, Any] = {}
    for name in scene_names():
        motions = ("jacobian", "exact") if name.startswith("chain") else ("jacobian",)
        for mode in ("none", "hard", "progressive"):
            for how in motions:
                run = run_scene(get_scene(name), mode=mode, observer_motion=how)
                runs[f"{name}|{mode}|{how}"] = {
                    "final_errors": run.final_errors, "min_clearance": run.min_clearance,
                    "min_self_clearance": run.min_self_clearance,
                    "q": run.trajectory[-1].tolist(), "clearance": run.clearance.tolist(),
                    "promoted": run.promoted.tolist()}
                print(name, mode, how, run.min_clearance, file=sys.stderr, flush=True)
    with open(out, "w") as f:
        json.dump(runs, f, indent=1, default=repr)


def _gap(u: float, v: float) -> float:
    return 0.0 if u == v else abs(u - v)  # inf == inf: no gap


def compare(before: str, after: str, tol: float) -> int:
    with open(before) as f:
        a = json.load(f)
    with open(after) as f:
        b = json.load(f)
    worst, differing = 0.0, 0
    for key, x in a.items():
        if key not in b:
            print(f"{key}: missing")
            differing += 1
            continue
        y = b[key]
        gaps = {f"error {t}": _gap(v, y["final_errors"].get(t, math.nan))
                for t, v in x["final_errors"].items()}
        gaps |= {f: _gap(x[f], y[f]) for f in ("min_clearance", "min_self_clearance")}
        gaps["q"] = max(abs(u - v) for u, v in zip(x["q"], y["q"], strict=True))
        gaps["clearance"] = max((_gap(u, v) for u, v in zip(x["clearance"], y["clearance"],
                                                            strict=True)), default=0.0)
        gaps["promoted"] = float(x["promoted"] != y["promoted"])
        largest = max(gaps.values())
        worst = max(worst, largest if not math.isnan(largest) else math.inf)
        if not largest <= tol:
            differing += 1
            print(f"{key}: " + ", ".join(f"{k} {v:.3g}" for k, v in gaps.items() if not v <= tol))
    print(f"{len(a)} runs, {differing} differ by more than {tol:g}; largest difference {worst:.3g}")
    return 1 if differing else 0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record")
    rec.add_argument("out")
    rec.add_argument("--core", choices=("compiled", "python"), default="compiled")
    cmp = sub.add_parser("compare")
    cmp.add_argument("before")
    cmp.add_argument("after")
    cmp.add_argument("--tol", type=float, default=1e-9)
    args = parser.parse_args()
    if args.command == "record":
        record(args.out, args.core)
    else:
        sys.exit(compare(args.before, args.after, args.tol))


if __name__ == "__main__":
    main()
