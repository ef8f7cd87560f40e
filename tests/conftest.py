"""Shared fixtures: robots are loaded once per test session."""

from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import settings

from smoothik import Robot, load_robot

REQUIRE_VIZ = os.environ.get("SMOOTHIK_REQUIRE_VIZ") == "1"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """With SMOOTHIK_REQUIRE_VIZ=1 (CI's viz step) a skipped viz test is a failure."""
    outcome = yield
    report = outcome.get_result()
    if (REQUIRE_VIZ and report.skipped and not hasattr(report, "wasxfail")
            and item.get_closest_marker("viz") is not None):
        report.outcome = "failed"
        report.longrepr = f"skipped although SMOOTHIK_REQUIRE_VIZ=1: {report.longrepr}"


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
