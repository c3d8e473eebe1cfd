"""The one signed-distance module of padhoi (phi > 0 outside, metres).

* Oriented boxes and unions of them (procedural objects, the refinement's oriented-box SDF):
  exact box SDF, union = min over boxes. The union is exact outside and on the surface; inside it
  is min over boxes, i.e. ``-(depth inside the deepest-containing box)``, which never exceeds
  the true depth (conservative where boxes overlap or touch, exact elsewhere).
* Imported meshes: a dense grid SDF (exact point-to-triangle distances at the grid points, sign
  from an exterior flood fill plus face normals in the surface band), queried by trilinear
  interpolation; outside the grid ``phi = distance to the grid box + phi(clamped point)``.

Every query takes numpy arrays or torch tensors of shape ``(..., 3)`` and returns ``(...)`` in the
same library (torch: differentiable w.r.t. the points; float dtype and device of the query).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from scipy import ndimage
from scipy.spatial import cKDTree

from padhoi.geometry.rotations import quat_to_matrix

try:
    import torch
except ImportError:  # pragma: no cover
    torch = None  # type: ignore[assignment]

Array = Any  # np.ndarray | torch.Tensor


def _is_torch(x: Array) -> bool:
    return torch is not None and isinstance(x, torch.Tensor)


def _like(value: Array, ref: Array) -> Array:
    """``value`` converted to ``ref``'s library (and torch dtype/device)."""
    if _is_torch(ref):
        if _is_torch(value):
            return value.to(dtype=ref.dtype, device=ref.device)
        return torch.as_tensor(np.asarray(value), dtype=ref.dtype, device=ref.device)
    if _is_torch(value):
        value = value.detach().cpu().numpy()
    return np.asarray(value, dtype=np.float64)


def _check_points(points: Array) -> Array:
    if not _is_torch(points):
        points = np.asarray(points, dtype=np.float64)
    if points.shape[-1] != 3:
        raise ValueError(f"points: expected shape (..., 3), got {tuple(points.shape)}")
    return points


def _safe_norm(x: Array) -> Array:
    """Euclidean norm over the last axis with a zero (not NaN) gradient at 0."""
    if _is_torch(x):
        sq = (x * x).sum(-1)
        positive = sq > 0
        return torch.where(
            positive, torch.sqrt(torch.where(positive, sq, torch.ones_like(sq))), torch.zeros_like(sq)
        )
    return np.linalg.norm(x, axis=-1)


def _clamp_min0(x: Array) -> Array:
    return x.clamp(min=0.0) if _is_torch(x) else np.maximum(x, 0.0)


def _clamp_max0(x: Array) -> Array:
    return x.clamp(max=0.0) if _is_torch(x) else np.minimum(x, 0.0)


def _max_last(x: Array) -> Array:
    return x.amax(-1) if _is_torch(x) else x.max(-1)


def _min_last(x: Array) -> Array:
    return x.amin(-1) if _is_torch(x) else x.min(-1)


def _transpose_last(m: Array) -> Array:
    return m.transpose(-1, -2) if _is_torch(m) else np.swapaxes(m, -1, -2)


def _rotation_matrix(rotation: Array) -> Array:
    """Rotation given as (..., 3, 3) matrix or (..., 4) wxyz quaternion -> (..., 3, 3)."""
    if rotation.shape[-1] == 4:
        return quat_to_matrix(rotation)
    if tuple(rotation.shape[-2:]) != (3, 3):
        raise ValueError(
            f"rotation: expected (..., 3, 3) matrix or (..., 4) wxyz quaternion, got {tuple(rotation.shape)}"
        )
    return rotation


# --------------------------------------------------------------------------- boxes
def box_sdf(local_points: Array, half_extents: Array) -> Array:
    """Exact SDF of an axis-aligned box centred at the origin.

    local_points (..., 3) in the box frame, m; half_extents (..., 3) broadcastable, m -> (...).
    """
    absolute = local_points.abs() if _is_torch(local_points) else np.abs(local_points)
    q = absolute - half_extents
    return _safe_norm(_clamp_min0(q)) + _clamp_max0(_max_last(q))


def oriented_box_sdf(
    points: Array, center: Array, half_extents: Array, rotation: Array | None = None
) -> Array:
    """Exact SDF of one oriented box (phi > 0 outside, m).

    points (..., 3); center (..., 3), half_extents (..., 3) and rotation ((..., 3, 3) box->query frame
    matrix or (..., 4) wxyz quaternion; None = identity) broadcast against the points' leading dims,
    e.g. points (T, N, 3) with center (T, 1, 3) and rotation (T, 1, 3, 3). Returns (...).
    """
    points = _check_points(points)
    center = _like(center, points)
    half_extents = _like(half_extents, points)
    local = points - center
    if rotation is not None:
        matrix = _rotation_matrix(_like(rotation, points))
        local = (_transpose_last(matrix) @ local[..., None])[..., 0]
    return box_sdf(local, half_extents)


@dataclass
class BoxUnionSDF:
    """SDF of a union of oriented boxes in the object frame.

    centers (B, 3) m, half_extents (B, 3) m, rotations (B, 3, 3) box->object matrices.
    ``__call__(points (..., 3)) -> (...)``.
    """

    centers: np.ndarray
    half_extents: np.ndarray
    rotations: np.ndarray
    _axis_aligned: bool = field(init=False)
    _torch_cache: dict = field(init=False, default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self.centers = np.asarray(self.centers, dtype=np.float64).reshape(-1, 3)
        self.half_extents = np.asarray(self.half_extents, dtype=np.float64).reshape(-1, 3)
        self.rotations = np.asarray(self.rotations, dtype=np.float64).reshape(-1, 3, 3)
        if not (len(self.centers) == len(self.half_extents) == len(self.rotations)) or len(self.centers) == 0:
            raise ValueError(
                "BoxUnionSDF: centers, half_extents and rotations need the same, non-zero box count"
            )
        if np.any(self.half_extents <= 0):
            raise ValueError("BoxUnionSDF: half_extents must be > 0 m")
        self._axis_aligned = bool(np.allclose(self.rotations, np.eye(3), atol=1e-12))

    @classmethod
    def from_quats(cls, centers: np.ndarray, half_extents: np.ndarray, quats_wxyz: np.ndarray) -> BoxUnionSDF:
        return cls(
            centers, half_extents, quat_to_matrix(np.asarray(quats_wxyz, dtype=np.float64).reshape(-1, 4))
        )

    def _arrays(self, ref: Array) -> tuple[Array, Array, Array]:
        if not _is_torch(ref):
            return self.centers, self.half_extents, self.rotations
        key = (ref.dtype, ref.device)
        if key not in self._torch_cache:
            self._torch_cache[key] = tuple(
                torch.as_tensor(a, dtype=ref.dtype, device=ref.device)
                for a in (self.centers, self.half_extents, self.rotations)
            )
        return self._torch_cache[key]

    def __call__(self, points: Array) -> Array:
        points = _check_points(points)
        centers, half, rotations = self._arrays(points)
        local = points[..., None, :] - centers  # (..., B, 3)
        if not self._axis_aligned:
            local = (_transpose_last(rotations) @ local[..., None])[..., 0]
        return _min_last(box_sdf(local, half))


# --------------------------------------------------------------------------- exact mesh distance
def closest_point_on_triangles(points: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Closest point on triangle (a, b, c) to each point (Ericson's region test), all (N, 3) -> (N, 3)."""
    ab, ac, ap = b - a, c - a, points - a
    d1 = np.einsum("ij,ij->i", ab, ap)
    d2 = np.einsum("ij,ij->i", ac, ap)
    bp = points - b
    d3 = np.einsum("ij,ij->i", ab, bp)
    d4 = np.einsum("ij,ij->i", ac, bp)
    cp = points - c
    d5 = np.einsum("ij,ij->i", ab, cp)
    d6 = np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    tiny = 1e-30

    denom = va + vb + vc
    denom = np.where(np.abs(denom) < tiny, tiny, denom)
    result = a + ab * (vb / denom)[:, None] + ac * (vc / denom)[:, None]

    e_bc = (d4 - d3) + (d5 - d6)
    w_bc = (d4 - d3) / np.where(np.abs(e_bc) < tiny, tiny, e_bc)
    region_bc = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
    result = np.where(region_bc[:, None], b + (c - b) * w_bc[:, None], result)

    e_ac = d2 - d6
    w_ac = d2 / np.where(np.abs(e_ac) < tiny, tiny, e_ac)
    region_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    result = np.where(region_ac[:, None], a + ac * w_ac[:, None], result)

    result = np.where(((d6 >= 0) & (d5 <= d6))[:, None], c, result)

    e_ab = d1 - d3
    v_ab = d1 / np.where(np.abs(e_ab) < tiny, tiny, e_ab)
    region_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    result = np.where(region_ab[:, None], a + ab * v_ab[:, None], result)

    result = np.where(((d3 >= 0) & (d4 <= d3))[:, None], b, result)
    result = np.where(((d1 <= 0) & (d2 <= 0))[:, None], a, result)
    return result


def mesh_closest_points(
    mesh: trimesh.Trimesh,
    points: np.ndarray,
    max_edge: float | None = None,
    max_distance: float | None = None,
    chunk: int = 8192,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact closest surface points of a triangle mesh.

    The mesh is subdivided (geometry unchanged) so no edge exceeds ``max_edge`` (m). Candidate
    triangles come from a KD-tree over centroids and the result is certified exact: with r the
    largest centroid-to-vertex distance, every unvisited triangle is at least ``(its centroid
    distance) - r`` away, and the search widens until that bound clears the best distance.
    Points farther than ``max_distance`` m from the surface (None: no limit) are skipped (distance
    ``inf``, closest point and normal zero) -- far queries are the slow ones.
    points (N, 3) m -> (distances (N,) m, closest points (N, 3), unit normals (N, 3) of the closest faces).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if max_edge is not None and max_edge > 0:
        vertices, faces = trimesh.remesh.subdivide_to_size(vertices, faces, max_edge=max_edge, max_iter=12)
    tri = vertices[faces]  # (F, 3, 3)
    centroids = tri.mean(axis=1)
    radius = float(np.linalg.norm(tri - centroids[:, None, :], axis=-1).max())
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-30)
    tree = cKDTree(centroids)
    bound = np.inf if max_distance is None else max_distance + radius

    n = len(points)
    best_d = np.full(n, np.inf)
    best_p = np.zeros((n, 3))
    best_f = np.full(n, -1, dtype=np.int64)
    pending = np.arange(n)
    k = min(16, len(faces))
    while len(pending):
        still = []
        for start in range(0, len(pending), chunk):
            idx = pending[start : start + chunk]
            cdist, cand = tree.query(points[idx], k=k, distance_upper_bound=bound)
            cdist, cand = cdist.reshape(len(idx), -1), cand.reshape(len(idx), -1)
            valid = np.isfinite(cdist)
            rows, cols = np.nonzero(valid)
            if len(rows):
                rep = points[idx[rows]]
                faces_hit = cand[rows, cols]
                closest = closest_point_on_triangles(
                    rep, tri[faces_hit, 0], tri[faces_hit, 1], tri[faces_hit, 2]
                )
                dist = np.full(cdist.shape, np.inf)
                dist[rows, cols] = np.linalg.norm(rep - closest, axis=-1)
                closest_all = np.zeros(cdist.shape + (3,))
                closest_all[rows, cols] = closest
                arg = dist.argmin(axis=1)
                r = np.arange(len(idx))
                d = dist[r, arg]
                improve = d < best_d[idx]
                best_d[idx[improve]] = d[improve]
                best_p[idx[improve]] = closest_all[r, arg][improve]
                best_f[idx[improve]] = cand[r, arg][improve]
            # unvisited triangles are at least (k-th centroid distance, or the bound) - r away
            reach = np.where(valid[:, -1], cdist[:, -1], bound) - radius
            uncertified = (reach < best_d[idx]) & valid[:, -1] & (k < len(faces))
            still.append(idx[uncertified])
        pending = np.concatenate(still)
        k = min(k * 4, len(faces))
    if max_distance is not None:
        far = best_d > max_distance
        best_d[far], best_p[far], best_f[far] = np.inf, 0.0, -1
    face_normals = np.where((best_f >= 0)[:, None], normals[np.maximum(best_f, 0)], 0.0)
    return best_d, best_p, face_normals


# --------------------------------------------------------------------------- grid SDF
@dataclass
class GridSDF:
    """Dense SDF samples on a regular grid (object frame), trilinear in between.

    values (Rx, Ry, Rz) m at points ``origin + index * spacing``; origin (3,) m, spacing (3,) m.
    """

    values: np.ndarray
    origin: np.ndarray
    spacing: np.ndarray
    _torch_cache: dict = field(init=False, default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self.values = np.asarray(self.values, dtype=np.float32)
        self.origin = np.asarray(self.origin, dtype=np.float64).reshape(3)
        self.spacing = np.asarray(self.spacing, dtype=np.float64).reshape(3)
        if self.values.ndim != 3 or min(self.values.shape) < 2:
            raise ValueError(
                f"GridSDF.values: expected (Rx, Ry, Rz) with every R >= 2, got {self.values.shape}"
            )
        if np.any(self.spacing <= 0):
            raise ValueError("GridSDF.spacing: must be > 0 m on every axis")

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(self.values.shape)  # type: ignore[return-value]

    @property
    def upper(self) -> np.ndarray:
        return self.origin + self.spacing * (np.asarray(self.shape) - 1)

    def grid_points(self) -> np.ndarray:
        """World (object-frame) positions of the samples, (Rx, Ry, Rz, 3)."""
        axes = [self.origin[i] + self.spacing[i] * np.arange(self.shape[i]) for i in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)

    # ---- construction
    @classmethod
    def from_mesh(cls, mesh: trimesh.Trimesh, resolution: int = 64, padding: float = 0.05) -> GridSDF:
        """Sample a mesh's SDF on a ``resolution``^3 grid over its bounds padded by ``padding`` m.

        Distances are exact within 2 cells of the surface (``mesh_closest_points``); farther out they
        are the distance to the closest surface point of the nearest near-surface grid point (an
        upper bound, typically off by << 1 cell). Trilinear interpolation adds O(cell) error at
        edges. Sign: grid points farther than 0.6 cell from
        the surface are outside iff connected (6-neighbourhood) to the grid border, so small holes and
        non-manifold edges do not flip the inside; points in the surface band take the sign of
        ``(p - closest) . face normal``.
        """
        if len(mesh.faces) == 0:
            raise ValueError("GridSDF.from_mesh: the mesh has no faces")
        lower = mesh.bounds[0] - padding
        upper = mesh.bounds[1] + padding
        # at least one cell of padding so the border is outside the surface
        spacing = (upper - lower) / (resolution - 1)
        lower, upper = lower - spacing, upper + spacing
        spacing = (upper - lower) / (resolution - 1)
        grid = cls(np.zeros((resolution,) * 3, dtype=np.float32), lower, spacing)
        points = grid.grid_points().reshape(-1, 3)
        band_width = 2.0 * float(spacing.max())
        dist, closest, normals = mesh_closest_points(
            mesh, points, max_edge=2.0 * float(spacing.min()), max_distance=band_width
        )
        near = np.isfinite(dist).reshape(grid.shape)
        if not near.any():
            raise ValueError("GridSDF.from_mesh: no grid point lies near the surface; raise the resolution")
        # farther out: the closest surface point of the nearest near-surface grid point (upper bound)
        _, nearest = ndimage.distance_transform_edt(~near, sampling=spacing, return_indices=True)
        source = np.ravel_multi_index(tuple(nearest.reshape(3, -1)), grid.shape)
        far = ~near.reshape(-1)
        dist[far] = np.linalg.norm(points[far] - closest[source[far]], axis=-1)
        dist = dist.reshape(grid.shape)

        band = dist < 0.6 * float(spacing.max())
        labels, _ = ndimage.label(~band, structure=ndimage.generate_binary_structure(3, 1))
        border = np.unique(
            np.concatenate(
                [
                    labels[0].ravel(),
                    labels[-1].ravel(),
                    labels[:, 0].ravel(),
                    labels[:, -1].ravel(),
                    labels[:, :, 0].ravel(),
                    labels[:, :, -1].ravel(),
                ]
            )
        )
        outside = np.isin(labels, border[border > 0])
        band_sign = np.einsum("ij,ij->i", points - closest, normals).reshape(grid.shape) >= 0
        sign = np.where(band, np.where(band_sign, 1.0, -1.0), np.where(outside, 1.0, -1.0))
        grid.values = (sign * dist).astype(np.float32)
        return grid

    # ---- I/O
    def save(self, path: str | Path) -> None:
        np.savez_compressed(path, values=self.values, origin=self.origin, spacing=self.spacing)

    @classmethod
    def load(cls, path: str | Path) -> GridSDF:
        try:
            with np.load(path) as data:
                return cls(data["values"], data["origin"], data["spacing"])
        except KeyError as err:
            raise ValueError(
                f"{path}: SDF grid file lacks array {err}; expected values, origin, spacing"
            ) from err

    def inside_volume(self) -> float:
        """Volume of the negative region, m^3 (grid cells counted by their centre sign)."""
        return float((self.values < 0).sum() * np.prod(self.spacing))

    # ---- query
    def _arrays(self, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.values.astype(np.float64), self.origin, self.spacing

    def _torch_arrays(
        self, ref: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Cached per (dtype, device): the volume ``(1, 1, Rz, Ry, Rx)`` laid out for ``grid_sample`` (its
        x coordinate indexes the last axis), ``origin (3,)``, ``upper (3,)`` and ``2 / (upper - origin) (3,)``."""
        key = (ref.dtype, ref.device)
        if key not in self._torch_cache:
            upper = self.upper
            volume = np.ascontiguousarray(self.values.transpose(2, 1, 0))[None, None]
            self._torch_cache[key] = tuple(
                torch.as_tensor(a, dtype=ref.dtype, device=ref.device)
                for a in (volume, self.origin, upper, 2.0 / (upper - self.origin))
            )
        return self._torch_cache[key]

    def __call__(self, points: Array) -> Array:
        points = _check_points(points)
        if _is_torch(points):
            return self._query_torch(points)
        values, origin, spacing = self._arrays(points)
        shape = self.shape
        top = np.asarray(shape, dtype=np.float64) - 1.0
        g = (points - origin) / spacing
        gc = np.clip(g, 0.0, top)
        i0 = np.minimum(np.floor(gc), top - 1).astype(np.int64)
        t = gc - i0
        outside = _safe_norm((g - gc) * spacing)
        flat = values.reshape(-1)
        sy, sz = shape[1] * shape[2], shape[2]
        ix, iy, iz = i0[..., 0], i0[..., 1], i0[..., 2]
        tx, ty, tz = t[..., 0], t[..., 1], t[..., 2]
        base = ix * sy + iy * sz + iz
        result = 0.0
        for dx in (0, 1):
            wx = tx if dx else 1 - tx
            for dy in (0, 1):
                wy = ty if dy else 1 - ty
                for dz in (0, 1):
                    wz = tz if dz else 1 - tz
                    result = result + wx * wy * wz * flat[base + (dx * sy + dy * sz + dz)]
        return result + outside

    def _query_torch(self, points: torch.Tensor) -> torch.Tensor:
        """Trilinear lookup as one ``grid_sample`` (5-D input, mode 'bilinear' = trilinear): the point is
        clamped to the grid box, mapped to [-1, 1] with ``align_corners=True`` (-1 / 1 = first / last
        sample, matching ``origin + index * spacing``), and the distance to the box is added."""
        volume, origin, upper, scale = self._torch_arrays(points)
        lead = points.shape[:-1]
        flat = points.reshape(-1, 3)
        clamped = torch.minimum(torch.maximum(flat, origin), upper)
        outside = _safe_norm(flat - clamped)
        coords = (clamped - origin) * scale - 1.0  # (N, 3) xyz in [-1, 1]
        sampled = torch.nn.functional.grid_sample(
            volume, coords.view(1, 1, 1, -1, 3), mode="bilinear", padding_mode="border", align_corners=True
        )  # (1, 1, 1, 1, N)
        return (sampled.view(-1) + outside).reshape(lead)
