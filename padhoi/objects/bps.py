"""Basis point set (BPS) object features (CHOIS, docs/paper.md#object-bps).

A fixed basis of points uniform in a ball (seeded); an object's feature is, for every basis point,
``nearest surface sample - basis point`` with the object centred on its centroid -> ``(1024, 3)``
(flattened to 3072 for the model). Works on any mesh or point cloud, e.g. a new mesh at generation time.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree


def make_bps_basis(n_points: int = 1024, radius: float = 1.0, seed: int = 0) -> np.ndarray:
    """(n_points, 3) float32 points uniform in the ball of ``radius`` m about the origin."""
    if n_points < 1 or radius <= 0:
        raise ValueError(f"make_bps_basis: need n_points >= 1 and radius > 0 m, got {n_points}, {radius}")
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(n_points, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    radii = radius * rng.uniform(size=(n_points, 1)) ** (1.0 / 3.0)
    return (directions * radii).astype(np.float32)


def surface_samples(mesh: trimesh.Trimesh, count: int, seed: int = 0) -> np.ndarray:
    """(count, 3) area-uniform surface samples of ``mesh`` (deterministic for a seed)."""
    points, _ = trimesh.sample.sample_surface(mesh, int(count), seed=seed)
    return np.asarray(points, dtype=np.float64)


def bps_centre(mesh_or_points: trimesh.Trimesh | np.ndarray) -> np.ndarray:
    """The centring point of the BPS (3,): the mesh's area-weighted surface centroid or the points' mean."""
    if isinstance(mesh_or_points, trimesh.Trimesh):
        return np.asarray(mesh_or_points.centroid, dtype=np.float64)
    return np.asarray(mesh_or_points, dtype=np.float64).reshape(-1, 3).mean(0)


def bps_features(
    mesh_or_points: trimesh.Trimesh | np.ndarray,
    basis: np.ndarray,
    n_samples: int = 20000,
    seed: int = 0,
) -> np.ndarray:
    """BPS deltas (n_basis, 3) float32, m: nearest centred surface sample minus each basis point.

    ``mesh_or_points``: a mesh (sampled with ``n_samples`` area-uniform points, ``seed``) or an
    (N, 3) point cloud of the surface, in any frame -- it is centred on ``bps_centre`` first.
    """
    basis = np.asarray(basis, dtype=np.float64)
    if basis.ndim != 2 or basis.shape[1] != 3:
        raise ValueError(f"bps_features: basis must be (n_basis, 3), got {basis.shape}")
    centre = bps_centre(mesh_or_points)
    if isinstance(mesh_or_points, trimesh.Trimesh):
        if len(mesh_or_points.faces) == 0:
            raise ValueError("bps_features: the mesh has no faces")
        points = surface_samples(mesh_or_points, n_samples, seed)
    else:
        points = np.asarray(mesh_or_points, dtype=np.float64).reshape(-1, 3)
        if len(points) == 0:
            raise ValueError("bps_features: empty point cloud")
    points = points - centre
    _, nearest = cKDTree(points).query(basis, k=1)
    return (points[nearest] - basis).astype(np.float32)
