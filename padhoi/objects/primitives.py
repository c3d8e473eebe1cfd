"""Box primitives (what MuJoCo collides with and what the exact SDF uses) and their union mesh.

The union of axis-aligned boxes is meshed exactly without a boolean engine: the boxes' face
coordinates cut space into a rectilinear grid of cells, each cell is filled iff its centre lies in
some box, and the mesh is the set of cell faces between a filled and an empty cell (outward
winding). Neighbouring faces share grid vertices, so there are no T-junctions and the result is
watertight whenever no two boxes touch along an edge only. Rotated boxes go through
``trimesh.boolean.union`` (needs the optional ``manifold3d`` package).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import trimesh

from padhoi.geometry.rotations import quat_to_matrix

_SNAP_M = 1e-7  # coordinates closer than this are the same grid plane


@dataclass(frozen=True)
class BoxPrimitive:
    """Oriented box in the object frame: centre (3,) m, half extents (3,) m, orientation wxyz."""

    center: tuple[float, float, float]
    half_extents: tuple[float, float, float]
    quat: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if len(self.center) != 3 or len(self.half_extents) != 3 or len(self.quat) != 4:
            raise ValueError("BoxPrimitive: center (3), half_extents (3) and quat (4, wxyz) expected")
        if min(self.half_extents) <= 0:
            raise ValueError(f"BoxPrimitive.half_extents must be > 0 m, got {self.half_extents}")

    @classmethod
    def from_bounds(cls, lower: Sequence[float], upper: Sequence[float]) -> BoxPrimitive:
        """Axis-aligned box from its lower/upper corners (m)."""
        lo, hi = np.asarray(lower, dtype=np.float64), np.asarray(upper, dtype=np.float64)
        return cls(tuple((0.5 * (lo + hi)).tolist()), tuple((0.5 * (hi - lo)).tolist()))

    @property
    def axis_aligned(self) -> bool:
        return bool(np.allclose(np.abs(self.quat), (1.0, 0.0, 0.0, 0.0), atol=1e-12))

    def rotation(self) -> np.ndarray:
        """(3, 3) box-to-object rotation matrix."""
        return quat_to_matrix(np.asarray(self.quat, dtype=np.float64))

    def corners(self) -> np.ndarray:
        """(8, 3) corners in the object frame, m."""
        signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij")).reshape(3, -1).T
        return np.asarray(self.center) + (signs * np.asarray(self.half_extents)) @ self.rotation().T

    def translated(self, offset: Sequence[float]) -> BoxPrimitive:
        return BoxPrimitive(
            tuple((np.asarray(self.center) + np.asarray(offset)).tolist()), self.half_extents, self.quat
        )

    def to_json(self) -> dict:
        return {
            "type": "box",
            "center": list(self.center),
            "half_extents": list(self.half_extents),
            "quat": list(self.quat),
        }

    @classmethod
    def from_json(cls, entry: dict) -> BoxPrimitive:
        if entry.get("type") != "box":
            raise ValueError(f"primitive type {entry.get('type')!r} is not supported; only 'box'")
        return cls(
            tuple(map(float, entry["center"])),
            tuple(map(float, entry["half_extents"])),
            tuple(map(float, entry["quat"])),
        )


def primitive_arrays(primitives: Sequence[BoxPrimitive]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """centers (B, 3), half_extents (B, 3), quats (B, 4) wxyz."""
    return (
        np.array([p.center for p in primitives], dtype=np.float64).reshape(-1, 3),
        np.array([p.half_extents for p in primitives], dtype=np.float64).reshape(-1, 3),
        np.array([p.quat for p in primitives], dtype=np.float64).reshape(-1, 4),
    )


def _snap(values: np.ndarray) -> np.ndarray:
    values = np.sort(values)
    keep = np.concatenate([[True], np.diff(values) > _SNAP_M])
    return values[keep]


def _axis_aligned_union(primitives: Sequence[BoxPrimitive]) -> trimesh.Trimesh:
    lowers = np.array([np.subtract(p.center, p.half_extents) for p in primitives])
    uppers = np.array([np.add(p.center, p.half_extents) for p in primitives])
    planes = [_snap(np.concatenate([lowers[:, a], uppers[:, a]])) for a in range(3)]
    mids = [0.5 * (pl[1:] + pl[:-1]) for pl in planes]
    cx, cy, cz = np.meshgrid(*mids, indexing="ij")
    centers = np.stack([cx, cy, cz], axis=-1)[..., None, :]  # (nx, ny, nz, 1, 3)
    filled = np.any(np.all((centers > lowers) & (centers < uppers), axis=-1), axis=-1)  # (nx, ny, nz)
    padded = np.pad(filled, 1)

    shape = tuple(len(pl) for pl in planes)  # vertex grid

    def vid(i: np.ndarray, j: np.ndarray, k: np.ndarray) -> np.ndarray:
        return (i * shape[1] + j) * shape[2] + k

    triangles = []
    for axis in range(3):
        # faces on plane index f along `axis`, between padded cells f and f+1
        lo_cell = np.take(padded, range(0, padded.shape[axis] - 1), axis=axis)
        hi_cell = np.take(padded, range(1, padded.shape[axis]), axis=axis)
        # crop the other two axes back to real cells
        sl = [slice(1, -1)] * 3
        sl[axis] = slice(None)
        lo_cell, hi_cell = lo_cell[tuple(sl)], hi_cell[tuple(sl)]
        for outward_positive, mask in ((True, lo_cell & ~hi_cell), (False, hi_cell & ~lo_cell)):
            idx = np.argwhere(mask)
            if len(idx) == 0:
                continue
            u, v = [a for a in range(3) if a != axis]
            base = idx.copy()  # plane index along axis, lower cell corner along u, v
            corners = []
            for du, dv in ((0, 0), (1, 0), (1, 1), (0, 1)):
                c = base.copy()
                c[:, u] += du
                c[:, v] += dv
                corners.append(vid(c[:, 0], c[:, 1], c[:, 2]))
            q0, q1, q2, q3 = corners
            # (u, v, axis) right-handed? u x v = +axis when (axis, u, v) is a cyclic order
            cyclic = (u - axis) % 3 == 1
            ccw = outward_positive == cyclic
            if ccw:
                triangles += [np.stack([q0, q1, q2], 1), np.stack([q0, q2, q3], 1)]
            else:
                triangles += [np.stack([q0, q2, q1], 1), np.stack([q0, q3, q2], 1)]
    faces = np.concatenate(triangles, axis=0)
    gx, gy, gz = np.meshgrid(*planes, indexing="ij")
    vertices = np.stack([gx, gy, gz], axis=-1).reshape(-1, 3)
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    mesh.remove_unreferenced_vertices()
    return mesh


def union_mesh(primitives: Sequence[BoxPrimitive]) -> trimesh.Trimesh:
    """Watertight triangle mesh of the union of the boxes (object frame, m).

    Raises ValueError if the result is not watertight (boxes touching only along an edge).
    """
    if not primitives:
        raise ValueError("union_mesh: no primitives")
    if all(p.axis_aligned for p in primitives):
        mesh = _axis_aligned_union(primitives)
    else:
        boxes = []
        for p in primitives:
            transform = np.eye(4)
            transform[:3, :3] = p.rotation()
            transform[:3, 3] = p.center
            boxes.append(trimesh.creation.box(extents=2 * np.asarray(p.half_extents), transform=transform))
        try:
            mesh = trimesh.boolean.union(boxes, engine="manifold") if len(boxes) > 1 else boxes[0]
        except (ImportError, ValueError) as err:
            raise ValueError(
                "union_mesh: rotated box primitives need the boolean engine from the 'manifold3d' package "
                f"(pip install manifold3d); trimesh said: {err}"
            ) from err
    if not mesh.is_watertight or not mesh.is_winding_consistent:
        raise ValueError(
            "union_mesh: the box union is not watertight (boxes touching along an edge only); "
            "adjust the family's params so parts overlap or share a face"
        )
    return mesh
