"""Fixtures for the physics-world tests."""

import pytest

from padhoi.sim.configuration_sim import SimConfig


@pytest.fixture
def sim_cfg() -> SimConfig:
    return SimConfig(num_threads=2)
