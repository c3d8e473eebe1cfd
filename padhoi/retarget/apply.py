"""Apply the coarse retargeter to simulator episodes and package results as ``MotionRecord``s."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from padhoi.geometry.rotations import heading_angle, matrix_to_quat, quat_to_matrix, yaw_matrix
from padhoi.retarget.body_utils import BodyModelLike, forward_at_pelvis
from padhoi.retarget.ik import PoseSolution, sim_pelvis_position
from padhoi.retarget.modeling_retarget import CoarseRetargeter, predict_rotations


def coarse_retarget(
    model: CoarseRetargeter,
    body: BodyModelLike,
    betas: np.ndarray,
    pelvis_offset: np.ndarray,
    body_pos: np.ndarray,
    body_quat: np.ndarray,
    fps: float,
    batch_size: int = 1024,
    decode_frames: int = 1,
) -> PoseSolution:
    """Humanoid ``body_pos (T,15,3)`` / ``body_quat (T,15,4)`` (world) → SMPL-22 pose (sliding windows, batched).

    Rotations come from the network (``predict_rotations``; ``decode_frames`` windows' last frames each); the pelvis
    from the simulator pelvis + fitted offset.
    """
    from padhoi.body.humanoid import humanoid_features

    feats = humanoid_features(np.asarray(body_pos, np.float64), np.asarray(body_quat, np.float64), fps)
    feats = feats.detach().numpy() if isinstance(feats, torch.Tensor) else np.asarray(feats)
    root_h, local = predict_rotations(model, feats.astype(np.float32), batch_size, decode_frames)
    f = torch.float32
    pelvis_rot = quat_to_matrix(torch.as_tensor(np.asarray(body_quat)[:, 0], dtype=f))
    root = yaw_matrix(heading_angle(pelvis_rot)) @ root_h  # network root is in the sim pelvis heading frame
    pelvis = sim_pelvis_position(
        torch.as_tensor(np.asarray(body_pos), dtype=f),
        torch.as_tensor(np.asarray(body_quat), dtype=f),
        torch.as_tensor(np.asarray(pelvis_offset), dtype=f),
    )
    with torch.no_grad():
        joints, _, _ = forward_at_pelvis(body, pelvis, root, local, torch.as_tensor(betas, dtype=f))
    return PoseSolution(pelvis, root, local, joints)


def pose_to_record(
    pose: PoseSolution,
    name: str,
    fps: float,
    betas: np.ndarray,
    obj_id: str | None,
    obj_trans: np.ndarray | None,
    obj_quat: np.ndarray | None,
    contacts: np.ndarray | None,
    text: str = "",
    task: str = "",
    source: str = "sim",
    meta: dict[str, Any] | None = None,
):
    """Package a pose as a ``MotionRecord`` (skeleton ``smpl22``, joints filled, object and contacts carried over)."""
    from padhoi.motion.record import MotionRecord

    return MotionRecord(
        name=name,
        fps=float(fps),
        skeleton="smpl22",
        root_trans=pose.pelvis.numpy().astype(np.float32),
        root_rot=matrix_to_quat(pose.root_rot.numpy().astype(np.float64)).astype(np.float32),
        local_rot=matrix_to_quat(pose.local_rot.numpy().astype(np.float64)).astype(np.float32),
        betas=np.asarray(betas, np.float32),
        joints=pose.joints.numpy().astype(np.float32),
        obj_id=obj_id,
        obj_trans=None if obj_trans is None else np.asarray(obj_trans, np.float32),
        obj_rot=None if obj_quat is None else np.asarray(obj_quat, np.float32),
        contacts=None if contacts is None else np.asarray(contacts, bool),
        text=text,
        task=task,
        source=source,
        meta=dict(meta or {}),
    )


def record_pose(record: Any) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """``MotionRecord`` (smpl22) → ``pelvis (T,3)``, ``root_rot (T,3,3)``, ``local_rot (T,21,3,3)`` float32 tensors."""
    f = torch.float32
    return (
        torch.as_tensor(np.asarray(record.root_trans), dtype=f),
        quat_to_matrix(torch.as_tensor(np.asarray(record.root_rot), dtype=f)),
        quat_to_matrix(torch.as_tensor(np.asarray(record.local_rot), dtype=f)),
    )
