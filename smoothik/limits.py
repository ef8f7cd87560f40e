"""Joint limits as bounds on ``x = Δq`` for every level of the hierarchy."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smoothik.errors import InvalidInput
from smoothik.robot import Robot


@dataclass(frozen=True)
class JointLimits:
    """Bounds ``lower ≤ Δq ≤ upper`` that keep ``integrate(q, Δq)`` within the joint limits.

    Built once per robot (the index arrays), evaluated per update by :meth:`bounds`.  For each
    one-degree-of-freedom joint with finite limits ``[lo, hi]``, ``Δq`` is bounded by
    ``[lo − q, hi − q]`` (exact: integration is addition for these joints).  ``max_step`` [rad
    or m per update] additionally bounds every tangent component, floating base included; it
    is the per-update velocity bound (``velocity · dt``).  A joint found outside its limits is
    brought back, at most ``max_step`` per update.  A joint whose limits are equal is locked at
    that value, as the URDF says — except ``0 == 0``, which urdfdom writes for a ``<limit>``
    tag without ``lower``/``upper`` and which is read as "no position limits" (the loader
    rejects ``lower > upper``).
    """

    idx_q: np.ndarray
    idx_v: np.ndarray
    lower_q: np.ndarray
    upper_q: np.ndarray
    max_step: np.ndarray  # (nv,), inf where unbounded

    @classmethod
    def from_robot(
        cls, robot: Robot, max_step: float | np.ndarray | None = None, dt: float | None = None
    ) -> JointLimits:
        """Limits of ``robot``; ``dt`` [s] turns the URDF velocity limits into step bounds."""
        model = robot.model
        iq, iv = [], []
        for jid in range(1, model.njoints):
            joint = model.joints[jid]
            if joint.nq == 1 and joint.nv == 1:
                i = joint.idx_q
                if (
                    np.isfinite(robot.lower_limits[i])
                    and np.isfinite(robot.upper_limits[i])
                    and robot.lower_limits[i] <= robot.upper_limits[i]
                    # 0 == 0 is urdfdom's fill-in for a <limit> without lower/upper (common on
                    # wheels and continuous-like knees): no limits, not a locked joint.
                    and not robot.lower_limits[i] == robot.upper_limits[i] == 0.0
                ):
                    iq.append(i)
                    iv.append(joint.idx_v)
        step = np.full(robot.nv, np.inf)
        if max_step is not None:
            ms = np.broadcast_to(np.asarray(max_step, dtype=float), (robot.nv,))
            if not np.all(ms > 0):
                raise InvalidInput("max_joint_step", max_step, "positive numbers (rad per update)")
            step = np.minimum(step, ms)
        if dt is not None:
            if not (np.isfinite(dt) and dt > 0):
                raise InvalidInput("dt", dt, "a positive duration in seconds")
            vel = np.asarray(model.velocityLimit, dtype=float)
            vel = np.where((vel > 0) & np.isfinite(vel) & (vel < 1e10), vel, np.inf)
            step = np.minimum(step, vel * dt)
        q_iq = np.array(iq, dtype=int)
        return cls(
            q_iq,
            np.array(iv, dtype=int),
            robot.lower_limits[q_iq].copy(),
            robot.upper_limits[q_iq].copy(),
            step,
        )

    def bounds(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` on ``Δq`` at ``q`` (size nv each)."""
        lower = -self.max_step.copy()
        upper = self.max_step.copy()
        qi = q[self.idx_q]
        lo = self.lower_q - qi
        hi = self.upper_q - qi
        cap = self.max_step[self.idx_v]
        # Outside its limits, a joint may only move back toward them (and at most ``cap``).
        lower[self.idx_v] = np.clip(np.maximum(lo, -cap), None, np.minimum(hi, cap))
        upper[self.idx_v] = np.maximum(np.minimum(hi, cap), lower[self.idx_v])
        return lower, upper

    def violation(self, q: np.ndarray) -> float:
        """Largest excursion of ``q`` beyond the limits [rad or m]; 0 when inside."""
        qi = q[self.idx_q]
        return float(
            max(0.0, np.max(self.lower_q - qi, initial=0.0), np.max(qi - self.upper_q, initial=0.0))
        )
