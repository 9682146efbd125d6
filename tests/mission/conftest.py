"""Shared fixtures for the mission tests: the paper's scenario 1 and a route through it."""

from pathlib import Path

import numpy as np
import pytest

from stealth_onboard.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def scenario():
    return load_scenario(ROOT / "missions" / "scenario1.yaml")


@pytest.fixture
def route_km():
    """A route of the kind the planner gives: (N, 3) km, x east, y north, z up."""
    return np.array([[5.0, 5.0, 2.0], [9.5, 12.25, 1.2], [17.0, 14.0, 0.8],
                     [21.0, 22.5, 1.5], [25.0, 25.0, 2.0]])
