"""Joint limits as bounds on ``x = Δq`` for every level of the hierarchy."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smoothik import core as _core_switch
from smoothik.errors import InvalidInput
from smoothik.robot import Robot


@dataclass(frozen=True)
class JointLimits:
    """Bounds ``lower ≤ Δq ≤ upper`` that keep ``integrate(q, Δq)`` within the joint limits.

    Built once per robot (the index arrays), evaluated per update by :meth:`bounds`.  For each
    one-degree-of-freedom joint with finite limits ``[lo, hi]``, ``Δq`` is bounded by
    ``[lo − q, hi − q]`` (exact: integration is addition for these joints).  ``max_step`` [rad
    or m per update] additionally bounds every tangent component, floating base included; it
    is the per-update velocity bound (``velocity · dt``).  A joint found outside its limits may
    only move back toward them, as fast as ``max_step`` allows and never faster (without a step
    bound: back within its limits in one update); :meth:`outside` names such joints (``IK``
    raises :class:`~smoothik.errors.OutsideLimits` by default).  A joint whose limits are equal
    is locked at that value, as the URDF says — except ``0 == 0``, which urdfdom writes for a
    ``<limit>`` tag without ``lower``/``upper`` and which is read as "no position limits" (the
    loader rejects ``lower > upper``).
    """

    idx_q: np.ndarray
    idx_v: np.ndarray
    lower_q: np.ndarray
    upper_q: np.ndarray
    max_step: np.ndarray  # (nv,), inf where unbounded
    names: tuple[str, ...] = ()  # joint name of each idx_q entry

    @classmethod
    def from_robot(
        cls, robot: Robot, max_step: float | np.ndarray | None = None, dt: float | None = None
    ) -> JointLimits:
        """Limits of ``robot``; ``dt`` [s] turns the URDF velocity limits into step bounds."""
        model = robot.model
        iq, iv, names = [], [], []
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
                    names.append(str(model.names[jid]))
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
            tuple(names),
        )

    def bounds(self, q: np.ndarray, core: str = "python") -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)`` on ``Δq`` at ``q`` (size nv each) [rad or m].

        ``core="compiled"`` (a resolved core name, :mod:`smoothik.core`) computes them in one
        call (:meth:`bounds_and_outside`), the same values bit for bit.
        """
        if core == "compiled":
            lower, upper, _ = self.bounds_and_outside(q, 0.0)
            return lower, upper
        lower = -self.max_step.copy()
        upper = self.max_step.copy()
        qi = q[self.idx_q]
        lo = self.lower_q - qi
        hi = self.upper_q - qi
        cap = self.max_step[self.idx_v]
        # Inside: [max(lo, -cap), min(hi, cap)].  Outside, farther than one step: exactly one
        # step back ([-cap, -cap] above the upper limit, [cap, cap] below the lower one).
        lower[self.idx_v] = np.minimum(np.maximum(lo, -cap), cap)
        upper[self.idx_v] = np.maximum(np.minimum(hi, cap), -cap)
        return lower, upper

    def bounds_and_outside(self, q: np.ndarray,
                           tol: float) -> tuple[np.ndarray, np.ndarray, int]:
        """:meth:`bounds` by the compiled core (:func:`smoothik._core.joint_bounds`, the same
        arithmetic) and the number of joints of ``q`` beyond their limits by more than ``tol``
        [rad or m]: one call where an update used ten NumPy calls."""
        return _core_switch.extension().joint_bounds(q, self.idx_q, self.idx_v, self.lower_q,
                                                     self.upper_q, self.max_step, float(tol))

    def outside_v(self, q: np.ndarray) -> np.ndarray:
        """Velocity indices of the joints of ``q`` beyond their limits."""
        qi = q[self.idx_q]
        return self.idx_v[(qi < self.lower_q) | (qi > self.upper_q)]

    def outside(self, q: np.ndarray, tol: float = 0.0) -> list[tuple[str, float, float, float]]:
        """``(name, value, lower, upper)`` of every joint of ``q`` beyond its limits by more
        than ``tol`` [rad or m]."""
        qi = q[self.idx_q]
        bad = np.flatnonzero((qi < self.lower_q - tol) | (qi > self.upper_q + tol))
        return [(self.names[j] if self.names else f"q[{int(self.idx_q[j])}]", float(qi[j]),
                 float(self.lower_q[j]), float(self.upper_q[j])) for j in bad]

    def violation(self, q: np.ndarray) -> float:
        """Largest excursion of ``q`` beyond the limits [rad or m]; 0 when inside."""
        qi = q[self.idx_q]
        return float(
            max(0.0, np.max(self.lower_q - qi, initial=0.0), np.max(qi - self.upper_q, initial=0.0))
        )
