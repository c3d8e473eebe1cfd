"""Vectorised (numpy, over N envs) humanoid state features: proprioception and AMP transition features.

All features are expressed in the **heading frame** of the pelvis: origin at the pelvis, yaw
removed (roll/pitch kept), Z-up. Body order = ``HUMANOID_BODY_NAMES``.

``humanoid_obs`` (223-d for 15 bodies; the paper's d_s = 222 plus the pelvis height):
    [pelvis height 1 | 14 non-root body positions rel. pelvis 42 | 15 body rotations 6D 90 |
     15 body linear velocities 45 | 15 body angular velocities 45]
``amp_features`` (per frame, 1+6+3+3+A+A+15 = 92-d for A=32 actions; the discriminator takes
(amp_t, amp_{t+1}) pairs):
    [pelvis height 1 | pelvis rotation 6D in heading frame 6 | pelvis linear velocity 3 |
     pelvis angular velocity 3 | joint angles A (rad) | joint velocities A (rad/s) |
     key body positions rel. pelvis (head, right hand, left hand, right foot, left foot) 15]
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from padhoi.body.constants import HUMANOID_BODY_INDEX
from padhoi.geometry.rotations import heading_inverse_matrix, matrix_to_rot6d, quat_to_matrix

KEY_BODIES: tuple[int, ...] = tuple(
    HUMANOID_BODY_INDEX[n] for n in ("head", "right_hand", "left_hand", "right_foot", "left_foot")
)


@dataclass
class BatchState:
    """Simulator state of N envs at one control frame (world frame, SI units)."""

    body_pos: np.ndarray  # (N, 15, 3)
    body_quat: np.ndarray  # (N, 15, 4) wxyz
    body_linvel: np.ndarray  # (N, 15, 3)
    body_angvel: np.ndarray  # (N, 15, 3)
    joint_pos: np.ndarray  # (N, A) hinge angles, rad
    joint_vel: np.ndarray  # (N, A) rad/s
    obj_pos: np.ndarray  # (N, 3)
    obj_quat: np.ndarray  # (N, 4)
    obj_linvel: np.ndarray  # (N, 3)
    obj_angvel: np.ndarray  # (N, 3)
    contacts: np.ndarray  # (N, 2) bool [left, right] hand–object
    floor_contact: np.ndarray  # (N,) bool: a non-foot, non-hand humanoid geom touches the floor
    power: np.ndarray  # (N,) W, Σ|actuator force · joint velocity|

    @property
    def n(self) -> int:
        return int(self.body_pos.shape[0])

    # derived rotations, computed once per state (observations, AMP features and task rewards share them)
    @cached_property
    def body_rotmat(self) -> np.ndarray:
        """(N, 15, 3, 3) world rotation matrices of the bodies."""
        return quat_to_matrix(self.body_quat)

    @cached_property
    def heading_inv(self) -> np.ndarray:
        """(N, 3, 3) world -> pelvis heading frame (yaw removed), :func:`heading_frame` of the pelvis."""
        return heading_frame(self.body_rotmat[:, 0])

    @cached_property
    def obj_rotmat(self) -> np.ndarray:
        """(N, 3, 3) world rotation matrix of the object."""
        return quat_to_matrix(self.obj_quat)


def heading_frame(root_rot: np.ndarray) -> np.ndarray:
    """(N, 4) pelvis quats or (N, 3, 3) matrices -> (N, 3, 3) matrices mapping world vectors into the heading frame."""
    return heading_inverse_matrix(root_rot)


def to_heading(h_inv: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """Rotate (N, ..., 3) world vectors by (N, 3, 3) heading-inverse matrices.

    Written as three broadcast multiply-adds over the matrix columns (≈2× faster than the
    equivalent ``einsum("nij,nkj->nki")`` on these small batches, same summation order, same bits)."""
    flat = vec.reshape(vec.shape[0], -1, 3)
    cols = h_inv[:, None]  # (N, 1, 3, 3): cols[..., j] is column j, broadcast over the K vectors
    out = cols[..., 0] * flat[..., 0:1] + cols[..., 1] * flat[..., 1:2] + cols[..., 2] * flat[..., 2:3]
    return out.reshape(vec.shape)


def humanoid_obs(
    body_pos: np.ndarray, body_quat: np.ndarray, body_linvel: np.ndarray, body_angvel: np.ndarray
) -> np.ndarray:
    """(N, 223) proprioception in the heading frame (layout in the module docstring)."""
    n = body_pos.shape[0]
    h_inv = heading_frame(body_quat[:, 0])
    root = body_pos[:, 0]
    local_pos = to_heading(h_inv, body_pos[:, 1:] - root[:, None])
    rot = h_inv[:, None] @ quat_to_matrix(body_quat)
    return np.concatenate(
        [
            root[:, 2:3],
            local_pos.reshape(n, -1),
            matrix_to_rot6d(rot).reshape(n, -1),
            to_heading(h_inv, body_linvel).reshape(n, -1),
            to_heading(h_inv, body_angvel).reshape(n, -1),
        ],
        axis=1,
    ).astype(np.float32)


def amp_features(
    body_pos: np.ndarray,
    body_quat: np.ndarray,
    body_linvel: np.ndarray,
    body_angvel: np.ndarray,
    joint_pos: np.ndarray,
    joint_vel: np.ndarray,
) -> np.ndarray:
    """(N, 1+6+3+3+2A+15) AMP per-frame features (layout in the module docstring)."""
    n = body_pos.shape[0]
    h_inv = heading_frame(body_quat[:, 0])
    root = body_pos[:, 0]
    root_rot = h_inv @ quat_to_matrix(body_quat[:, 0])
    key = to_heading(h_inv, body_pos[:, list(KEY_BODIES)] - root[:, None])
    return np.concatenate(
        [
            root[:, 2:3],
            matrix_to_rot6d(root_rot),
            to_heading(h_inv, body_linvel[:, 0]),
            to_heading(h_inv, body_angvel[:, 0]),
            joint_pos,
            joint_vel,
            key.reshape(n, -1),
        ],
        axis=1,
    ).astype(np.float32)


def humanoid_obs_and_amp(
    body_pos: np.ndarray,
    body_quat: np.ndarray,
    body_linvel: np.ndarray,
    body_angvel: np.ndarray,
    joint_pos: np.ndarray,
    joint_vel: np.ndarray,
    body_rotmat: np.ndarray | None = None,
    h_inv: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``(humanoid_obs(...), amp_features(...))`` in one pass (the batched env's hot path).

    The AMP features are rows of the proprioception's heading-frame quantities (pelvis rotation,
    velocities, key-body positions), so the heading frame, the 15 rotation matrices and the rotated
    vectors are computed once; the values equal the two separate functions (tested bit for bit).
    ``body_rotmat`` (N, 15, 3, 3) / ``h_inv`` (N, 3, 3): already computed rotations (:class:`BatchState`'s)."""
    n = body_pos.shape[0]
    body_rotmat = quat_to_matrix(body_quat) if body_rotmat is None else body_rotmat
    h_inv = heading_frame(body_rotmat[:, 0]) if h_inv is None else h_inv
    root = body_pos[:, 0]
    local_pos = to_heading(h_inv, body_pos[:, 1:] - root[:, None])  # (N, 14, 3)
    rot6d = matrix_to_rot6d(h_inv[:, None] @ body_rotmat)  # (N, 15, 6)
    lin = to_heading(h_inv, body_linvel)
    ang = to_heading(h_inv, body_angvel)
    height = root[:, 2:3]
    obs = np.concatenate(
        [height, local_pos.reshape(n, -1), rot6d.reshape(n, -1), lin.reshape(n, -1), ang.reshape(n, -1)],
        axis=1,
    ).astype(np.float32)
    key = local_pos[:, [k - 1 for k in KEY_BODIES]]  # KEY_BODIES are non-root bodies
    amp = np.concatenate(
        [height, rot6d[:, 0], lin[:, 0], ang[:, 0], joint_pos, joint_vel, key.reshape(n, -1)], axis=1
    ).astype(np.float32)
    return obs, amp


def humanoid_obs_dim(num_bodies: int = 15) -> int:
    return 1 + 3 * (num_bodies - 1) + 6 * num_bodies + 3 * num_bodies + 3 * num_bodies


def amp_obs_dim(num_actions: int) -> int:
    return 1 + 6 + 3 + 3 + 2 * num_actions + 3 * len(KEY_BODIES)


__all__ = [
    "BatchState",
    "heading_frame",
    "to_heading",
    "humanoid_obs",
    "amp_features",
    "humanoid_obs_and_amp",
    "humanoid_obs_dim",
    "amp_obs_dim",
    "KEY_BODIES",
]
