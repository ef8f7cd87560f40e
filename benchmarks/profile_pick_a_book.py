"""Where the time of one pick-a-book update goes: cProfile over the scene's run.

    PYTHONPATH=. python benchmarks/profile_pick_a_book.py [MODE] [--steps N] [--top K]

Runs the scene once untimed (warm-up), then once under cProfile, and prints the functions with
the largest own time (``tottime``) and their share of the profiled ``IK.step`` time.  C++ calls
(proxsuite, Pinocchio) are charged to the Python function that makes them.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats

from smoothik.bench.runs import SceneRunner
from smoothik.scenes import get_scene


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", nargs="?", default="progressive")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--top", type=int, default=20)
    args = parser.parse_args()
    runner = SceneRunner(get_scene("pick-a-book").build(), args.mode, args.steps)
    runner()  # warm-up
    profile = cProfile.Profile()
    profile.enable()
    times = runner()
    profile.disable()
    stats = pstats.Stats(profile)
    step_total = next(v[3] for k, v in stats.stats.items()  # type: ignore[attr-defined]
                      if k[2] == "step" and k[0].endswith("two_pass.py"))
    rows = sorted(stats.stats.items(), key=lambda kv: kv[1][2], reverse=True)  # type: ignore[attr-defined]
    print(f"pick-a-book {args.mode}: {args.steps} updates, {times.sum() * 1e3:.0f} ms "
          f"(profiled IK.step total {step_total * 1e3:.0f} ms)")
    print(f"{'own share':>9s} {'own ms':>8s} {'cum ms':>8s} {'calls':>7s}  function")
    for (path, line, name), (_, ncalls, tottime, cumtime, _) in rows[: args.top]:
        where = f"{path.rsplit('/', 2)[-2]}/{path.rsplit('/', 1)[-1]}:{line}" if "/" in path \
            else path
        print(f"{tottime / step_total:9.1%} {tottime * 1e3:8.1f} {cumtime * 1e3:8.1f} "
              f"{ncalls:7d}  {name} ({where})")
    print("\nby cumulative time (smoothik functions):")
    cum = sorted(((k, v) for k, v in stats.stats.items()  # type: ignore[attr-defined]
                  if "smoothik" in k[0]), key=lambda kv: kv[1][3], reverse=True)
    for (path, line, name), (_, ncalls, _, cumtime, _) in cum[: args.top]:
        print(f"{cumtime / step_total:9.1%} {cumtime * 1e3:8.1f} {ncalls:7d}  {name} "
              f"({path.rsplit('/', 1)[-1]}:{line})")


if __name__ == "__main__":
    main()
