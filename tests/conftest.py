"""Shared fixtures: robots are loaded once per test session."""

from __future__ import annotations

import numpy as np
import pytest

from smoothik import Robot, load_robot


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
