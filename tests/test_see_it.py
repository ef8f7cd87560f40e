"""The "See it" material: notebooks on the public API stored with their outputs, their text
in line with what they print, a screenshot per scene in the README.

(Executing the notebooks again is CI's ``pytest --nbmake notebooks`` step, with the docs extra.)
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from smoothik.scenes import scene_names

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ["01_chain_three_modes.ipynb", "02_moving_obstacle.ipynb", "03_pick_a_book.ipynb"]
#: The public API every notebook builds its run from.
PUBLIC_CALLS = ("sik.load_robot(", "sik.Level(", "sik.Observer(", "sik.IK(", "sik.viz.Viewer(",
                "sik.viz.notebook_view(", ".show(")


def _load(name: str) -> dict:
    return json.loads((ROOT / "notebooks" / name).read_text())


def _code(nb: dict) -> list[dict]:
    return [c for c in nb["cells"] if c["cell_type"] == "code"]


def _stdout(nb: dict) -> str:
    return "".join("".join(o["text"]) for c in _code(nb) for o in c["outputs"]
                   if o["output_type"] == "stream" and o["name"] == "stdout")


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_is_stored_with_its_outputs(name):
    nb = _load(name)
    code = _code(nb)
    assert code, "a notebook runs something"
    # Executed once, top to bottom, without an error or a warning on stderr.
    assert [c["execution_count"] for c in code] == list(range(1, len(code) + 1))
    for cell in code:
        assert cell["outputs"], f"{name}: a code cell without output"
        for out in cell["outputs"]:
            assert out["output_type"] != "error", f"{name}: {out.get('ename')}"
            assert out.get("name") != "stderr", f"{name}: {''.join(out['text'])[:200]}"
    kinds = {k for c in code for o in c["outputs"] for k in o.get("data", {})}
    assert {"image/png", "text/html"} <= kinds  # the plot and the 3-D view
    assert "widgets" not in nb["metadata"]


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_explains_and_runs_on_the_public_api(name):
    nb = _load(name)
    text = "".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "markdown")
    source = "".join("".join(c["source"]) for c in _code(nb))
    assert len(text.split()) > 80  # a few sentences of explanation
    for call in PUBLIC_CALLS:
        assert call in source, f"{name} does not call {call}"
    for internal in ("run_scene", "smoothik.scenes", "smoothik.timeline", "smoothik.plots"):
        assert internal not in source, f"{name} uses {internal}, not the public API"


def _figure(pattern: str, text: str) -> list[float]:
    values = [float(m) for m in re.findall(pattern, text)]
    assert values, pattern
    return values


def test_chain_notebook_text_matches_its_outputs():
    nb = _load("01_chain_three_modes.ipynb")
    out = _stdout(nb)
    none, hard, prog = _figure(r"\n(?:none|hard|progressive) +([-+][0-9.]+) mm", out)
    assert none < 0.0 < hard < 2.0  # "goes through", "almost touching"
    ratio = _figure(r"progressive +[-+][0-9.]+ mm +([-0-9.]+)", out)[0]
    assert 0.25 <= ratio <= 0.40  # "about a third of the zone away"
    assert max(_figure(r"mm +[-0-9.]+ +([0-9.]+) mm", out)) < 1.0  # "the tip reaches the goal"
    assert "about a third of the zone" in "".join(
        "".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "markdown")


def test_moving_obstacle_notebook_text_matches_its_outputs():
    out = _stdout(_load("02_moving_obstacle.ipynb"))
    none, prog = _figure(r"min clearance ([-+][0-9.]+) mm", out)
    assert none < -10.0  # "goes right through the chain"
    assert -2.0 < prog < 0.0  # "the deepest any gets inside is a millimetre or two"
    moved = _figure(r"progressive .*tip moved up to ([0-9.]+) mm", out)[0]
    back = _figure(r"progressive .*back within ([0-9.]+) mm", out)[0]
    assert moved > 10.0 and back < 0.1  # "moves away ... back on it"


def test_pick_a_book_notebook_text_matches_its_outputs():
    out = _stdout(_load("03_pick_a_book.ipynb"))
    hand_none, hand_prog = _figure(r"hand ([0-9.]+) mm from the book", out)
    assert 10.0 <= hand_none <= 30.0  # "within a couple of centimetres"
    assert 400.0 <= hand_prog <= 600.0  # "about half a metre out of reach"
    wall_none, wall_prog = _figure(r"closest to the wall ([-+][0-9.]+) mm", out)
    assert wall_none < -100.0 and wall_prog > 0.0  # "far inside the wall", "stays out"
    assert out.count("left short (> 1 mm or mrad): ('reach book', 'posture')") == 2


def test_every_scene_has_a_screenshot_referenced_from_the_readme():
    readme = (ROOT / "README.md").read_text()
    referenced = set(re.findall(r"\(docs/([\w-]+)\.png\)", readme))
    for scene in scene_names():
        png = ROOT / "docs" / f"{scene}.png"
        assert png.is_file(), f"missing {png.relative_to(ROOT)} (python docs/make_screenshots.py)"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert scene in referenced, f"README does not show docs/{scene}.png"
