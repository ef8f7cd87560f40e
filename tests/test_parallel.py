"""Scale-out on local processes: ``smoothik check --workers`` / ``--out`` and
``smoothik.batch.solve_many``, identical to the serial run, also when a worker is killed.

(The Ray backend has the same tests in tests/test_ray.py.)
"""

from __future__ import annotations

import json
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scaleout import SCENES, SEED, UPDATES, batch_problems, without_times

import smoothik as sik
from smoothik.batch import Problem, robot_loads, same_outcome, solve_many
from smoothik.check import run_check, run_self_check
from smoothik.cli import main
from smoothik.errors import (
    FrameNotFound,
    InvalidInput,
    ProblemError,
    RobotLoadError,
    SolverError,
    SweepFileMismatch,
    UnknownName,
    WorkerLost,
)
from smoothik.parallel import ProcessPool, SerialPool, dispatch
from smoothik.sweep import run_sweep

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def serial_report() -> dict[str, Any]:
    """The serial run (run_check, the code path of plain `smoothik check`)."""
    return run_check(SCENES, SEED, updates=UPDATES).as_dict()


@pytest.fixture(scope="module")
def pool() -> Any:
    with ProcessPool(2) as p:
        yield p


# -- the sweep ----------------------------------------------------------------------------------


def test_two_processes_give_the_serial_report(serial_report: dict[str, Any], pool: Any) -> None:
    run = run_sweep(SCENES, SEED, updates=UPDATES, pool=pool)
    assert run.computed == tuple(range(SCENES)) and not run.losses and run.workers == 2
    assert without_times(run.report.as_dict()) == without_times(serial_report)
    assert run.report.mode("progressive").updates == SCENES * UPDATES


def test_cli_workers_prints_the_serial_json(serial_report: dict[str, Any],
                                            capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["check", "--scenes", "6", "--seed", str(SEED), "--updates", str(UPDATES),
                 "--workers", "2", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert without_times(out) == without_times(run_check(6, SEED, updates=UPDATES).as_dict())


def test_a_killed_worker_loses_no_scene(serial_report: dict[str, Any]) -> None:
    """SIGKILL one of two workers after the 3rd scene (dispatch refills before reporting,
    so both are busy with a scene then): it is reported, replaced, its scene rerun, and the
    counters are those of the undisturbed serial run."""
    killed: list[int] = []
    with ProcessPool(2) as p:
        def progress(done: int, total: int) -> None:
            if done == 3 and not killed:
                killed.append(p.pids()[0])
                os.kill(killed[0], signal.SIGKILL)

        run = run_sweep(SCENES, SEED, updates=UPDATES, pool=p, progress=progress)
        assert killed and killed[0] not in p.pids()  # slot 0 has a new worker
    assert len(run.losses) >= 1 and run.losses[0].pid == killed[0]
    assert run.losses[0].slot == 0 and run.losses[0].backend == "process"
    assert "rerunning" in run.losses[0].describe()
    assert run.computed == tuple(range(SCENES))
    assert without_times(run.report.as_dict()) == without_times(serial_report)


def _lines(path: Path) -> int:
    return path.read_bytes().count(b"\n") if path.exists() else 0


def test_killed_sweep_resumes_and_computes_only_the_missing(
        tmp_path: Path, serial_report: dict[str, Any],
        capsys: pytest.CaptureFixture[str]) -> None:
    """Kill a whole `smoothik check --workers 2 --out F` (its process group) mid-sweep, rerun
    it with the same arguments: only the scenes missing from F are computed, and the JSON
    is the serial run's; a run with other arguments refuses F."""
    out = tmp_path / "sweep.jsonl"
    args = ["check", "--scenes", str(SCENES), "--seed", str(SEED), "--updates", str(UPDATES),
            "--json", "--workers", "2", "--out", str(out)]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])]))
    proc = subprocess.Popen([sys.executable, "-m", "smoothik.cli", *args], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 300
        while _lines(out) < 1 + 5 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    stored = _lines(out) - 1
    assert 5 <= stored < SCENES, "the sweep should have been killed mid-way"
    with out.open("ab") as f:  # and a line cut short, as a kill while writing leaves it
        f.write(b'{"scene": 19, "robot": "tal')
    done_before = {json.loads(line)["scene"] for line in out.read_text().splitlines()[1:-1]}

    run = run_sweep(SCENES, SEED, updates=UPDATES, backend="serial", out=out)
    assert set(run.resumed) == done_before
    assert set(run.computed) == set(range(SCENES)) - done_before
    assert without_times(run.report.as_dict()) == without_times(serial_report)
    assert _lines(out) == 1 + SCENES  # the cut line was replaced, nothing twice

    # The same arguments again: nothing left to compute, the same JSON.
    assert main(args) == 0
    captured = capsys.readouterr()
    assert without_times(json.loads(captured.out)) == without_times(serial_report)
    assert f"{SCENES} scenes read from" in captured.err and "0 computed" in captured.err

    # Other arguments: refused with a clear error (exit code 2), the file untouched.
    before = out.read_bytes()
    assert main([*args[:4], str(SEED + 1), *args[5:]]) == 2
    assert "written with other arguments" in capsys.readouterr().err
    with pytest.raises(SweepFileMismatch, match="updates 10 there, 11 here"):
        run_sweep(SCENES, SEED, updates=UPDATES + 1, backend="serial", out=out)
    assert out.read_bytes() == before
    other = tmp_path / "other.jsonl"
    other.write_text("hello\n")
    with pytest.raises(SweepFileMismatch, match="not a results file"):
        run_sweep(2, SEED, updates=1, backend="serial", out=other)


def test_sweep_file_records_the_version_and_refuses_another(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The header names the smoothik version that wrote the file; a file of another version
    (or of one that recorded none) is refused, untouched, rather than mixed into one report."""
    out = tmp_path / "sweep.jsonl"
    first = run_sweep(2, SEED, updates=1, backend="serial", out=out)
    lines = out.read_text().splitlines()
    header = json.loads(lines[0])
    assert header["smoothik_version"] == sik.__version__
    assert len(lines) == 3
    # The same version resumes it (nothing left to compute).
    again = run_sweep(2, SEED, updates=1, backend="serial", out=out)
    assert again.resumed == (0, 1) and again.computed == ()
    assert without_times(again.report.as_dict()) == without_times(first.report.as_dict())
    for old_header, said in (({**header, "smoothik_version": "0.0.9"}, "smoothik 0.0.9"),
                             ({k: v for k, v in header.items() if k != "smoothik_version"},
                              "did not record its version")):
        out.write_text("\n".join([json.dumps(old_header), *lines[1:]]) + "\n")
        before = out.read_bytes()
        with pytest.raises(SweepFileMismatch, match=said) as info:
            run_sweep(2, SEED, updates=1, backend="serial", out=out)
        assert f"this is smoothik {sik.__version__}" in str(info.value)
        assert out.read_bytes() == before
    # The command line: exit code 2 and the reason.
    assert main(["check", "--scenes", "2", "--seed", str(SEED), "--updates", "1",
                 "--out", str(out)]) == 2
    assert "did not record its version" in capsys.readouterr().err


def test_cli_rejects_bad_worker_counts(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", "--scenes", "2", "--workers", "0"]) == 2
    assert "invalid workers" in capsys.readouterr().err


def test_ray_addresses_are_compared_as_host_and_port() -> None:
    from smoothik.parallel import _same_cluster

    assert _same_cluster("127.0.0.1:6379", "127.0.0.1:6379")
    assert _same_cluster(" localhost:6379", "127.0.0.1:6379")  # the name resolved
    assert not _same_cluster("127.0.0.1:6380", "127.0.0.1:6379")
    assert not _same_cluster("10.0.0.1:6379", "127.0.0.1:6379")
    for unknown in ("auto", "ray://127.0.0.1:10001", "127.0.0.1", ":6379", "host:port"):
        assert not _same_cluster(unknown, "127.0.0.1:6379")


# -- dispatch -----------------------------------------------------------------------------------


def _die_on_three(x: int) -> int:
    if x == 3:
        os.kill(os.getpid(), signal.SIGKILL)
    return x * x


def test_dispatch_gives_up_an_item_that_always_kills_its_worker() -> None:
    with ProcessPool(2) as p:
        results: dict[Any, Any] = {}
        given_up: dict[Any, WorkerLost] = {}
        losses = dispatch(p, [(i, i) for i in range(6)], _die_on_three,
                          on_result=results.__setitem__, on_give_up=given_up.__setitem__,
                          max_attempts=2)
        assert results == {i: i * i for i in range(6) if i != 3}
        assert list(given_up) == [3] and given_up[3].attempts == 2
        assert [loss.item for loss in losses] == [3, 3]
        with pytest.raises(WorkerLost, match="died 1 times"):
            dispatch(p, [(3, 3)], _die_on_three, on_result=results.__setitem__,
                     max_attempts=1)
        assert p.call_each(os.getpid) == p.pids()  # every slot has a live worker again


# -- the batch API ------------------------------------------------------------------------------


def test_tasks_obstacles_observers_and_errors_pickle(talos: sik.Robot) -> None:
    pose = talos.compute_kinematics(talos.q0).frame_placement(talos.frame_id("left_sole_link"))
    things = [
        sik.PositionTask("tip", [0.1, 0.2, 0.0], max_step=0.02),
        sik.FrameTask("left_sole_link", pose),
        sik.OrientationTask("base", np.eye(3)), sik.CoMTask([0, 0, 0.8], axes="xy"),
        sik.PostureTask(np.zeros(15)), sik.JointTask(["joint_1"], [0.3]),
        sik.Sphere([1, 0, 0], 0.1, zone=0.05), sik.Capsule([0, 0, 0], [0, 0, 1], 0.1),
        sik.Cylinder([0, 0, 0], [0, 0, 1], 0.1, 0.5, zone=0.1), sik.HalfSpace([0, 0, 1], 0.0),
        sik.Observer("link_3", sik.Capsule([0, 0, 0], [0.1, 0, 0], 0.03)),
        FrameNotFound("x", ["y"]), SolverError(2, "PROXQP_MAX_ITER_REACHED", 1e-3, "n=4"),
        WorkerLost(3, 2, "killed"), ProblemError(4, "TypeError", "boom", "tb"),
    ]
    for thing in things:
        copy = pickle.loads(pickle.dumps(thing))
        if isinstance(thing, BaseException):
            assert type(copy) is type(thing) and str(copy) == str(thing)
            assert vars(copy) == vars(thing)
        else:
            assert repr(copy) == repr(thing)
    sphere = pickle.loads(pickle.dumps(things[6]))
    assert sphere.to_coal()[0].radius == pytest.approx(0.1)  # the coal geometry is rebuilt


def test_batch_is_identical_on_serial_and_processes_and_keeps_errors(pool: Any) -> None:
    """100 problems: the same entries, in input order, whichever backend; each worker loaded
    each robot once; a broken problem is that problem's typed error only."""
    problems = batch_problems()
    serial = solve_many(problems)
    done: list[int] = []
    on_processes = solve_many(problems, pool=pool, progress=lambda d, t: done.append(d))
    assert done[-1] == len(problems) and len(on_processes) == len(problems)
    assert all(same_outcome(a, b) for a, b in zip(serial, on_processes, strict=True))
    for i, result in enumerate(serial):
        if i not in (7, 13, 29, 41):
            assert isinstance(result, sik.SolveResult), (i, result)
            assert result.iterations >= 1 and np.isfinite(result.q).all()
    assert isinstance(serial[7], FrameNotFound)
    assert isinstance(serial[13], InvalidInput)
    assert isinstance(serial[29], RobotLoadError)
    assert isinstance(serial[41], ProblemError) and serial[41].error_type == "TypeError"
    assert serial[41].index == 41 and "no_such_option" in serial[41].traceback
    for loads in pool.call_each(robot_loads):
        assert loads and set(loads.values()) == {1}
        assert set(loads) <= {"chain15", "talos", "human22"}


def test_batch_survives_a_killed_worker() -> None:
    problems = batch_problems(30)
    serial = solve_many(problems)
    killed: list[int] = []
    lost: list[Any] = []
    with ProcessPool(2) as p:
        def progress(done: int, total: int) -> None:
            if done == 8 and not killed:
                killed.append(p.pids()[1])
                os.kill(killed[0], signal.SIGKILL)

        again = solve_many(problems, pool=p, progress=progress, on_lost=lost.append)
    assert killed and lost and lost[0].pid == killed[0]
    assert all(same_outcome(a, b) for a, b in zip(serial, again, strict=True))


def test_batch_inputs_are_validated() -> None:
    good = batch_problems(1)[0]
    with pytest.raises(InvalidInput):
        Problem("chain15", ())
    with pytest.raises(InvalidInput):
        Problem("", good.levels)
    with pytest.raises(InvalidInput):
        Problem("chain15", good.levels, max_iterations=0)
    with pytest.raises(InvalidInput):
        Problem("chain15", good.levels, ik_options={"robot": 1})
    with pytest.raises(InvalidInput):
        solve_many([good, "not a problem"])  # type: ignore[list-item]
    with pytest.raises(UnknownName):
        solve_many([good], backend="threads")
    with pytest.raises(InvalidInput):
        solve_many([good], backend="process", workers=0)
    assert solve_many([]) == []
    reach = (sik.Level([sik.PositionTask("tip", [0.3, 0.9, 0.0])]),)
    by_path = Problem(ROOT / "models" / "chain15.urdf", reach, ik_options={"mode": "hard"})
    assert by_path.robot == str(ROOT / "models" / "chain15.urdf")  # a path becomes a str
    by_name = Problem("chain15", reach, ik_options={"mode": "hard"})
    a, b = solve_many([by_path, by_name], pool=SerialPool())
    assert isinstance(a, sik.SolveResult) and same_outcome(a, b)
    assert a.errors["tip position"] < 1e-3  # reachable: the tip gets there


def test_problems_compare_by_value_and_are_not_hashable() -> None:
    def make(goal: list[float], **kw: Any) -> Problem:
        obstacle = sik.Sphere([0.8, 0.2, 0.0], 0.15, zone=0.1)
        observer = sik.Observer("tip", sik.Sphere([0.0, 0.0, 0.0], 0.05))
        return Problem("chain15", [sik.Level([sik.PositionTask("tip", goal)])],
                       **{"q0": np.full(15, 0.1), "obstacles": [obstacle],
                          "observers": [observer],
                          "ik_options": {"mode": "progressive", "qp_solver": ("daqp",)}, **kw})

    p = make([0.3, 0.4, 0.0])
    same = make([0.3, 0.4, 0.0])
    assert p == same  # separate objects, arrays, dicts: equal by value
    assert p == pickle.loads(pickle.dumps(p))  # as a worker sees it
    assert p == make([0.3, 0.4, 0.0], q0=[0.1] * 15)  # q0 is normalised to a float array
    for other in (make([0.3, 0.4, 1e-12]),  # a task's target array
                  make([0.3, 0.4, 0.0], q0=np.full(15, 0.2)),
                  make([0.3, 0.4, 0.0], q0=None),
                  make([0.3, 0.4, 0.0], obstacles=()),
                  make([0.3, 0.4, 0.0], ik_options={"mode": "hard"}),
                  make([0.3, 0.4, 0.0], tol=1e-5),
                  make([0.3, 0.4, 0.0], max_iterations=3)):
        assert p != other
    assert p != "chain15" and p in [make([0.0, 0.0, 0.0]), same]
    with_nan = make([0.3, 0.4, 0.0], q0=np.full(15, np.nan))
    assert with_nan == pickle.loads(pickle.dumps(with_nan))  # a value equals its copy
    with pytest.raises(TypeError, match="unhashable type: 'Problem'"):
        hash(p)
    with pytest.raises(TypeError):
        {p}  # noqa: B018


class _DriverOnlyTask(sik.PositionTask):
    """A task class that only the driver's ``__main__`` has (as one defined under a script's
    ``if __name__ == "__main__":``): it pickles here, a spawned worker cannot load it."""


def test_a_problem_a_worker_cannot_load_is_its_own_error(monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    """It killed its worker three times and came back as WorkerLost; now it is that problem's
    ProblemError, and the other problems are solved as on the serial backend."""
    main_module = sys.modules["__main__"]
    monkeypatch.setattr(_DriverOnlyTask, "__module__", "__main__")
    monkeypatch.setattr(main_module, "_DriverOnlyTask", _DriverOnlyTask, raising=False)
    good = Problem("chain15", [sik.Level([sik.PositionTask("tip", [0.15, 0.3, 0.0])])],
                   max_iterations=2)
    bad = Problem("chain15", [sik.Level([_DriverOnlyTask("tip", [0.15, 0.3, 0.0])])],
                  max_iterations=2)
    pickle.dumps(bad)  # the driver can send it
    serial = solve_many([good, bad])
    process = solve_many([good, bad], backend="process", workers=1)
    assert same_outcome(process[0], serial[0])
    assert isinstance(process[1], ProblemError) and "unpickle" in str(process[1])


# -- the self-collision sweep on workers ----------------------------------------------------------

SELF_SCENES = 4
SELF_UPDATES = 4


def test_self_collision_sweep_on_two_processes_gives_the_serial_report(
        pool: Any, tmp_path: Path) -> None:
    """`smoothik check --self-collision --workers 2`: the counters of run_self_check, bit for
    bit; its results file is refused by the obstacle sweep (and the other way round)."""
    serial = run_self_check(SELF_SCENES, SEED, updates=SELF_UPDATES).as_dict()
    out = tmp_path / "self.jsonl"
    run = run_sweep(SELF_SCENES, SEED, updates=SELF_UPDATES, pool=pool, out=out,
                    kind="self-collision")
    assert run.computed == tuple(range(SELF_SCENES)) and not run.losses
    assert without_times(run.report.as_dict()) == without_times(serial)
    assert serial["sweep"] == "self-collision" and set(serial["robots"]) == {"talos", "g1"}
    # Resumed from the file: nothing computed, the same report.
    again = run_sweep(SELF_SCENES, SEED, updates=SELF_UPDATES, backend="serial", out=out,
                      kind="self-collision")
    assert again.computed == () and again.resumed == tuple(range(SELF_SCENES))
    assert without_times(again.report.as_dict()) == without_times(serial)
    with pytest.raises(SweepFileMismatch):
        run_sweep(SELF_SCENES, SEED, updates=SELF_UPDATES, backend="serial", out=out)
    with pytest.raises(UnknownName, match="kind"):
        run_sweep(1, SEED, updates=1, backend="serial", kind="mystery")


def test_cli_self_collision_with_workers(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["check", "--self-collision", "--scenes", "2", "--seed", str(SEED),
                 "--updates", "2", "--workers", "2", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["sweep"] == "self-collision"
    assert without_times(out) == without_times(run_self_check(2, SEED, updates=2).as_dict())
