import numpy as np
import pytest


def box_sdf_factory(half_extents):
    """Exact SDF of an axis-aligned box centred at the origin (object frame), φ > 0 outside."""
    h = np.asarray(half_extents, dtype=np.float64)

    def sdf(p):
        q = np.abs(p) - h
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
        inside = np.minimum(np.max(q, axis=-1), 0.0)
        return outside + inside

    return sdf


@pytest.fixture
def unit_box_sdf():
    """Box with half extents 0.5 m (a 1 m cube)."""
    return box_sdf_factory([0.5, 0.5, 0.5])


@pytest.fixture
def long_box_sdf():
    """Box 2 m along x, 0.2 m along y and z (anisotropic: exposes R vs Rᵀ)."""
    return box_sdf_factory([1.0, 0.1, 0.1])
