"""Progressive directional viscosity: correcting a desired displacement (docs/design.md §3).

For a point ``p`` with desired displacement ``Δ`` [m] and obstacles ``k = 0..K−1`` of zone
thickness ``D_k`` [m], let ``d0_k`` be the signed distance [m] of ``p``, ``d'_k`` that of the end
point ``p' = p + Δ``, ``n_k`` the unit normal at ``p'`` (from the obstacle toward the point),
``Δn = n_k·Δ`` the normal part and ``Δt = Δ − Δn n_k`` the tangential part.  Per obstacle:

* hard collision, ``d'_k < 0`` (the end point is inside the obstacle): the end point is pushed
  onto the surface along the repulsive direction, ``Δc_k = Δ − d'_k n_k``, ``η_k = 1``;
* moving away (``Δn ≥ 0``) or ending outside the zone (``d'_k ≥ D_k``): no correction from ``k``;
* ending inside the zone (``0 ≤ d'_k < D_k``) while approaching (``Δn < 0``):
  ``η_k = law(d'_k, D_k)`` and only the part ``Δn_in`` of ``Δn`` that lies inside the zone is
  damped, ``Δc_k = Δt + (Δn_out + (1 − η_k) Δn_in) n_k = Δ − η_k Δn_in n_k``.  When ``p``
  started inside the zone (``d0_k < D_k``), ``Δn_out = 0`` and ``Δn_in = Δn``, i.e.
  ``Δc_k = Δt + (1 − η_k) Δn n_k``.  Partial entry (``d0_k ≥ D_k``): ``Δn_out =
  max(Δn, −(d0_k − D_k))`` is the part that brings ``p`` to the zone border, kept as asked.

Several acting obstacles (``η_k > 0``) are combined by the viscosity-weighted average
``Δc = Σ η_k Δc_k / Σ η_k`` (the paper's "normalized vector average").  The *overlap rule*
decides what happens next: ``overlap="paper"`` returns that average as it is (the paper's rule);
``overlap="bounded"`` (the default) applies the safety projection below to it.  Both keep the
per-obstacle rules above, including the first interpretation below (a hard push also when
moving away); only the projection distinguishes them.

Interpretation and safety beyond the paper
------------------------------------------
* The hard branch takes precedence over the "moving away" rule: a desired end point inside an
  obstacle is always pushed onto its surface, even when ``Δn ≥ 0`` (e.g. an obstacle moved onto a
  point at rest).  Without it a point engulfed by a moving obstacle would never be pushed out.
* ``overlap="bounded"``: the weighted average can undo part of a hard push, push the end point
  into another obstacle, or, since each ``Δc_k`` moves along its own normal, move it *toward*
  another obstacle whose zone holds it (a wall's push with a downward normal component, near a
  floor).  After averaging, the shift ``s = Δc − Δ`` must satisfy two kinds of bound: every
  obstacle's *linearly predicted* corrected end distance ``d'_k + n_k·s`` is at least 0 (out of
  it), and for every obstacle whose zone holds the end point (``d'_k < D_k``) the approach is
  not increased, ``n_k·Δc ≥ min(n_k·Δ, 0)`` (zones are ignored with ``hard_only``).  With one
  obstacle both hold as computed.  When one fails, ``s`` is replaced by the closest shift that
  satisfies them all (an exact projection: a 3-variable QP, solved by daqp); if none does (a
  narrow wedge), by the closest one that is out of every obstacle; if none is (a gap narrower
  than the point's sphere), the most violated obstacles are pushed out of in turn, at most
  :data:`MAX_SAFETY_PUSHES` times.  These steps do not change ``state`` or ``eta``;
  :attr:`Correction.pushes` reports the bounds they made active.  The linear model is exact for
  half-spaces and first-order for curved surfaces.

Distances, normals and displacements are in metres, world axes (LOCAL_WORLD_ALIGNED).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal, TypeAlias

import daqp
import numpy as np
from numpy.typing import ArrayLike, NDArray

from smoothik import core as _core_switch
from smoothik import viscosity
from smoothik.errors import InvalidInput, UnknownName
from smoothik.geometry import MovingObstacle, Obstacle, sphere_distances
from smoothik.geometry.checks import finite_scalar, readonly, vector3
from smoothik.viscosity import ViscosityLaw

FloatArray: TypeAlias = NDArray[np.float64]
CorrectionState: TypeAlias = Literal["free", "zone", "hard"]

MAX_SAFETY_PUSHES = 16
"""Bound on the sequential pushes of the last-resort safety step (see the module docstring)."""

SAFETY_TOLERANCE = 1e-12
"""[m] predicted penetration below which no safety projection is made (rounding noise)."""

_EYE3 = np.eye(3)
_DAQP_OPTIONS = {"primal_tol": 1e-12, "dual_tol": 1e-12}
_DAQP_OPTIMAL = 1
_PROJECTION_TOL = 1e-10  # [m] a projected shift short of a bound by more is not accepted
_MAX_PROJECTION_RATIO = 10.0  # longest accepted projection, relative to the bounds' scale

_BUILTIN_LAWS = (viscosity.linear, viscosity.smoothstep)

#: The overlap rules of :func:`correct`: ``"bounded"`` (default: the weighted average projected
#: onto "out of every obstacle, no more approach than asked") or ``"paper"`` (the average alone).
OVERLAP_RULES = ("bounded", "paper")
OverlapRule: TypeAlias = Literal["bounded", "paper"]


def check_overlap(overlap: object) -> OverlapRule:
    """``overlap`` if it names an overlap rule of :data:`OVERLAP_RULES`.

    Raises:
        UnknownName: it does not.
    """
    if overlap not in OVERLAP_RULES:
        raise UnknownName("overlap", str(overlap), OVERLAP_RULES)
    return overlap  # type: ignore[return-value]


@dataclass(frozen=True, slots=True)
class Correction:
    """The outcome of :func:`correct` (docs/design.md §3).

    Attributes:
        delta: (3,) corrected displacement [m] (read-only).
        state: ``"hard"`` if any obstacle had the end point inside it, else ``"zone"`` if any
            zone damped the displacement, else ``"free"`` (``delta`` is then the asked one).
        eta: (K,) viscosity applied per obstacle: 1 for a hard collision, ``law(d', D)`` for a
            zone, 0 where nothing was applied (read-only).
        closest: index of the acting obstacle (``eta > 0``) with the smallest end distance;
            -1 if free.
        end_distance: (K,) signed end distances ``d'`` [m] of the uncorrected end point
            (read-only copy).
        pushes: safety bounds made active after averaging (0 in the paper's cases; see the
            module docstring): active bounds of the projection, or pushes of the last resort.
    """

    delta: FloatArray
    state: CorrectionState
    eta: FloatArray
    closest: int
    end_distance: FloatArray
    pushes: int = 0


def _bad(name: str, value: object, expected: str) -> InvalidInput:
    return InvalidInput(name, value, expected)


def correct(
    delta: ArrayLike,
    start_distance: ArrayLike,
    end_distance: ArrayLike,
    end_normal: ArrayLike,
    zone: ArrayLike,
    law: ViscosityLaw = viscosity.linear,
    *,
    hard_only: bool = False,
    overlap: OverlapRule = "bounded",
) -> Correction:
    """Correct one point's desired displacement against K obstacles (docs/design.md §3).

    Vectorised over the obstacles (no Python loop over them); see the module docstring for the
    rules, the weighted average and the safety projections.

    Args:
        delta: (3,) desired displacement ``Δ`` [m].
        start_distance: (K,) signed distances ``d0`` [m] of the start point to each obstacle.
        end_distance: (K,) signed distances ``d'`` [m] of the end point ``p + Δ``.
        end_normal: (K, 3) unit normals at the end point, from each obstacle toward the point.
        zone: (K,) or scalar zone thicknesses ``D`` [m], ``> 0``.
        law: ``η(d', D)``, vectorised (default :func:`smoothik.viscosity.linear`).  Custom
            laws are checked to return values in ``[0, 1]`` where they are used.
        hard_only: apply only the hard branch (the product's ``hard`` mode): zones are
            ignored.
        overlap: how several acting obstacles combine: ``"paper"`` is exactly the
            viscosity-weighted average ``Σ η_k Δc_k / Σ η_k``; ``"bounded"`` (default)
            projects it onto the safety bounds of the module docstring when it violates them
            (with one obstacle both agree).

    Returns:
        The corrected displacement [m], its state, the viscosities and the end distances [m].

    Raises:
        InvalidInput: wrong shapes, non-finite values, ``zone ≤ 0``, or a custom law
            returning values outside ``[0, 1]``.
        UnknownName: ``overlap`` is not one of :data:`OVERLAP_RULES`.
    """
    if overlap != "bounded":
        check_overlap(overlap)
    dlt = np.asarray(delta, dtype=np.float64)
    d0 = np.asarray(start_distance, dtype=np.float64)
    d1 = np.asarray(end_distance, dtype=np.float64)
    nrm = np.asarray(end_normal, dtype=np.float64)
    dz = np.asarray(zone, dtype=np.float64)
    if dlt.shape != (3,):
        raise _bad("delta", delta, "a displacement of 3 finite numbers [m]")
    if d1.ndim != 1:
        raise _bad("end_distance", end_distance, "a vector of K signed distances [m]")
    n_obs = d1.shape[0]
    if d0.shape != (n_obs,):
        raise _bad("start_distance", start_distance, f"a vector of {n_obs} signed distances [m]")
    if nrm.shape != (n_obs, 3):
        raise _bad("end_normal", end_normal, f"an ({n_obs}, 3) array of unit normals")
    if dz.shape != (n_obs,):
        if dz.ndim != 0:
            raise _bad("zone", zone, f"a vector of {n_obs} zone thicknesses > 0 [m]")
        dz = np.full(n_obs, float(dz))

    if n_obs == 0:
        return _free(dlt, d1)
    # One cheap finiteness screen (Python floats: no numpy warnings): NaN/inf anywhere in the
    # inputs make the sum non-finite.
    if not math.isfinite(
        sum(dlt.tolist() + d0.tolist() + d1.tolist() + nrm.ravel().tolist() + dz.tolist())
    ):
        _raise_non_finite(dlt, d0, d1, nrm, dz)
    if dz[dz.argmin()] <= 0.0:
        raise _bad("zone", zone, "zone thicknesses > 0 [m]")
    return correct_checked(dlt, d0, d1, nrm, dz, law, hard_only=hard_only, overlap=overlap)


def correct_checked(
    dlt: FloatArray,
    d0: FloatArray,
    d1: FloatArray,
    nrm: FloatArray,
    dz: FloatArray,
    law: ViscosityLaw = viscosity.linear,
    *,
    hard_only: bool = False,
    overlap: OverlapRule = "bounded",
) -> Correction:
    """:func:`correct` on inputs it would accept as they are, for the update's hot path.

    ``dlt`` (3,) [m], ``d0`` and ``d1`` (K,) [m], ``nrm`` (K, 3) and ``dz`` (K,) [m]: float64
    arrays of these shapes, finite, ``dz > 0``, ``K >= 1``, ``overlap`` one of
    :data:`OVERLAP_RULES` (the IK's effectors and observers against an
    :class:`~smoothik.geometry.ObstacleBatch`: its kernels' distances and normals, its
    validated zones).  The same answer as :func:`correct`, without checking again.
    """
    n_obs = d1.shape[0]
    dn = nrm.dot(dlt)  # normal parts Δn

    # margin_k < 0 exactly when obstacle k acts: d' < 0 (hard), or d' < D while approaching.
    margin = d1 if hard_only else d1 - dz * np.less(dn, 0.0)
    if not margin[margin.argmin()] < 0.0:
        return _free(dlt, d1)

    acting = np.less(margin, 0.0)
    hard = np.less(d1, 0.0)
    if hard_only:
        eta = hard.astype(np.float64)
        # Σ η_k Δc_k / Σ η_k = Δ + shift, with Δc_k = Δ − d'_k n_k on the hard ones.
        pull = d1 * eta
    else:
        eta_law = law(d1, dz)
        if law in _BUILTIN_LAWS:  # η = 1 where d' ≤ 0, so the hard entries need no override
            eta = np.where(acting, eta_law, 0.0)
        else:
            zone_hit = acting & ~hard
            eta_law = _checked_law_output(eta_law, zone_hit, n_obs)
            eta = np.where(hard, 1.0, np.where(zone_hit, eta_law, 0.0))
            acting = np.greater(eta, 0.0)
        # Δn_in: the part of Δn (< 0) inside the zone.  Started inside (d0 < D): all of it;
        # partial entry (d0 ≥ D): Δn_in = Δn − max(Δn, −(d0 − D)) = min(0, Δn + (d0 − D)).
        dn_in = np.minimum(np.maximum(d0 - dz, 0.0) + dn, 0.0)
        # Δc_k = Δ − pull_k / η_k n_k:  pull = d' (hard, η = 1) or η² Δn_in (zone).
        pull = np.where(hard, d1, (eta * eta) * dn_in)
    weight = sum(eta.tolist())
    if weight <= 0.0:  # a custom law gave η = 0 for every zone entry
        return _free(dlt, d1)
    shift = pull.dot(nrm) * (-1.0 / weight)
    state: CorrectionState = "hard" if d1[d1.argmin()] < 0.0 else "zone"
    closest = int(np.where(acting, d1, np.inf).argmin())
    if overlap == "paper":
        return Correction(readonly(dlt + shift), state, readonly(eta), closest,
                          readonly(d1.copy()))

    # Safety beyond the paper: the shift must keep n_k·shift ≥ bound_k for every obstacle.
    # -d'_k: out of every obstacle (linearly predicted); and, for the zones that hold the end
    # point, -max(Δn_k, 0): no more approach toward k than asked (an average of several
    # corrections, each along its own normal, can push toward another obstacle).
    out_bound = -d1
    if hard_only:
        bound = out_bound
    else:
        bound = np.where(np.less(d1, dz), np.maximum(out_bound, np.minimum(-dn, 0.0)), out_bound)
    pushes = 0
    if (nrm.dot(shift) - bound).min() < -SAFETY_TOLERANCE:
        shift, pushes = _safe_shift(shift, nrm, bound, out_bound)
    return Correction(
        readonly(dlt + shift), state, readonly(eta), closest, readonly(d1.copy()), pushes
    )


_LAW_CODES: dict[object, int] = {viscosity.linear: 0, viscosity.smoothstep: 1}  # correction.hpp
#: The compiled core's correction states, by code (0 free, 1 zone, 2 hard; correction.hpp).
STATES: tuple[CorrectionState, ...] = ("free", "zone", "hard")


def law_code(law: ViscosityLaw, hard_only: bool) -> int | None:
    """The compiled core's code of a built-in viscosity law (0 linear, 1 smoothstep), or None
    for a custom law (corrected by the reference).  ``hard_only`` corrections use no law."""
    return 0 if hard_only else _LAW_CODES.get(law)


def correct_on(
    core: str,
    dlt: FloatArray,
    d0: FloatArray,
    d1: FloatArray,
    nrm: FloatArray,
    dz: FloatArray,
    law: ViscosityLaw = viscosity.linear,
    *,
    hard_only: bool = False,
    overlap: OverlapRule = "bounded",
) -> Correction:
    """:func:`correct_checked` (same inputs) by ``core``: ``"compiled"`` corrects the point in
    one call into the compiled core (:func:`smoothik._core.correct_point`) for the built-in
    laws, to rounding of the reference's answer; a custom law, or an average that needs the
    bounded rule's projection, goes to :func:`correct_checked`."""
    code = law_code(law, hard_only)
    if core == "compiled" and code is not None:
        out = _core_switch.extension().correct_point(dlt, d0, d1, nrm, dz, code, hard_only,
                                                     overlap == "paper")
        if out is not None:
            state, delta, eta, closest = out
            return Correction(readonly(delta), STATES[state], readonly(eta), closest,
                              readonly(d1.copy()))
    return correct_checked(dlt, d0, d1, nrm, dz, law, hard_only=hard_only, overlap=overlap)


def _project(shift: FloatArray, nrm: FloatArray, bound: FloatArray
             ) -> tuple[FloatArray, int] | None:
    """The shift closest to ``shift`` with ``nrm @ s ≥ bound`` (exact: daqp on a 3-variable
    QP) and its number of active bounds; None when no shift satisfies every bound."""
    k = bound.shape[0]
    # daqp's binding refuses read-only buffers: a caller's frozen normals would raise below
    # and silently leave the exact projection to the pushes (1 117 of 3 000 random corners).
    nrm_c = np.require(nrm, np.float64, ("C", "W"))
    try:
        x, _, flag, info = daqp.solve(_EYE3, -shift, nrm_c, np.full(k, np.inf), bound,
                                      np.zeros(k, dtype=np.intc), **_DAQP_OPTIONS)
    except Exception:  # noqa: BLE001 - a failed projection falls back to the pushes
        return None
    if flag != _DAQP_OPTIMAL:
        return None
    s = np.asarray(x, dtype=np.float64)
    if (nrm.dot(s) - bound).min() < -_PROJECTION_TOL:
        return None
    # Nearly opposite normals with a small tilt admit "solutions" metres away along the tilt:
    # not a correction.  Any bound satisfiable within a box of half-width max|bound| gives a
    # projection shorter than the cap (the closest point is within |shift| + √3 max|bound|).
    scale = float(np.abs(bound).max()) + math.sqrt(float(shift.dot(shift)))
    if math.sqrt(float(s.dot(s))) > _MAX_PROJECTION_RATIO * scale:
        return None
    return s, int(np.count_nonzero(np.asarray(info["lam"])))


def _safe_shift(shift: FloatArray, nrm: FloatArray, bound: FloatArray, out_bound: FloatArray
                ) -> tuple[FloatArray, int]:
    """Restore the safety bounds after averaging; staying out of every obstacle comes first."""
    projected = _project(shift, nrm, bound)
    if projected is None and bound is not out_bound:
        # The no-more-approach bounds conflict with staying out (a narrow wedge): keep out.
        projected = _project(shift, nrm, out_bound)
    if projected is not None:
        return projected
    # No shift is out of every obstacle (a gap narrower than the point's sphere): push out of
    # the most violated ones in turn, as far as MAX_SAFETY_PUSHES allows.
    slack = nrm.dot(shift) - out_bound
    pushes = 0
    while pushes < MAX_SAFETY_PUSHES:
        k = int(slack.argmin())
        short = -float(slack[k])
        if short <= SAFETY_TOLERANCE:
            break
        shift = shift + short * nrm[k]
        slack = slack + short * nrm.dot(nrm[k])
        pushes += 1
    return shift, pushes


def _free(dlt: FloatArray, d1: FloatArray) -> Correction:
    return Correction(
        readonly(dlt.copy()), "free", readonly(np.zeros(d1.shape[0])), -1, readonly(d1.copy())
    )


def _raise_non_finite(
    dlt: FloatArray, d0: FloatArray, d1: FloatArray, nrm: FloatArray, dz: FloatArray
) -> None:
    for name, arr in (
        ("delta", dlt),
        ("start_distance", d0),
        ("end_distance", d1),
        ("end_normal", nrm),
        ("zone", dz),
    ):
        if not np.isfinite(arr).all():
            raise _bad(name, arr, "finite values (no NaN or inf)")
    raise _bad("delta", dlt, "values small enough for their sums to stay finite")


def _checked_law_output(value: object, zone_hit: NDArray[np.bool_], n_obs: int) -> FloatArray:
    try:
        eta = np.broadcast_to(np.asarray(value, dtype=np.float64), (n_obs,))
    except (TypeError, ValueError):
        raise _bad("law(d, D)", value, f"{n_obs} viscosities in [0, 1]") from None
    used = eta[zone_hit]
    if not (np.isfinite(used).all() and (used >= 0.0).all() and (used <= 1.0).all()):
        raise _bad("law(d, D)", value, "viscosities in [0, 1] inside the zone")
    return eta


def correct_displacement(
    point: ArrayLike,
    delta: ArrayLike,
    obstacles: Obstacle | Sequence[Obstacle],
    law: ViscosityLaw | str = viscosity.linear,
    *,
    radius: float = 0.0,
    hard_only: bool = False,
    overlap: OverlapRule = "bounded",
) -> NDArray[np.float64]:
    """The corrected displacement [m] of a point, or of a sphere around it (docs/design.md §3).

    A pure function: the start and end distances and the end normals are the obstacles'
    closed-form kernels (:func:`smoothik.geometry.sphere_distances`, the ball of ``radius``
    about the point), then :func:`correct` is applied.

    Args:
        point: (3,) current position [m] (world frame).
        delta: (3,) desired displacement [m].
        obstacles: world-frame obstacles; an empty sequence leaves ``delta`` unchanged.
        law: viscosity law or its name in :data:`smoothik.viscosity.LAWS`.
        radius: radius [m] of the ball centred on ``point``, ``>= 0`` (0 for a point).
        hard_only: only push end points out of obstacles; ignore the zones.
        overlap: the overlap rule of :func:`correct` (``"paper"``: the weighted average alone).

    Returns:
        (3,) the corrected displacement [m] (a new array).

    Raises:
        InvalidInput: a non-finite point or displacement, ``radius < 0``, a moving obstacle
            (resolve it with ``.at(t)``) or anything that is not an obstacle.
        UnknownName: an unknown law or overlap rule.
    """
    p = vector3(point, "point")
    dlt = vector3(delta, "delta")
    r = finite_scalar(radius, "radius", minimum=0.0)
    eta_law = viscosity.get_law(law)
    check_overlap(overlap)
    if isinstance(obstacles, MovingObstacle):
        raise _bad("obstacles", obstacles, "obstacles at one instant (use MovingObstacle.at(t))")
    if isinstance(obstacles, Obstacle):
        obs: list[Obstacle] = [obstacles]
    else:
        try:
            obs = list(obstacles)
        except TypeError:
            raise _bad("obstacles", obstacles, "an obstacle or a sequence of obstacles") from None
    if not obs:
        return np.array(dlt)
    distance, normal = sphere_distances(obs, np.stack((p, p + dlt)), r)
    zone = np.array([o.zone for o in obs])
    result = correct(dlt, distance[0], distance[1], normal[1], zone, eta_law,
                     hard_only=hard_only, overlap=overlap)
    return np.array(result.delta)


__all__ = [
    "MAX_SAFETY_PUSHES",
    "OVERLAP_RULES",
    "SAFETY_TOLERANCE",
    "Correction",
    "CorrectionState",
    "correct",
    "correct_checked",
    "correct_displacement",
    "correct_on",
    "law_code",
]
