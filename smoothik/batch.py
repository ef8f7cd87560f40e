"""Solve many IK problems at once: :func:`solve_many` on this process, worker processes or Ray.

A :class:`Problem` is everything :meth:`smoothik.IK.solve` needs — a robot (name or URDF
path), the start configuration, the levels, obstacles and observers, the options of
:class:`~smoothik.IK` and of ``solve`` — as one frozen, picklable value::

    import smoothik as sik
    from smoothik.batch import Problem, solve_many

    problems = [Problem("chain15", levels=[sik.Level([sik.PositionTask("tip", goal)])],
                        ik_options={"mode": "progressive", "max_joint_step": 0.1})
                for goal in goals]
    results = solve_many(problems, backend="process", workers=2)

Results come back in input order and are the same whichever backend solved them (each problem
gets a fresh :class:`~smoothik.IK`, so nothing carries over from one problem to the next; only
the step timings differ) — bit for bit as far as the QP solvers repeat themselves: proxsuite,
the default first solver of a bounded level, does not quite (fresh QP objects given the same
arrays were measured to return answers differing in the last bits, and about 1 in 100
ten-update Talos problems then ended 1e-11..1e-9 apart, also between two serial runs);
``ik_options={"solver": SolverOptions(qp_solver=("daqp", "proxsuite"))}`` repeats exactly.

Each worker loads a robot once, the first time one of its problems
names it, and keeps it for the others.  A problem that raises does not stop the batch: its
entry is the error — a :class:`~smoothik.errors.SmoothIKError` as raised, any other exception
as a :class:`~smoothik.errors.ProblemError`, a worker that died on it every time as a
:class:`~smoothik.errors.WorkerLost`.

Worker processes are *spawned* (fresh interpreters, see :class:`smoothik.parallel.ProcessPool`):
they re-import the main script, so a script that calls ``solve_many(..., backend="process")``
keeps its work under ``if __name__ == "__main__":``, as with :mod:`multiprocessing`.
"""

from __future__ import annotations

import dataclasses
import os
import pickle
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from smoothik.errors import InvalidInput, ProblemError, SmoothIKError, WorkerLost
from smoothik.geometry import Obstacle
from smoothik.observers import Observer
from smoothik.parallel import BACKENDS, DEFAULT_MAX_ATTEMPTS, WorkerLoss, dispatch, make_pool
from smoothik.robot import Robot, load_robot
from smoothik.tasks import Level
from smoothik.two_pass import IK, SolveResult

#: What a problem's entry of :func:`solve_many` can be.
Outcome = SolveResult | SmoothIKError


def _same_value(a: Any, b: Any) -> bool:
    """Whether two problem parts are equal by value, down to their arrays.

    Arrays compare by shape and elements (``np.array_equal``, NaN equal to NaN so that a
    value equals its copy); dataclasses (levels, tasks, obstacles, observers) by type and
    their compared fields; tuples, lists and mappings element by element; anything else with
    ``==``.  The tasks' own ``==`` cannot be used: on their array fields it raises.
    """
    if a is b:
        return True
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        if not (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)) \
                or a.shape != b.shape:
            return False
        floats = a.dtype.kind in "fc" and b.dtype.kind in "fc"
        return bool(np.array_equal(a, b, equal_nan=floats))
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        return type(a) is type(b) and all(
            _same_value(getattr(a, f.name), getattr(b, f.name))
            for f in dataclasses.fields(a) if f.compare)
    if isinstance(a, (tuple, list)):
        return type(a) is type(b) and len(a) == len(b) and all(
            _same_value(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, Mapping):
        return isinstance(b, Mapping) and a.keys() == b.keys() and all(
            _same_value(a[k], b[k]) for k in a)
    return bool(a == b)


@dataclass(frozen=True, eq=False)
class Problem:
    """One IK problem of a batch.

    Problems compare by value (the robot, every level and task down to
    their target arrays, ``q0`` element by element, the obstacles, observers and options),
    so that a problem equals its copy, e.g. one that went through pickle to a worker and
    back.  They are not hashable: a problem holds arrays (the tasks' targets) and a dict
    (``ik_options``) that can still change after it is made, and a hash taken before such a
    change would file it under the wrong key; key a cache by something of your own (the
    problem's index in the batch, say).

    Attributes:
        robot: a robot name (``"chain15"``, ``"talos"``, ...) or a URDF path, as
            :func:`smoothik.load_robot` takes.
        levels: the levels, highest priority first.
        q0: start configuration (size nq); None starts from the robot's reference
            configuration.
        obstacles: obstacles (metres).
        observers: observers on the robot.
        ik_options: keyword arguments of :class:`smoothik.IK` (``mode``, ``max_joint_step``,
            ...), besides the robot.
        max_iterations: most updates of :meth:`smoothik.IK.solve`.
        tol: its convergence tolerance [rad or m].
    """

    robot: str
    levels: tuple[Level, ...]
    q0: np.ndarray | None = None
    obstacles: tuple[Obstacle, ...] = ()
    observers: tuple[Observer, ...] = ()
    ik_options: Mapping[str, Any] = field(default_factory=dict)
    max_iterations: int = 200
    tol: float = 1e-6

    def __post_init__(self) -> None:
        robot = self.robot
        if isinstance(robot, os.PathLike):
            robot = os.fspath(robot)
        if not isinstance(robot, str) or not robot:
            raise InvalidInput("robot", self.robot, "a robot name or a URDF path")
        # Frozen: normalised once here (tuples, a float copy of q0) so that a problem is a value.
        object.__setattr__(self, "robot", robot)
        for name in ("levels", "obstacles", "observers"):
            value = getattr(self, name)
            if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
                raise InvalidInput(name, value, "a sequence")
            object.__setattr__(self, name, tuple(value))
        if not self.levels or not all(isinstance(lv, Level) for lv in self.levels):
            raise InvalidInput("levels", self.levels, "a non-empty sequence of smoothik.Level")
        if self.q0 is not None:
            try:
                q0 = np.array(self.q0, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise InvalidInput("q0", self.q0, "a 1-D float array (size nq)") from exc
            if q0.ndim != 1:
                raise InvalidInput("q0", self.q0, "a 1-D float array (size nq)")
            q0.setflags(write=False)
            object.__setattr__(self, "q0", q0)
        if not isinstance(self.ik_options, Mapping) or "robot" in self.ik_options:
            raise InvalidInput("ik_options", self.ik_options,
                               "a mapping of smoothik.IK keyword arguments (without robot)")
        object.__setattr__(self, "ik_options", dict(self.ik_options))
        if (isinstance(self.max_iterations, bool) or not isinstance(self.max_iterations, int)
                or self.max_iterations < 1):
            raise InvalidInput("max_iterations", self.max_iterations, "an integer >= 1")
        if not (isinstance(self.tol, (int, float)) and np.isfinite(self.tol) and self.tol > 0):
            raise InvalidInput("tol", self.tol, "a positive number")

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Problem):
            return NotImplemented
        return all(_same_value(getattr(self, f.name), getattr(other, f.name))
                   for f in dataclasses.fields(self))

    # Unhashable, said so by name (the generated hash would fail on the dict, obscurely).
    __hash__ = None  # type: ignore[assignment]


# -- in each worker ---------------------------------------------------------------------------

#: Robots loaded by this process (name or path → robot), and how often each was loaded.
_ROBOTS: dict[str, Robot] = {}
_LOADS: dict[str, int] = {}


def _robot(name: str) -> Robot:
    robot = _ROBOTS.get(name)
    if robot is None:
        robot = load_robot(name)
        _ROBOTS[name] = robot
        _LOADS[name] = _LOADS.get(name, 0) + 1
    return robot


def robot_loads() -> dict[str, int]:
    """Robot name or path → times this process loaded it (each at most once)."""
    return dict(_LOADS)


def solve_problem(problem: Problem, index: int = 0) -> Outcome:
    """Solve one problem here; an exception is returned, never raised (see the module)."""
    try:
        robot = _robot(problem.robot)
        ik = IK(robot, **problem.ik_options)  # a fresh solver: no warm start across problems
        q0 = robot.q0 if problem.q0 is None else problem.q0
        return ik.solve(q0, problem.levels, problem.obstacles, problem.observers,
                        max_iterations=problem.max_iterations, tol=problem.tol)
    except SmoothIKError as exc:
        exc.__traceback__ = None  # frames do not pickle; the error's fields say what failed
        return exc
    except Exception as exc:  # noqa: BLE001 - one problem's failure must not stop the batch
        return ProblemError(index, type(exc).__name__, str(exc),
                            "".join(traceback.format_exception(exc)))


def _solve_item(item: tuple[int, Problem | bytes]) -> Outcome:
    index, problem = item
    if isinstance(problem, bytes):
        # Sent pickled and loaded here, so that a problem this worker cannot load (a class
        # defined under the driver's `if __name__ == "__main__":`) is that problem's error,
        # not a worker dying while it unpickles its arguments.
        try:
            problem = pickle.loads(problem)  # noqa: S301 - our own driver's bytes
        except Exception as exc:  # noqa: BLE001 - any unpickling failure
            return ProblemError(index, type(exc).__name__,
                                f"cannot be loaded in a worker (unpickle): {exc}",
                                "".join(traceback.format_exception(exc)))
    return solve_problem(problem, index)


# -- the batch ----------------------------------------------------------------------------------


def solve_many(problems: Sequence[Problem], *, backend: str = "serial",
               workers: int | None = None, address: str | None = None, pool: Any = None,
               progress: Callable[[int, int], None] | None = None,
               on_lost: Callable[[WorkerLoss], None] | None = None,
               max_attempts: int = DEFAULT_MAX_ATTEMPTS) -> list[Outcome]:
    """Solve every problem with :meth:`smoothik.IK.solve`; results in input order.

    Args:
        problems: the :class:`Problem` s.
        backend: ``"serial"`` (this process), ``"process"`` (local worker processes) or
            ``"ray"`` (extra ``ray``; a local cluster unless ``address`` is given).
        workers: worker processes or Ray actors (default: the CPU count).
        address: Ray only: an existing cluster's address.
        pool: a :mod:`smoothik.parallel` pool to use instead (left open; ``backend``,
            ``workers`` and ``address`` are then ignored): e.g. one Ray cluster for several
            batches.
        progress: ``progress(done, total)`` after each problem.
        on_lost: called with each worker that died (its problem is rerun).
        max_attempts: a problem whose worker dies this many times is given up (its entry is
            a :class:`~smoothik.errors.WorkerLost`).

    Returns:
        One entry per problem: its :class:`~smoothik.SolveResult` or its error.
    """
    if isinstance(problems, (str, bytes)) or not isinstance(problems, Sequence):
        raise InvalidInput("problems", problems, "a sequence of smoothik.batch.Problem")
    for i, p in enumerate(problems):
        if not isinstance(p, Problem):
            raise InvalidInput(f"problems[{i}]", p, "a smoothik.batch.Problem")
    if pool is None and backend not in BACKENDS:
        make_pool(backend)  # raises UnknownName
    results: list[Outcome | None] = [None] * len(problems)
    todo: list[tuple[int, tuple[int, Problem | bytes]]] = []
    remote = (pool.kind if pool is not None else backend) != "serial"
    for i, p in enumerate(problems):
        if remote:
            # A problem that cannot be sent to a worker is that problem's error, found here.
            try:
                payload = pickle.dumps(p)
            except Exception as exc:  # noqa: BLE001 - any pickling failure
                results[i] = ProblemError(i, type(exc).__name__, f"cannot be sent to a worker "
                                          f"(pickle): {exc}")
                continue
            todo.append((i, (i, payload)))
        else:
            todo.append((i, (i, p)))
    done = len(problems) - len(todo)

    def finished(key: Any, value: Outcome) -> None:
        nonlocal done
        results[int(key)] = value
        done += 1
        if progress is not None:
            progress(done, len(problems))

    def give_up(key: Any, error: WorkerLost) -> None:
        finished(key, error)

    own = pool is None
    try:
        if own and todo:
            pool = make_pool(backend, workers, address)
        if todo:
            dispatch(pool, todo, _solve_item, on_result=finished, on_lost=on_lost,
                     on_give_up=give_up, max_attempts=max_attempts)
    finally:
        if own and pool is not None:
            pool.close()
    return [_filled(r) for r in results]


def _filled(result: Outcome | None) -> Outcome:
    if result is None:  # dispatch hands every item to finished() or give_up()
        raise RuntimeError("internal error: a problem of the batch got no result")
    return result


def same_outcome(a: Outcome, b: Outcome) -> bool:
    """Whether two entries of :func:`solve_many` are the same result (bit for bit: final and
    visited configurations, task errors, iterations, convergence, last step; not its timings)
    or the same error (class and message)."""
    if isinstance(a, BaseException) or isinstance(b, BaseException):
        return type(a) is type(b) and str(a) == str(b)
    if not (np.array_equal(a.q, b.q) and a.errors == b.errors
            and a.iterations == b.iterations and a.converged == b.converged
            and len(a.trajectory) == len(b.trajectory)
            and all(np.array_equal(x, y) for x, y in zip(a.trajectory, b.trajectory,
                                                          strict=True))):
        return False
    if (a.last is None) != (b.last is None):
        return False
    if a.last is None or b.last is None:
        return True
    return (np.array_equal(a.last.dq, b.last.dq) and a.last.ok == b.last.ok
            and a.last.step_scale == b.last.step_scale
            and np.array_equal(a.last.observer_distances, b.last.observer_distances))


__all__ = ["Outcome", "Problem", "robot_loads", "same_outcome", "solve_many", "solve_problem"]
