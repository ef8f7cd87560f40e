"""Compare the two overlap rules of ``smoothik.correction.correct`` on random overlapping zones.

A case is a point and a desired displacement whose end point lies inside the smooth zones of
at least two obstacles (spheres, capsules, half-spaces), approaching at least two of them.
For each rule the corrected end point is measured exactly (closed-form distances):

* how often, and by how much, ``"paper"`` (the viscosity-weighted average alone) and
  ``"bounded"`` (the default: the average projected onto "out of every obstacle, no more
  approach than asked") differ;
* how often each rule ends inside an obstacle (deeper than 0.1 mm), and how often it moves the
  point toward an obstacle whose zone holds it by more than was asked (beyond 0.1 mm).

Run: ``python benchmarks/overlap_rules.py [--cases N] [--seed S]``.
"""

from __future__ import annotations

import argparse

import numpy as np

import smoothik as sik
from smoothik.correction import correct
from smoothik.geometry import ObstacleBatch

TOL_M = 1e-4


def _random_obstacle(rng: np.random.Generator) -> sik.Sphere | sik.Capsule | sik.HalfSpace:
    zone = rng.uniform(0.05, 0.3)
    kind = rng.integers(3)
    if kind == 0:
        return sik.Sphere(rng.uniform(-0.4, 0.4, 3), rng.uniform(0.05, 0.3), zone=zone)
    if kind == 1:
        a = rng.uniform(-0.4, 0.4, 3)
        return sik.Capsule(a, a + rng.normal(size=3) * 0.3, rng.uniform(0.02, 0.15), zone=zone)
    normal = rng.normal(size=3)
    return sik.HalfSpace(normal, rng.uniform(-0.4, 0.0), zone=zone)


def run(cases: int, seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    found = differ = 0
    diffs: list[float] = []
    inside = {"paper": 0, "bounded": 0}
    overshoot = {"paper": 0, "bounded": 0}
    while found < cases:
        obstacles = [_random_obstacle(rng) for _ in range(int(rng.integers(2, 4)))]
        batch = ObstacleBatch(obstacles)
        point = rng.uniform(-0.5, 0.5, 3)
        delta = rng.normal(size=3) * rng.uniform(0.01, 0.15)
        d0, _ = batch.sphere_distances(point[None])
        d1, n1 = batch.sphere_distances((point + delta)[None])
        d0, d1, n1 = d0[0], d1[0], n1[0]
        zones = batch.zones
        approaching = (n1 @ delta) < 0.0
        if d0.min() < 0.0 or np.count_nonzero((d1 < zones) & approaching) < 2:
            continue
        found += 1
        out = {}
        for rule in ("paper", "bounded"):
            c = correct(delta, d0, d1, n1, zones, overlap=rule).delta  # type: ignore[arg-type]
            out[rule] = c
            end_d, _ = batch.sphere_distances((point + c)[None])
            if end_d.min() < -TOL_M:
                inside[rule] += 1
            # more approach than asked toward an obstacle whose zone holds the end point
            held = d1 < zones
            asked = np.minimum(n1 @ delta, 0.0)
            if (held & (n1 @ c < asked - TOL_M)).any():
                overshoot[rule] += 1
        gap = float(np.linalg.norm(out["paper"] - out["bounded"]))
        if gap > 1e-9:
            differ += 1
            diffs.append(gap)
    d = np.array(diffs) if diffs else np.zeros(1)
    return {
        "cases": cases,
        "differ_fraction": differ / cases,
        "median_difference_mm": float(np.median(d)) * 1e3,
        "p95_difference_mm": float(np.percentile(d, 95)) * 1e3,
        "max_difference_mm": float(d.max()) * 1e3,
        "paper_ends_inside_fraction": inside["paper"] / cases,
        "bounded_ends_inside_fraction": inside["bounded"] / cases,
        "paper_more_approach_fraction": overshoot["paper"] / cases,
        "bounded_more_approach_fraction": overshoot["bounded"] / cases,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=20000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    for key, value in run(args.cases, args.seed).items():
        print(f"{key:32s} {value:.4g}")


if __name__ == "__main__":
    main()
