"""Shared fixtures and hypothesis settings."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import settings

from mecanum.model.sensors import PoseSensor
from mecanum.scenario.files import load_scenario
from mecanum.scenario.spec import Scenario

settings.register_profile("default", max_examples=200, deadline=None)
settings.load_profile("default")


@pytest.fixture(scope="session")
def paper() -> Scenario:
    """The built-in paper scenario, obstacles removed (Section 5, first simulation)."""
    return load_scenario("paper").with_changes(obstacles=())


@pytest.fixture(scope="session")
def paper_noiseless(paper: Scenario) -> Scenario:
    return paper.with_changes(sensor=PoseSensor(np.zeros((3, 3))))
