"""The choices of :class:`smoothik.IK`, grouped: how to avoid, what to guard, how to solve.

Each group is a small frozen dataclass validated once, when it is built, so an update never
re-checks them::

    ik = sik.IK(robot, mode="progressive", max_joint_step=0.05,
                avoidance=sik.Avoidance(viscosity="smoothstep", promoted_rows="normal"),
                safeguards=sik.Safeguards(on_failure="keep"),
                solver=sik.SolverOptions(qp_solver=("daqp", "proxsuite")))

Where to change the method (docs/design.md):

* the viscosity law ``η(d, D)``: :mod:`smoothik.viscosity` (``Avoidance.viscosity`` takes a
  name or any callable);
* the overlap rule of several zones: :func:`smoothik.correction.correct`
  (``Avoidance.overlap``);
* the promotion policy (which promoted observer goes to which level):
  :mod:`smoothik.promotion` (``Avoidance.promotion`` takes a name or any callable).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from smoothik.core import CORES
from smoothik.correction import OverlapRule, check_overlap
from smoothik.errors import InvalidInput, UnknownName
from smoothik.observers import OBSERVER_MOTIONS
from smoothik.promotion import PROMOTED_ROWS, PromotionPolicy, get_policy
from smoothik.viscosity import ViscosityLaw, get_law

__all__ = ["Avoidance", "Safeguards", "SolverOptions"]

ON_FAILURE = ("raise", "keep")
OUTSIDE_LIMITS = ("raise", "recover")


@dataclass(frozen=True)
class Avoidance:
    """How effectors and observers avoid the obstacles: the paper's choices.

    Attributes:
        viscosity: the law ``η(d, D)`` of the smooth zone, by name (``"linear"``,
            ``"smoothstep"``, see :data:`smoothik.viscosity.LAWS`) or a callable.
        overlap: how overlapping zones combine in the corrections: ``"bounded"`` (the
            viscosity-weighted average, then projected so that it leaves every obstacle and
            approaches none more than asked) or ``"paper"`` (the weighted average alone); see
            :func:`smoothik.correction.correct`.
        observer_motion: ``"jacobian"`` (an observer moves by ``J_obs Δθ₁``) or ``"exact"``
            (the kinematics of ``q ⊕ Δθ₁``), docs/design.md §4.3.
        promotion: ``"paper"`` (hard colliders in one level, then one level per smooth
            collider, the closest highest), ``"single-level"``, or a policy callable (see
            :mod:`smoothik.promotion`).
        promoted_rows: ``"position"`` (the paper: a promoted observer asks its whole corrected
            displacement) or ``"normal"`` (only its normal component, leaving the tangential
            motion to the levels below; see :func:`smoothik.promotion.promoted_levels`).
    """

    viscosity: str | ViscosityLaw = "linear"
    overlap: OverlapRule = "bounded"
    observer_motion: str = "jacobian"
    promotion: str | PromotionPolicy = "paper"
    promoted_rows: str = "position"
    #: The viscosity law as a callable (resolved from ``viscosity`` once).
    law: ViscosityLaw = field(init=False, repr=False, compare=False)
    #: The promotion policy as a callable (resolved from ``promotion`` once).
    policy: PromotionPolicy = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_overlap(self.overlap)
        if self.observer_motion not in OBSERVER_MOTIONS:
            raise UnknownName("observer_motion", self.observer_motion, OBSERVER_MOTIONS)
        if self.promoted_rows not in PROMOTED_ROWS:
            raise UnknownName("promoted_rows", self.promoted_rows, PROMOTED_ROWS)
        object.__setattr__(self, "law", get_law(self.viscosity))
        object.__setattr__(self, "policy", get_policy(self.promotion))


@dataclass(frozen=True)
class Safeguards:
    """What an update does beyond the paper to stay safe, and when it cannot.

    Attributes:
        guard: in ``hard`` and ``progressive`` modes, keep the linearised non-penetration rows
            of the close pairs as constraints of both passes, and shorten a step whose real
            (second-order) motion would still take an observer into an obstacle
            (:mod:`smoothik.guard`). Without it, about 40 % of random chain runs penetrated
            an obstacle by more than 1 mm. ``False`` is the paper's method alone.
        refine_top_level: after integrating, correct the second-order error of the highest
            user level (feet fixed, say) with one Newton step within the joint bounds
            (:mod:`smoothik.refine`): without it a "fixed" foot drifts by ``O(|Δq|²)`` per
            update.
        outside_limits: an input ``q`` with joints beyond their limits: ``"raise"``
            :class:`~smoothik.errors.OutsideLimits`, or ``"recover"``: bring them back as fast
            as the step bounds allow (named in :attr:`StepResult.outside_limits`).
        on_failure: when no solver reaches a checked answer: ``"raise"`` the
            :class:`~smoothik.errors.SolverError`, or ``"keep"`` the input configuration and
            flag the :class:`StepResult` (``ok=False``).
    """

    guard: bool = True
    refine_top_level: bool = True
    outside_limits: str = "raise"
    on_failure: str = "raise"

    def __post_init__(self) -> None:
        for name in ("guard", "refine_top_level"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidInput(name, getattr(self, name), "True or False")
        if self.outside_limits not in OUTSIDE_LIMITS:
            raise UnknownName("outside_limits", self.outside_limits, OUTSIDE_LIMITS)
        if self.on_failure not in ON_FAILURE:
            raise UnknownName("on_failure", self.on_failure, ON_FAILURE)

    @classmethod
    def paper(cls) -> Safeguards:
        """The paper's method alone: no guard rows, no step shortening, no refinement."""
        return cls(guard=False, refine_top_level=False)


@dataclass(frozen=True)
class SolverOptions:
    """How the levels are solved (see :class:`smoothik.hierarchy.HierarchySolver`).

    Attributes:
        qp_solver: QP solvers of a bounded level, in order, each answer checked:
            ``("proxsuite", "daqp")`` (the design card's order) or ``("daqp", "proxsuite")``
            (daqp first: faster, same answers).
        eps_abs: absolute accuracy of every level QP [unit of Δq].
        core: ``"compiled"`` (default) or ``"python"``, see :mod:`smoothik.core`; None takes
            ``SMOOTHIK_CORE`` or the compiled one when built.
    """

    qp_solver: Sequence[str] = ("proxsuite", "daqp")
    eps_abs: float = 1e-9
    core: str | None = None

    def __post_init__(self) -> None:
        from smoothik.hierarchy import QP_SOLVERS

        order = (self.qp_solver,) if isinstance(self.qp_solver, str) else tuple(self.qp_solver)
        if (not order or len(set(order)) != len(order)
                or any(name not in QP_SOLVERS for name in order)):
            raise InvalidInput("qp_solver", self.qp_solver,
                               f"distinct names among {', '.join(map(repr, QP_SOLVERS))}")
        object.__setattr__(self, "qp_solver", order)
        eps = self.eps_abs
        if isinstance(eps, bool) or not isinstance(eps, int | float) or not (
                math.isfinite(eps) and eps > 0):
            raise InvalidInput("eps_abs", eps, "a finite number > 0")
        if self.core is not None and self.core not in CORES:
            raise UnknownName("core", self.core, CORES)
