"""Frozen records made on the hot path without their dataclass ``__init__``.

A frozen dataclass's generated ``__init__`` sets each field through ``object.__setattr__``
(about 0.3 µs a field here): 5 µs for a :class:`~smoothik.StepResult` of 17 fields, more
than a compiled kernel call.  :func:`frozen_record` fills the instance's ``__dict__`` in one
update instead; the record is the one ``cls(**fields)`` makes (the same fields, equal, as
frozen).  Only for the package's own dataclasses without ``__post_init__`` or ``__slots__``,
every field named, and only where the pieces are already valid (never for a user's input):
:class:`~smoothik.StepResult`, :class:`~smoothik.HierarchySolution`,
:class:`~smoothik.promotion.Promotion`, :class:`~smoothik.context.UpdateContext` and the
records the stages pass on (the stack's, the guard's, the landing's, pass 2's, the
observers' states, the problems and their levels; tests/test_records.py checks each against
its ``__init__``).
"""

from __future__ import annotations

from typing import Any, TypeVar

__all__ = ["frozen_record"]

T = TypeVar("T")


def frozen_record(cls: type[T], fields: dict[str, Any]) -> T:
    """``cls(**fields)`` without the field-by-field ``__init__``: ``fields`` must name every
    field of ``cls`` (defaults included)."""
    record = object.__new__(cls)
    record.__dict__.update(fields)
    return record
