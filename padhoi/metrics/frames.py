"""Frame helpers shared by the metrics: world → object frame, SDF evaluation.

The object pose ``(t, R)`` maps object-frame points to world: ``p_world = R @ p_obj + t``.
Its inverse, used for every SDF query here, is ``p_obj = Rᵀ (p_world − t)`` (CHOIS's released
code multiplies by R instead of Rᵀ; that is wrong for any non-symmetric rotation,
see docs/paper.md#object-frame-transform).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

SDFFunction = Callable[[np.ndarray], Any]
"""Signed distance of object-frame points ``(..., 3)`` [m] → ``(...)`` [m], φ > 0 outside."""


def _as_numpy(x: Any) -> np.ndarray:
    if hasattr(x, "detach"):  # torch tensor
        x = x.detach().cpu().numpy()
    return np.asarray(x, dtype=np.float64)


def check_pose(
    obj_trans: np.ndarray, obj_rot: np.ndarray, frames: int, name: str = "obj"
) -> tuple[np.ndarray, np.ndarray]:
    """Validate an object trajectory: translation ``(T, 3)`` [m] and rotation matrices ``(T, 3, 3)``."""
    obj_trans = _as_numpy(obj_trans)
    obj_rot = _as_numpy(obj_rot)
    if obj_trans.shape != (frames, 3):
        raise ValueError(
            f"{name}_trans must have shape ({frames}, 3) (T, xyz in metres); got {obj_trans.shape}"
        )
    if obj_rot.shape == (frames, 4):
        raise ValueError(
            f"{name}_rot must be rotation matrices (T, 3, 3); got quaternions (T, 4) — convert with "
            "padhoi.geometry.rotations.quat_to_matrix"
        )
    if obj_rot.shape != (frames, 3, 3):
        raise ValueError(
            f"{name}_rot must have shape ({frames}, 3, 3) (rotation matrices); got {obj_rot.shape}"
        )
    return obj_trans, obj_rot


def world_to_object(points: np.ndarray, obj_trans: np.ndarray, obj_rot: np.ndarray) -> np.ndarray:
    """Map world points ``(T, N, 3)`` [m] into the object frame: ``Rᵀ (p − t)`` per frame → ``(T, N, 3)``."""
    points = _as_numpy(points)
    if points.ndim != 3 or points.shape[-1] != 3:
        raise ValueError(f"points must have shape (T, N, 3) in world metres; got {points.shape}")
    obj_trans, obj_rot = check_pose(obj_trans, obj_rot, points.shape[0])
    # row-vector form: (p - t) @ R  ==  (Rᵀ (p - t))ᵀ
    return np.einsum("tni,tij->tnj", points - obj_trans[:, None, :], obj_rot)


def signed_distance_world(
    points: np.ndarray, obj_trans: np.ndarray, obj_rot: np.ndarray, sdf: SDFFunction
) -> np.ndarray:
    """Signed distance [m] of world points ``(T, N, 3)`` to the posed object → ``(T, N)`` (φ > 0 outside)."""
    local = world_to_object(points, obj_trans, obj_rot)
    phi = _as_numpy(sdf(local))
    if phi.shape != local.shape[:-1]:
        raise ValueError(
            f"sdf(points (..., 3)) must return shape (...); got {phi.shape} for input {local.shape}"
        )
    return phi
