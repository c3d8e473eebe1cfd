"""Object-aware RSI start states: :class:`InteractionState` (a humanoid ``qpos``/``qvel`` plus the object's pose and
velocity, humanoid root at the xy origin; metres, m/s, rad/s, quaternions wxyz) and :func:`object_clip_start`, one
such start from a played-back clip whose object is fixed (authored sit clips, IK'd climbing mocap). The simulator
resets from them (``padhoi.sim.vec_env``); mocap starts come from ``padhoi.sim.interaction_reference``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from padhoi.sim.reference import PlaybackFrames
from padhoi.sim.tracking import TrackingClip


@dataclass
class InteractionState:
    """One RSI start of a human–object clip, in the clip's world orientation with the humanoid root
    at the origin of xy: humanoid ``qpos (7+A,)``/``qvel (6+A,)``; object ``obj_pos (3,)`` (centre,
    m), ``obj_quat (4,)`` wxyz, ``obj_linvel (3,)`` world m/s, ``obj_angvel (3,)`` body-frame rad/s."""

    qpos: np.ndarray
    qvel: np.ndarray
    object_id: str
    obj_pos: np.ndarray
    obj_quat: np.ndarray
    obj_linvel: np.ndarray
    obj_angvel: np.ndarray
    clip: str = ""
    frame: int = 0
    contacts: np.ndarray | None = None  # (2,) clip's [left, right] hand contacts at this frame
    lifted: bool = False
    # where the clip puts the object down after this frame: its resting centre (3,), same frame as obj_pos;
    # None when the object is not set down again later in the clip
    put_down_pos: np.ndarray | None = None
    # the clip's per-frame reference (padhoi.sim.tracking), for a tracking reward from ``frame`` on
    reference: TrackingClip | None = None

    def object_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self.obj_pos, self.obj_quat, self.obj_linvel, self.obj_angvel


def object_clip_start(
    pb: PlaybackFrames, frame: int, object_id: str, obj_pos: np.ndarray, reference: TrackingClip | None = None
) -> InteractionState:
    """Frame ``frame`` of a played-back clip whose (fixed) object sits at ``obj_pos (3,)`` (centre, clip frame, yaw 0)
    as an RSI start: the humanoid root xy moved to 0 and the object with it, identity object quaternion (object yaw =
    clip-frame yaw), zero object velocity (authored sit clips, IK'd climbing mocap)."""
    q = pb.qpos[frame].copy()
    xy = q[:2].copy()
    q[:2] = 0.0
    obj = np.asarray(obj_pos, float).copy()
    obj[:2] -= xy
    return InteractionState(
        q,
        pb.qvel[frame].copy(),
        object_id,
        obj,
        np.array([1.0, 0.0, 0.0, 0.0]),
        np.zeros(3),
        np.zeros(3),
        pb.name,
        frame,
        reference=reference,
    )


__all__ = ["InteractionState", "object_clip_start"]
