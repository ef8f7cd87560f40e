"""Input checks shared by the geometry and the displacement correction.

Each function returns the value in its canonical float64 form or raises
:class:`~smoothik.errors.InvalidInput` naming the argument, the value and what was expected.
Lengths are in metres.
"""

from __future__ import annotations

from typing import Any, TypeAlias

import numpy as np
from numpy.typing import NDArray

from smoothik.errors import InvalidInput

FloatArray: TypeAlias = NDArray[np.float64]

MIN_DIRECTION_NORM = 1e-12
"""[m] a direction (normal, axis) shorter than this is rejected as zero."""

ROTATION_TOLERANCE = 1e-6
"""Largest entry of ``RᵀR − I`` accepted for a rotation matrix."""


def readonly(arr: FloatArray) -> FloatArray:
    """``arr`` itself, marked read-only (frozen shapes share their arrays)."""
    arr.setflags(write=False)
    return arr


def vector3(value: Any, name: str) -> FloatArray:
    """A finite 3-vector as a fresh read-only float64 array.

    Args:
        value: anything ``numpy.array`` reads as 3 numbers (a position [m] or a direction).
        name: the argument's name, for the error.

    Returns:
        A new read-only array of shape (3,).

    Raises:
        InvalidInput: not 3 numbers, or NaN/inf among them.
    """
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInput(name, value, "a vector of 3 finite numbers [m]") from None
    if arr.shape != (3,):
        raise InvalidInput(name, value, "a vector of 3 finite numbers [m]")
    if not np.isfinite(arr).all():
        raise InvalidInput(name, value, "finite values (no NaN or inf)")
    return readonly(arr)


def unit_vector3(value: Any, name: str) -> FloatArray:
    """A non-zero finite 3-vector, normalised, as a fresh read-only array.

    Raises:
        InvalidInput: as :func:`vector3`, or a norm below :data:`MIN_DIRECTION_NORM`.
    """
    arr = np.array(vector3(value, name))
    norm = float(np.linalg.norm(arr))
    if norm < MIN_DIRECTION_NORM:
        raise InvalidInput(name, value, "a non-zero direction vector")
    return readonly(arr / norm)


def finite_scalar(
    value: Any, name: str, *, minimum: float | None, strict: bool = False, unit: str = "m"
) -> float:
    """A finite float, optionally bounded below.

    Args:
        value: a real number (``bool`` is refused).
        name: the argument's name, for the error.
        minimum: the lower bound, or None for none.
        strict: the bound is strict (``value > minimum``) rather than ``value >= minimum``.
        unit: the unit shown in the error ("m", "s", ...).

    Raises:
        InvalidInput: not a finite number, or below the bound.
    """
    if minimum is None:
        expected = f"a finite number [{unit}]"
    else:
        expected = f"a finite number {'>' if strict else '>='} {minimum:g} [{unit}]"
    if isinstance(value, bool):
        raise InvalidInput(name, value, expected)
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InvalidInput(name, value, expected) from None
    if not np.isfinite(x):
        raise InvalidInput(name, value, expected)
    if minimum is not None and (x <= minimum if strict else x < minimum):
        raise InvalidInput(name, value, expected)
    return x


def points3(value: Any, name: str = "points") -> FloatArray:
    """Positions [m] as an ``(N, 3)`` finite float64 array; a ``(3,)`` is one point.

    No copy is made when ``value`` already is such an array.

    Raises:
        InvalidInput: another shape, or NaN/inf.
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInput(name, value, "an (N, 3) array of finite positions [m]") from None
    if arr.ndim == 1 and arr.shape == (3,):
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InvalidInput(name, value, "an (N, 3) array of finite positions [m]")
    if not np.isfinite(arr).all():
        raise InvalidInput(name, value, "finite values (no NaN or inf)")
    return arr


def rotation3(value: Any, name: str) -> FloatArray:
    """A 3×3 rotation matrix (orthonormal to :data:`ROTATION_TOLERANCE`, determinant +1).

    Raises:
        InvalidInput: another shape, NaN/inf, not orthonormal, or a reflection.
    """
    try:
        R = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InvalidInput(name, value, "a 3×3 rotation matrix") from None
    if R.shape != (3, 3) or not np.isfinite(R).all():
        raise InvalidInput(name, value, "a finite 3×3 rotation matrix")
    if np.abs(R.T @ R - np.eye(3)).max() > ROTATION_TOLERANCE or np.linalg.det(R) < 0:
        raise InvalidInput(name, value, "an orthonormal matrix with determinant +1")
    return R


__all__ = [
    "MIN_DIRECTION_NORM",
    "ROTATION_TOLERANCE",
    "finite_scalar",
    "points3",
    "readonly",
    "rotation3",
    "unit_vector3",
    "vector3",
]
