"""The command line explains itself: units on every figure, named penetrations, the default
demo's outcome explained, one name per task in JSON and Python."""

from __future__ import annotations

import json
import re

import smoothik as sik
from smoothik.cli import main

# A figure with a unit: "12.3 mm", "4 µm", "0.514 m", "2.292 rad", "1e-08 (norm of its m and rad)".
UNIT = re.compile(r"[-+]?[0-9.]+(e[-+]?\d+)? ?((mm|µm|m|rad)\b|\(norm of its m and rad\))")


def _run(capsys, *argv: str) -> str:
    assert main(["run", *argv]) == 0
    return capsys.readouterr().out


def test_every_task_error_has_a_unit(capsys):
    out = _run(capsys, "pick-a-book", "--steps", "20")
    lines = out.split("final task errors:", 1)[1].split("  goal", 1)[0].strip().splitlines()
    assert len(lines) == 5
    for line in lines:
        assert UNIT.search(line), line
    assert re.search(r"posture +[0-9.]+ rad", out)


def test_default_demo_says_why_the_book_is_not_reached_and_what_to_run(capsys):
    out = _run(capsys, "--steps", "20")  # the default scene and mode: pick-a-book progressive
    assert out.startswith("pick-a-book:")
    assert "goal 'reach book': not reached" in out
    assert "expected outcome" in out and "cannot pick a book" in out.replace("\n  ", " ")
    assert "smoothik run pick-a-book --mode none" in out.replace("\n  ", " ")


def test_none_mode_names_who_went_into_what_and_promotes_nobody(capsys):
    out = _run(capsys, "pick-a-book", "--mode", "none", "--steps", "120")
    assert "observers promoted" not in out and "0 observer" not in out
    assert "no avoidance (mode none)" in out
    match = re.search(r"observer '([\w ]+)' went ([0-9.]+) mm into the wall", out)
    assert match is not None, out
    assert match.group(1) == "buttocks" and float(match.group(2)) > 1.0
    assert "expected outcome" not in out  # the note is for the modes with avoidance


def test_penetrations_in_the_json_agree_with_the_clearance(capsys):
    assert main(["run", "chain-sphere", "--mode", "none", "--steps", "150", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    deepest = out["penetrations"][0]
    assert deepest["obstacle"] == "sphere"
    assert abs(deepest["depth_m"] + out["min_clearance_m"]) < 1e-12
    assert all(p["depth_m"] > 1e-3 for p in out["penetrations"])


def test_no_promotion_is_said_in_words(capsys):
    out = _run(capsys, "chain-sphere", "--mode", "hard", "--steps", "2")
    assert "up to 0" not in out and "0 observers" not in out
    assert "no observer promoted" in out or "observer promoted in one update" in out \
        or "observers promoted in one update" in out


def test_one_name_per_task_in_json_and_python(capsys, chain15):
    assert main(["run", "chain-sphere", "--steps", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    python_name = sik.PositionTask("tip", [0.15, 0.30, 0.0]).name
    assert python_name in out["final_errors"] and out["goal_task"] == python_name
    assert out["final_error_units"] == {python_name: "m", "posture": "rad"}
