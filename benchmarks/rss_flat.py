"""Resident memory over many IK updates: does a run grow? (``python benchmarks/rss_flat.py``)

Replays a scene from its start again and again with one IK object, as a controller would, and
prints the resident set size (``VmRSS``, kB) at every tenth of the updates and its growth from
the first tenth to the end.  Linux only (reads ``/proc/self/status``).

Usage::

    PYTHONPATH=. python benchmarks/rss_flat.py [SCENE] [UPDATES] [--core python|compiled]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

from smoothik.options import SolverOptions
from smoothik.scenes import get_scene
from smoothik.two_pass import IK


def rss_kb() -> int:
    """Resident set size of this process [kB]."""
    with open("/proc/self/status", encoding="ascii") as status:
        for line in status:
            if line.startswith("VmRSS"):
                return int(line.split()[1])
    raise RuntimeError("no VmRSS in /proc/self/status")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene", nargs="?", default="pick-a-book")
    parser.add_argument("updates", nargs="?", type=int, default=100_000)
    parser.add_argument("--core", default="compiled", choices=("python", "compiled"))
    args = parser.parse_args()
    scene = get_scene(args.scene)
    setup = scene.build()
    options = dict(setup.ik_options)
    solver = replace(options.pop("solver", None) or SolverOptions(), core=args.core)
    ik = IK(setup.robot, mode=scene.default_mode, solver=solver, **options)
    tenth = max(1, args.updates // 10)
    marks: list[int] = []
    done = 0
    start = time.perf_counter()
    while done < args.updates:
        q = setup.q0.copy()
        for i in range(scene.default_steps):
            q = ik.step(q, setup.levels(i, q), setup.obstacles(i + 1), setup.observers).q
            done += 1
            if done % tenth == 0:
                marks.append(rss_kb())
            if done >= args.updates:
                break
    print(f"{args.scene}, core {args.core}: {done} updates in {time.perf_counter() - start:.0f} s;"
          f" RSS at each tenth [kB]: {marks}; growth from the first tenth to the end: "
          f"{marks[-1] - marks[0]} kB")


if __name__ == "__main__":
    main()
