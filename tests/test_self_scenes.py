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


def test_self_collision_notebook_is_stored_with_outputs_that_match_its_text() -> None:
    import json
    import re
    from pathlib import Path

    nb = json.loads((Path(__file__).resolve().parents[1] / "notebooks"
                     / "04_talos_self_collision.ipynb").read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert [c["execution_count"] for c in code] == list(range(1, len(code) + 1))
    for cell in code:
        assert cell["outputs"]
        for out in cell["outputs"]:
            assert out["output_type"] != "error" and out.get("name") != "stderr"
    source = "".join("".join(c["source"]) for c in code)
    for call in ("sik.load_robot(", "sik.observers_from_collision(", "sik.SelfCollision(",
                 "sik.IK(", "self_collision=", "sik.viz.Viewer("):
        assert call in source
    for internal in ("run_scene", "smoothik.scenes", "smoothik.selfcollision"):
        assert internal not in source
    out = "".join("".join(o["text"]) for c in code for o in c["outputs"]
                  if o["output_type"] == "stream")
    none, prog = (float(v) for v in re.findall(r"closest pair ([-+][0-9.]+) mm", out))
    assert none < -200.0  # "about a quarter of a metre inside"
    assert prog >= -0.1  # "no pair deeper than the guard's 0.1 mm tolerance"
    # "the feet stay met ... names the centre of mass with the hands and the posture"
    assert "('centre of mass', 'left hand', 'right hand', 'posture')" in out
    feet = re.search(r"progressive .*feet within ([0-9.e+-]+) m", out)
    assert feet is not None and float(feet.group(1)) < 1e-6
