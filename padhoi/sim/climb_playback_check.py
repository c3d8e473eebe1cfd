"""Kinematic playback check of a fitted climb segment in its platform scene.

Playback check per segment (:func:`check_segment`, kinematic in the platform scene): deepest humanoid–platform and
humanoid–floor penetration, the largest amount the last IK update per frame pushed a joint past its range (clipped
away), the fraction of frames with a joint at a limit, and foot skate (largest xy excursion of a humanoid foot within
one planted run of the mocap foot).

Units: metres, radians.
"""

from __future__ import annotations

import numpy as np

from padhoi.sim.climb_segment_fit import ClimbSegment, kinematic_penetrations
from padhoi.sim.configuration_sim import SimConfig
from padhoi.sim.scene import SceneObject, fixed_object_scene


def _planted_skate(xy: np.ndarray, planted: np.ndarray) -> float:
    """Largest xy excursion (m) of ``xy (T, 2, 2)`` from its first position within each planted run of ``planted (T, 2)``."""
    skate = 0.0
    for f in range(2):
        p = np.concatenate([[False], planted[:, f], [False]])
        for a, b in zip(np.flatnonzero(~p[:-1] & p[1:]), np.flatnonzero(p[:-1] & ~p[1:]), strict=False):
            skate = max(skate, float(np.linalg.norm(xy[a:b, f] - xy[a, f], axis=-1).max()))
    return skate


def check_segment(seg: ClimbSegment, platform: SceneObject, sim: SimConfig | None = None) -> dict[str, float]:
    """Kinematic playback check of ``seg`` in ``platform``'s scene (module docstring): ``max_object_penetration_m``,
    ``max_floor_penetration_m``, ``max_joint_limit_excess_rad``, ``joint_limit_active_frac``, ``max_foot_skate_m``
    (humanoid feet) and ``mocap_foot_skate_m`` (the same measure on the mocap ankles, for comparison)."""
    sim = sim or SimConfig()
    scene = fixed_object_scene(platform, sim, seg.obj_pos)
    pen_obj, pen_floor, foot_xy = kinematic_penetrations(scene, seg.qpos, seg.obj_pos)
    return {
        "num_frames": float(len(seg.qpos)),
        "max_object_penetration_m": float(pen_obj.max()),
        "max_floor_penetration_m": float(pen_floor.max()),
        "max_joint_limit_excess_rad": float(seg.limit_excess.max()),
        "joint_limit_active_frac": float(seg.at_limit.mean()),
        "max_foot_skate_m": _planted_skate(foot_xy, seg.planted),
        "mocap_foot_skate_m": _planted_skate(seg.mocap_ankle_xy, seg.planted),
    }


__all__ = ["check_segment"]
