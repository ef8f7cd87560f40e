"""The Ray backend: a local cluster (loopback only, no dashboard) gives the serial sweep's
counters and the serial batch's results, also when an actor is killed; the cluster is shut
down at the end.  Skipped without the ``ray`` extra, failed instead when
SMOOTHIK_REQUIRE_RAY=1 (CI's ray step)."""

from __future__ import annotations

import importlib.util
import json
import os
import signal
from typing import Any

import pytest
from scaleout import SCENES, SEED, UPDATES, batch_problems, without_times

from smoothik.batch import robot_loads, same_outcome, solve_many
from smoothik.bench import BenchOptions, results_json, run_bench, throughput
from smoothik.check import run_check, run_self_check
from smoothik.sweep import run_sweep

pytestmark = [
    pytest.mark.ray,
    pytest.mark.skipif(importlib.util.find_spec("ray") is None,
                       reason="needs the ray extra (pip install -e \".[ray]\")"),
]


def test_bench_case_runs_ray_too(monkeypatch: pytest.MonkeyPatch) -> None:
    """`smoothik bench sweep-throughput` with Ray (its own clusters of 1 and 2 actors: run
    before or after the module's cluster, never beside it)."""
    import ray

    if ray.is_initialized():
        pytest.fail("a Ray cluster is still up: this test needs the machine to itself")
    monkeypatch.setattr(throughput, "THROUGHPUT_SCENES", 3)
    (obj,) = json.loads(results_json(run_bench(["sweep-throughput"],
                                               BenchOptions(repeat=1, steps=2, warmup=0))))
    assert obj["identical_counters"] is True and obj["ray"] == "run"
    assert {"ray-1", "ray-2"} <= set(obj["scenes_per_s"]) and obj["startup_s"]["ray-2"] > 0
    assert len(obj["targets"]) == 2
    assert not ray.is_initialized()


def test_a_pool_reuses_the_connection_only_for_the_cluster_it_names() -> None:
    """In a process already connected to Ray, a pool uses that connection (and leaves it
    open) for address None, "auto" or that cluster's own address; another address is a
    RayError naming both, not a silent run on the wrong cluster."""
    import ray

    from smoothik.errors import RayError
    from smoothik.parallel import RayPool, import_ray

    if ray.is_initialized():
        pytest.fail("a Ray cluster is still up: this test needs the machine to itself")
    import_ray()  # the loopback-only settings
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        current = ray.get_runtime_context().gcs_address
        port = current.rpartition(":")[2]
        for address in (None, "auto", current, f"localhost:{port}"):
            pool = RayPool(1, address=address)
            try:
                assert pool.address == current and pool.size == 1
                assert pool.call_each(os.getpid) == pool.pids()
            finally:
                pool.close()
            assert ray.is_initialized()  # the caller's connection stays open
        for other in ("127.0.0.1:1", f"127.0.0.2:{port}", "ray://127.0.0.1:10001"):
            with pytest.raises(RayError, match="already connected") as info:
                RayPool(1, address=other)
            assert current in str(info.value) and other in str(info.value)
    finally:
        ray.shutdown()


@pytest.fixture(scope="module")
def ray_pool() -> Any:
    """One local cluster of two actors for the module, shut down after it."""
    from smoothik.parallel import RayPool

    pool = RayPool(2)
    try:
        yield pool
    finally:
        pool.close()
        import ray

        assert not ray.is_initialized()  # the cluster it started is gone


def test_local_cluster_is_loopback_only_without_dashboard(ray_pool: Any) -> None:
    import ray

    assert ray_pool.address.startswith("127.0.0.1:"), ray_pool.address
    context = ray.get_runtime_context()
    assert context.gcs_address.startswith("127.0.0.1:")
    assert ray_pool.size == 2 and len(set(ray_pool.pids())) == 2
    assert os.getpid() not in ray_pool.pids()
    assert ray_pool.startup_seconds > 0
    nodes = ray.nodes()
    assert len(nodes) == 1 and nodes[0]["NodeManagerAddress"] == "127.0.0.1"


def test_ray_sweep_gives_the_serial_counters(ray_pool: Any) -> None:
    serial = run_check(SCENES, SEED, updates=UPDATES).as_dict()
    run = run_sweep(SCENES, SEED, updates=UPDATES, pool=ray_pool)
    assert run.backend == "ray" and run.computed == tuple(range(SCENES)) and not run.losses
    assert without_times(run.report.as_dict()) == without_times(serial)


def test_ray_self_collision_sweep_gives_the_serial_counters(ray_pool: Any) -> None:
    serial = run_self_check(3, SEED, updates=3).as_dict()
    run = run_sweep(3, SEED, updates=3, pool=ray_pool, kind="self-collision")
    assert run.backend == "ray" and run.computed == (0, 1, 2) and not run.losses
    assert without_times(run.report.as_dict()) == without_times(serial)


def test_ray_batch_is_identical_to_serial(ray_pool: Any) -> None:
    problems = batch_problems()
    serial = solve_many(problems)
    on_ray = solve_many(problems, pool=ray_pool)
    assert all(same_outcome(a, b) for a, b in zip(serial, on_ray, strict=True))
    for loads in ray_pool.call_each(robot_loads):
        assert loads and set(loads.values()) == {1}


def test_a_killed_ray_actor_loses_no_scene(ray_pool: Any) -> None:
    serial = run_check(12, SEED + 1, updates=UPDATES).as_dict()
    killed: list[int] = []

    def progress(done: int, total: int) -> None:
        if done == 3 and not killed:
            killed.append(ray_pool.pids()[0])
            os.kill(killed[0], signal.SIGKILL)

    run = run_sweep(12, SEED + 1, updates=UPDATES, pool=ray_pool, progress=progress)
    assert killed and run.losses and run.losses[0].pid == killed[0]
    assert killed[0] not in ray_pool.pids()
    assert without_times(run.report.as_dict()) == without_times(serial)

