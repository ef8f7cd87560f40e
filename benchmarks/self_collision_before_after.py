"""The self-collision update's kernels against an earlier version of them, in one run.

Loads ``smoothik/selfcollision.py`` of ``--rev`` (a git revision of this clone) beside the
current one, and on Talos and G1 (auto pairs, the ``self-collision`` case of ``smoothik
bench``: 50 random configurations, pass-1 steps of 0.02 rad) times what an update adds —
``SelfPass`` (the measure), ``guard_rows`` and ``promotions`` — both versions interleaved, CPU
time of this thread, the minimum of ``--repeat`` rounds; it also checks that both give the same
distances, normals, witnesses, guard rows and promotions, bit for bit.

    PYTHONPATH=$PWD python benchmarks/self_collision_before_after.py [--rev 6f81865] [--repeat 30]
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path
from types import ModuleType

import numpy as np

import smoothik as sik
import smoothik.selfcollision as current
from smoothik.robot import Kinematics
from smoothik.viscosity import linear

ROOT = Path(__file__).resolve().parents[1]


def _module_at(rev: str, folder: Path) -> ModuleType:
    source = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:smoothik/selfcollision.py"],
                            check=True, capture_output=True, text=True).stdout
    path = folder / "selfcollision_before.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("selfcollision_before", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["selfcollision_before"] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def _update(mod: ModuleType, sc: object, kin: Kinematics, dq: np.ndarray) -> tuple:
    sp = mod.SelfPass(sc, kin)
    rows = sp.guard_rows()
    return sp, rows, sp.promotions(dq, linear, False)


def _identical(a: tuple, b: tuple) -> bool:
    (sa, ra, pa), (sb, rb, pb) = a, b
    same = all(np.array_equal(getattr(sa.state, f), getattr(sb.state, f))
               for f in ("distances", "normals", "witness_a", "witness_b"))
    same &= (ra is None) == (rb is None)
    if ra is not None and rb is not None:
        same &= np.array_equal(ra.matrix, rb.matrix) and np.array_equal(ra.lower, rb.lower)
    same &= [p.pair for p in pa] == [p.pair for p in pb]
    for x, y in zip(pa, pb, strict=False):
        same &= x.state == y.state and x.distance == y.distance
        same &= all(np.array_equal(getattr(x, f), getattr(y, f))
                    for f in ("delta", "corrected", "normal", "jacobian"))
    return bool(same)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rev", default="6f81865", help="git revision of the earlier kernels")
    parser.add_argument("--repeat", type=int, default=30)
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    with tempfile.TemporaryDirectory() as folder:
        before = _module_at(args.rev, Path(folder))
        print(f"{'robot':6} {'pairs':>5} {'before us/pair':>14} {'now us/pair':>11} "
              f"{'now/before':>10} {'bit for bit':>11}")
        for name in ("talos", "g1"):
            robot = sik.load_robot(name)
            observers = sik.observers_from_collision(robot)
            versions = {"before": (before, before.SelfCollision(observers)),
                        "now": (current, current.SelfCollision(observers))}
            pairs = len(versions["now"][1].pairs_for(robot))
            rng = np.random.default_rng(0)
            kins = [Kinematics(robot, robot.random_configuration(rng, margin=0.1),
                               robot.model.createData(), False) for _ in range(50)]
            steps = [0.02 * rng.uniform(-1.0, 1.0, robot.nv) for _ in kins]
            same = all(_identical(_update(*versions["before"], kin, dq),
                                  _update(*versions["now"], kin, dq))
                       for kin, dq in zip(kins, steps, strict=True))
            best = dict.fromkeys(versions, np.inf)
            for _ in range(args.repeat):
                for key, (mod, sc) in versions.items():
                    t0 = time.thread_time()
                    for kin, dq in zip(kins, steps, strict=True):
                        _update(mod, sc, kin, dq)
                    best[key] = min(best[key], (time.thread_time() - t0) / len(kins))
            us = {k: v * 1e6 / pairs for k, v in best.items()}
            print(f"{name:6} {pairs:5d} {us['before']:14.3f} {us['now']:11.3f} "
                  f"{us['now'] / us['before']:10.3f} {'yes' if same else 'NO':>11}")


if __name__ == "__main__":
    main()
