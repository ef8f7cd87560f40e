"""Every script in examples/ runs headless with a few updates, exits 0 and prints figures with
units; with ``--record`` it writes the page of its viewer (extra viz)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from vizdeps import need

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted(p.name for p in (ROOT / "examples").glob("*.py") if not p.name.startswith("_"))
FIGURE = re.compile(r"[-+]?\d+(\.\d+)?(e[-+]?\d+)? ?(mm|ms|µm|m|cm)\b")


def _run(name: str, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))  # this tree's smoothik
    return subprocess.run([sys.executable, str(ROOT / "examples" / name), *args],
                          capture_output=True, text=True, timeout=600, env=env, cwd=ROOT)


def test_there_are_the_three_examples():
    assert EXAMPLES == ["moving_target.py", "panda_around_sphere.py", "talos_two_hands.py"]


@pytest.mark.parametrize("name", EXAMPLES)
def test_example_runs_headless_and_prints_figures_with_units(name):
    done = _run(name, "--steps", "6")
    assert done.returncode == 0, done.stderr
    lines = [line for line in done.stdout.splitlines() if line.startswith("  ")]
    assert lines, done.stdout
    for line in lines:  # every result line carries figures with their units
        assert len(FIGURE.findall(line)) >= 2, line
    assert "(median of 6)" in done.stdout


@pytest.mark.viz
def test_example_records_its_viewer(tmp_path):
    need("meshcat")
    page = tmp_path / "run.html"
    done = _run("moving_target.py", "--steps", "4", "--record", str(page))
    assert done.returncode == 0, done.stderr
    assert f"recorded to {page}" in done.stdout
    assert "new MeshCat.Viewer" in page.read_text()
