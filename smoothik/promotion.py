"""Promotion: colliding observers become high-priority position effectors (docs/design.md §4.4).

An observer whose motion under the first solution would enter an obstacle's smooth zone (or
the obstacle itself) is *promoted*, for this update only, to a position effector that asks for
its corrected displacement.  A *policy* decides the priority levels of the promoted effectors;
it is a plain function from the promotions to groups (levels, highest first), all placed above
the user's levels.  New policies are new functions in :data:`POLICIES`.
"""

from __future__ import annotations

import operator
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from smoothik import core as _core_switch
from smoothik.context import UpdateContext
from smoothik.correction import STATES, OverlapRule, correct_checked, correct_on, law_code
from smoothik.errors import InvalidInput, UnknownName
from smoothik.geometry import ObstacleBatch
from smoothik.observers import (
    Observer,
    ObserverMotion,
    ObserverSet,
    ObserverState,
    anchor_jacobian,
    observer_motion,
)
from smoothik.problem import HierarchyProblem, LevelRows
from smoothik.records import frozen_record
from smoothik.robot import Kinematics
from smoothik.selfcollision import SelfPass, SelfPromotion
from smoothik.viscosity import ViscosityLaw

if TYPE_CHECKING:
    from smoothik.options import Avoidance


@dataclass(frozen=True)
class Promotion:
    """One observer promoted to a position effector for the second pass.

    Attributes:
        observer: the observer.
        obstacle_index: index (in the update's obstacles) of the closest obstacle it would reach.
        distance: signed distance to it now [m].
        end_distance: signed distance at the end of its uncorrected displacement [m].
        state: ``"hard"`` (would end inside an obstacle) or ``"zone"`` (inside a smooth zone).
        delta: displacement [m] the first solution would give its anchor.
        corrected: the corrected displacement [m] it asks for in the second pass.
        level: index of its level in the second-pass stack (0 = highest); set by the policy.
        jacobian: (3, nv) Jacobian of its anchor point.
        normal: unit normal from the obstacle toward the observer at the end point.
    """

    observer: Observer
    obstacle_index: int
    distance: float
    end_distance: float
    state: str
    delta: np.ndarray
    corrected: np.ndarray
    level: int = -1
    jacobian: np.ndarray = field(default_factory=lambda: np.zeros((3, 0)), repr=False)
    normal: np.ndarray = field(default_factory=lambda: np.zeros(3), repr=False)


PromotionPolicy = Callable[[Sequence[Promotion]], list[list[Promotion]]]

_end_distance = operator.attrgetter("end_distance")


def paper(promotions: Sequence[Promotion]) -> list[list[Promotion]]:
    """The paper's policy: hard-colliding observers in one level above all others, then one
    level per smooth-colliding observer, sorted by distance — the closest highest."""
    hard = [p for p in promotions if p.state == "hard"]
    # attrgetter: the key read in C, not by a Python call per promotion.
    smooth = sorted([p for p in promotions if p.state != "hard"], key=_end_distance)
    return ([hard] if hard else []) + [[p] for p in smooth]


def single_level(promotions: Sequence[Promotion]) -> list[list[Promotion]]:
    """Hard-colliding observers in one level, every smooth-colliding one in one shared level
    below it (fewer levels: cheaper, but smooth effectors then trade off against each other)."""
    hard = [p for p in promotions if p.state == "hard"]
    smooth = [p for p in promotions if p.state != "hard"]
    return [g for g in (hard, smooth) if g]


POLICIES: dict[str, PromotionPolicy] = {"paper": paper, "single-level": single_level}


def get_policy(policy: str | PromotionPolicy) -> PromotionPolicy:
    """A policy by name (``"paper"``, ``"single-level"``) or a callable used as is."""
    if callable(policy):
        return policy
    try:
        return POLICIES[policy]
    except KeyError:
        raise UnknownName("promotion", policy, tuple(POLICIES)) from None


PROMOTED_ROWS = ("position", "normal")


def promoted_levels(
    groups: list[list[Promotion]], rows: str = "position"
) -> tuple[list[LevelRows], list[Promotion]]:
    """The levels of the promoted groups, and the promotions with their level set.

    ``rows="position"`` (the paper): each promoted observer is a 3-D position effector asking
    its corrected displacement, tangential part included.  ``rows="normal"``: only its normal
    component ``nᵀ J Δq = nᵀ Δc`` is asked, leaving the tangential motion to the levels below
    (measured: keeps the feet fixed in pick-a-book, where pinning pass 1's tangential motion
    above the feet made them slide; but lets the chain creep closer in chain-sphere).
    """
    if rows not in PROMOTED_ROWS:
        raise UnknownName("promoted_rows", rows, PROMOTED_ROWS)
    blocks = []
    placed = []
    for level, group in enumerate(groups):
        if len(group) == 1:  # the paper's smooth levels: one observer each, no stacking
            (p,) = group
            if rows == "position":
                A, b = p.jacobian.copy(), p.corrected.copy()
            else:
                A, b = (p.normal @ p.jacobian).reshape(1, -1), np.array([p.normal @ p.corrected])
        elif rows == "position":
            A = np.vstack([p.jacobian for p in group])
            b = np.concatenate([p.corrected for p in group])
        else:
            A = np.vstack([p.normal @ p.jacobian for p in group])
            b = np.array([p.normal @ p.corrected for p in group])
        blocks.append(frozen_record(LevelRows, {"A": A, "b": b, "w": 1.0}))
        placed += [_at_level(p, level) for p in group]
    return blocks, placed


def _at_level(promotion: Promotion, level: int) -> Promotion:
    """``dataclasses.replace(promotion, level=level)`` without its field-by-field re-init (a
    fifth of pass 2's Python time on pick-a-book): the same fields, ``level`` set."""
    return frozen_record(Promotion, {**promotion.__dict__, "level": level})


def find_promotions(
    oset: ObserverSet,
    kin: Kinematics,
    state: ObserverState,
    motion: ObserverMotion,
    obstacles: ObstacleBatch,
    law: ViscosityLaw,
    hard_only: bool,
    obstacle_motion: np.ndarray | None = None,
    start_distances: np.ndarray | None = None,
    overlap: OverlapRule = "bounded",
) -> list[Promotion]:
    """Observers whose displacement would enter a zone (or an obstacle), with their correction.

    Each observer's anchor displacement toward its closest obstacle (smallest end distance) is
    corrected against every obstacle (docs/design.md §3).  Observers ending outside every zone
    (outside every obstacle in ``hard_only`` mode), or inside a zone but moving away, are not
    promoted;
    an observer that would end inside an obstacle always is.

    ``obstacles`` are where they will be at the end of the update.  With ``obstacle_motion``
    ((K, 3) displacement of each obstacle over the update [m]) and ``start_distances`` ((N, K)
    distances at the start of the update, to the obstacles where they were), the correction
    works on the anchor's motion *relative to* its closest obstacle, ``Δ − Δo``, and the
    promoted observer asks ``Δ'rel + Δo``: an obstacle coming onto a resting observer pushes it
    — inside the zone by the fraction η of the obstacle's normal motion, the whole of it at the
    surface.  (Relative to the closest obstacle only: with several obstacles moving
    differently, the others are corrected in that obstacle's frame.)

    The promoted point is the anchor facing the closest obstacle ``k``; for a capsule or a
    cylinder (whose anchor differs per obstacle) it is corrected with *that point's* distances
    and normals to every other obstacle, not with those of the anchors facing them.
    ``overlap`` is the overlap rule of :func:`smoothik.correction.correct`.
    """
    if not len(oset) or not len(obstacles):
        return []
    moved = _moved(obstacle_motion, start_distances)
    zones = obstacles.zones
    d_end = motion.end_distances
    rel = motion.displacement - obstacle_motion[None, :, :] if moved else motion.displacement  # type: ignore[index]
    d_start = start_distances if (moved and start_distances is not None) else state.distances
    # Cheap vectorised screen: an observer can only be promoted if it ends inside some
    # obstacle (whatever its motion: a moving obstacle may come onto a resting observer), or
    # inside some zone while moving toward it.
    approach = np.einsum("nkj,nkj->nk", motion.end_normals, rel) < 0.0
    inside = d_end < 0.0
    entering = inside if hard_only else inside | (approach & (d_end < zones))
    candidates = np.flatnonzero(np.any(entering, axis=1))
    promotions = []
    for i in candidates:
        k = int(np.argmin(d_end[i]))
        delta = motion.displacement[i, k]
        if oset.is_sphere[i]:
            # A sphere's anchor (its centre) is the same point for every obstacle.
            start_i, end_i, normals_i = d_start[i], d_end[i], motion.end_normals[i]
        else:
            start_i, end_i, normals_i = _anchor_distances(
                state, motion, obstacles, int(i), k, d_start[i],
                obstacle_motion if moved else None)
        result = correct_on(
            obstacles.core,
            rel[i, k],
            start_i,
            end_i,
            normals_i,
            zones,
            law,
            hard_only=hard_only,
            overlap=overlap,
        )
        if result.state == "free":
            continue
        promotions.append(
            Promotion(
                observer=oset.observers[i],
                obstacle_index=k,
                distance=float(state.distances[i, k]),
                end_distance=float(d_end[i, k]),
                state=result.state,
                delta=delta,
                corrected=result.delta + obstacle_motion[k] if moved else result.delta,  # type: ignore[index]
                jacobian=anchor_jacobian(kin, oset, int(i), state.local_anchors[i, k]),
            normal=motion.end_normals[i, k].copy(),
            )
        )
    return promotions


def _moved(obstacle_motion: np.ndarray | None, start_distances: np.ndarray | None) -> bool:
    """Whether any obstacle moved over the update (then the start distances are needed)."""
    moved = obstacle_motion is not None and bool(np.any(obstacle_motion))
    if moved and start_distances is None:
        # Without them the start distances would be to the obstacles where they end.
        raise InvalidInput("start_distances", None, "the (N, K) distances to the obstacles "
                           "where they were, whenever obstacle_motion is given")
    return moved


def find_promotions_compiled(
    oset: ObserverSet,
    kin: Kinematics,
    state: ObserverState,
    dq: np.ndarray,
    obstacles: ObstacleBatch,
    law: ViscosityLaw,
    hard_only: bool,
    obstacle_motion: np.ndarray | None = None,
    start_distances: np.ndarray | None = None,
    overlap: OverlapRule = "bounded",
) -> list[Promotion]:
    """:func:`find_promotions` of :func:`observer_motion` ``"jacobian"`` under ``dq`` in one
    call into the compiled core (:func:`smoothik._core.observer_promotions`: the anchors'
    motion, the screen, the corrections and the anchors' Jacobians), to rounding of the
    reference's answer; a candidate whose average needs the bounded rule's projection is
    corrected by the reference.

    ``obstacles`` must run on the compiled core (``obstacles.native_kernel``) and ``law`` be
    a built-in one (:func:`compiled_promotions_apply`).
    """
    code = law_code(law, hard_only)
    if obstacles.native_kernel is None or code is None:
        raise InvalidInput("obstacles, law", (obstacles.core, law),
                           "obstacles on the compiled core and a built-in viscosity law")
    if not len(oset) or not len(obstacles):
        return []
    moved = _moved(obstacle_motion, start_distances)
    out = _core_switch.extension().observer_promotions(
        obstacles.native_kernel, kin.data.J, oset.support, dq, state.anchors, state.distances,
        state.normals, oset.is_sphere, oset.radii, obstacles.zones, code, hard_only,
        overlap == "paper", obstacle_motion if moved else None,
        start_distances if moved else None)
    if out is None:
        return []
    index, closest, states, delta, rel, start, end, normals, corrected, jacobian = out
    promotions = []
    for c, outcome in enumerate(states.tolist()):
        if outcome == 0:  # moving away inside its zone: free
            continue
        i, k = int(index[c]), int(closest[c])
        if outcome < 0:  # the bounded rule's projection: the reference corrects this one
            result = correct_checked(rel[c], start[c], end[c], normals[c], obstacles.zones,
                                     law, hard_only=hard_only, overlap=overlap)
            if result.state == "free":
                continue
            kind, asked = result.state, result.delta
        else:
            kind, asked = STATES[outcome], corrected[c]
        promotions.append(frozen_record(Promotion, {
            "observer": oset.observers[i], "obstacle_index": k,
            "distance": float(state.distances[i, k]), "end_distance": float(end[c, k]),
            "state": kind, "delta": delta[c],
            "corrected": asked + obstacle_motion[k] if moved else asked,  # type: ignore[index]
            "level": -1, "jacobian": jacobian[c], "normal": normals[c, k]}))
    return promotions


def _anchor_distances(
    state: ObserverState,
    motion: ObserverMotion,
    obstacles: ObstacleBatch,
    i: int,
    k: int,
    pair_start: np.ndarray,
    obstacle_motion: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start distances (K,), end distances (K,) and end normals (K, 3) of observer ``i``'s
    anchor facing obstacle ``k``, to every obstacle [m].

    Obstacle ``k`` keeps the pair's own measure (the observer's distance to it); the others are
    measured from that same anchor point, before and after its displacement.  With moving
    obstacles the start distance to ``j`` is taken to ``j`` where it was, i.e. from the point
    shifted by ``j``'s motion to ``j`` where it is.
    """
    start_point = state.anchors[i, k]
    end_d, end_n = obstacles.sphere_distances((start_point + motion.displacement[i, k])[None])
    if obstacle_motion is None:
        start_d = obstacles.sphere_distances(start_point[None])[0][0]
    else:
        start_d = np.diagonal(obstacles.sphere_distances(start_point[None] + obstacle_motion)[0])
    start_d, end_d, end_n = start_d.copy(), end_d[0], end_n[0]
    start_d[k] = pair_start[k]
    end_d[k] = motion.end_distances[i, k]
    end_n[k] = motion.end_normals[i, k]
    return start_d, end_d, end_n


def compiled_promotions_apply(obstacles: ObstacleBatch, avoidance: Avoidance,
                              hard_only: bool) -> bool:
    """Whether the compiled core finds the promotions (:func:`find_promotions_compiled`): the
    obstacles run on it, the anchors move by their Jacobians, the law is a built-in one."""
    return (obstacles.native_kernel is not None and avoidance.observer_motion == "jacobian"
            and law_code(avoidance.law, hard_only) is not None)


def promotions_after(ctx: UpdateContext, dq: np.ndarray, avoidance: Avoidance
                     ) -> tuple[list[Promotion], list[SelfPromotion]]:
    """The observers (and self-collision pairs) that pass 1's step ``dq`` would take into a
    zone or an obstacle, with their corrected displacements (docs/design.md §4.3–4.4)."""
    promoted: list[Promotion] = []
    if ctx.avoids_obstacles and compiled_promotions_apply(ctx.obstacles, avoidance,
                                                          ctx.hard_only):
        promoted = find_promotions_compiled(
            ctx.observers, ctx.kin, ctx.state, dq, ctx.obstacles, avoidance.law, ctx.hard_only,
            ctx.obstacle_motion, ctx.start_distances, avoidance.overlap)
    elif ctx.avoids_obstacles:
        motion = observer_motion(ctx.observers, ctx.kin, ctx.state, ctx.obstacles, dq,
                                 avoidance.observer_motion)
        promoted = find_promotions(ctx.observers, ctx.kin, ctx.state, motion, ctx.obstacles,
                                   avoidance.law, ctx.hard_only, ctx.obstacle_motion,
                                   ctx.start_distances, avoidance.overlap)
    self_promoted: list[SelfPromotion] = []
    if ctx.avoids_itself and ctx.self_pass is not None:
        self_promoted = ctx.self_pass.promotions(dq, avoidance.law, ctx.hard_only)
    return promoted, self_promoted


@dataclass(frozen=True)
class SecondPass:
    """The problem of pass 2 and where everything sits in it.

    Attributes:
        problem: pass 1's problem with the promoted levels above the user's.
        promoted: the promoted observers, their ``level`` set by the policy.
        user_levels: index of each user level in ``problem.levels``.
    """

    problem: HierarchyProblem
    promoted: tuple[Promotion, ...]
    user_levels: tuple[int, ...]


def second_pass(first: HierarchyProblem, promotions: Sequence[Promotion],
                self_promotions: Sequence[SelfPromotion], avoidance: Avoidance,
                self_below_levels: int = 0) -> SecondPass:
    """Pass 2's problem: the promoted observers' levels (the policy's groups, highest first),
    then the user's — with the self-collision pairs' levels below the first
    ``self_below_levels`` user levels (0: above them all; see
    :class:`~smoothik.SelfCollision`)."""
    promoted, placed = promoted_levels(avoidance.policy(list(promotions)),
                                       avoidance.promoted_rows)
    self_levels = SelfPass.levels(self_promotions, avoidance.promoted_rows)
    user = first.levels
    keep = min(self_below_levels, len(user))
    levels = (*promoted, *user[:keep], *self_levels, *user[keep:])
    above, between = len(promoted), len(self_levels)
    user_levels = (*range(above, above + keep),
                   *range(above + keep + between, above + between + len(user)))
    problem = frozen_record(HierarchyProblem, {  # dataclasses.replace, without its lookups
        "levels": levels, "lower": first.lower, "upper": first.upper, "damping": first.damping,
        "inequalities": first.inequalities})
    return frozen_record(SecondPass, {"problem": problem, "promoted": tuple(placed),
                                      "user_levels": user_levels})
