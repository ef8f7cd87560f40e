"""The self-collision scenes (issue 15): the arms go through the body without avoidance and
stay out of it with it, the feet fixed."""

from __future__ import annotations

import warnings

import pytest

from smoothik.errors import SmoothIKError
from smoothik.scenes import run_scene


def _run(scene: str, mode: str):  # type: ignore[no-untyped-def]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return run_scene(scene, mode=mode)
        except SmoothIKError as exc:  # a robot without its collision meshes here
            pytest.skip(f"{scene}: {exc}")


@pytest.mark.parametrize("scene", ["talos-self-collision", "g1-self-collision"])
def test_self_collision_scene_in_every_mode(scene: str) -> None:
    none = _run(scene, "none")
    assert none.min_self_clearance < -0.01  # the arms through the torso or each other
    assert none.summary()["min_self_clearance_m"] == pytest.approx(none.min_self_clearance)
    for mode in ("hard", "progressive"):
        run = _run(scene, mode)
        assert len(run.self_clearance) == run.steps + 1
        assert run.min_self_clearance >= -1e-3, mode  # no pair deeper than 1 mm
        assert run.extra["feet_drift_m"] < 1e-3, mode  # the feet within 1 mm
