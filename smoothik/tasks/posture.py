"""Joint-space tasks: whole posture and selected joints."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import pinocchio as pin

from smoothik.errors import InvalidInput
from smoothik.tasks.base import Task, as_vector

if TYPE_CHECKING:
    from smoothik.robot import Kinematics, Robot


def _actuated_v(robot: Robot) -> np.ndarray:
    """Tangent indices of every joint but a floating base."""
    start = 6 if robot.floating_base else 0
    return np.arange(start, robot.nv)


@dataclass(frozen=True)
class PostureTask(Task):
    """Keep the joints near a reference configuration ``q_ref`` (size nq).

    Error ``e = difference(q_ref, q)`` [rad, or m for prismatic joints] on every joint except a
    floating base (the base pose is left to the other tasks).  Each component of the asked step
    is clamped to ``max_step`` per update.  Usually the lowest level: it removes the remaining
    redundancy.
    """

    error_unit: ClassVar[str] = "rad"
    q_ref: Any
    max_step: float = field(default=0.2, kw_only=True)

    def __post_init__(self) -> None:
        object.__setattr__(self, "q_ref", as_vector(self.q_ref, "q_ref"))
        if not (np.isfinite(self.max_step) and self.max_step > 0):
            raise InvalidInput("max_step", self.max_step, "a positive number")
        super().__post_init__()

    def default_name(self) -> str:
        return "posture"

    def with_target(self, q_ref: Any) -> PostureTask:
        """The same task (name, weight, gain, ``max_step``) with another reference.

        Args:
            q_ref: the new reference configuration (size nq; checked against the robot at the
                next update, as when the task is built).

        Returns:
            A new :class:`PostureTask`; raises :class:`~smoothik.errors.InvalidInput` for
            non-finite values.
        """
        return self._retargeted(q_ref=as_vector(q_ref, "q_ref"))

    def _check(self, kin: Kinematics) -> None:
        if self.q_ref.shape != (kin.robot.nq,):
            raise InvalidInput("q_ref", self.q_ref, f"a vector of size nq={kin.robot.nq}")

    def compute_error(self, kin: Kinematics) -> np.ndarray:
        self._check(kin)
        return pin.difference(kin.robot.model, self.q_ref, kin.q)[_actuated_v(kin.robot)]

    def compute_jacobian(self, kin: Kinematics) -> np.ndarray:
        self._check(kin)
        J = pin.dDifference(kin.robot.model, self.q_ref, kin.q, pin.ArgumentPosition.ARG1)
        return J[_actuated_v(kin.robot)]

    def error_and_jacobian(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        # One check and one index lookup for both.
        if not self._own_pair(PostureTask):
            return super().error_and_jacobian(kin)
        self._check(kin)
        model, rows = kin.robot.model, _actuated_v(kin.robot)
        J = pin.dDifference(model, self.q_ref, kin.q, pin.ArgumentPosition.ARG1)
        return pin.difference(model, self.q_ref, kin.q)[rows], J[rows]

    def asked_step(self, error: np.ndarray) -> np.ndarray:
        return np.clip(-self.gain * error, -self.max_step, self.max_step)


@dataclass(frozen=True)
class JointTask(Task):
    """Bring named one-degree-of-freedom joints to given values [rad or m].

    Error ``e = q[joints] − values``; each component of the asked step is clamped to
    ``max_step``.
    """

    error_unit: ClassVar[str] = "rad"
    joints: Sequence[str]
    values: Any
    max_step: float = field(default=0.2, kw_only=True)

    def __post_init__(self) -> None:
        joints = (self.joints,) if isinstance(self.joints, str) else tuple(self.joints)
        if not joints:
            raise InvalidInput("joints", self.joints, "at least one joint name")
        object.__setattr__(self, "joints", joints)
        object.__setattr__(self, "values", as_vector(self.values, "values", len(joints)))
        if not (np.isfinite(self.max_step) and self.max_step > 0):
            raise InvalidInput("max_step", self.max_step, "a positive number")
        super().__post_init__()
        self.check_weight_size(len(joints))

    def default_name(self) -> str:
        return "joints " + ",".join(self.joints)

    def with_target(self, values: Any) -> JointTask:
        """The same task (joints, name, weight, gain, ``max_step``) with other joint values.

        Args:
            values: the new values of the task's joints [rad or m], one per joint.

        Returns:
            A new :class:`JointTask`; raises :class:`~smoothik.errors.InvalidInput` for a wrong
            count or non-finite values.
        """
        return self._retargeted(
            values=as_vector(values, "values", len(self.joints)))

    def _indices(self, robot: Robot) -> tuple[list[int], list[int]]:
        iq, iv = [], []
        for name in self.joints:
            joint = robot.model.joints[robot.joint_id(name)]
            if joint.nq != 1:
                raise InvalidInput("joints", name, "one-degree-of-freedom joints")
            iq.append(joint.idx_q)
            iv.append(joint.idx_v)
        return iq, iv

    def compute_error(self, kin: Kinematics) -> np.ndarray:
        iq, _ = self._indices(kin.robot)
        return kin.q[iq] - self.values

    def compute_jacobian(self, kin: Kinematics) -> np.ndarray:
        _, iv = self._indices(kin.robot)
        J = np.zeros((len(iv), kin.robot.nv))
        J[np.arange(len(iv)), iv] = 1.0
        return J

    def asked_step(self, error: np.ndarray) -> np.ndarray:
        return np.clip(-self.gain * error, -self.max_step, self.max_step)
