"""Timeline and recorded page of a self-collision scene (issue 15): each pair's state (free, in
its zone, hard, promoted) at each configuration, and the observers of the pairs coloured by
them on the page."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from smoothik.scenes import get_scene, run_scene
from smoothik.timeline import (
    FREE,
    HARD,
    HARD_TOLERANCE_M,
    OBSERVER_STATES,
    PROMOTED,
    ZONE,
    shown_observers,
    timeline,
)

STEPS = 60
SCENE = "talos-self-collision"


@pytest.fixture(scope="module")
def setup():
    return get_scene(SCENE).build()


@pytest.fixture(scope="module")
def runs(setup):
    return {mode: run_scene(SCENE, mode=mode, steps=STEPS, setup=setup)
            for mode in ("none", "progressive")}


@pytest.fixture(scope="module")
def timelines(runs):
    return {mode: timeline(run) for mode, run in runs.items()}


def _promoted(run):
    out = np.zeros((run.steps + 1, len(run.setup.self_collision.pairs_for(run.setup.robot))),
                   dtype=bool)
    for t, ids in enumerate(run.self_promoted_pairs):
        out[t, list(ids)] = True
    return out


@pytest.mark.parametrize("mode", ["none", "progressive"])
def test_pair_distances_follow_the_run(runs, timelines, mode):
    run, tl = runs[mode], timelines[mode]
    sc = run.setup.self_collision
    assert tl.self_pairs == sc.pairs_for(run.setup.robot)
    assert tl.self_zone == sc.zone
    assert tl.self_clearance.shape == (STEPS + 1, len(tl.self_pairs))
    np.testing.assert_allclose(tl.self_clearance.min(axis=1), run.self_clearance, atol=1e-12)
    # Each row is the configuration's own distances (not a neighbour's).
    for t in (0, STEPS // 2, STEPS):
        np.testing.assert_allclose(tl.self_clearance[t],
                                   sc.distances(run.setup.robot, run.trajectory[t]).distances,
                                   atol=1e-12)


@pytest.mark.parametrize("mode", ["none", "progressive"])
def test_pair_states_match_distances_and_promotions(runs, timelines, mode):
    run, tl = runs[mode], timelines[mode]
    d, st, promoted = tl.self_clearance, tl.self_states, _promoted(run)
    hard = d < -HARD_TOLERANCE_M
    assert np.array_equal(st == HARD, hard)
    assert np.array_equal(st == PROMOTED, promoted & ~hard)
    assert np.array_equal(st == ZONE, (d < tl.self_zone) & ~promoted & ~hard)
    assert np.array_equal(st == FREE, (d >= tl.self_zone) & ~promoted)


def test_progressive_promotes_pairs_and_none_goes_through(timelines, runs):
    prog, none = timelines["progressive"].self_state_counts(), timelines["none"].self_state_counts()
    assert prog["promoted"] > 0 and prog["zone"] > 0 and prog["hard"] == 0
    assert runs["progressive"].min_self_clearance > -1e-3
    assert none["promoted"] == 0 and none["hard"] > 0
    assert runs["none"].min_self_clearance < -0.01
    assert sum(prog.values()) == (STEPS + 1) * len(timelines["progressive"].self_pairs)


@pytest.mark.parametrize("mode", ["none", "progressive"])
def test_observer_states_are_raised_by_their_pairs(runs, timelines, mode):
    """Each observer of the pairs takes its pairs' strongest state: hard over promoted over
    zone over free (recomputed here pair by pair)."""
    tl = timelines[mode]
    strength = {FREE: 0, ZONE: 1, PROMOTED: 2, HARD: 3}
    names = tl.self_observer_names
    assert names == tuple(o.name for o in runs[mode].setup.self_collision.observers)
    expected = np.full((STEPS + 1, len(names)), FREE, dtype=np.int8)
    index = {n: i for i, n in enumerate(names)}
    for t in range(STEPS + 1):
        for p, (a, b) in enumerate(tl.self_pairs):
            for i in (index[a], index[b]):
                if strength[int(tl.self_states[t, p])] > strength[int(expected[t, i])]:
                    expected[t, i] = tl.self_states[t, p]
    np.testing.assert_array_equal(tl.self_observer_states, expected)
    if mode == "progressive":
        assert (tl.self_observer_states == PROMOTED).any()


def test_page_draws_and_colours_the_pairs_observers(runs, timelines):
    pytest.importorskip("meshcat")
    from smoothik.viz import Viewer, scene_html

    run, tl = runs["progressive"], timelines["progressive"]
    observers, states = shown_observers(run, tl)
    assert run.setup.observers == ()  # only the pairs' observers are drawn
    assert tuple(o.name for o in observers) == tl.self_observer_names
    viewer = Viewer.replay(run, tl=tl, live=False)
    assert viewer.observers == observers
    assert len(viewer.frames) == STEPS + 1
    for t, frame in enumerate(viewer.frames):
        np.testing.assert_array_equal(frame.states, states[t])
    assert {OBSERVER_STATES[c] for c in np.unique(states)} >= {"free", "promoted"}
    page = scene_html(run, tl=tl)
    assert "min self clearance" in page


def test_scene_observer_in_a_pair_takes_the_stronger_state(setup):
    """An observer both on the scene (no obstacle: free) and in the pairs shows its pairs'
    state; the pairs' other observers are appended after the scene's."""
    sc = setup.self_collision
    mixed = dataclasses.replace(setup, observers=tuple(sc.observers[:3]))
    run = run_scene(SCENE, mode="progressive", steps=10, setup=mixed)
    tl = timeline(run)
    assert (tl.states == FREE).all()
    observers, states = shown_observers(run, tl)
    assert [o.name for o in observers] == [o.name for o in sc.observers]
    np.testing.assert_array_equal(states, tl.self_observer_states)


def test_scene_without_pairs_is_unchanged():
    run = run_scene("chain-sphere", mode="progressive", steps=5)
    tl = timeline(run)
    assert tl.self_pairs == () and tl.self_zone is None and tl.self_states.size == 0
    observers, states = shown_observers(run, tl)
    assert observers == tuple(run.setup.observers)
    np.testing.assert_array_equal(states, tl.states)
    assert run.self_promoted_pairs == [()] * 5
