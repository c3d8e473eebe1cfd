"""SDF sign and accuracy against trimesh (whose signed distance is positive INSIDE: we flip it)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from padhoi.geometry.rotations import axis_angle_to_matrix, matrix_to_quat
from padhoi.objects.configuration_objects import ObjectsConfig
from padhoi.objects.families import sample_procedural
from padhoi.objects.primitives import BoxPrimitive, primitive_arrays, union_mesh
from padhoi.objects.sdf import BoxUnionSDF, GridSDF, mesh_closest_points, oriented_box_sdf


def trimesh_phi(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """trimesh's signed distance with our sign (phi > 0 outside)."""
    return -trimesh.proximity.signed_distance(mesh, points)


def _query_points(mesh: trimesh.Trimesh, rng: np.random.Generator, n: int, margin: float) -> np.ndarray:
    return rng.uniform(mesh.bounds[0] - margin, mesh.bounds[1] + margin, size=(n, 3))


def test_oriented_box_matches_trimesh(rng):
    rotation = axis_angle_to_matrix(np.array([0.3, -0.5, 0.8]))
    center, half = np.array([0.1, -0.2, 0.3]), np.array([0.2, 0.15, 0.1])
    transform = np.eye(4)
    transform[:3, :3], transform[:3, 3] = rotation, center
    mesh = trimesh.creation.box(extents=2 * half, transform=transform)
    points = _query_points(mesh, rng, 400, 0.1)
    ours = oriented_box_sdf(points, center, half, rotation)
    assert np.allclose(ours, trimesh_phi(mesh, points), atol=1e-6)
    # the quaternion form agrees with the matrix form
    assert np.allclose(oriented_box_sdf(points, center, half, matrix_to_quat(rotation)), ours, atol=1e-9)


@pytest.mark.parametrize(
    "family,index", [("table", 0), ("table", 1), ("chair", 0), ("chair", 4), ("box", 0), ("platform", 0)]
)
def test_box_union_matches_trimesh(family, index, rng):
    config = ObjectsConfig(chairs={"armrest_probability": 1.0 if index == 4 else 0.0})
    spec = sample_procedural(family, index, config)
    mesh = union_mesh(spec.primitives)
    sdf = BoxUnionSDF.from_quats(*primitive_arrays(spec.primitives))
    points = np.concatenate(
        [_query_points(mesh, rng, 500, 0.15), mesh.sample(200, seed=3) + rng.normal(0, 0.01, (200, 3))]
    )
    ours, ref = sdf(points), trimesh_phi(mesh, points)
    outside = ref > 1e-9
    assert outside.sum() > 100 and (~outside).sum() > 10
    # exact outside; inside the sign is right and the depth never exceeds the true depth
    assert np.allclose(ours[outside], ref[outside], atol=1e-6)
    assert np.all(ours[~outside] <= 1e-9)
    assert np.all(ours[~outside] >= ref[~outside] - 1e-6)


def test_box_union_torch_matches_numpy_and_is_differentiable(rng):
    spec = sample_procedural("chair", 1, ObjectsConfig())
    sdf = BoxUnionSDF.from_quats(*primitive_arrays(spec.primitives))
    points = rng.uniform(-0.6, 0.6, size=(7, 11, 3))
    values = sdf(torch.tensor(points, requires_grad=True))
    assert values.shape == (7, 11)
    assert np.allclose(values.detach().numpy(), sdf(points), atol=1e-12)


def test_gradient_is_outward_face_normal():
    spec = sample_procedural("table", 2, ObjectsConfig())
    sdf = BoxUnionSDF.from_quats(*primitive_arrays(spec.primitives))
    top = spec.primitives[0]
    z_top = top.center[2] + top.half_extents[2]
    for offset in (2e-3, -2e-3):  # just above and just below the top face, away from edges
        points = torch.tensor(
            [[0.05, -0.02, z_top + offset], [-0.1, 0.08, z_top + offset]],
            dtype=torch.float64,
            requires_grad=True,
        )
        sdf(points).sum().backward()
        assert torch.allclose(
            points.grad, torch.tensor([[0.0, 0.0, 1.0]] * 2, dtype=torch.float64), atol=1e-9
        )
    # a rotated single box: gradient = rotated +x axis near its +x face
    rotation = axis_angle_to_matrix(np.array([0.0, 0.4, 0.7]))
    half = np.array([0.2, 0.1, 0.3])
    point = torch.tensor(rotation @ np.array([0.2 + 1e-3, 0.02, -0.05]), requires_grad=True)
    oriented_box_sdf(point, np.zeros(3), half, torch.tensor(rotation)).backward()
    assert torch.allclose(point.grad, torch.tensor(rotation[:, 0]), atol=1e-9)


def test_oriented_box_broadcasts_over_frames():
    centers = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])[:, None, :]  # (T=2, 1, 3)
    points = np.array([[[0.3, 0.0, 0.0], [1.0, 0.0, 0.0]]] * 2)  # (2, 2, 3)
    phi = oriented_box_sdf(points, centers, np.array([0.1, 0.1, 0.1]), np.eye(3)[None, None])
    assert phi.shape == (2, 2)
    assert np.allclose(phi, [[0.2, 0.9], [0.6, -0.1]])


def test_bad_points_shape_names_the_argument():
    sdf = BoxUnionSDF(np.zeros((1, 3)), np.ones((1, 3)), np.eye(3)[None])
    with pytest.raises(ValueError, match="points"):
        sdf(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="half_extents"):
        BoxUnionSDF(np.zeros((1, 3)), -np.ones((1, 3)), np.eye(3)[None])


def test_mesh_closest_points_exact(rng):
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.25)
    points = rng.uniform(-0.4, 0.4, size=(300, 3))
    dist, closest, _ = mesh_closest_points(mesh, points)
    ref_closest, ref_dist, _ = trimesh.proximity.closest_point(mesh, points)
    assert np.allclose(dist, ref_dist, atol=1e-9)
    assert np.allclose(np.linalg.norm(points - closest, axis=1), dist, atol=1e-9)


@pytest.fixture(scope="module")
def capsule_grid():
    mesh = trimesh.creation.capsule(height=0.3, radius=0.12, count=[16, 16])
    return mesh, GridSDF.from_mesh(mesh, resolution=32, padding=0.05)


def test_grid_sdf_accuracy_against_trimesh(capsule_grid, rng):
    mesh, grid = capsule_grid
    cell = float(grid.spacing.max())
    inside_grid = rng.uniform(grid.origin, grid.upper, size=(600, 3))
    ours, ref = grid(inside_grid), trimesh_phi(mesh, inside_grid)
    err = np.abs(ours - ref)
    assert err.mean() < 0.1 * cell and err.max() < 0.6 * cell
    clear = np.abs(ref) > cell
    assert np.all(np.sign(ours[clear]) == np.sign(ref[clear]))
    # outside the grid: distance to the box + boundary value, an upper bound of the true distance
    far = grid.upper + rng.uniform(0.05, 0.3, size=(50, 3))
    far_ours, far_ref = grid(far), trimesh_phi(mesh, far)
    assert np.all(far_ours >= far_ref - 0.6 * cell) and np.all(far_ours > 0)
    # grid volume ~ mesh volume
    assert abs(grid.inside_volume() - mesh.volume) < 0.1 * mesh.volume


def test_grid_sdf_torch_gradient_is_radial(capsule_grid):
    _, grid = capsule_grid
    directions = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.6, 0.8, 0.0]])
    points = torch.tensor(0.14 * directions, requires_grad=True)  # just outside the cylinder part
    values = grid(points)
    assert np.allclose(values.detach().numpy(), grid(0.14 * directions), atol=1e-6)
    values.sum().backward()
    grads = points.grad.numpy()
    assert np.all(
        np.einsum("ij,ij->i", grads / np.linalg.norm(grads, axis=1, keepdims=True), directions) > 0.97
    )


def test_grid_sdf_roundtrip(tmp_path, capsule_grid, rng):
    _, grid = capsule_grid
    grid.save(tmp_path / "g.npz")
    loaded = GridSDF.load(tmp_path / "g.npz")
    points = rng.uniform(-0.4, 0.4, size=(20, 3))
    assert np.allclose(loaded(points), grid(points))


def test_union_mesh_rejects_edge_only_contact():
    boxes = [BoxPrimitive.from_bounds([0, 0, 0], [1, 1, 1]), BoxPrimitive.from_bounds([1, 1, 0], [2, 2, 1])]
    with pytest.raises(ValueError, match="not watertight"):
        union_mesh(boxes)


def test_grid_sdf_torch_matches_numpy_inside_and_outside(capsule_grid, rng):
    """The torch path (one grid_sample) equals the numpy trilinear path, in the grid and beyond it, and its
    gradient matches central differences of the numpy path away from cell faces."""
    _, grid = capsule_grid
    points = rng.uniform(grid.origin - 0.15, grid.upper + 0.15, size=(2000, 3))
    assert (np.any(points < grid.origin, axis=1) | np.any(points > grid.upper, axis=1)).mean() > 0.3
    points_t = torch.tensor(points, requires_grad=True)
    values = grid(points_t)
    assert values.shape == (2000,) and values.dtype == torch.float64
    assert np.allclose(values.detach().numpy(), grid(points), atol=1e-9)
    assert np.allclose(grid(torch.tensor(points, dtype=torch.float32)).numpy(), grid(points), atol=1e-5)
    values.sum().backward()
    eps = 1e-6
    cell_pos = (points - grid.origin) / grid.spacing
    frac = cell_pos - np.round(cell_pos)
    away = np.all(np.abs(frac) > 1e-3, axis=1)  # trilinear gradients jump across cell faces
    numeric = np.stack([(grid(points + eps * e) - grid(points - eps * e)) / (2 * eps) for e in np.eye(3)], -1)
    assert away.sum() > 1500
    assert np.allclose(points_t.grad.numpy()[away], numeric[away], atol=1e-5)
    batched = grid(torch.tensor(points.reshape(4, 500, 3)))
    assert np.allclose(batched.numpy().reshape(-1), values.detach().numpy(), atol=1e-12)
