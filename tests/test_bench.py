"""Smoke test of ``smoothik bench``: every case with one tiny repeat.

Checks the shape and sanity of the output (keys, finite positive times, nv), never the
speed.  The pink comparison needs ``pin-pink``: it is in the ``test`` extra so that CI
exercises it (pink's API is the part most likely to drift), and its part is skipped when pink
is absent.
"""

from __future__ import annotations

import json
import math

import pytest

import smoothik as sik
from smoothik.bench import BenchOptions, case_names, results_json, run_bench
from smoothik.bench.pink_ref import PINK_SOLVERS
from smoothik.cli import main

TINY = BenchOptions(repeat=1, steps=2, warmup=1)
KEYS = {"case", "robot", "nv", "levels", "observers", "obstacles", "mode", "update_us"}


def _positive(x: float) -> bool:
    return isinstance(x, float) and math.isfinite(x) and x > 0.0


def _check_common(obj: dict, case: str, nv: int) -> None:
    assert set(obj) >= KEYS
    assert obj["case"] == case
    assert obj["nv"] == nv
    t = obj["update_us"]
    assert set(t) == {"median", "p10", "p90"}
    assert all(_positive(t[k]) for k in t)
    assert t["p10"] <= t["median"] <= t["p90"]


def _json(case: str, opts: BenchOptions = TINY) -> list[dict]:
    return json.loads(results_json(run_bench([case], opts)))


def test_cases_listed() -> None:
    assert case_names() == ["pick-a-book", "talos-4-levels", "talos-vs-pink", "moving-targets",
                            "scaling", "cores", "sweep-throughput", "self-collision"]


def test_self_collision_case() -> None:
    objs = _json("self-collision")
    assert [o["robot"] for o in objs] == ["talos", "g1"]
    for o, nv, pairs in zip(objs, (38, 35), (870, 390), strict=True):
        _check_common(o, "self-collision", nv)
        assert o["pairs"] == pairs
        assert _positive(o["per_pair_us"]) and _positive(o["measure_per_pair_us"])
        assert o["per_pair_us"] == pytest.approx(o["update_us"]["median"] / pairs)
        # The NumPy reference measured beside the compiled kernels, in the same run.
        assert o["core"] in ("compiled", "python") and _positive(o["python_per_pair_us"])
        assert o["python_per_pair_us"] == pytest.approx(o["python_update_us"] / pairs)
        (target,) = o["targets"]
        assert target["limit"] == 1.0 and target["unit"] == "us"


def test_moving_targets_case() -> None:
    (o,) = _json("moving-targets")
    _check_common(o, "moving-targets", 38)
    assert set(o["ways_us"]) == {"fixed", "retargeted", "moved", "rebuilt"}
    assert _positive(o["retargeted_over_fixed"]) and _positive(o["moved_over_rebuilt"])
    assert o["same_answers"] is True


def test_pick_a_book_every_mode() -> None:
    objs = _json("pick-a-book")
    assert [o["mode"] for o in objs] == ["none", "hard", "progressive"]
    for o in objs:
        _check_common(o, "pick-a-book", 22)
        assert o["levels"] == 4 and o["observers"] == 5 and o["obstacles"] == 1
        assert o["stages_us"]["total"] > 0
    assert [t["name"] for t in objs[2]["targets"]] == ["pick-a-book progressive median"]


def test_talos_floor() -> None:
    (o,) = _json("talos-4-levels")
    _check_common(o, "talos-4-levels", 38)
    assert (o["levels"], o["observers"], o["obstacles"], o["mode"]) == (4, 0, 0, "none")
    assert _positive(o["floor_us"]) and _positive(o["floor_ratio"])
    assert o["floor_ratio"] == pytest.approx(o["update_us"]["median"] / o["floor_us"])
    assert o["floor"]["kinematics_calls_per_update"] >= 1


def test_talos_vs_pink() -> None:
    pytest.importorskip("pink")
    (o,) = _json("talos-vs-pink")
    _check_common(o, "talos-vs-pink", 38)
    assert set(o["pink_ratio"]) == set(PINK_SOLVERS)
    for solver in PINK_SOLVERS:
        assert _positive(o["pink_us"][solver]["median"])
        assert o["pink_ratio"][solver] == pytest.approx(
            o["update_us"]["median"] / o["pink_us"][solver]["median"])
    errors = o["task_errors"]
    assert set(errors) == {"smoothik"} | {f"pink-{s}" for s in PINK_SOLVERS}
    names = set(errors["smoothik"]["final"])
    assert names == {"left foot", "right foot", "centre of mass", "right hand", "posture"}
    for e in errors.values():
        assert set(e["final"]) == names
        assert all(math.isfinite(v) and v >= 0 for v in e["final"].values())


def test_scaling_sweeps() -> None:
    (o,) = _json("scaling", BenchOptions(repeat=1, steps=1, warmup=0))
    _check_common(o, "scaling", 16)
    sweeps = o["sweeps"]
    assert set(sweeps) == {"observers", "obstacles", "levels", "dof"}
    assert sweeps["observers"]["values"] == [1, 2, 4, 8, 16, 32, 64]
    assert sweeps["obstacles"]["values"] == [1, 2, 4, 8, 16, 32]
    assert sweeps["levels"]["values"] == list(range(1, 9))
    assert sweeps["dof"]["values"][0] == 6 and sweeps["dof"]["values"][-1] == 60
    for s in sweeps.values():
        assert all(_positive(m) for m in s["median_us"])
        assert math.isfinite(s["fit"]["slope_us"])
        assert s["fit"]["r2"] is None or s["fit"]["r2"] <= 1.0
    # Obstacles are out of every zone: watched, never promoted.
    assert max(sweeps["obstacles"]["promoted_max"]) == 0


def test_cli_json_and_out(tmp_path, capsys) -> None:
    out = tmp_path / "bench.json"
    code = main(["bench", "talos-4-levels", "--repeat", "1", "--steps", "2", "--json",
                 "--out", str(out)])
    assert code == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed == json.loads(out.read_text())
    assert printed[0]["case"] == "talos-4-levels"


def test_cli_unknown_case(capsys) -> None:
    assert main(["bench", "pick-a-boo"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pick-a-boo" in err[0] and "pick-a-book" in err[0]


def test_cli_bad_repeat(capsys) -> None:
    assert main(["bench", "talos-4-levels", "--repeat", "0"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


@pytest.mark.parametrize("order", [("proxsuite", "daqp"), ("daqp", "proxsuite")])
def test_floor_records_the_level_qps_of_either_backend(order: tuple[str, str]) -> None:
    """The floor replays the QPs the run solved, whichever backend solved them."""
    from smoothik.bench.runs import FloorRunner, record_floor
    from smoothik.scenes import get_scene

    setup = get_scene("pick-a-book").build()
    record = record_floor(setup, "none", 40, solver=sik.SolverOptions(qp_solver=order))
    backends = [item.backend for update in record.qps for item in update]
    assert backends, "pick-a-book solves bounded level QPs (joint limits bind)"
    # Which backend answers a level may differ between machines (rounding): only that each
    # recorded QP names one of the run's backends, so that the floor replays it with it.
    assert set(backends) <= set(order)
    floor = FloorRunner(setup.robot, record, 1e-9, 300)
    times = floor()
    assert times.shape == (40,) and (times > 0).all()
    assert (floor.qp_s[[bool(u) for u in record.qps]] > 0).all()


def test_sweep_throughput_case(monkeypatch: pytest.MonkeyPatch) -> None:
    """The scale-out case on 4 scenes of 2 updates, Ray left out here (tests/test_ray.py runs
    it with Ray): every configuration gives the serial counters; figures are positive."""
    from smoothik.bench import throughput

    monkeypatch.setattr(throughput, "THROUGHPUT_SCENES", 4)
    monkeypatch.setattr(throughput, "ray_available", lambda: False)
    (obj,) = _json("sweep-throughput", BenchOptions(repeat=1, steps=2, warmup=0))
    _check_common(obj, "sweep-throughput", 0)
    assert obj["identical_counters"] is True
    assert set(obj["scenes_per_s"]) == {"serial", "process-1", "process-2"}
    assert all(_positive(v) for v in obj["scenes_per_s"].values())
    assert set(obj["startup_s"]) == {"process-1", "process-2"}
    assert set(obj["cores_used"]) == set(obj["scenes_per_cpu_s"]) == set(obj["scenes_per_s"])
    assert all(_positive(v) for v in obj["cores_used"].values())
    assert obj["ray"].startswith("skipped")
    assert [t["unit"] for t in obj["targets"]] == ["×"]
