"""The per-frame HOI diffusion feature (216 + 4) and window canonicalisation (docs/paper.md#per-frame-feature).

Layout of one frame (``FEATURE_DIM = 216``, ``FEATURE_DIM_WITH_CONTACTS = 220``)::

    [0:3)     OBJ_TRANS  object translation (m), the object-frame origin in the world/canonical frame
    [3:12)    OBJ_ROT    object rotation matrix, row-major (R[0,0], R[0,1], ..., R[2,2])
    [12:84)   JOINTS     24 SMPL joint positions (m), joint-major: joint j at [12+3j, 15+3j)
    [84:216)  ROT6D      22 SMPL joint *global* rotations, continuous 6D (first two matrix columns),
                         joint j at [84+6j, 90+6j)
    [216:220) CONTACTS   left hand, right hand, left foot, right foot contact in {0, 1}
                         (feet are zeros when the source has no foot labels)

Canonical frame of a window: rotate the world about +Z by ``-yaw`` and shift so that the pelvis
(joint 0) of frame 0 sits at the xy origin, where ``yaw = heading_angle(pelvis global rotation at
frame 0)``; heights are untouched. ``canon = (yaw, x, y)`` (radians, metres) maps back:
``p_world = Rz(yaw) p_canon + (x, y, 0)``; rotations ``R_world = Rz(yaw) R_canon``.

Every function is pure and works on numpy arrays and torch tensors alike (torch stays
differentiable), batched over leading dims: features ``(..., T, D)``, canon ``(..., 3)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from padhoi.geometry.rotations import heading_angle, rot6d_to_matrix, yaw_matrix

Array = Any  # np.ndarray | torch.Tensor

NUM_JOINTS = 24  # SMPL-22 + 2 hand joints (positions)
NUM_ROT_JOINTS = 22  # joints with a rotation
NUM_CONTACTS = 4  # [left hand, right hand, left foot, right foot]

OBJ_TRANS = slice(0, 3)
OBJ_ROT = slice(3, 12)
JOINTS = slice(12, 12 + 3 * NUM_JOINTS)  # 12:84
ROT6D = slice(84, 84 + 6 * NUM_ROT_JOINTS)  # 84:216
CONTACTS = slice(216, 220)
OBJECT = slice(0, 12)  # object state (translation + rotation)
HUMAN = slice(12, 216)  # human pose (joints + rotations)
OBJ_XY = slice(0, 2)
OBJ_XYZ = slice(0, 3)
FEATURE_DIM = 216
FEATURE_DIM_WITH_CONTACTS = 220
WAYPOINT_FRAMES: tuple[int, ...] = (29, 59, 89)  # object-xy waypoints inside a 120-frame window

FEATURE_SLICES: dict[str, slice] = {
    "obj_trans": OBJ_TRANS,
    "obj_rot": OBJ_ROT,
    "joints": JOINTS,
    "rot6d": ROT6D,
    "contacts": CONTACTS,
}


def _is_torch(x: Array) -> bool:
    return type(x).__module__.startswith("torch")


def _xp(x: Array):
    if _is_torch(x):
        import torch

        return torch
    return np


def _check_dim(features: Array, name: str = "features") -> int:
    d = features.shape[-1]
    if d not in (FEATURE_DIM, FEATURE_DIM_WITH_CONTACTS):
        raise ValueError(
            f"{name}: last dim is {d}; expected {FEATURE_DIM} or {FEATURE_DIM_WITH_CONTACTS} "
            "(build it with padhoi.dataset.features.sequence_to_features)"
        )
    if features.ndim < 2:
        raise ValueError(f"{name}: shape {tuple(features.shape)} needs at least (T, D)")
    return d


def sequence_to_features(
    joints: Array, global_rot6d: Array, obj_trans: Array, obj_rot: Array, contacts: Array | None = None
) -> Array:
    """Stack one sequence into diffusion features.

    joints ``(..., T, 24, 3)`` world positions (m); global_rot6d ``(..., T, 22, 6)`` world joint
    rotations in 6D; obj_trans ``(..., T, 3)`` (m); obj_rot ``(..., T, 3, 3)`` matrices; contacts
    ``(..., T, 4)`` (or ``(..., T, 2)`` hands only, feet padded with zeros) or None.
    Returns ``(..., T, 216)`` without contacts, ``(..., T, 220)`` with.
    """
    lead = joints.shape[:-2]
    checks = {
        "joints": (joints, (NUM_JOINTS, 3)),
        "global_rot6d": (global_rot6d, (NUM_ROT_JOINTS, 6)),
        "obj_trans": (obj_trans, (3,)),
        "obj_rot": (obj_rot, (3, 3)),
    }
    for name, (arr, tail) in checks.items():
        if tuple(arr.shape[-len(tail) :]) != tail or tuple(arr.shape[: arr.ndim - len(tail)]) != tuple(lead):
            raise ValueError(
                f"sequence_to_features: {name} has shape {tuple(arr.shape)}; expected "
                f"{tuple(lead) + tail} (leading dims (..., T) = {tuple(lead)})"
            )
    xp = _xp(joints)
    parts = [
        obj_trans,
        obj_rot.reshape(*lead, 9),
        joints.reshape(*lead, 3 * NUM_JOINTS),
        global_rot6d.reshape(*lead, 6 * NUM_ROT_JOINTS),
    ]
    if contacts is not None:
        if tuple(contacts.shape[:-1]) != tuple(lead) or contacts.shape[-1] not in (2, 4):
            raise ValueError(
                f"sequence_to_features: contacts has shape {tuple(contacts.shape)}; expected "
                f"{tuple(lead) + (4,)} [l_hand, r_hand, l_foot, r_foot] or {tuple(lead) + (2,)}"
            )
        c = contacts.astype(joints.dtype) if not _is_torch(contacts) else contacts.to(joints.dtype)
        if c.shape[-1] == 2:
            c = xp.concatenate([c, xp.zeros_like(c)], -1)
        parts.append(c)
    if _is_torch(joints):
        return xp.concatenate([p.to(joints.dtype) for p in parts], -1)
    return np.concatenate([np.asarray(p, dtype=joints.dtype) for p in parts], -1)


def features_to_sequence(features: Array, orthonormalize: bool = False) -> dict[str, Array]:
    """Split ``(..., T, D)`` features into ``obj_trans (..., T, 3)``, ``obj_rot (..., T, 3, 3)``,
    ``joints (..., T, 24, 3)``, ``global_rot6d (..., T, 22, 6)``, ``rot_mats (..., T, 22, 3, 3)`` and
    ``contacts (..., T, 4)`` (None when D = 216). ``orthonormalize`` projects the (possibly generated)
    object rotation onto SO(3) by SVD; joint matrices always go through Gram–Schmidt."""
    d = _check_dim(features)
    lead = features.shape[:-1]
    out = {
        "obj_trans": features[..., OBJ_TRANS],
        "obj_rot": features[..., OBJ_ROT].reshape(*lead, 3, 3),
        "joints": features[..., JOINTS].reshape(*lead, NUM_JOINTS, 3),
        "global_rot6d": features[..., ROT6D].reshape(*lead, NUM_ROT_JOINTS, 6),
        "contacts": features[..., CONTACTS] if d == FEATURE_DIM_WITH_CONTACTS else None,
    }
    out["rot_mats"] = rot6d_to_matrix(out["global_rot6d"])
    if orthonormalize:
        out["obj_rot"] = project_to_rotation(out["obj_rot"])
    return out


def project_to_rotation(m: Array) -> Array:
    """Nearest rotation matrix (Frobenius) to ``(..., 3, 3)`` by SVD, det fixed to +1."""
    xp = _xp(m)
    u, _, vh = xp.linalg.svd(m)
    det = xp.linalg.det(u @ vh)
    ones = xp.ones_like(det)
    fix = xp.stack([ones, ones, det], -1)
    return (u * fix[..., None, :]) @ vh


def canonical_transform(features: Array) -> Array:
    """``(..., T, D)`` world features → canon ``(..., 3)`` = (yaw rad, x m, y m) of frame 0:
    yaw = heading of the pelvis global rotation, (x, y) = pelvis joint position."""
    _check_dim(features)
    f0 = features[..., 0, :]
    pelvis_rot = rot6d_to_matrix(f0[..., ROT6D.start : ROT6D.start + 6])
    yaw = heading_angle(pelvis_rot)
    xy = f0[..., JOINTS.start : JOINTS.start + 2]
    return _xp(features).concatenate([yaw[..., None], xy], -1)


def _rigid_yaw(features: Array, yaw: Array, shift_xy: Array, translate_first: bool) -> Array:
    """Rotate every feature part about +Z by ``yaw`` (..., ) and translate points by ``shift_xy`` (..., 2);
    translation applied before the rotation when ``translate_first`` (world → canonical)."""
    xp = _xp(features)
    d = features.shape[-1]
    lead = features.shape[:-1]
    rz = yaw_matrix(yaw)  # (..., 3, 3)
    zero = xp.zeros_like(shift_xy[..., :1])
    shift = xp.concatenate([shift_xy, zero], -1)[..., None, None, :]  # (..., 1, 1, 3)

    points = xp.concatenate(
        [features[..., OBJ_TRANS][..., None, :], features[..., JOINTS].reshape(*lead, NUM_JOINTS, 3)], -2
    )  # (..., T, 25, 3)
    rz_t = rz.swapaxes(-1, -2)[..., None, :, :]  # (..., 1, 3, 3); row vectors: v' = v @ Rzᵀ
    if translate_first:
        points = (points + shift) @ rz_t
    else:
        points = points @ rz_t + shift
    obj_rot = rz[..., None, :, :] @ features[..., OBJ_ROT].reshape(*lead, 3, 3)
    cols = features[..., ROT6D].reshape(*lead, 2 * NUM_ROT_JOINTS, 3) @ rz_t
    parts = [
        points[..., 0, :],
        obj_rot.reshape(*lead, 9),
        points[..., 1:, :].reshape(*lead, 3 * NUM_JOINTS),
        cols.reshape(*lead, 6 * NUM_ROT_JOINTS),
    ]
    if d == FEATURE_DIM_WITH_CONTACTS:
        parts.append(features[..., CONTACTS])
    return xp.concatenate(parts, -1)


def to_canonical(features: Array, canon: Array) -> Array:
    """Map world features ``(..., T, D)`` into the canonical frame given by canon ``(..., 3)``."""
    _check_dim(features)
    return _rigid_yaw(features, -canon[..., 0], -canon[..., 1:3], translate_first=True)


def decanonicalize(features: Array, canon: Array) -> Array:
    """Map canonical features ``(..., T, D)`` back to the world with canon ``(..., 3)`` = (yaw, x, y)."""
    _check_dim(features)
    return _rigid_yaw(features, canon[..., 0], canon[..., 1:3], translate_first=False)


def canonicalize_window(features: Array) -> tuple[Array, Array]:
    """World window ``(..., T, D)`` → (canonical features ``(..., T, D)``, canon ``(..., 3)``):
    frame 0's pelvis faces +X (heading 0) and stands over the xy origin."""
    canon = canonical_transform(features)
    return to_canonical(features, canon), canon


def condition_mask(
    window: int, length: int, dim: int = FEATURE_DIM, waypoint_frames: tuple[int, ...] = WAYPOINT_FRAMES
) -> np.ndarray:
    """Which feature entries are given as conditions, ``(window, dim)`` bool (docs/paper.md#conditioning).

    Frame 0: the full object state and human pose (dims 0:216; contacts are never given).
    Last valid frame ``length - 1``: object xyz. ``waypoint_frames`` earlier than the last valid
    frame: object xy.
    """
    if dim not in (FEATURE_DIM, FEATURE_DIM_WITH_CONTACTS):
        raise ValueError(f"condition_mask: dim={dim}; expected {FEATURE_DIM} or {FEATURE_DIM_WITH_CONTACTS}")
    if not 1 <= length <= window:
        raise ValueError(f"condition_mask: length={length} must be in [1, window={window}]")
    mask = np.zeros((window, dim), dtype=bool)
    for f in waypoint_frames:
        if 0 < f < length - 1:
            mask[f, OBJ_XY] = True
    mask[length - 1, OBJ_XYZ] = True
    mask[0, :FEATURE_DIM] = True
    return mask


def global_rotations(root_rot: np.ndarray, local_rot: np.ndarray) -> np.ndarray:
    """World rotation matrices of the 22 SMPL joints ``(T, 22, 3, 3)`` from the root rotation
    ``(T, 3, 3)`` and joints 1..21 local rotations ``(T, 21, 3, 3)`` (parent frame), composed down
    the SMPL tree (``padhoi.body.constants.SMPL_PARENTS``)."""
    from padhoi.body.constants import SMPL_PARENTS

    t = root_rot.shape[0]
    if root_rot.shape != (t, 3, 3) or local_rot.shape != (t, NUM_ROT_JOINTS - 1, 3, 3):
        raise ValueError(
            f"global_rotations: root_rot {root_rot.shape} / local_rot {local_rot.shape}; "
            f"expected (T, 3, 3) / (T, 21, 3, 3)"
        )
    out = np.empty((t, NUM_ROT_JOINTS, 3, 3), dtype=np.float64)
    out[:, 0] = root_rot
    for j in range(1, NUM_ROT_JOINTS):
        out[:, j] = out[:, SMPL_PARENTS[j]] @ local_rot[:, j - 1]
    return out


__all__ = [
    "NUM_JOINTS",
    "NUM_ROT_JOINTS",
    "NUM_CONTACTS",
    "OBJ_TRANS",
    "OBJ_ROT",
    "JOINTS",
    "ROT6D",
    "CONTACTS",
    "OBJECT",
    "HUMAN",
    "OBJ_XY",
    "OBJ_XYZ",
    "FEATURE_DIM",
    "FEATURE_DIM_WITH_CONTACTS",
    "WAYPOINT_FRAMES",
    "FEATURE_SLICES",
    "sequence_to_features",
    "features_to_sequence",
    "project_to_rotation",
    "canonical_transform",
    "to_canonical",
    "decanonicalize",
    "canonicalize_window",
    "condition_mask",
    "global_rotations",
]
