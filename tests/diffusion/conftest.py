"""Fixtures of the diffusion tests (helpers live in diffusion_fixtures.py)."""

import pytest
import torch
from diffusion_fixtures import HashTextEncoder, SyntheticWindows


@pytest.fixture(autouse=True)
def _one_thread():
    torch.set_num_threads(1)


@pytest.fixture
def synthetic_dataset():
    return SyntheticWindows()


@pytest.fixture
def hash_text():
    from padhoi.text import CachedTextEncoder

    return CachedTextEncoder(encoder=HashTextEncoder())
