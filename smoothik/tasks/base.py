"""The task contract and the level container.

A task maps the kinematics at ``q`` to rows ``A x ≈ b`` of the IK problem in ``x = Δq``
(tangent space, size nv).  Following first-order task dynamics, ``A = J`` (the Jacobian of the
task error ``e(q)``) and ``b = −gain · e`` clamped to a maximum step, so that one update removes
the fraction ``gain`` of the error:  ``J Δq = −gain · e``.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

import numpy as np

from smoothik.errors import InvalidInput, ShapeMismatch

if TYPE_CHECKING:
    from smoothik.robot import Kinematics

_T = TypeVar("_T", bound="Task")
#: The modules of smoothik's own task classes, whose ``__post_init__`` only validates (so
#: that :meth:`Task._retargeted` may skip it).
_OWN_TASK_MODULES = "smoothik.tasks."


def as_vector(value: Any, name: str, size: int | None = None) -> np.ndarray:
    """A finite float vector (read-only copy); raises :class:`InvalidInput` otherwise."""
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInput(name, value, "a numeric vector") from None
    if size is not None and arr.shape != (size,):
        raise InvalidInput(name, value, f"a vector of {size} numbers")
    # The dot product is finite for finite values (bar an overflow, which the exact check
    # below clears): one cheap test on the path of a target moved at every update.
    if not math.isfinite(float(arr @ arr)) and not np.all(np.isfinite(arr)):
        raise InvalidInput(name, value, "finite values (no NaN or inf)")
    arr.setflags(write=False)
    return arr


def as_rotation(value: Any, name: str) -> np.ndarray:
    """A 3×3 rotation matrix (orthonormal, det +1, to 1e-6)."""
    try:
        R = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInput(name, value, "a 3×3 rotation matrix") from None
    if R.shape != (3, 3):
        raise InvalidInput(name, value, "a finite 3×3 rotation matrix")
    # On nine Python floats: a target rotation may be moved at every update, and numpy's
    # per-call overhead on a 3×3 is ten times this.  Any NaN or inf fails the ``<=`` tests.
    (a, b, c), (d, e, f), (g, h, i) = R.tolist()
    gram_error = max(abs(a * a + d * d + g * g - 1.0), abs(b * b + e * e + h * h - 1.0),
                     abs(c * c + f * f + i * i - 1.0), abs(a * b + d * e + g * h),
                     abs(a * c + d * f + g * i), abs(b * c + e * f + h * i))
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if not (gram_error <= 1e-6 and det > 0.0):
        if not np.all(np.isfinite(R)):
            raise InvalidInput(name, value, "a finite 3×3 rotation matrix")
        raise InvalidInput(name, value, "an orthonormal matrix with determinant +1")
    R.setflags(write=False)
    return R


def clamp_norm(v: np.ndarray, max_norm: float) -> np.ndarray:
    """``v`` scaled down, if needed, to Euclidean norm ``max_norm``."""
    # np.linalg.norm's own arithmetic on a vector (sqrt of its dot product), without the
    # call's overhead: the same norm, bit for bit.
    norm = math.sqrt(float(v.dot(v)))
    return v * (max_norm / norm) if norm > max_norm else v


@dataclass(frozen=True)
class Effector:
    """Rows of a task that move a point: a *position effector* of the paper.

    ``rows`` are three consecutive rows of the task whose right-hand side is the point's asked
    displacement [m] in world axes; pass 1 of an update corrects it against the obstacles.
    """

    point: np.ndarray  # world position of the point now [m]
    row: int  # index of the first of the three rows within the task's rows


@dataclass(frozen=True)
class TaskRows:
    """What one task contributes to its level: ``A x ≈ b`` with per-row weights ``w``."""

    A: np.ndarray  # (m, nv)
    b: np.ndarray  # (m,)
    w: np.ndarray  # (m,), > 0
    effector: Effector | None = None
    error: np.ndarray | None = None  # (m,) the task error e(q) the rows were built from


@dataclass(frozen=True)
class Task(abc.ABC):
    """Base class of tasks: subclasses implement ``compute_error`` and ``compute_jacobian``.

    A task that reads the centre of mass (``kin.com``, ``kin.com_jacobian``) says so with the
    class attribute ``needs_com = True``: the update computes it only for such tasks.

    Attributes:
        weight: weight of the task's rows within their level (scalar or one per row, > 0).
        gain: fraction of the error asked per update, in (0, 1].
        name: label used in results; defaults to a description of the task.
        error_unit: unit of the task's error norm, for reports (class attribute: ``"m"``,
            ``"rad"``, or ``"m, rad"`` for a pose, whose error mixes both).
    """

    error_unit: ClassVar[str] = "m or rad"
    #: Whether the task reads the centre of mass from the kinematics.
    needs_com: ClassVar[bool] = False
    weight: float | Sequence[float] = field(default=1.0, kw_only=True)
    gain: float = field(default=1.0, kw_only=True)
    name: str = field(default="", kw_only=True)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.gain) and 0.0 < self.gain <= 1.0):
            raise InvalidInput("gain", self.gain, "a number in (0, 1]")
        w = np.asarray(self.weight, dtype=float)
        if w.ndim > 1 or w.size == 0 or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise InvalidInput("weight", self.weight, "a positive number or one per row")
        if not self.name:
            object.__setattr__(self, "name", self.default_name())

    # -- contract ------------------------------------------------------------------------------
    def default_name(self) -> str:
        return type(self).__name__

    @abc.abstractmethod
    def compute_error(self, kin: Kinematics) -> np.ndarray:
        """Task error ``e(q)`` (metres / radians); the task is met when it is zero."""

    @abc.abstractmethod
    def compute_jacobian(self, kin: Kinematics) -> np.ndarray:
        """Jacobian ``∂e/∂Δq`` (m, nv) at ``q`` (LOCAL_WORLD_ALIGNED for Cartesian tasks)."""

    def asked_step(self, error: np.ndarray) -> np.ndarray:
        """Right-hand side ``b = −gain · e``, clamped by the task's maximum step."""
        return -self.gain * error

    def error_and_jacobian(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        """``(compute_error(kin), compute_jacobian(kin))``, what :meth:`compute_rows` reads.

        A task whose two share work (an orientation's rotation error, say) overrides it to do
        that work once; such an override must give way to a subclass that overrides
        ``compute_error`` or ``compute_jacobian`` (see :meth:`_own_pair`).
        """
        return self.compute_error(kin), self.compute_jacobian(kin)

    def _own_pair(self, cls: type[Task]) -> bool:
        """Whether ``compute_error`` and ``compute_jacobian`` are still ``cls``'s own (no
        subclass replaced either), so that ``cls``'s fused :meth:`error_and_jacobian` holds."""
        own = type(self)
        return (own.compute_error is cls.compute_error
                and own.compute_jacobian is cls.compute_jacobian)

    def effector(self, kin: Kinematics) -> Effector | None:
        """The position effector carried by this task, if any (see :class:`Effector`)."""
        return None

    def _retargeted(self: _T, **fields: Any) -> _T:
        """A shallow copy with ``fields`` replaced by already validated values.

        :meth:`with_target` of the subclasses goes through here instead of
        ``dataclasses.replace``: only the new target is validated, the name, weight, gain and
        step bounds are carried over as they are (they were checked when the task was built),
        so moving a target every update costs one validation of a few numbers.

        A subclass defined outside smoothik may derive state from its fields in its own
        ``__post_init__``: its tasks are rebuilt by ``dataclasses.replace`` (every field
        validated again, ``__post_init__`` run), so nothing derived from the old target stays.
        """
        cls = type(self)
        if not cls.__module__.startswith(_OWN_TASK_MODULES):
            return dataclasses.replace(self, **fields)
        new = object.__new__(cls)
        new.__dict__.update(self.__dict__)
        new.__dict__.pop("_spec", None)  # the compiled core's view of the old target
        new.__dict__.update(fields)  # frozen: set as dataclasses' own __init__ does
        return new

    def __getstate__(self) -> dict[str, Any]:
        # Without the compiled core's view of the task (smoothik.tasks.specs): it is remade
        # where the task is used (another process, another robot).
        state = dict(self.__dict__)
        state.pop("_spec", None)
        return state

    # -- derived -------------------------------------------------------------------------------
    def compute_rows(self, kin: Kinematics) -> TaskRows:
        """Rows ``A x ≈ b`` for the level: ``A = J``, ``b = asked_step(e)``, weights ``w``."""
        error, jacobian = self.error_and_jacobian(kin)
        if type(self).__module__.startswith(_OWN_TASK_MODULES):
            # smoothik's own tasks give float64 rows of the right shapes, finite at finite
            # kinematics (q and the targets were validated): nothing to check on every update.
            return TaskRows(jacobian, self.asked_step(error), self._row_weights(error.size),
                            self.effector(kin), error)
        error = np.asarray(error, dtype=float)
        A = np.asarray(jacobian, dtype=float)
        nv = kin.robot.nv
        if error.ndim != 1 or A.shape != (error.size, nv):
            raise ShapeMismatch(f"rows of task {self.name!r}",
                                {"error": error.shape, "jacobian": A.shape},
                                f"an error of m values and an (m, nv={nv}) Jacobian")
        # One reduction each: a NaN or inf makes the sum non-finite (as may an overflow of
        # finite values, which the exact check below then clears).
        if not math.isfinite(float(error.sum()) + float(A.sum())) and not (
                np.isfinite(error).all() and np.isfinite(A).all()):
            bad, what = (error, "error") if not np.isfinite(error).all() else (A, "jacobian")
            raise InvalidInput(f"{what} of task {self.name!r}", bad,
                               "finite values (no NaN or inf)")
        w = self._row_weights(error.size)
        b = np.asarray(self.asked_step(error), dtype=float)
        if b.shape != error.shape:
            raise ShapeMismatch(f"asked step of task {self.name!r}", b.shape,
                                f"shape {error.shape} like its error")
        return TaskRows(A, b, w, self.effector(kin), error)

    def _row_weights(self, rows: int) -> np.ndarray:
        """(rows,) weight of each row, from ``weight`` (checked when the task was built)."""
        weights = self.__dict__.get("_weights")
        if weights is None:  # once per task: a frozen field, so the array never changes
            weights = np.asarray(self.weight, dtype=float)
            weights.setflags(write=False)
            object.__setattr__(self, "_weights", weights)
        if weights.ndim == 0 or weights.size == 1:
            # One row of weights per size, made once; read-only, as a one-task level holds it.
            full = self.__dict__.get("_full_weights")
            if full is None or full.size != rows:
                full = np.full(rows, float(weights.reshape(-1)[0]))
                full.setflags(write=False)
                object.__setattr__(self, "_full_weights", full)
            return full
        if weights.shape != (rows,):
            raise InvalidInput("weight", self.weight, f"a scalar or {rows} weights "
                               f"(task {self.name!r})")
        return weights

    def check_weight_size(self, rows: int) -> None:
        w = np.asarray(self.weight, dtype=float)
        if w.ndim == 1 and w.size not in (1, rows):
            raise InvalidInput("weight", self.weight, f"a scalar or {rows} weights")


@dataclass(frozen=True)
class Level:
    """One priority level: tasks solved together, weighted by their ``weight``.

    Levels are given in order of priority, the first one highest.
    """

    tasks: tuple[Task, ...]
    name: str = ""
    #: Whether a task of the level reads the centre of mass (see :attr:`Task.needs_com`).
    needs_com: bool = field(default=False, init=False, compare=False)

    def __init__(self, tasks: Task | Sequence[Task], name: str = "") -> None:
        items = (tasks,) if isinstance(tasks, Task) else tuple(tasks)
        for t in items:
            if not isinstance(t, Task):
                raise InvalidInput("tasks", t, "smoothik tasks (FrameTask, PositionTask, ...)")
        object.__setattr__(self, "tasks", items)
        object.__setattr__(self, "name", name or " + ".join(t.name for t in items))
        object.__setattr__(self, "needs_com", any(t.needs_com for t in items))

    def __getstate__(self) -> dict[str, Any]:
        # Without the compiled core's plan of the level (smoothik.stack._spec_plan): it is
        # remade where the level is used.
        state = dict(self.__dict__)
        state.pop("_plan", None)
        return state
