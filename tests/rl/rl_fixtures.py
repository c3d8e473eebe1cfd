"""Tiny synthetic data shared by the rl tests (imported by name; conftest modules are not importable)."""

from __future__ import annotations

import numpy as np


def smooth_reference(n_clips: int = 8, length: int = 60, dim: int = 4, seed: int = 0) -> list[np.ndarray]:
    """Smooth sinusoidal per-frame features (T, dim) per clip."""
    rng = np.random.default_rng(seed)
    t = np.arange(length)[:, None] / 30.0
    return [
        np.sin(2 * np.pi * rng.uniform(0.3, 1.0, dim) * t + rng.uniform(0, 6, dim)).astype(np.float32)
        for _ in range(n_clips)
    ]
