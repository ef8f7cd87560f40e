"""Records the hot path makes without their dataclass ``__init__`` (smoothik.records) are the
ones ``__init__`` makes: every field set, the same values, equal, frozen."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

import smoothik as sik
from smoothik.context import UpdateContext
from smoothik.guard import ApproachRows, GuardRows, Landing
from smoothik.hierarchy import HierarchySolution
from smoothik.observers import ObserverState
from smoothik.problem import HierarchyProblem, LevelRows
from smoothik.promotion import Promotion, SecondPass, promotions_after, second_pass
from smoothik.records import frozen_record
from smoothik.refine import TopLevel
from smoothik.scenes.chain import chain_observers
from smoothik.stack import EffectorRef, Stack, build_stack

FAST_RECORDS = (sik.StepResult, HierarchySolution, Promotion, UpdateContext, Landing,
                GuardRows, ApproachRows, TopLevel, Stack, EffectorRef, SecondPass,
                ObserverState, LevelRows, HierarchyProblem)


def _chain_result(chain15: sik.Robot,
                  core: str) -> tuple[sik.StepResult, UpdateContext, sik.IK]:
    """An update of the chain that promotes an observer (so pass 2 runs), its context and IK."""
    levels = [sik.Level([sik.PositionTask("tip", [0.15, 0.30, 0.0], gain=0.5, max_step=0.02)]),
              sik.Level([sik.PostureTask(np.zeros(15), gain=0.05)])]
    obstacles = [sik.Sphere([0.55, 0.35, 0.0], 0.15, zone=0.1)]
    ik = sik.IK(chain15, max_joint_step=0.1, solver=sik.SolverOptions(core=core))
    q = chain15.q0.copy()
    for _ in range(60):
        result = ik.step(q, levels, obstacles, chain_observers())
        if result.promoted:
            return result, ik._context(q, levels, obstacles, chain_observers(), None, None), ik
        q = result.q
    raise AssertionError("the chain must promote an observer within 60 updates")


def _same_value(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.array_equal(a, b))
    return bool(a == b)


@pytest.mark.parametrize("cls", FAST_RECORDS)
def test_fast_record_classes_have_a_plain_init(cls: type) -> None:
    # frozen_record skips __init__: nothing else may run there, and fields live in __dict__.
    assert dataclasses.is_dataclass(cls) and cls.__dataclass_params__.frozen  # type: ignore[attr-defined]
    assert not hasattr(cls, "__post_init__") and not hasattr(cls, "__slots__")


def _stage_records(ik: sik.IK, ctx: UpdateContext) -> list[Any]:
    """The records the stages of the update at ``ctx`` make on the way (pass 1's stack, guard
    rows, top level and problem; pass 2; the landing)."""
    stack = build_stack(ctx.levels, ctx.kin)
    problem, _, rows, top = ik._first_pass(ctx)
    first = ik.solver.solve_problem(problem, trusted=True)
    promoted, self_promoted = promotions_after(ctx, first.x, ik.avoidance)
    pass2 = second_pass(problem, promoted, self_promoted, ik.avoidance)
    second = ik.solver.solve_problem(pass2.problem, trusted=True)
    landing = ik._land(ctx, pass2.problem, second, rows, top)
    return [stack, *stack.levels, *stack.effectors, rows, rows.obstacles, top, problem,
            *problem.levels, pass2, pass2.problem, *pass2.problem.levels, ctx.state, landing]


@pytest.mark.parametrize("core", ["compiled", "python"])
def test_records_of_an_update_are_those_of_their_init(chain15: sik.Robot, core: str) -> None:
    result, context, ik = _chain_result(chain15, core)
    records: list[Any] = [result, result.first, result.second, *result.promoted, context,
                          *_stage_records(ik, context)]
    assert all(r is not None for r in records)
    assert set(FAST_RECORDS) <= {type(r) for r in records}
    for record in records:
        cls = type(record)
        names = {f.name for f in dataclasses.fields(cls)}
        assert set(vars(record)) == names  # every field set, nothing else
        again = cls(**vars(record))
        assert all(_same_value(getattr(record, n), getattr(again, n)) for n in names)
        with pytest.raises(dataclasses.FrozenInstanceError):
            record.q = None  # frozen, as __init__ makes it


def test_frozen_record_is_the_init_made_record() -> None:
    fields = {"x": np.ones(2), "residuals": np.zeros(1), "status": ("closed_form",),
              "iterations": (0,), "solve_time_s": (1e-6,), "ranks": (2,)}
    made = frozen_record(HierarchySolution, fields)
    assert type(made) is HierarchySolution
    assert repr(made) == repr(HierarchySolution(**fields))
    with pytest.raises(dataclasses.FrozenInstanceError):
        made.x = np.zeros(2)
