"""Which implementation solves the level hierarchy: the compiled core or the Python reference.

``core="compiled"`` (the default) runs :func:`smoothik._core.solve_hierarchy`, a C++ port of
:func:`smoothik.hierarchy.nullspace.solve_levels`: the same decomposition per level with the
same rank decision (singular values ``> rank_tol · max(1, σ_max)``), computed the cheap way that
is accurate for the level (``docs/design.md`` §17: zero columns split off, reflectors applied
to the null-space basis, small SVDs by eigenvectors and one-sided Jacobi sweeps, a tall level
of certified full rank by a Cholesky factor of its Hessian), the same closed form when no bound
binds, and for a bounded level an exact dual active-set method (Goldfarb–Idnani, written for
smoothik) whose answer is accepted only when it passes the optimality check of the Python
reference (:func:`smoothik.hierarchy.qp_solvers.kkt_ok`) and stays within the bounds.  A level
whose compiled answer fails that check is handed to the Python chain
(:mod:`smoothik.hierarchy.qp_solvers`: proxsuite, daqp, the exact fallbacks, else
:class:`~smoothik.errors.SolverError`); its status is then ``"solved_fallback"`` (or the
chain's own status when that says more than solved).  Arguments that are already what the
validation would make of them go to the extension without copies (:func:`solve_fast`), the
levels as tuples or :class:`~smoothik.problem.LevelRows`.

The same switch chooses who builds the tasks' rows (:attr:`smoothik.Kinematics.core`, set by
the IK: a whole stack by :func:`smoothik._core.stack_rows`, or the NumPy reference), the joint
bounds (:meth:`smoothik.limits.JointLimits.bounds_and_outside`) and the obstacles' kernels
(:class:`smoothik.geometry.ObstacleBatch`'s ``core``).

``core="python"`` is the reference implementation, unchanged.

When the extension is missing (a machine without a C++ compiler installed smoothik from its
sources as pure Python), ``"compiled"`` runs the Python reference instead and warns once
(:class:`CompiledCoreMissing`).  ``SMOOTHIK_CORE=python`` in the environment changes the
default core.
"""

from __future__ import annotations

import importlib
import os
import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from smoothik.errors import UnknownName
from smoothik.problem import LinearInequalities
from smoothik.records import frozen_record

if TYPE_CHECKING:
    from smoothik.hierarchy import HierarchySolver
    from smoothik.hierarchy.level_qp import Limits
    from smoothik.hierarchy.nullspace import StackedRows

__all__ = ["CORES", "CompiledCoreMissing", "available", "coal_mismatch", "default_core",
           "extension", "resolve"]

#: The implementations of the hierarchy, by name.
CORES = ("compiled", "python")


def coal_mismatch(built: str, running: str) -> ImportError | None:
    """Why the compiled core may not run beside the coal ``running`` (its ``__version__``)
    when it was built against coal ``built`` (``smoothik._core.coal_version``), or None.

    The extension links coal's C++ library (capsule and cylinder observers are measured
    through it), whose ABI is its exact version's: another version means another build.
    """
    if built == running:
        return None
    return ImportError(
        f"smoothik._core was built against coal {built}, and coal {running} is installed: "
        "reinstall smoothik (pip install -e .) to build it against this coal")


_ext: Any
_IMPORT_ERROR: ImportError | None
try:
    # coal's C++ library, which the extension links, loaded by coal's own module first.
    import coal as _coal

    # By module path: `from smoothik import _core` would blame a "circular import" when the
    # extension is simply not there (smoothik is still initialising).
    _ext = importlib.import_module("smoothik._core")
except ImportError as exc:  # no compiler at install time, or a broken build
    _ext = None
    _IMPORT_ERROR = exc
else:
    # An extension built before it linked coal says no version: a mismatch too.
    _IMPORT_ERROR = coal_mismatch(str(getattr(_ext, "coal_version", "unknown")),
                                  str(_coal.__version__))
    if _IMPORT_ERROR is not None:
        _ext = None

_warned = False



class CompiledCoreMissing(UserWarning):
    """The compiled core (``smoothik._core``) is not installed: the Python reference runs."""


def available() -> bool:
    """Whether the compiled extension ``smoothik._core`` could be imported."""
    return _ext is not None


def extension() -> Any:
    """The compiled extension module ``smoothik._core``, or None when it is not installed."""
    return _ext


def default_core() -> str:
    """``$SMOOTHIK_CORE`` when set, else ``"compiled"``."""
    return os.environ.get("SMOOTHIK_CORE", "compiled")


def resolve(core: str | None) -> str:
    """The core that will run for ``core`` (None: :func:`default_core`).

    Raises:
        UnknownName: ``core`` is not one of :data:`CORES`.
    """
    name = default_core() if core is None else core
    if name not in CORES:
        raise UnknownName("core", name, CORES)
    if name == "compiled" and _ext is None:
        global _warned
        if not _warned:
            _warned = True
            warnings.warn(
                "smoothik's compiled core (smoothik._core) is not installed "
                f"({_IMPORT_ERROR}); running the Python reference implementation, which is "
                "exact but slower. Reinstall on a machine with a C++17 compiler "
                "(pip install -e .) for the compiled core.",
                CompiledCoreMissing, stacklevel=3)
        return "python"
    return name


def solve_fast(
    solver: HierarchySolver,
    levels: Any,
    lower: Any,
    upper: Any,
    damping: Any,
    inequalities: Any,
) -> HierarchySolution | None:
    """:meth:`HierarchySolver.solve` by the compiled core straight from its arguments.

    The extension reads float64 C-contiguous arrays without copies, the levels as tuples or
    :class:`~smoothik.problem.LevelRows`, and checks what the validation would (shapes,
    finite rows, positive weights, ordered bounds, inequalities feasible at the start point):
    validating constant inputs in Python on every call was a large part of a compiled solve's
    time.

    Args:
        solver: the solver whose settings apply (its Python chain solves the levels the
            compiled core hands back).
        levels, lower, upper, damping, inequalities: as :meth:`HierarchySolver.solve`.

    Returns:
        The solution, or None when the arguments need the Python validation (which then
        raises, or converts them and calls :func:`solve_compiled`).

    Raises:
        SolverError: from the Python chain on a level handed back.
    """

    if type(damping) is not float or (inequalities is not None
                                       and type(inequalities) is not LinearInequalities):
        return None
    g_mat = g_lo = g_hi = None
    if inequalities is not None and len(inequalities.lower):
        g_mat, g_lo, g_hi = inequalities.matrix, inequalities.lower, inequalities.upper
    limits: list[Limits] = []
    hows: dict[int, str] = {}

    def fallback(k: int, x: np.ndarray, base: float, zv: np.ndarray, h: np.ndarray,
                 g: np.ndarray) -> tuple[np.ndarray, int, float]:
        if not limits:  # the Python chain's view of the bounds, built only when needed
            from smoothik.hierarchy.level_qp import Limits
            from smoothik.hierarchy.nullspace import box_of

            n = x.size
            # The extension has checked the bounds: float64 (n,) arrays, lower <= upper.
            lo, hi, width = box_of(lower, upper, n)
            if lo is None or hi is None or width is None:
                lo, hi = np.full(n, -np.inf), np.full(n, np.inf)
                width = hi - lo
            limits.append(Limits.of(lo, hi, width, inequalities if g_mat is not None else None))
        x_new, n_it, hows[k], ex = solver._solve_qp(k, x, base, zv, h, g, limits[0])
        return x_new, n_it, ex

    out = _ext.solve_levels(levels, lower, upper, damping, g_mat, g_lo, g_hi, solver.rank_tol,
                            solver.eps_abs, solver.max_iter, fallback)
    if out is None:
        return None
    return _solution(solver, out, hows)


def _solution(solver: HierarchySolver, out: tuple[Any, ...],
              hows: dict[int, str]) -> HierarchySolution:
    """The HierarchySolution of the extension's tuple.

    Args:
        solver: counts the levels handed back (``n_core_fallbacks``).
        out: the extension's ``(x, residuals, status, iterations, ranks, times, n_fallback)``,
            x and residuals read-only, the status names and the others tuples.
        hows: the statuses the Python chain gave the levels handed to it.
    """
    x, residuals, names, iters, ranks, times, n_fb = out
    if n_fb:
        solver.n_core_fallbacks += n_fb
    if hows:
        status = list(names)
        for k, how in hows.items():
            # Handed back: "solved_fallback"; a status of the Python chain's own that says
            # more (an answer it could not verify, say) is kept as it is.
            if how not in ("solved", "solved_fallback"):
                status[k] = how
        names = tuple(status)
    return frozen_record(HierarchySolution, {"x": x, "residuals": residuals, "status": names,
                                             "iterations": iters, "solve_time_s": times,
                                             "ranks": ranks})


def solve_compiled(
    solver: HierarchySolver,
    st: StackedRows,
    lo: np.ndarray | None,
    hi: np.ndarray | None,
    width: np.ndarray | None,
    lam: float,
    ineq: LinearInequalities | None,
    *,
    force_fallback: bool = False,
) -> HierarchySolution:
    """The hierarchy by the compiled core, on inputs ``solve`` validated (or trusted).

    Args:
        solver: the solver whose settings apply.
        st: the levels' rows, stacked.
        lo: (n,) lower bounds, or None (then ``hi`` and ``width`` are None too).
        hi: (n,) upper bounds, or None.
        width: ``hi - lo``, or None.
        lam: the damping.
        ineq: general rows with at least one row, or None (then given, the bounds are).
        force_fallback: hand every bounded level to the Python chain (tests of that path).

    Returns:
        The solution.

    Raises:
        InvalidInput: ``x = 0`` clipped into the bounds violates ``ineq``.
        SolverError: from the Python chain on a level handed back.
    """
    from smoothik.errors import InvalidInput
    from smoothik.hierarchy.level_qp import BOUND_TOL, Limits

    n = st.n
    empty_row = np.zeros((0, n))
    empty = np.zeros(0)
    if lo is not None and hi is not None:
        if ineq is not None:
            x0 = np.minimum(np.maximum(lo, 0.0), hi)
            excess = ineq.violation(x0)
            if excess > BOUND_TOL:
                raise InvalidInput(
                    "inequalities", f"violated by {excess:.3g} at the start point",
                    "rows that x = 0 (clipped into the bounds) satisfies")
        bounded, lo_a, hi_a = True, lo, hi
    else:
        bounded, lo_a, hi_a = False, empty, empty
    g_mat, g_lo, g_hi = ((ineq.matrix, ineq.lower, ineq.upper) if ineq is not None
                         else (empty_row, empty, empty))
    sqrt_w = np.concatenate([
        np.full(st.starts[k + 1] - st.starts[k], sw) if isinstance(sw, float) else sw
        for k, sw in enumerate(st.sqrt_w)])
    limits: list[Limits] = []
    hows: dict[int, str] = {}

    def fallback(k: int, x: np.ndarray, base: float, zv: np.ndarray, h: np.ndarray,
                 g: np.ndarray) -> tuple[np.ndarray, int, float]:
        # The Python reference's chain for this one level, on the very level problem.
        if not limits:  # only bounded levels come here: lo_a and hi_a are the bounds
            limits.append(Limits.of(lo_a, hi_a, hi_a - lo_a, ineq))
        x_new, n_it, hows[k], ex = solver._solve_qp(k, x, base, zv, h, g, limits[0])
        return x_new, n_it, ex

    return _solution(solver, _ext.solve_hierarchy(
        st.a, st.b, sqrt_w, st.starts, bounded, lo_a, hi_a, g_mat, g_lo, g_hi, lam,
        solver.rank_tol, solver.eps_abs, solver.max_iter, fallback, force_fallback), hows)


# Last, as the hierarchy imports this module: an import inside _solution cost ~2 µs a solve.
from smoothik.hierarchy.nullspace import HierarchySolution  # noqa: E402
