"""One typed exception hierarchy for smoothik.

Every error raised on purpose by smoothik derives from :class:`SmoothIKError`, carries the
offending value and, where it helps, what would have been valid.  Input errors also derive from
:class:`ValueError` so that generic callers that catch ``ValueError`` keep working.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Sequence
from typing import Any


def _rebuild_error(cls: type[SmoothIKError], args: tuple[Any, ...],
                   state: dict[str, Any]) -> SmoothIKError:
    """Unpickle an error without calling its ``__init__`` (see :meth:`SmoothIKError.__reduce__`)."""
    error = cls.__new__(cls)
    error.args = args
    error.__dict__.update(state)
    return error


class SmoothIKError(Exception):
    """Base class of every error raised by smoothik.

    Every subclass pickles (errors cross process boundaries in :mod:`smoothik.batch` and
    :mod:`smoothik.parallel`): the default reduction of an exception calls ``cls(*args)``
    with the formatted message alone, which the subclasses' signatures do not accept.
    """

    def __reduce__(self) -> tuple[Any, ...]:
        return (_rebuild_error, (type(self), self.args, dict(self.__dict__)))


class InvalidInput(SmoothIKError, ValueError):
    """An argument is malformed: wrong shape, non-finite, out of range.

    Attributes:
        name: the argument's name.
        value: the offending value.
        expected: what would have been valid, in words.
    """

    def __init__(self, name: str, value: Any, expected: str) -> None:
        self.name = name
        self.value = value
        self.expected = expected
        shown = repr(value)
        if len(shown) > 200:
            shown = shown[:197] + "..."
        super().__init__(f"invalid {name}: {shown}; expected {expected}")


class OutsideLimits(InvalidInput):
    """A configuration has joints outside their position limits (beyond the tolerance).

    Attributes:
        joints: per offending joint ``(name, value, lower, upper)`` [rad or m].
    """

    def __init__(self, joints: Sequence[tuple[str, float, float, float]],
                 tolerance: float) -> None:
        self.joints = tuple(joints)
        shown = "; ".join(f"{name} = {value:.6g} not in [{lo:.6g}, {hi:.6g}]"
                          for name, value, lo, hi in self.joints[:10])
        more = f" (and {len(self.joints) - 10} more)" if len(self.joints) > 10 else ""
        super().__init__(
            "q", shown + more,
            f"every joint within its limits (tolerance {tolerance:g} rad or m); "
            "IK(..., safeguards=Safeguards(outside_limits=\"recover\")) brings such joints "
            "back within the step bounds")


class ShapeMismatch(InvalidInput):
    """Blocks of a level (or a configuration) have incompatible shapes."""


class EmptyStack(InvalidInput):
    """A hierarchy was given no level, or only levels without rows."""

    def __init__(self, value: Any = ()) -> None:
        super().__init__("levels", value, "at least one level with at least one row")


def _close_names(name: str, existing: Sequence[str], n: int = 5) -> tuple[str, ...]:
    """Names like ``name``: similar spellings first, then names containing it (any case)."""
    close = difflib.get_close_matches(name, existing, n=n, cutoff=0.4)
    low = name.lower()
    close += [e for e in existing if low and low in e.lower() and e not in close]
    return tuple(close[:n])


class FrameNotFound(SmoothIKError, KeyError):
    """A frame name does not exist in the model; lists the closest existing names."""

    kind = "frame"

    def __init__(self, frame: str, existing: Iterable[str]) -> None:
        self.frame = frame
        self.existing = tuple(existing)
        self.close = _close_names(frame, self.existing)
        if self.close:
            hint = f"; did you mean {', '.join(map(repr, self.close))}?"
        elif self.existing:  # nothing alike: show what names look like
            hint = f"; e.g. {', '.join(map(repr, self.existing[:5]))}"
        else:
            hint = ""
        count = len(self.existing)
        super().__init__(
            f"{self.kind} {frame!r} not found in the model ({count} {self.kind}s){hint}"
        )

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return str(self.args[0])


class JointNotFound(FrameNotFound):
    """A joint name does not exist in the model; lists the closest existing names."""

    kind = "joint"


class RobotLoadError(SmoothIKError):
    """A robot could not be loaded: unknown name, missing or unparsable URDF."""

    def __init__(self, name_or_path: str, reason: str, known: Sequence[str] = ()) -> None:
        self.name_or_path = name_or_path
        self.reason = reason
        self.known = tuple(known)
        close = difflib.get_close_matches(name_or_path, self.known, n=5, cutoff=0.4)
        hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
        super().__init__(f"cannot load robot {name_or_path!r}: {reason}{hint}")


class StaleKinematics(SmoothIKError, RuntimeError):
    """A :class:`~smoothik.robot.Kinematics` was read after the robot's kinematics were
    computed again (its Pinocchio data now holds another configuration)."""

    def __init__(self, robot: str) -> None:
        self.robot = robot
        super().__init__(
            f"these kinematics of robot {robot!r} are stale: robot.compute_kinematics was "
            "called again since, and its data now hold another configuration; compute them "
            "again for this q (or copy what you need before the next computation)")


class NoCollisionGeometry(SmoothIKError):
    """A robot has no collision model to build observers or self-collision pairs from.

    Attributes:
        robot: the robot's name.
        reason: why (no URDF, no ``<collision>`` element, meshes that do not load).
    """

    def __init__(self, robot: str, reason: str) -> None:
        self.robot = robot
        self.reason = reason
        super().__init__(f"robot {robot!r} has no collision geometry: {reason}; place "
                         "observers by hand with smoothik.Observer")


class LinkWithoutGeometry(FrameNotFound):
    """A link name has no collision geometry (or does not exist); lists the closest links
    that have some."""

    kind = "collision link"


class ObserverNotFound(FrameNotFound):
    """A name in a self-collision pair is not one of the observers; lists the closest."""

    kind = "observer"


class InvalidPair(InvalidInput):
    """A self-collision pair that cannot be checked (an observer paired with itself).

    Attributes:
        pair: the offending pair.
        reason: what is wrong with it.
    """

    def __init__(self, pair: object, reason: str) -> None:
        self.pair = pair
        self.reason = reason
        super().__init__("pair", pair, f"two different observers, not {reason}")


class UnknownName(InvalidInput):
    """A name (scene, mode, policy, law, ...) is not one of the known ones."""

    def __init__(self, kind: str, value: str, known: Sequence[str]) -> None:
        self.known = tuple(known)
        super().__init__(kind, value, "one of " + ", ".join(map(repr, self.known)))


class SolverError(SmoothIKError):
    """A QP of the hierarchy could not be solved to tolerance.

    Attributes:
        level: index of the failing level (0 = highest priority).
        status: the solver's status string.
        residual: the primal residual the solver reached (inf when unknown).
        detail: free text (problem size, iterations).
    """

    def __init__(self, level: int, status: str, residual: float = float("inf"),
                 detail: str = "") -> None:
        self.level = level
        self.status = status
        self.residual = residual
        self.detail = detail
        extra = f" ({detail})" if detail else ""
        super().__init__(
            f"QP of level {level} failed: status {status}, primal residual {residual:.3g}{extra}"
        )


class GeometryError(SmoothIKError):
    """A distance query gave no usable answer (coal returned a non-finite distance even after
    its retries with looser tolerances)."""


class MissingExtra(SmoothIKError, ImportError):
    """An optional feature needs packages of an extra that is not installed.

    Attributes:
        feature: what was asked (``"--plot"``, ``"smoothik.viz"``, ...).
        module: the module that could not be imported.
        extra: the extra that provides it (``pip install "smoothik[extra]"``).
    """

    def __init__(self, feature: str, module: str, extra: str = "viz") -> None:
        self.feature = feature
        self.module = module
        self.extra = extra
        super().__init__(
            f"{feature} needs {module}, which is not installed; install the '{extra}' extra: "
            f"pip install -e \".[{extra}]\" (from the clone)"
        )


class WorkerLost(SmoothIKError):
    """A worker process died (killed, out of memory, crashed) each time it ran the same item.

    A worker lost once is replaced and its item rerun (:func:`smoothik.parallel.dispatch`);
    this error is raised (sweep) or returned for that item (batch) only after
    ``attempts`` losses in a row on it.

    Attributes:
        item: what the worker was running (scene index, problem index).
        attempts: how many times it was tried.
        reason: what the backend said about the last loss.
    """

    def __init__(self, item: Any, attempts: int, reason: str) -> None:
        self.item = item
        self.attempts = attempts
        self.reason = reason
        super().__init__(f"the worker running {item!r} died {attempts} times (last: {reason})")


class ProblemError(SmoothIKError):
    """A problem of :func:`smoothik.batch.solve_many` raised an exception that is not a
    :class:`SmoothIKError` (those are returned as they are).

    Attributes:
        index: the problem's position in the batch.
        error_type: the class name of the original exception.
        message: its message.
        traceback: the formatted traceback, from the process that ran the problem.
    """

    def __init__(self, index: int, error_type: str, message: str, traceback: str = "") -> None:
        self.index = index
        self.error_type = error_type
        self.message = message
        self.traceback = traceback
        super().__init__(f"problem {index} raised {error_type}: {message}")


class SweepFileMismatch(SmoothIKError):
    """A results file of ``smoothik check --out`` cannot be resumed by this run: it was
    written with other arguments, or it is not such a file.

    Attributes:
        path: the file.
        reason: what differs (or what is wrong with it).
    """

    def __init__(self, path: str, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(f"cannot resume {path}: {reason}")


class RayError(SmoothIKError):
    """Ray did not start as asked (e.g. a local cluster that is not on the loopback interface:
    :class:`smoothik.parallel.RayPool` then shuts it down)."""
