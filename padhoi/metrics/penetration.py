"""Penetration metrics: hand–object (P_hand) and body–floor.

P_hand (docs/paper.md#hand-penetration): mean over hand vertices and frames of ``max(−φ, 0)`` where φ is the object
SDF at the vertex mapped into the object frame with ``Rᵀ (v − t)``. Reported in **centimetres**
(the paper's 0.19 / 0.02 are cm: a mean over all hand vertices, most of which do not penetrate).
"""

from __future__ import annotations

import numpy as np

from padhoi.metrics.frames import SDFFunction, signed_distance_world

M_TO_CM = 100.0


def hand_penetration_depths(
    hand_vertices: np.ndarray, obj_trans: np.ndarray, obj_rot: np.ndarray, sdf: SDFFunction
) -> np.ndarray:
    """Per-vertex penetration depth [m] ``max(−φ, 0)``: ``hand_vertices (T, V, 3)`` world → ``(T, V)``."""
    phi = signed_distance_world(hand_vertices, obj_trans, obj_rot, sdf)
    return np.maximum(-phi, 0.0)


def hand_penetration(
    hand_vertices: np.ndarray, obj_trans: np.ndarray, obj_rot: np.ndarray, sdf: SDFFunction
) -> float:
    """P_hand [cm]: mean over frames and hand vertices ``(T, V, 3)`` (world, metres) of ``max(−φ, 0)``.

    Pass both hands' vertices concatenated along V (e.g. ``BodyModel.vertex_ids("left_hand")`` and
    ``("right_hand")``). Object pose ``obj_trans (T, 3)`` [m], ``obj_rot (T, 3, 3)``.
    """
    depths = hand_penetration_depths(hand_vertices, obj_trans, obj_rot, sdf)
    if depths.size == 0:
        raise ValueError("hand_penetration needs at least one frame and one vertex")
    return float(depths.mean() * M_TO_CM)


def floor_penetration(points: np.ndarray, floor_height: float = 0.0) -> float:
    """Floor penetration [cm]: mean over frames of ``max(floor − min_n z_n, 0)``.

    ``points (T, N, 3)`` world [m] (joints or skinned vertices); Z-up, floor at ``floor_height`` [m].
    """
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 3 or points.shape[-1] != 3 or points.shape[0] == 0:
        raise ValueError(f"points must have shape (T, N, 3) in world metres with T >= 1; got {points.shape}")
    depth = np.maximum(floor_height - points[..., 2].min(axis=1), 0.0)
    return float(depth.mean() * M_TO_CM)
