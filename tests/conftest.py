"""Shared fixtures: robots are loaded once per test session."""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import settings

from smoothik import Robot, load_robot

REQUIRE_VIZ = os.environ.get("SMOOTHIK_REQUIRE_VIZ") == "1"
REQUIRE_RAY = os.environ.get("SMOOTHIK_REQUIRE_RAY") == "1"
# Marker → whether its CI step demands that its tests really run.
_REQUIRED = {"viz": ("SMOOTHIK_REQUIRE_VIZ", REQUIRE_VIZ),
             "ray": ("SMOOTHIK_REQUIRE_RAY", REQUIRE_RAY)}


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """With SMOOTHIK_REQUIRE_VIZ=1 (CI's viz step) a skipped viz test is a failure; with
    SMOOTHIK_REQUIRE_RAY=1 (CI's ray step) a skipped ray test is."""
    outcome = yield
    report = outcome.get_result()
    if not report.skipped or hasattr(report, "wasxfail"):
        return
    for marker, (variable, required) in _REQUIRED.items():
        if required and item.get_closest_marker(marker) is not None:
            report.outcome = "failed"
            report.longrepr = f"skipped although {variable}=1: {report.longrepr}"
            return


# The same examples on every run: CI results are reproducible (a failure found by exploring
# with another seed, e.g. `pytest --hypothesis-seed=N`, becomes a regression test here).
settings.register_profile("deterministic", derandomize=True)
settings.load_profile("deterministic")



@pytest.fixture(scope="session")
def talos() -> Robot:
    return load_robot("talos")


@pytest.fixture(scope="session")
def chain15() -> Robot:
    return load_robot("chain15")


@pytest.fixture(scope="session")
def ur5() -> Robot:
    """A fixed-base arm from example-robot-data."""
    return load_robot("ur5")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261214)
