"""The README's Python example runs as written and reaches its goal."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_example_runs_and_reaches_the_goal():
    text = README.read_text()
    code = text.split("```python", 1)[1].split("```", 1)[0]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(README), "exec"), {})  # noqa: S102 - our own README
    match = re.search(r"tip error ([0-9.]+) mm", out.getvalue())
    assert match is not None and float(match.group(1)) < 5.0


def test_readme_has_exactly_the_two_setup_commands():
    text = README.read_text()
    assert 'pip install -e . && smoothik run' in text
    assert 'pip install -e ".[test]" && pytest' in text


def test_docs_home_loop_runs_and_follows_its_target():
    import numpy as np

    text = (README.parent / "docs" / "index.md").read_text()
    code = text.split("```python", 1)[1].split("```", 1)[0]
    scope: dict = {}
    exec(compile(code, "docs/index.md", "exec"), scope)  # noqa: S102 - our own docs
    tool, robot, q = scope["tool"], scope["robot"], scope["q"]
    error = np.linalg.norm(tool.compute_error(robot.compute_kinematics(q)))
    assert error < 0.01  # the moving target is followed within 1 cm


def test_readme_batch_example_runs() -> None:
    """The README's batch example (the second Python block) on 2 worker processes."""
    text = README.read_text()
    (code,) = [block.split("```", 1)[0] for block in text.split("```python")[1:]
               if "solve_many" in block.split("```", 1)[0]]
    namespace: dict = {"__name__": "readme_batch"}  # not __main__: call main() here
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(README), "exec"), namespace)  # noqa: S102 - our own README
        namespace["main"]()
    errors = [float(e) for e in re.findall(r"([0-9.]+) mm", out.getvalue())]
    assert len(errors) == 4 and max(errors) < 1.0  # every target reached
