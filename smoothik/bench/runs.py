"""Timed smoothik runs of a scene setup, and the bare floor of the same run.

:class:`SceneRunner` replays a :class:`~smoothik.scenes.SceneSetup` for a fixed number of
updates from its start, timing every :meth:`IK.step <smoothik.IK.step>` — the loop of
:func:`smoothik.scenes.run_scene` (:func:`~smoothik.scenes.base.scene_updates`), minus the
bookkeeping between updates.

:func:`record_floor` runs the same updates once more with instruments that note what the run
needs from its two libraries: every kinematics evaluation (configuration, CoM or not, the
frames whose Jacobians are read) and every proxsuite QP (its exact data).
:class:`FloorRunner` then times, per update, only those calls — Pinocchio's forward kinematics
and Jacobians, and the same number of warm proxsuite solves of the same QPs — without
smoothik around them: what no implementation of this run on these two libraries can avoid.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from types import SimpleNamespace
from typing import Any
from unittest import mock

import daqp
import numpy as np
import pinocchio as pin
from proxsuite import proxqp

from smoothik.hierarchy import qp_solvers
from smoothik.hierarchy.qp_solvers import DAQP_OPTIONS, PROXSUITE_EPS_FACTOR, PROXSUITE_MAX_ITER_IN
from smoothik.options import SolverOptions
from smoothik.robot import Kinematics, Robot
from smoothik.scenes.base import SceneSetup, scene_updates
from smoothik.tasks import Level
from smoothik.two_pass import IK, StepResult, task_errors

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _with_obstacles_and_observers(setup: SceneSetup) -> tuple[int, int, int]:
    """(levels, observers, obstacles) of a setup at its start."""
    return (len(setup.levels(0, setup.q0)), len(setup.observers), len(setup.obstacles(0)))


@dataclass
class RunRecord:
    """What the last run of a :class:`SceneRunner` did, besides its times.

    Attributes:
        trajectory: configurations visited, the start first (updates + 1).
        stage_s: per update, seconds per stage of :attr:`StepResult.timings`.
        promoted: observers promoted at each update.
        qp_solves: level QPs handed to proxsuite at each update (refinement excluded).
    """

    trajectory: list[np.ndarray] = field(default_factory=list)
    stage_s: list[dict[str, float]] = field(default_factory=list)
    promoted: list[int] = field(default_factory=list)
    qp_solves: list[int] = field(default_factory=list)


def _qp_levels(result: StepResult) -> int:
    solutions = [s for s in (result.first, result.second) if s is not None]
    return sum(st not in ("closed_form", "empty", "no_freedom")
               for s in solutions for st in s.status)


class SceneRunner:
    """Replays a scene setup for ``steps`` updates from its start; one IK kept across runs.

    Calling the runner does one run and returns the wall time of each ``IK.step`` [s]; the
    IK object (and its warm proxsuite objects) lives as long as the runner, like a controller.
    """

    def __init__(self, setup: SceneSetup, mode: str, steps: int, **ik_overrides: Any) -> None:
        self.setup = setup
        self.mode = mode
        self.steps = steps
        self.ik = IK(setup.robot, mode=mode, **{**setup.ik_options, **ik_overrides})
        self.record = RunRecord()

    @property
    def robot(self) -> Robot:
        return self.setup.robot

    def sizes(self) -> tuple[int, int, int]:
        """(levels, observers, obstacles) of the run."""
        return _with_obstacles_and_observers(self.setup)

    def __call__(self) -> np.ndarray:
        record = RunRecord(trajectory=[self.setup.q0.copy()])
        times = np.empty(self.steps)
        for update in scene_updates(self.setup, self.ik, self.steps):
            result = update.result
            times[update.index] = update.step_s
            record.trajectory.append(result.q)
            record.stage_s.append(dict(result.timings))
            record.promoted.append(len(result.promoted))
            record.qp_solves.append(_qp_levels(result))
        self.record = record
        return times

    def final_errors(self) -> dict[str, float]:
        """Task name → error norm at the end of the last run [m or rad]."""
        q = self.record.trajectory[-1]
        return task_errors(self.setup.levels(self.steps, q), self.robot.compute_kinematics(q))

    def stage_medians_us(self) -> dict[str, float]:
        """Median over the last run's updates of each stage's time [µs]."""
        keys = sorted({k for s in self.record.stage_s for k in s})
        return {k: float(np.median([s.get(k, 0.0) for s in self.record.stage_s]) * 1e6)
                for k in keys}


def max_errors_along(setup: SceneSetup, trajectory: Sequence[np.ndarray]) -> dict[str, float]:
    """Task name → largest error norm over the configurations of ``trajectory``."""
    worst: dict[str, float] = {}
    for i, q in enumerate(trajectory):
        errs = task_errors(setup.levels(i, q), setup.robot.compute_kinematics(q))
        for name, err in errs.items():
            worst[name] = max(worst.get(name, 0.0), err)
    return worst


# -- the floor --------------------------------------------------------------------------------


@dataclass(frozen=True)
class KinematicsCall:
    """One kinematics evaluation the run made: at ``q``, CoM or not, Jacobians of ``frames``."""

    q: np.ndarray
    with_com: bool
    frames: tuple[int, ...]


@dataclass(frozen=True)
class LevelQP:
    """One level QP solve the run made: the backend, the QP's dimensions and its data.

    ``data`` are, in proxsuite's order ``(H, g, A, b, C, l, u)`` (copies; ``None`` where
    absent), the arguments of the last ``init`` / ``update`` before a proxsuite solve, or the
    arguments of a daqp solve (the hierarchy's second backend, or its first with
    ``qp_solver=("daqp", ...)``).
    """

    dims: tuple[int, int, int]  # (variables, equality rows, inequality rows)
    data: tuple[np.ndarray | None, ...]
    backend: str = "proxsuite"


@dataclass(frozen=True)
class FloorRecord:
    """Per update, the kinematics calls and the QPs of one run."""

    kinematics: tuple[tuple[KinematicsCall, ...], ...]
    qps: tuple[tuple[LevelQP, ...], ...]

    @property
    def kinematics_per_update(self) -> float:
        return float(np.mean([len(k) for k in self.kinematics]))

    @property
    def qps_per_update(self) -> float:
        return float(np.mean([len(q) for q in self.qps]))


def _copy(value: Any) -> np.ndarray | None:
    return None if value is None else np.array(value, dtype=float)


class _RecordingQP:
    """A proxsuite dense QP that notes the data of each of its solves (bench instrument)."""

    def __init__(self, dims: tuple[int, int, int], sink: list[LevelQP]) -> None:
        self._real = _REAL_PROXQP.dense.QP(*dims)
        self._dims = dims
        self._sink = sink
        self._data: list[np.ndarray | None] = [None] * 7

    def _note(self, args: tuple[Any, ...], kwargs: dict[str, Any]) -> None:
        names = ("H", "g", "A", "b", "C", "l", "u")
        for j, value in enumerate(args[:7]):
            if value is not None:
                self._data[j] = _copy(value)
        for j, name in enumerate(names):
            if kwargs.get(name) is not None:
                self._data[j] = _copy(kwargs[name])

    def init(self, *args: Any, **kwargs: Any) -> Any:
        self._data = [None] * 7
        self._note(args, kwargs)
        return self._real.init(*args, **kwargs)

    def update(self, *args: Any, **kwargs: Any) -> Any:
        self._note(args, kwargs)
        return self._real.update(*args, **kwargs)

    def solve(self, *args: Any, **kwargs: Any) -> Any:
        self._sink.append(LevelQP(self._dims, tuple(self._data)))
        return self._real.solve(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:  # settings, results, ...
        return getattr(self._real, name)


_REAL_PROXQP = proxqp


class _RecordingProxQP:
    """Stands for ``proxsuite.proxqp`` inside :mod:`smoothik.hierarchy` while recording."""

    def __init__(self, sink: list[LevelQP]) -> None:
        self.dense = SimpleNamespace(
            QP=lambda n, n_eq, n_in: _RecordingQP((int(n), int(n_eq), int(n_in)), sink))

    def __getattr__(self, name: str) -> Any:
        return getattr(_REAL_PROXQP, name)


def _frames_of(levels: Sequence[Level], robot: Robot) -> tuple[int, ...]:
    names = {frame for lv in levels for t in lv.tasks
             if isinstance(frame := getattr(t, "frame", None), str)}
    return tuple(sorted(robot.frame_id(n) for n in names))


def record_floor(setup: SceneSetup, mode: str, steps: int, **ik_overrides: Any) -> FloorRecord:
    """Run ``steps`` updates of ``setup`` once and note its kinematics calls and QP solves.

    The first kinematics call of an update reads the Jacobians of every Cartesian task's frame
    and of every observer's frame (when there are obstacles and avoidance is on); a later one
    (the refinement of the top level) those of the top level's frames.  QP solves are noted at
    the proxsuite boundary (``proxsuite.proxqp`` as seen by :mod:`smoothik.hierarchy` is
    replaced, for this run only, by a recording stand-in).
    """
    # The Python core unless one is named: its level QPs are what the floor replays (the
    # compiled core's are C++).
    solver = ik_overrides.pop("solver", None) or SolverOptions()
    runner = SceneRunner(setup, mode, steps, solver=replace(solver, core=solver.core or "python"),
                         **ik_overrides)
    ik, robot = runner.ik, setup.robot
    seen: list[LevelQP] = []
    calls: list[tuple[np.ndarray, bool]] = []
    real_daqp_level = qp_solvers.daqp_level

    def recording_daqp(h: np.ndarray, g: np.ndarray, c_mat: np.ndarray, l_vec: np.ndarray,
                       u_vec: np.ndarray, max_iter: int) -> Any:
        seen.append(LevelQP((int(h.size), 0, int(c_mat.shape[0])),
                            (np.diag(h), _copy(g), None, None, _copy(c_mat), _copy(l_vec),
                             _copy(u_vec)), "daqp"))
        return real_daqp_level(h, g, c_mat, l_vec, u_vec, max_iter)

    original = robot.compute_kinematics

    def recording(q: np.ndarray, *, with_com: bool = True, validate: bool = True,
                  core: str = "python") -> Kinematics:
        calls.append((np.array(q, dtype=float), with_com))
        return original(q, with_com=with_com, validate=validate, core=core)

    kin_per_update: list[tuple[KinematicsCall, ...]] = []
    qps_per_update: list[tuple[LevelQP, ...]] = []
    def reset() -> None:  # each update notes its own calls and solves
        calls.clear()
        seen.clear()

    robot.compute_kinematics = recording  # type: ignore[method-assign]
    try:
        with mock.patch.object(qp_solvers, "proxqp", _RecordingProxQP(seen)), \
                mock.patch.object(qp_solvers, "daqp_level", recording_daqp):
            for update in scene_updates(setup, ik, steps, before_step=reset):
                levels, obstacles = update.levels, update.obstacles
                all_frames = set(_frames_of(levels, robot))
                if mode != "none" and len(obstacles):
                    all_frames |= {robot.frame_id(o.frame) for o in setup.observers}
                top = _frames_of(levels[:1], robot)
                kin_per_update.append(tuple(
                    KinematicsCall(qc, wc, tuple(sorted(all_frames)) if j == 0 else top)
                    for j, (qc, wc) in enumerate(calls)))
                qps_per_update.append(tuple(seen))
    finally:
        del robot.compute_kinematics  # back to the class's method
    return FloorRecord(tuple(kin_per_update), tuple(qps_per_update))


class FloorRunner:
    """Times, per update, the recorded kinematics and QPs on bare Pinocchio and proxsuite.

    Kinematics: ``computeJointJacobians`` + ``updateFramePlacements`` (+
    ``jacobianCenterOfMass``) + ``getFrameJacobian`` (LOCAL_WORLD_ALIGNED) of the frames used.
    QPs: one dense proxsuite object per shape, reused (``update`` + solve warm-started from
    the previous result), with smoothik's settings; the daqp solves by ``daqp.solve`` with
    smoothik's options.  Returns seconds per update.
    """

    def __init__(self, robot: Robot, record: FloorRecord, eps_abs: float, max_iter: int) -> None:
        self.model = robot.model
        self.data = robot.model.createData()
        self.record = record
        self.eps_abs = eps_abs
        self.max_iter = max_iter
        self._qps: dict[tuple[int, int, int], Any] = {}
        self._senses: dict[int, np.ndarray] = {}
        self.kinematics_s = np.zeros(len(record.kinematics))
        self.qp_s = np.zeros(len(record.qps))

    def _qp(self, item: LevelQP) -> Any:
        qp = self._qps.get(item.dims)
        if qp is None:
            qp = proxqp.dense.QP(*item.dims)
            qp.settings.eps_abs = PROXSUITE_EPS_FACTOR * self.eps_abs  # as the hierarchy does
            qp.settings.max_iter_in = PROXSUITE_MAX_ITER_IN
            qp.settings.eps_rel = 0.0
            qp.settings.max_iter = self.max_iter
            qp.settings.verbose = False
            qp.init(*item.data)
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            self._qps[item.dims] = qp
        return qp

    def _sense(self, rows: int) -> np.ndarray:
        sense = self._senses.get(rows)
        if sense is None:
            sense = self._senses[rows] = np.zeros(rows, dtype=np.intc)
        return sense

    def __call__(self) -> np.ndarray:
        model, data = self.model, self.data
        n = len(self.record.kinematics)
        times = np.empty(n)
        for i in range(n):
            kin_calls = self.record.kinematics[i]
            qps = self.record.qps[i]
            # Allocation is not part of the floor (daqp allocates nothing ahead: None).
            objects = [self._qp(item) if item.backend == "proxsuite" else None for item in qps]
            t0 = time.perf_counter()
            for call in kin_calls:
                pin.computeJointJacobians(model, data, call.q)
                pin.updateFramePlacements(model, data)
                if call.with_com:
                    pin.jacobianCenterOfMass(model, data, False)
                for fid in call.frames:
                    pin.getFrameJacobian(model, data, fid, _LWA)
            t1 = time.perf_counter()
            for qp, item in zip(objects, qps, strict=True):
                if qp is None:
                    h_mat, g, _, _, c_mat, l_vec, u_vec = item.data
                    daqp.solve(h_mat, g, c_mat, u_vec, l_vec, self._sense(item.dims[2]),
                               iter_limit=self.max_iter, **DAQP_OPTIONS)
                    continue
                qp.update(*item.data)
                qp.solve()
            t2 = time.perf_counter()
            times[i] = t2 - t0
            self.kinematics_s[i] = t1 - t0
            self.qp_s[i] = t2 - t1
        return times


__all__ = [
    "FloorRecord",
    "FloorRunner",
    "KinematicsCall",
    "LevelQP",
    "RunRecord",
    "SceneRunner",
    "max_errors_along",
    "record_floor",
]
