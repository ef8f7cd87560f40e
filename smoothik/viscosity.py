"""Progressive directional viscosity laws ``η(d, D)`` (docs/design.md §3).

A law maps the signed distance ``d`` [m] of a displacement's end point to an obstacle, and the
obstacle's zone thickness ``D`` [m] (``> 0``), to a viscosity ``η ∈ [0, 1]``: 0 at the zone's
outer border and beyond (``d ≥ D``), 1 at the surface and inside (``d ≤ 0``), increasing
progressively in between.  The correction (:mod:`smoothik.correction`) damps the part of the
displacement toward the obstacle by ``(1 − η)``.

The paper's Figure 3 (its retained "progressive" law) is not in the text, so the law is a named,
swappable plain function.  The default is :func:`linear`; :func:`smoothstep` has zero slope at
both ends of the zone, so the damping starts and saturates gently.  Any callable with the same
signature (vectorised over numpy arrays) may be used instead.

Laws are on the hot path: they are not validated (``D > 0`` is the obstacles' invariant).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeAlias

import numpy as np
from numpy.typing import ArrayLike, NDArray

from smoothik.errors import InvalidInput, UnknownName

ViscosityLaw: TypeAlias = Callable[[NDArray[np.float64], "NDArray[np.float64] | float"], NDArray]
"""``η(d, D)``: end distances [m] and zone thicknesses [m] (broadcast) to viscosities."""


def linear(d: ArrayLike, D: ArrayLike) -> NDArray[np.float64]:
    """Linear viscosity ``η = clip(1 − d/D, 0, 1)`` (the default law, docs/design.md §3).

    Args:
        d: signed distance [m] of the displacement's end point to the obstacle.
        D: zone thickness [m], ``> 0`` (broadcast against ``d``).

    Returns:
        ``η ∈ [0, 1]``: 1 for ``d ≤ 0``, 0 for ``d ≥ D`` (a numpy scalar for scalar inputs).
    """
    s = 1.0 - np.divide(d, D)
    return np.minimum(np.maximum(s, 0.0), 1.0)


def smoothstep(d: ArrayLike, D: ArrayLike) -> NDArray[np.float64]:
    """Smoothstep viscosity ``η = 3s² − 2s³`` with ``s = clip(1 − d/D, 0, 1)`` (docs/design.md §3).

    Same end values as :func:`linear` (1 for ``d ≤ 0`` [m], 0 for ``d ≥ D`` [m]) with zero
    slope at both borders of the zone; ``η = 1/2`` in the middle of the zone, like the linear law.
    """
    s = np.minimum(np.maximum(1.0 - np.divide(d, D), 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


LAWS: dict[str, ViscosityLaw] = {"linear": linear, "smoothstep": smoothstep}
"""The named laws, as accepted by :func:`get_law` (and by the CLI)."""


def get_law(name_or_callable: str | ViscosityLaw) -> ViscosityLaw:
    """The viscosity law named ``name_or_callable`` (a key of :data:`LAWS`), or the callable itself.

    Raises:
        UnknownName: for a string that is not a key of :data:`LAWS`.
        InvalidInput: for anything that is neither a string nor a callable.
    """
    if isinstance(name_or_callable, str):
        try:
            return LAWS[name_or_callable]
        except KeyError:
            raise UnknownName("viscosity law", name_or_callable, sorted(LAWS)) from None
    if callable(name_or_callable):
        return name_or_callable
    raise InvalidInput(
        "viscosity law", name_or_callable, f"a callable η(d, D) or one of {sorted(LAWS)}"
    )


__all__ = ["LAWS", "ViscosityLaw", "get_law", "linear", "smoothstep"]
