"""Validation of a user's hierarchy: levels, bounds, damping, inequalities.

Run by the public entry points only (:meth:`~smoothik.hierarchy.HierarchySolver.solve`,
:func:`~smoothik.hierarchy.solve_hierarchy`, and
:meth:`~smoothik.hierarchy.HierarchySolver.solve_problem` unless ``trusted``): each check
raises a typed error of :mod:`smoothik.errors` that names the offending value, and converts
what it accepts into what :mod:`smoothik.hierarchy.nullspace` reads.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from smoothik.errors import EmptyStack, InvalidInput, ShapeMismatch
from smoothik.hierarchy.nullspace import StackedRows
from smoothik.problem import LevelRows, LinearInequalities

__all__ = ["validate_bounds", "validate_damping", "validate_inequalities", "validate_levels"]

FloatArray = NDArray[np.float64]


def _first_bad(mask: np.ndarray) -> tuple[int, ...]:
    """Index (as a tuple) of the first True of ``mask``."""
    return tuple(int(i) for i in np.argwhere(mask)[0])


def validate_levels(levels: Any) -> StackedRows:
    """The levels of :meth:`~smoothik.hierarchy.HierarchySolver.solve`, checked and stacked.

    Args:
        levels: a sequence of :class:`~smoothik.problem.LevelRows` or ``(A, b)`` /
            ``(A, b, weights)`` tuples.

    Returns:
        The rows of all levels, stacked, with the square roots of the weights.

    Raises:
        EmptyStack: ``levels`` is not a sequence, is empty or has no row at all.
        InvalidInput: a level is not a 2- or 3-tuple, not numeric, or has a non-finite entry
            or weight, or a weight ≤ 0.
        ShapeMismatch: ``A``, ``b`` or the weights of a level have the wrong shape.
    """
    if isinstance(levels, str | bytes) or not isinstance(levels, Sequence) or len(levels) == 0:
        raise EmptyStack(levels)
    a_list: list[FloatArray] = []
    b_list: list[FloatArray] = []
    w_list: list[FloatArray | float] = []
    starts = [0]
    n = -1
    for k, level in enumerate(levels):
        if isinstance(level, LevelRows):
            level = (level.A, level.b, level.w)
        if not isinstance(level, tuple | list) or len(level) not in (2, 3):
            raise InvalidInput(f"levels[{k}]", level, "a tuple (A, b) or (A, b, weights)")
        try:
            a = np.asarray(level[0], dtype=np.float64)
            b = np.asarray(level[1], dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise InvalidInput(f"levels[{k}]", level, f"numeric arrays A and b ({exc})") from exc
        if a.ndim != 2:
            raise ShapeMismatch(f"levels[{k}].A", a.shape, "a 2-D array of shape (rows, n)")
        m = a.shape[0]
        if n < 0:
            n = a.shape[1]
        elif a.shape[1] != n:
            raise ShapeMismatch(f"levels[{k}].A", a.shape, f"{n} columns like levels[0].A")
        if b.shape != (m,):
            raise ShapeMismatch(f"levels[{k}].b", b.shape, f"shape ({m},) to match levels[{k}].A")
        w: FloatArray | float = 1.0
        if len(level) == 3 and level[2] is not None:
            w = _sqrt_weights(level[2], k, m)
        a_list.append(a)
        b_list.append(b)
        w_list.append(w)
        starts.append(starts[-1] + m)
    if starts[-1] == 0:
        raise EmptyStack(levels)
    st = StackedRows.of(a_list, b_list, w_list)
    if not np.isfinite(st.a).all():
        _raise_non_finite(a_list, "A")
    if not np.isfinite(st.b).all():
        _raise_non_finite(b_list, "b")
    return st


def _sqrt_weights(value: Any, k: int, m: int) -> FloatArray | float:
    """Square roots of the weights of level k (a float for a scalar weight)."""
    if isinstance(value, int | float | np.number) and not isinstance(value, bool):
        w = float(value)
        if not (math.isfinite(w) and w > 0.0):
            raise InvalidInput(f"levels[{k}].weights", value, "a finite number > 0")
        return math.sqrt(w)
    try:
        wa = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(f"levels[{k}].weights", value, "numbers > 0") from exc
    if wa.ndim == 0:
        return _sqrt_weights(float(wa), k, m)
    if wa.shape != (m,):
        raise ShapeMismatch(f"levels[{k}].weights", wa.shape, f"a scalar or shape ({m},)")
    if not m or (float(wa.min()) > 0.0 and float(wa.max()) < math.inf):  # NaN fails both
        return np.sqrt(wa)
    bad = ~(np.isfinite(wa) & (wa > 0.0))
    if bad.any():
        i = _first_bad(bad)[0]
        raise InvalidInput(f"levels[{k}].weights[{i}]", float(wa[i]), "a finite number > 0")
    return np.sqrt(wa)


def _raise_non_finite(blocks: list[FloatArray], what: str) -> None:
    for k, blk in enumerate(blocks):
        bad = ~np.isfinite(blk)
        if bad.any():
            idx = _first_bad(bad)
            where = ", ".join(map(str, idx))
            raise InvalidInput(f"levels[{k}].{what}[{where}]", float(blk[idx]), "a finite number")


def validate_bounds(
    lower: Any, upper: Any, n: int
) -> tuple[FloatArray | None, FloatArray | None, FloatArray | None]:
    """Box bounds as float arrays of shape (n,) and their widths.

    Args:
        lower: (n,) lower bounds (``-inf`` allowed, NaN not), or None.
        upper: (n,) upper bounds (``+inf`` allowed, NaN not), or None.
        n: number of variables.

    Returns:
        ``(lo, hi, hi - lo)``, a missing side as ``∓inf``; Nones when both are None.

    Raises:
        InvalidInput: not numbers of shape (n,), NaN, an infinity on the wrong side, or
            ``lower > upper`` somewhere.
    """
    if lower is None and upper is None:
        return None, None, None
    lo = _bound_array("lower", lower, n, -np.inf)
    hi = _bound_array("upper", upper, n, np.inf)
    with np.errstate(invalid="ignore"):  # inf - inf: reported below, not warned about
        width = hi - lo
    # One vectorised test catches NaN (comparisons are False), crossed bounds and +-inf on the
    # wrong side (inf - inf is NaN) alike; the slow path only names the culprit.
    if not (width >= 0.0).all():
        for name, arr, forbidden in (("lower", lo, np.inf), ("upper", hi, -np.inf)):
            bad = np.isnan(arr) | (arr == forbidden)
            if bad.any():
                i = _first_bad(bad)[0]
                raise InvalidInput(f"{name}[{i}]", float(arr[i]), f"a number < {forbidden}")
        i = _first_bad(~(lo <= hi))[0]
        raise InvalidInput(f"lower[{i}]", float(lo[i]), f"<= upper[{i}] = {float(hi[i])!r}")
    return lo, hi, width


def _bound_array(name: str, value: Any, n: int, fill: float) -> FloatArray:
    if value is None:
        return np.full(n, fill)
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInput(name, value, f"a float array of shape ({n},)") from exc
    if arr.shape != (n,):
        raise InvalidInput(name, arr.shape, f"shape ({n},) like the columns of A")
    return arr


def validate_damping(damping: Any) -> float:
    """The damping ``λ`` as a float.

    Raises:
        InvalidInput: not a finite number ≥ 0.
    """
    try:
        lam = float(damping)
    except (TypeError, ValueError) as exc:
        raise InvalidInput("damping", damping, "a finite number >= 0") from exc
    if not (math.isfinite(lam) and lam >= 0.0):
        raise InvalidInput("damping", damping, "a finite number >= 0")
    return lam



def validate_inequalities(inequalities: Any, n: int) -> LinearInequalities | None:
    """General rows for ``n`` variables (a :class:`~smoothik.problem.LinearInequalities`
    checks its own rows when it is built).

    Returns:
        ``inequalities``, or None when it is None.

    Raises:
        InvalidInput: not a :class:`~smoothik.problem.LinearInequalities`.
        ShapeMismatch: its rows do not have ``n`` columns.
    """
    if inequalities is None:
        return None
    if not isinstance(inequalities, LinearInequalities):
        raise InvalidInput("inequalities", inequalities, "a LinearInequalities")
    if inequalities.matrix.shape[1] != n:
        raise ShapeMismatch("inequalities.matrix", inequalities.matrix.shape,
                            f"{n} columns like the levels' A")
    return inequalities
