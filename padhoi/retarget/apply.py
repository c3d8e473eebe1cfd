"""Apply the coarse retargeter to simulator episodes and package results as ``MotionRecord``s."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

from padhoi.geometry.rotations import heading_angle, matrix_to_quat, quat_to_matrix, yaw_matrix
from padhoi.retarget.body_utils import BodyModelLike, forward_at_pelvis
from padhoi.retarget.ik import PoseSolution, sim_pelvis_position
from padhoi.retarget.modeling_retarget import CoarseRetargeter, predict_rotations_many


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
    bf16: bool = False,
) -> PoseSolution:
    """Humanoid ``body_pos (T,15,3)`` [m] / ``body_quat (T,15,4)`` (world, wxyz) at ``fps`` [Hz] → SMPL-22 pose
    (sliding windows, batched; :func:`coarse_retarget_many` of one episode).

    Rotations come from the network (``predict_rotations``; ``decode_frames`` windows' last frames each); the pelvis
    from the simulator pelvis + fitted offset. ``bf16``: bfloat16 network (opt-in, ~0.5° max rotation change).
    """
    return coarse_retarget_many(
        model, body, betas, pelvis_offset, [(body_pos, body_quat, fps)], batch_size, decode_frames, bf16
    )[0]


def coarse_retarget_many(
    model: CoarseRetargeter,
    body: BodyModelLike,
    betas: np.ndarray,
    pelvis_offset: np.ndarray,
    episodes: Sequence[tuple[np.ndarray, np.ndarray, float]],
    batch_size: int = 1024,
    decode_frames: int = 1,
    bf16: bool = False,
) -> list[PoseSolution]:
    """:func:`coarse_retarget` of several episodes ``(body_pos (T_i,15,3), body_quat (T_i,15,4), fps)`` at once:
    the windows of all episodes share the network's batches (``predict_rotations_many``) and one FK call covers
    all frames. Returns one ``PoseSolution`` per episode (``pelvis (T_i,3)``, ``root_rot (T_i,3,3)``,
    ``local_rot (T_i,21,3,3)``, ``joints (T_i,24,3)``), equal to one-by-one calls to float rounding."""
    from padhoi.body.humanoid import humanoid_features

    if not episodes:
        return []
    feats = []
    for body_pos, body_quat, fps in episodes:
        f = humanoid_features(np.asarray(body_pos, np.float64), np.asarray(body_quat, np.float64), fps)
        f = f.detach().numpy() if isinstance(f, torch.Tensor) else np.asarray(f)
        feats.append(f.astype(np.float32))
    rots = predict_rotations_many(model, feats, batch_size, decode_frames, bf16)
    f32 = torch.float32
    pos = torch.cat([torch.as_tensor(np.asarray(p), dtype=f32) for p, _, _ in episodes])  # (ΣT, 15, 3)
    quat = torch.cat([torch.as_tensor(np.asarray(q), dtype=f32) for _, q, _ in episodes])  # (ΣT, 15, 4)
    root_h = torch.cat([r for r, _ in rots])
    local = torch.cat([lr for _, lr in rots])
    pelvis_rot = quat_to_matrix(quat[:, 0])
    root = yaw_matrix(heading_angle(pelvis_rot)) @ root_h  # network root is in the sim pelvis heading frame
    pelvis = sim_pelvis_position(pos, quat, torch.as_tensor(np.asarray(pelvis_offset), dtype=f32))
    with torch.no_grad():
        joints, _, _ = forward_at_pelvis(body, pelvis, root, local, torch.as_tensor(betas, dtype=f32))
    counts = [r.shape[0] for r, _ in rots]
    return [
        PoseSolution(*(x.clone() for x in parts))  # own storage per episode, not views of the batch
        for parts in zip(
            pelvis.split(counts), root.split(counts), local.split(counts), joints.split(counts), strict=True
        )
    ]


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
