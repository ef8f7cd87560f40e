"""Cartesian tasks on a frame: position of a point, orientation, full pose.

Errors are expressed in world axes: positions in metres, orientations as the rotation vector
``log3(R R*ᵀ)`` in radians (the world-frame rotation that takes the target to the current
orientation).  Jacobians are built from LOCAL_WORLD_ALIGNED frame Jacobians.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import pinocchio as pin

from smoothik import core as _core_switch
from smoothik.errors import InvalidInput
from smoothik.tasks.base import Effector, Task, as_rotation, as_vector, clamp_norm

if TYPE_CHECKING:
    from smoothik.robot import Kinematics


def _check_frame(value: object) -> None:
    if not isinstance(value, str) or not value:
        raise InvalidInput("frame", value, "a frame name (a non-empty string)")


def _check_step(value: float, name: str) -> None:
    if not (np.isfinite(value) and value > 0):
        raise InvalidInput(name, value, "a positive number")


def _as_placement(value: object) -> pin.SE3:
    """A private copy of a validated ``pinocchio.SE3`` (SE3 objects are mutable)."""
    if not isinstance(value, pin.SE3):
        raise InvalidInput("target", value, "a pinocchio.SE3 placement")
    as_vector(value.translation, "target.translation", 3)
    as_rotation(value.rotation, "target.rotation")
    return value.copy()


# Kinds of smoothik._core.frame_rows.
_POSE, _POSITION, _ORIENTATION = 0, 1, 2
_ORIGIN = np.zeros(3)
_ORIGIN.setflags(write=False)
_IDENTITY = np.eye(3)  # the target rotation a position task does not have
_IDENTITY.setflags(write=False)


def _compiled_rows(kin: Kinematics, frame_id: int, kind: int, target_rotation: np.ndarray,
                   target_position: np.ndarray,
                   local_point: np.ndarray = _ORIGIN) -> tuple[np.ndarray, np.ndarray]:
    """(error, Jacobian) of a frame task by the compiled core, from the joint Jacobians and the
    frame's placement Pinocchio computed for ``kin`` (equal to the NumPy rows to rounding)."""
    data = kin.data
    placement = data.oMf[frame_id]
    return _core_switch.extension().frame_rows(
        data.J, kin.robot.frame_support(frame_id), placement.rotation, placement.translation,
        local_point, target_rotation, target_position, kind)


def _rotation_error_and_jacobian(
    R: np.ndarray, R_target: np.ndarray, J_angular: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    # e = log3(R R*ᵀ); with δR = [ω]× R (ω world), e(exp(ω)R R*ᵀ) ≈ e + Jlog3(Rerr) Rerrᵀ ω.
    R_err = R @ R_target.T
    error = pin.log3(R_err)
    return error, pin.Jlog3(R_err) @ R_err.T @ J_angular


@dataclass(frozen=True)
class PositionTask(Task):
    """Bring a point of a frame to a world position.

    Error ``e = p − target`` [m], with ``p`` the world position of ``local_point`` (given in the
    frame's coordinates).  The asked displacement ``−gain·e`` is clamped to ``max_step`` metres
    per update.  Its three rows are a *position effector*: pass 1 of an update corrects the
    asked displacement against obstacles (docs/design.md §4.2).
    """

    error_unit: ClassVar[str] = "m"
    frame: str
    target: Any
    local_point: Any = (0.0, 0.0, 0.0)
    max_step: float = field(default=0.05, kw_only=True)

    def __post_init__(self) -> None:
        _check_frame(self.frame)
        object.__setattr__(self, "target", as_vector(self.target, "target", 3))
        object.__setattr__(self, "local_point", as_vector(self.local_point, "local_point", 3))
        _check_step(self.max_step, "max_step")
        super().__post_init__()
        self.check_weight_size(3)

    def default_name(self) -> str:
        return f"{self.frame} position"

    def with_target(self, target: Any) -> PositionTask:
        """The same task (name, weight, gain, ``max_step``, point) with another target.

        Args:
            target: the new world position [m], 3 numbers.

        Returns:
            A new :class:`PositionTask` (tasks are immutable); raises
            :class:`~smoothik.errors.InvalidInput` for a target that is not 3 finite numbers.
        """
        return self._retargeted(target=as_vector(target, "target", 3))

    def compute_error(self, kin: Kinematics) -> np.ndarray:
        fid = kin.robot.frame_id(self.frame)
        return kin.point_position(fid, self.local_point) - self.target

    def compute_jacobian(self, kin: Kinematics) -> np.ndarray:
        return kin.point_jacobian(kin.robot.frame_id(self.frame), self.local_point)

    def error_and_jacobian(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        if kin.core != "compiled" or not self._own_pair(PositionTask):
            return super().error_and_jacobian(kin)
        return _compiled_rows(kin, kin.robot.frame_id(self.frame), _POSITION, _IDENTITY,
                              self.target, self.local_point)

    def asked_step(self, error: np.ndarray) -> np.ndarray:
        return clamp_norm(-self.gain * error, self.max_step)

    def effector(self, kin: Kinematics) -> Effector:
        fid = kin.robot.frame_id(self.frame)
        return Effector(kin.point_position(fid, self.local_point), 0)


@dataclass(frozen=True)
class OrientationTask(Task):
    """Bring a frame's orientation to a world rotation.

    Error ``e = log3(R R*ᵀ)`` [rad] (world axes); the asked rotation ``−gain·e`` is clamped to
    ``max_step`` radians per update.
    """

    error_unit: ClassVar[str] = "rad"
    frame: str
    target_rotation: Any
    max_step: float = field(default=0.3, kw_only=True)

    def __post_init__(self) -> None:
        _check_frame(self.frame)
        object.__setattr__(
            self, "target_rotation", as_rotation(self.target_rotation, "target_rotation")
        )
        _check_step(self.max_step, "max_step")
        super().__post_init__()
        self.check_weight_size(3)

    def default_name(self) -> str:
        return f"{self.frame} orientation"

    def with_target(self, target_rotation: Any) -> OrientationTask:
        """The same task (name, weight, gain, ``max_step``) with another target rotation.

        Args:
            target_rotation: the new world orientation, a 3×3 rotation matrix.

        Returns:
            A new :class:`OrientationTask`; raises :class:`~smoothik.errors.InvalidInput` for a
            matrix that is not a rotation (orthonormal to 1e-6, determinant +1).
        """
        return self._retargeted(
            target_rotation=as_rotation(target_rotation, "target_rotation"))

    def compute_error(self, kin: Kinematics) -> np.ndarray:
        R = kin.frame_placement(kin.robot.frame_id(self.frame), copy=False).rotation
        return pin.log3(R @ self.target_rotation.T)

    def compute_jacobian(self, kin: Kinematics) -> np.ndarray:
        fid = kin.robot.frame_id(self.frame)
        R = kin.frame_placement(fid, copy=False).rotation
        return _rotation_error_and_jacobian(R, self.target_rotation, kin.frame_jacobian(fid)[3:])[1]

    def error_and_jacobian(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        if not self._own_pair(OrientationTask):
            return super().error_and_jacobian(kin)
        fid = kin.robot.frame_id(self.frame)
        if kin.core == "compiled":
            return _compiled_rows(kin, fid, _ORIENTATION, self.target_rotation, _ORIGIN)
        R = kin.frame_placement(fid, copy=False).rotation
        return _rotation_error_and_jacobian(R, self.target_rotation, kin.frame_jacobian(fid)[3:])

    def asked_step(self, error: np.ndarray) -> np.ndarray:
        return clamp_norm(-self.gain * error, self.max_step)


@dataclass(frozen=True)
class FrameTask(Task):
    """Bring a frame to a world pose (position and orientation).

    Error ``e = [p − p*; log3(R R*ᵀ)]`` (metres, radians; world axes).  The asked step is
    clamped to ``max_step`` metres for the translation and ``max_rotation_step`` radians for the
    rotation.  Rows 0–2 (translation) are a position effector corrected against obstacles.
    ``weight`` may be one number or six (e.g. to weigh orientation less than position).
    """

    error_unit: ClassVar[str] = "m, rad"
    frame: str
    target: pin.SE3
    max_step: float = field(default=0.05, kw_only=True)
    max_rotation_step: float = field(default=0.3, kw_only=True)

    def __post_init__(self) -> None:
        _check_frame(self.frame)
        object.__setattr__(self, "target", _as_placement(self.target))
        _check_step(self.max_step, "max_step")
        _check_step(self.max_rotation_step, "max_rotation_step")
        super().__post_init__()
        self.check_weight_size(6)

    def default_name(self) -> str:
        return f"{self.frame} pose"

    def with_target(self, target: pin.SE3) -> FrameTask:
        """The same task (name, weight, gain, step bounds) with another target pose.

        Args:
            target: the new world placement of the frame (a ``pinocchio.SE3``; copied, so
                changing it afterwards does not move the task's target).

        Returns:
            A new :class:`FrameTask`; raises :class:`~smoothik.errors.InvalidInput` for
            anything but an SE3 with a finite translation and a rotation matrix.
        """
        return self._retargeted(target=_as_placement(target))

    def compute_error(self, kin: Kinematics) -> np.ndarray:
        oMf = kin.frame_placement(kin.robot.frame_id(self.frame), copy=False)
        return np.concatenate(
            [
                oMf.translation - self.target.translation,
                pin.log3(oMf.rotation @ self.target.rotation.T),
            ]
        )

    def compute_jacobian(self, kin: Kinematics) -> np.ndarray:
        fid = kin.robot.frame_id(self.frame)
        J = kin.frame_jacobian(fid)
        R = kin.frame_placement(fid, copy=False).rotation
        J_rot = _rotation_error_and_jacobian(R, self.target.rotation, J[3:])[1]
        return np.vstack([J[:3], J_rot])

    def error_and_jacobian(self, kin: Kinematics) -> tuple[np.ndarray, np.ndarray]:
        # The rotation error and its Jacobian from one R R*ᵀ and one log3.
        if not self._own_pair(FrameTask):
            return super().error_and_jacobian(kin)
        fid = kin.robot.frame_id(self.frame)
        if kin.core == "compiled":
            return _compiled_rows(kin, fid, _POSE, self.target.rotation, self.target.translation)
        oMf = kin.frame_placement(fid, copy=False)
        J = kin.frame_jacobian(fid)  # a new array: its angular rows are replaced in place
        e_rot, J[3:] = _rotation_error_and_jacobian(oMf.rotation, self.target.rotation, J[3:])
        return np.concatenate([oMf.translation - self.target.translation, e_rot]), J

    def asked_step(self, error: np.ndarray) -> np.ndarray:
        step = -self.gain * error
        return np.concatenate(
            [clamp_norm(step[:3], self.max_step), clamp_norm(step[3:], self.max_rotation_step)]
        )

    def effector(self, kin: Kinematics) -> Effector:
        return Effector(kin.frame_placement(kin.robot.frame_id(self.frame), copy=False)
                        .translation.copy(), 0)
