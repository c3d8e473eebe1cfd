"""The 15-body physics humanoid as kinematic data: FK, the 270-d retargeter feature, SMPL -> humanoid view.

Rest pose (all local rotations identity): standing, facing +X, left +Y, Z-up; body origins at
``HUMANOID_OFFSETS`` from the parent (``padhoi.body.constants``). Quaternions are wxyz.

**270-d feature** (:func:`humanoid_features`), per frame, body-major: ``feat[t, 18*b : 18*(b+1)]``
for body ``b`` in ``HUMANOID_BODY_NAMES`` order holds

=========  ===================================================================================
[0:6]      local rotation, 6D: ``R_parent(b)ᵀ R_b`` (world rotations); root: ``H_tᵀ R_root``
[6:12]     global rotation in the root heading frame, 6D: ``H_tᵀ R_b``
[12:15]    linear velocity of the body origin in the root heading frame: ``H_tᵀ v_b`` (m/s)
[15:18]    angular velocity in the root heading frame: ``H_tᵀ ω_b`` (rad/s)
=========  ===================================================================================

where ``H_t`` is the yaw-only rotation of the root at frame t (``heading_angle`` of the pelvis'
+X axis), 6D is the first two matrix columns, ``v`` central finite differences (one-sided at the
ends) of world positions and ``ω = log(R_{t+1} R_tᵀ)·fps`` (last frame repeats). The feature is
invariant to world yaw and to horizontal translation; positions are not part of it.
"""

from __future__ import annotations

import numpy as np
import torch

from padhoi.body.constants import HUMANOID_BODY_NAMES, HUMANOID_OFFSETS, HUMANOID_PARENTS, HUMANOID_TO_SMPL
from padhoi.geometry import rotations as rot

NUM_HUMANOID_BODIES = 15
HUMANOID_FEATURE_DIM = 18 * NUM_HUMANOID_BODIES  # 270
FEATURE_SLICES = {
    "local_rot6d": slice(0, 6),
    "global_rot6d": slice(6, 12),
    "lin_vel": slice(12, 15),
    "ang_vel": slice(15, 18),
}


def _offsets_like(x):
    off = np.asarray(HUMANOID_OFFSETS, dtype=np.float64)
    if isinstance(x, torch.Tensor):
        return torch.as_tensor(off, dtype=x.dtype, device=x.device)
    return off.astype(x.dtype if np.issubdtype(x.dtype, np.floating) else np.float64)


def humanoid_fk(root_pos, root_quat, local_quat, offsets=None):
    """FK of the 15-body humanoid (numpy or torch, batched, differentiable).

    ``root_pos (..., 3)`` world pelvis, ``root_quat (..., 4)`` wxyz, ``local_quat (..., 14, 4)``
    (bodies 1..14 relative to their parent) -> ``body_pos (..., 15, 3)``, ``body_quat (..., 15, 4)`` world.
    ``offsets (15, 3)`` overrides the rest offsets (default ``HUMANOID_OFFSETS``).
    """
    if local_quat.shape[-2:] != (14, 4):
        raise ValueError(f"local_quat: expected shape (..., 14, 4), got {tuple(local_quat.shape)}")
    if root_quat.shape[-1] != 4 or root_pos.shape[-1] != 3:
        raise ValueError(
            f"root_pos/root_quat: expected (..., 3)/(..., 4), got {tuple(root_pos.shape)}/{tuple(root_quat.shape)}"
        )
    off = _offsets_like(root_pos) if offsets is None else offsets
    quats = [root_quat]
    pos = [root_pos]
    for b in range(1, NUM_HUMANOID_BODIES):
        p = HUMANOID_PARENTS[b]
        lead = quats[p].shape[:-1]
        ob = off[b].expand(*lead, 3) if isinstance(off, torch.Tensor) else np.broadcast_to(off[b], (*lead, 3))
        pos.append(pos[p] + rot.quat_rotate(quats[p], ob))
        quats.append(rot.quat_mul(quats[p], local_quat[..., b - 1, :]))
    xp = torch if isinstance(root_pos, torch.Tensor) else np
    if xp is torch:
        shape_q = torch.broadcast_shapes(*[q.shape for q in quats])
        shape_p = torch.broadcast_shapes(*[q.shape for q in pos])
        return torch.stack([q.expand(shape_p) for q in pos], -2), torch.stack(
            [q.expand(shape_q) for q in quats], -2
        )
    shape_q = np.broadcast_shapes(*[q.shape for q in quats])
    shape_p = np.broadcast_shapes(*[q.shape for q in pos])
    return (
        np.stack([np.broadcast_to(q, shape_p) for q in pos], -2),
        np.stack([np.broadcast_to(q, shape_q) for q in quats], -2),
    )


def humanoid_local_quats(body_quat):
    """World ``body_quat (..., 15, 4)`` -> local ``(..., 14, 4)`` relative to the parent (inverse of FK)."""
    parents = list(HUMANOID_PARENTS[1:])
    return rot.quat_normalize(
        rot.quat_mul(rot.quat_conjugate(body_quat[..., parents, :]), body_quat[..., 1:, :])
    )


def humanoid_features(body_pos, body_quat, fps: float):
    """``body_pos (T, 15, 3)``, ``body_quat (T, 15, 4)`` world, fps -> ``(T, 270)`` (see module docstring).

    numpy or torch (differentiable). T >= 2 for meaningful velocities (T = 1 gives zeros)."""
    if (
        body_pos.ndim != 3
        or tuple(body_pos.shape[1:]) != (15, 3)
        or tuple(body_quat.shape) != (body_pos.shape[0], 15, 4)
    ):
        raise ValueError(
            f"humanoid_features: expected body_pos (T, 15, 3) and body_quat (T, 15, 4), got "
            f"{tuple(body_pos.shape)} and {tuple(body_quat.shape)}"
        )
    if fps <= 0:
        raise ValueError(f"humanoid_features: fps must be > 0, got {fps}")
    is_t = isinstance(body_pos, torch.Tensor)
    mats = rot.quat_to_matrix(body_quat)  # (T, 15, 3, 3)
    heading = rot.yaw_matrix(rot.heading_angle(mats[:, 0]))  # (T, 3, 3)
    h_inv = heading.transpose(-1, -2) if is_t else np.swapaxes(heading, -1, -2)
    h_inv_b = h_inv[:, None]
    parents = list(HUMANOID_PARENTS[1:])
    par_t = mats[:, parents].transpose(-1, -2) if is_t else np.swapaxes(mats[:, parents], -1, -2)
    local = par_t @ mats[:, 1:]
    root_local = h_inv @ mats[:, 0]
    cat = torch.cat if is_t else np.concatenate
    local_all = cat([root_local[:, None], local], 1)
    glob = h_inv_b @ mats
    lin = rot.linear_velocity(body_pos, fps)
    ang = rot.angular_velocity(mats, fps)
    lin_h = (h_inv_b @ lin[..., None])[..., 0]
    ang_h = (h_inv_b @ ang[..., None])[..., 0]
    feat = cat([rot.matrix_to_rot6d(local_all), rot.matrix_to_rot6d(glob), lin_h, ang_h], -1)  # (T, 15, 18)
    return feat.reshape(feat.shape[0], HUMANOID_FEATURE_DIM)


# Rest-pose difference at the arms: SMPL's T-pose arms point along ±Y (palms down), the humanoid's hang
# along -Z (palms inward). A humanoid arm body's world rotation is R_smpl · C with C = Rx(±90°), which takes
# the humanoid's rest arm onto the SMPL one (left +90°, right -90°; upper arm, lower arm and hand alike).
_S = 0.5**0.5
ARM_REST_CORRECTION: dict[str, tuple[float, float, float, float]] = {
    **{n: (_S, _S, 0.0, 0.0) for n in ("left_upper_arm", "left_lower_arm", "left_hand")},
    **{n: (_S, -_S, 0.0, 0.0) for n in ("right_upper_arm", "right_lower_arm", "right_hand")},
}
_REST_CORRECTION = np.tile(
    [1.0, 0.0, 0.0, 0.0], (len(HUMANOID_BODY_NAMES), 1)
)  # (15, 4) wxyz, identity off the arms
for _name, _q in ARM_REST_CORRECTION.items():
    _REST_CORRECTION[HUMANOID_BODY_NAMES.index(_name)] = _q
del _name, _q
HUMANOID_FEATURE_VERSION = (
    2  # 2: arm rest correction in smpl_to_humanoid_bodies (1 treated both rests as equal)
)


def smpl_to_humanoid_bodies(joints, global_rot):
    """What the simulator would report for an SMPL-22 motion.

    ``joints (..., 24, 3)``, ``global_rot (..., 22, 3, 3)`` world (canonical body frame, see
    ``padhoi.body.kinematic``) -> ``body_pos (..., 15, 3)``, ``body_quat (..., 15, 4)`` wxyz: body
    b takes position of SMPL joint ``HUMANOID_TO_SMPL[b]`` and its world rotation times the body's rest
    correction (``ARM_REST_CORRECTION``; identity for every non-arm body: both rests are Z-up, facing +X,
    left +Y, legs straight), so that a humanoid posed with these rotations points its bones where the
    SMPL body does.
    """
    idx = list(HUMANOID_TO_SMPL)
    if joints.shape[-2:] != (24, 3) or global_rot.shape[-3:] != (22, 3, 3):
        raise ValueError(
            f"smpl_to_humanoid_bodies: expected (...,24,3) and (...,22,3,3), got {tuple(joints.shape)}, {tuple(global_rot.shape)}"
        )
    quat = rot.matrix_to_quat(global_rot[..., idx, :, :])
    if isinstance(quat, torch.Tensor):
        c = torch.as_tensor(_REST_CORRECTION, dtype=quat.dtype, device=quat.device).expand(quat.shape)
    else:
        c = np.broadcast_to(_REST_CORRECTION.astype(quat.dtype), quat.shape)
    return joints[..., idx, :], rot.quat_mul(quat, c)


__all__ = [
    "humanoid_fk",
    "humanoid_local_quats",
    "humanoid_features",
    "smpl_to_humanoid_bodies",
    "ARM_REST_CORRECTION",
    "HUMANOID_FEATURE_VERSION",
    "HUMANOID_FEATURE_DIM",
    "FEATURE_SLICES",
    "NUM_HUMANOID_BODIES",
]
