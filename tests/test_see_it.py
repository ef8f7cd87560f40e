"""The "See it" material: notebooks stored without outputs, a screenshot per scene in the README.

(Executing the notebooks is CI's ``pytest --nbmake notebooks`` step, with the docs extra.)
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from smoothik.scenes import scene_names

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ["01_chain_three_modes.ipynb", "02_moving_obstacle.ipynb", "03_pick_a_book.ipynb"]


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_is_stored_without_outputs(name):
    nb = json.loads((ROOT / "notebooks" / name).read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    assert code, "a notebook runs something"
    for cell in code:
        assert cell["outputs"] == [], f"{name}: outputs stored; strip them"
        assert cell["execution_count"] is None, f"{name}: execution count stored"
    assert "widgets" not in nb["metadata"]


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_explains_runs_plots_and_shows_the_viewer(name):
    nb = json.loads((ROOT / "notebooks" / name).read_text())
    text = "".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "markdown")
    source = "".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code")
    assert len(text.split()) > 80  # a few sentences of explanation
    for call in ("run_scene(", "runs_figure(", "notebook_view(", "print("):
        assert call in source, f"{name} does not call {call}"


def test_every_scene_has_a_screenshot_referenced_from_the_readme():
    readme = (ROOT / "README.md").read_text()
    referenced = set(re.findall(r"\(docs/([\w-]+)\.png\)", readme))
    for scene in scene_names():
        png = ROOT / "docs" / f"{scene}.png"
        assert png.is_file(), f"missing {png.relative_to(ROOT)} (python docs/make_screenshots.py)"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert scene in referenced, f"README does not show docs/{scene}.png"
