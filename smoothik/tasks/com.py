"""Centre-of-mass task."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from smoothik.errors import InvalidInput
from smoothik.tasks.base import Task, as_vector, clamp_norm

if TYPE_CHECKING:
    from smoothik.robot import Kinematics

_AXES = {"xyz": (0, 1, 2), "xy": (0, 1), "z": (2,)}


@dataclass(frozen=True)
class CoMTask(Task):
    """Bring the whole-body centre of mass to a world position.

    Error ``e = c − target`` [m] on the selected ``axes`` (``"xyz"``, or ``"xy"`` to keep the
    CoM over a point of the ground — the support polygon — whatever its height).  The asked
    displacement is clamped to ``max_step`` metres per update.  ``target`` has 3 coordinates;
    unselected ones are ignored.
    """

    error_unit: ClassVar[str] = "m"
    needs_com: ClassVar[bool] = True
    target: Any
    axes: str = "xyz"
    max_step: float = field(default=0.05, kw_only=True)

    def __post_init__(self) -> None:
        object.__setattr__(self, "target", as_vector(self.target, "target", 3))
        if self.axes not in _AXES:
            raise InvalidInput("axes", self.axes, "one of 'xyz', 'xy', 'z'")
        if not (np.isfinite(self.max_step) and self.max_step > 0):
            raise InvalidInput("max_step", self.max_step, "a positive number")
        super().__post_init__()
        self.check_weight_size(len(self.axes))

    def default_name(self) -> str:
        return "centre of mass" if self.axes == "xyz" else f"centre of mass ({self.axes})"

    def with_target(self, target: Any) -> CoMTask:
        """The same task (name, axes, weight, gain, ``max_step``) with another target.

        Args:
            target: the new world position of the centre of mass [m], 3 numbers (those off
                the task's ``axes`` are ignored).

        Returns:
            A new :class:`CoMTask`; raises :class:`~smoothik.errors.InvalidInput` for a target
            that is not 3 finite numbers.
        """
        return self._retargeted(target=as_vector(target, "target", 3))

    def compute_error(self, kin: Kinematics) -> np.ndarray:
        idx = _AXES[self.axes]
        return kin.com[list(idx)] - self.target[list(idx)]

    def compute_jacobian(self, kin: Kinematics) -> np.ndarray:
        return kin.com_jacobian[list(_AXES[self.axes])]

    def asked_step(self, error: np.ndarray) -> np.ndarray:
        return clamp_norm(-self.gain * error, self.max_step)
