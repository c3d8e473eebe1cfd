"""Tiny synthetic fixtures for the objects tests."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from padhoi.objects.configuration_objects import ObjectsConfig

torch.set_num_threads(1)


def small_config(**overrides) -> ObjectsConfig:
    """A few objects of every family, small BPS sample and grid, no real meshes."""
    data = {
        "seed": 7,
        "boxes": {"count": 3},
        "tables": {"count": 2},
        "chairs": {"count": 3, "armrest_probability": 0.5},
        "platforms": {"count": 2},
        "bps_points": 64,
        "bps_surface_samples": 2000,
        "sdf_grid_resolution": 16,
        "include_omomo_largebox": False,
    }
    data.update(overrides)
    return ObjectsConfig.model_validate(data)


@pytest.fixture(scope="session")
def make_config():
    """``make_config(**overrides) -> ObjectsConfig`` (small; see ``small_config``)."""
    return small_config


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
