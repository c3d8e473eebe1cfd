"""BPS basis and features."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from padhoi.objects.bps import bps_features, make_bps_basis


def test_basis_shape_determinism_and_ball():
    basis = make_bps_basis(1024, radius=1.0, seed=0)
    assert basis.shape == (1024, 3) and basis.dtype == np.float32
    assert np.array_equal(basis, make_bps_basis(1024, 1.0, 0))
    assert not np.array_equal(basis, make_bps_basis(1024, 1.0, 1))
    radii = np.linalg.norm(basis, axis=1)
    assert radii.max() <= 1.0 + 1e-6
    # uniform in the ball: P(r < 0.5) = 1/8
    assert abs((radii < 0.5).mean() - 0.125) < 0.03
    assert np.linalg.norm(make_bps_basis(256, radius=0.5, seed=0), axis=1).max() <= 0.5 + 1e-6


def test_features_shape_determinism_and_meaning():
    mesh = trimesh.creation.box(extents=[0.4, 0.3, 0.2])
    basis = make_bps_basis(1024, 1.0, 0)
    feats = bps_features(mesh, basis, n_samples=5000, seed=0)
    assert feats.shape == (1024, 3) and feats.dtype == np.float32
    assert np.array_equal(feats, bps_features(mesh, basis, n_samples=5000, seed=0))
    # basis + delta lies on the (centred) box surface
    on_surface = basis + feats
    assert np.all(np.abs(on_surface) <= np.array([0.2, 0.15, 0.1]) + 1e-5)
    assert np.allclose(np.max(np.abs(on_surface) / [0.2, 0.15, 0.1], axis=1), 1.0, atol=1e-4)
    # and it is (nearly) the nearest surface point: |delta| ~ distance to the box
    q = np.abs(basis) - [0.2, 0.15, 0.1]
    outside = np.all(q > 0, axis=1) | (np.max(q, axis=1) > 0)
    true = np.linalg.norm(np.maximum(q, 0), axis=1)
    assert np.all(np.linalg.norm(feats, axis=1)[outside] - true[outside] < 0.02)


def test_features_are_translation_invariant_and_accept_points():
    mesh = trimesh.creation.cylinder(radius=0.2, height=0.5)
    basis = make_bps_basis(128, 1.0, 3)
    moved = mesh.copy()
    moved.apply_translation([3.0, -2.0, 0.7])
    assert np.allclose(bps_features(mesh, basis, 3000, 0), bps_features(moved, basis, 3000, 0), atol=1e-5)
    points = mesh.sample(3000, seed=1)
    assert bps_features(points, basis).shape == (128, 3)


def test_bad_basis_shape():
    with pytest.raises(ValueError, match="basis"):
        bps_features(np.zeros((10, 3)), np.zeros((5, 2)))
