"""Command line: ``smoothik run``, ``smoothik scenes``, ``smoothik bench``.

Errors in what the user typed (unknown scene or mode, bad numbers) end with exit code 2 and a
one-line message, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import textwrap
from collections.abc import Sequence
from pathlib import Path

from smoothik.errors import InvalidInput, SmoothIKError
from smoothik.two_pass import MODES


def _parser() -> argparse.ArgumentParser:
    from smoothik.observers import OBSERVER_MOTIONS
    from smoothik.scenes import DEFAULT_SCENE

    parser = argparse.ArgumentParser(
        prog="smoothik",
        description="Hierarchical IK with progressive Cartesian inequality constraints.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="run a scene and report what happened")
    run.add_argument(
        "scene",
        nargs="?",
        default=DEFAULT_SCENE,
        help=f"scene name (default: {DEFAULT_SCENE}; see `smoothik scenes`)",
    )
    run.add_argument("--steps", type=int, default=None, help="number of updates")
    run.add_argument("--mode", default=None, help=f"avoidance mode: {', '.join(MODES)}")
    run.add_argument(
        "--observer-motion",
        default="jacobian",
        help=f"how observer displacements are found: {', '.join(OBSERVER_MOTIONS)}",
    )
    run.add_argument("--json", action="store_true", help="print one JSON object")
    run.add_argument("--plot", metavar="FILE.png", default=None,
                     help="write plots: observer clearances and level errors over the updates "
                     "(chain scenes: the three modes side by side; extra viz)")
    run.add_argument("--record", metavar="FILE.html", default=None,
                     help="write a self-contained 3-D animation of the run (extra viz)")
    run.add_argument("--view", action="store_true",
                     help="play the run in a meshcat viewer, print its URL (extra viz)")

    sub.add_parser("scenes", help="list the scenes")
    _add_bench_parser(sub)
    from smoothik.check import add_check_parser

    add_check_parser(sub)
    return parser


def _figure(value: float, unit: str) -> str:
    """An error norm with its unit: metres in m, mm or µm, radians as they are."""
    if unit == "m":
        if value >= 1.0:
            return f"{value:.3f} m"
        return f"{value * 1e3:.1f} mm" if value >= 1e-3 else f"{value * 1e6:.2f} µm"
    if unit == "rad":
        return f"{value:.4g} rad"
    return f"{value:.3g} (norm of its {unit.replace(', ', ' and ')})"


def _print_summary(summary: dict, description: str, note: str = "") -> None:
    print(f"{summary['scene']}: {description}")
    print(
        f"  robot {summary['robot']} (nv = {summary['nv']}), mode {summary['mode']}, "
        f"{summary['steps']} updates, observer motion {summary['observer_motion']}"
    )
    upd = summary["update_ms"]
    print(f"  update time: median {upd['median']:.3f} ms, p95 {upd['p95']:.3f} ms")
    clearance = summary["min_clearance_m"]
    if clearance is not None:
        inside = summary.get("penetrations", [])
        verdict = "went into an obstacle" if inside else "stayed out of the obstacles"
        n = summary["promoted_max"]
        promoted = ("no avoidance (mode none)" if summary["mode"] == "none"
                    else "no observer promoted" if n == 0
                    else f"at most {n} observer{'s' if n > 1 else ''} promoted in one update")
        print(f"  smallest observer clearance {clearance * 1e3:+.1f} mm: the body {verdict}; "
              f"{promoted}")
        for p in inside[:5]:
            print(f"    observer '{p['observer']}' went {p['depth_m'] * 1e3:.1f} mm into the "
                  f"{p['obstacle']}")
        if len(inside) > 5:
            print(f"    ... and {len(inside) - 5} more observer–obstacle pairs")
    units = summary.get("final_error_units", {})
    print("  final task errors:")
    for name, err in summary["final_errors"].items():
        print(f"    {name:<28s} {_figure(err, units.get(name, 'm or rad'))}")
    goal = summary.get("goal_task")
    if goal and goal in summary["final_errors"]:
        err = summary["final_errors"][goal]
        reached = err < 5e-3
        verdict = (f"reached (within {err * 1e3:.1f} mm)" if reached
                   else f"not reached: stopped {err:.3f} m short")
        print(f"  goal '{goal}': {verdict}")
        if not reached and note and summary["mode"] != "none":
            for line in textwrap.wrap(note, width=92):
                print(f"  {line}")


def check_output_paths(**paths: str | None) -> None:
    """Fail before any work when an output file could not be written: its folder must exist
    and be writable (``--plot /nonexistent/x.png`` used to fail after the whole run)."""
    for option, path in paths.items():
        if path is None:
            continue
        folder = Path(path).expanduser().resolve().parent
        if Path(path).is_dir():
            raise InvalidInput(f"--{option}", path, "a file name, not a folder")
        if not folder.is_dir():
            raise InvalidInput(f"--{option}", path, f"a file in an existing folder ({folder} "
                               "does not exist)")
        if not os.access(folder, os.W_OK):
            raise InvalidInput(f"--{option}", path, f"a file in a writable folder ({folder})")


def _cmd_run(args: argparse.Namespace) -> int:
    from smoothik.scenes import get_scene, run_scene

    check_output_paths(plot=args.plot, record=args.record)
    scene = get_scene(args.scene)
    if args.plot or args.record or args.view:
        from smoothik.viz.outputs import require_extras

        require_extras(plot=args.plot, record=args.record, view=args.view)
    run = run_scene(scene, mode=args.mode, steps=args.steps, observer_motion=args.observer_motion)
    summary = run.summary()
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        _print_summary(summary, scene.description, run.setup.unreached_note)
    if args.plot or args.record or args.view:
        from smoothik.viz.outputs import show_run

        show_run(run, plot=args.plot, record=args.record, view=args.view,
                 out=sys.stderr if args.json else sys.stdout)
    return 0


def _add_bench_parser(sub: argparse._SubParsersAction) -> None:
    bench = sub.add_parser("bench", help="time the benchmark cases (see benchmarks/README.md)")
    bench.add_argument("cases", nargs="*", metavar="CASE",
                       help="pick-a-book, talos-4-levels, talos-vs-pink, moving-targets, scaling "
                       "(default: all)")
    bench.add_argument("--repeat", type=int, default=5, help="timed runs per case (default 5)")
    bench.add_argument("--steps", type=int, default=None,
                       help="updates per run (default: each case's own)")
    bench.add_argument("--json", action="store_true", help="print one JSON object per case")
    bench.add_argument("--out", default=None, metavar="FILE", help="also write the JSON here")
    bench.add_argument("--core", action="append", choices=("python", "compiled"), default=None,
                       help="core(s) the 'cores' case measures, repeatable (default both)")


def _cmd_bench(args: argparse.Namespace) -> int:
    from smoothik.bench import main_bench

    check_output_paths(out=args.out)
    return main_bench(args.cases, repeat=args.repeat, steps=args.steps, as_json=args.json,
                      cores=args.core,
                      out=args.out)


def _cmd_scenes(args: argparse.Namespace) -> int:
    from smoothik.scenes import get_scene, scene_names

    for name in scene_names():
        scene = get_scene(name)
        print(f"{name:<22s} {scene.robot:<8s} {scene.description}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``smoothik`` console script; returns the exit code."""
    parser = _parser()
    args = parser.parse_args(argv)
    from smoothik.check import main_check

    commands = {"run": _cmd_run, "scenes": _cmd_scenes, "bench": _cmd_bench, "check": main_check}
    try:
        return commands[args.command](args)
    except SmoothIKError as exc:
        print(f"smoothik: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
