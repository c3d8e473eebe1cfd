"""HumanML3D-style motion features (Guo et al. 2022's 263-d layout) of SMPL-22 joints, and their inverse.

Input: ``joints (T, 22, 3)`` world positions (m, padhoi Z-up) and optionally local rotations ``(T, 21, 3, 3)``.
Processing, as HumanML3D: Y-up (x, z, −y), the lowest joint of the clip on the floor, the pelvis at the xz origin
and the body facing +Z at frame 0 (forward = up × across, across = right − left of hips and shoulders). Per frame
``t < T − 1`` (``T − 1`` rows, 263 columns)::

    [0]        root angular velocity about +Y (rad/frame, the half-angle of the quaternion step, as HumanML3D)
    [1:3]      root linear velocity in the root's facing frame, x and z (m/frame)
    [3]        root height (m)
    [4:67]     joints 1..21 relative to the root's ground point, in the root's facing frame (m)
    [67:193]   joints 1..21 local rotations, continuous 6D (HumanML3D: its IK; here padhoi's rotations, canonical
               T-pose rest frame; zeros when the record has none)
    [193:259]  joints 0..21 velocities in the root's facing frame (m/frame)
    [259:263]  foot contacts: left ankle, left foot, right ankle, right foot (squared step < ``FOOT_THRESHOLD``)

``recover_joints`` is the inverse of the position part (HumanML3D's ``recover_from_ric``): features → the processed
joints ``(T − 1, 22, 3)`` (Y-up), so the file can be checked without HumanML3D's code.
"""

from __future__ import annotations

import numpy as np

from padhoi.geometry import rotations as rot

NUM_JOINTS = 22
FEATURE_DIM = 263
FOOT_THRESHOLD = 0.002  # HumanML3D's contact threshold on the squared per-frame displacement (m²)
L_HIP, R_HIP, L_SHOULDER, R_SHOULDER = 1, 2, 16, 17
FEET = ((7, 10), (8, 11))  # (ankle, foot) left, right
Y_UP_FROM_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def _facing_yaw(joints: np.ndarray) -> np.ndarray:
    """``(T,)`` yaw about +Y that turns each frame's forward direction (Y-up joints) to +Z."""
    across = (joints[:, R_HIP] - joints[:, L_HIP]) + (joints[:, R_SHOULDER] - joints[:, L_SHOULDER])
    forward = np.cross(np.array([0.0, 1.0, 0.0]), across)
    return -np.arctan2(forward[:, 0], forward[:, 2])  # rotating by this about +Y brings forward to +Z


def _rot_y(angle: np.ndarray) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    z, o = np.zeros_like(angle), np.ones_like(angle)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def process_joints(joints_world: np.ndarray) -> np.ndarray:
    """World joints ``(T, 22, 3)`` (Z-up) → HumanML3D's processed joints (Y-up, on the floor, pelvis at the xz origin
    and facing +Z at frame 0)."""
    j = np.asarray(joints_world, np.float64)[:, :NUM_JOINTS] @ Y_UP_FROM_Z_UP.T
    j[..., 1] -= j[..., 1].min()
    j -= j[0, 0] * np.array([1.0, 0.0, 1.0])
    return j @ _rot_y(_facing_yaw(j[:1]))[0].T


def humanml3d_features(joints_world: np.ndarray, local_rot: np.ndarray | None = None) -> np.ndarray:
    """``(T − 1, 263)`` features (module docstring) of world joints ``(T, ≥22, 3)``; ``local_rot (T, 21, 3, 3)``."""
    j = process_joints(joints_world)
    t = j.shape[0]
    if t < 2:
        raise ValueError(f"humanml3d_features: needs at least 2 frames, got {t}")
    yaw = _facing_yaw(j)  # per frame: rotate by yaw about +Y to face +Z
    r = _rot_y(yaw)  # (T, 3, 3) world -> facing frame
    step = np.diff(yaw)
    step = (step + np.pi) % (2 * np.pi) - np.pi
    r_velocity = np.sin(step / 2)[
        :, None
    ]  # the quaternion step's y component (HumanML3D: arcsin of it, later)
    r_velocity = np.arcsin(np.clip(r_velocity, -1, 1))
    velocity = np.einsum("tij,tj->ti", r[1:], j[1:, 0] - j[:-1, 0])
    ground = j[:, :1] * np.array([1.0, 0.0, 1.0])
    ric = np.einsum("tij,tkj->tki", r, j[:, 1:] - ground)  # (T, 21, 3)
    local_vel = np.einsum("tij,tkj->tki", r[1:], j[1:] - j[:-1])  # (T-1, 22, 3)
    rot6 = (
        np.zeros((t, 21, 6))
        if local_rot is None
        else rot.matrix_to_rot6d(np.asarray(local_rot, np.float64).reshape(t, 21, 3, 3))
    )
    contacts = [((j[1:, list(f)] - j[:-1, list(f)]) ** 2).sum(-1) < FOOT_THRESHOLD for f in FEET]
    return np.concatenate(
        [
            r_velocity,
            velocity[:, [0, 2]],
            j[:-1, 0, 1:2],
            ric[:-1].reshape(t - 1, -1),
            rot6[:-1].reshape(t - 1, -1),
            local_vel.reshape(t - 1, -1),
            np.concatenate(contacts, -1).astype(np.float64),
        ],
        axis=1,
    )


def recover_joints(features: np.ndarray) -> np.ndarray:
    """The processed joints ``(N, 22, 3)`` (Y-up) of ``(N, 263)`` features: root yaw and ground track integrated
    from the velocities (frame 0 faces +Z at the origin), the other joints from the root-relative positions."""
    f = np.asarray(features, np.float64)
    n = f.shape[0]
    yaw = np.zeros(n)
    yaw[1:] = np.cumsum(2 * f[:-1, 0])  # the facing rotation's angle, from the half-angle steps
    r_inv = np.swapaxes(_rot_y(yaw), -1, -2)  # facing frame -> world
    vel = np.zeros((n, 3))
    vel[1:, [0, 2]] = f[:-1, 1:3]
    root = np.cumsum(np.einsum("tij,tj->ti", r_inv, vel), 0)
    root[:, 1] = f[:, 3]
    ric = f[:, 4:67].reshape(n, 21, 3)
    others = np.einsum("tij,tkj->tki", r_inv, ric) + (root * np.array([1.0, 0.0, 1.0]))[:, None]
    return np.concatenate([root[:, None], others], 1)


__all__ = ["FEATURE_DIM", "humanml3d_features", "process_joints", "recover_joints"]
