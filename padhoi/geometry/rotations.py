"""The one rotation-utilities module of padhoi.

Works on numpy arrays and torch tensors alike (batched over leading dims, differentiable under
torch). Conventions: quaternions are ``wxyz``, unit norm; rotation matrices act on column vectors
(``v_world = R @ v_local``); axis-angle is a 3-vector whose norm is the angle in radians;
continuous 6D (Zhou et al.) is the first two *columns* of the matrix, flattened as
``[R[:,0], R[:,1]]`` -> shape ``(..., 6)``. World frame is Z-up; the *heading* of a body is its
yaw about +Z, measured from +X of its local forward axis (+X).
"""

from __future__ import annotations

from typing import Any

import numpy as np

try:  # torch is a hard dependency of padhoi, but keep numpy-only use cheap to import
    import torch
except ImportError:  # pragma: no cover
    torch = None  # type: ignore[assignment]

Array = Any  # np.ndarray | torch.Tensor

_EPS = 1e-12


def _is_torch(x: Array) -> bool:
    return torch is not None and isinstance(x, torch.Tensor)


def _xp(x: Array):
    return torch if _is_torch(x) else np


def _stack(xs: list, axis: int) -> Array:
    return _xp(xs[0]).stack(xs, axis)


def _cross(a: Array, b: Array) -> Array:
    if _is_torch(a):
        return torch.linalg.cross(a, b, dim=-1)
    return np.cross(a, b, axis=-1)


def _norm(x: Array, keepdim: bool = True) -> Array:
    if _is_torch(x):
        return torch.linalg.norm(x, dim=-1, keepdim=keepdim)
    return np.linalg.norm(x, axis=-1, keepdims=keepdim)


def _clip(x: Array, lo: float, hi: float) -> Array:
    return x.clamp(lo, hi) if _is_torch(x) else np.clip(x, lo, hi)


def _atan2(y: Array, x: Array) -> Array:
    return torch.atan2(y, x) if _is_torch(y) else np.arctan2(y, x)


def _sinc_safe(angle: Array) -> Array:
    """sin(angle)/angle, exact at 0 (Taylor series below 1e-4)."""
    xp = _xp(angle)
    small = angle.abs() < 1e-4 if _is_torch(angle) else np.abs(angle) < 1e-4
    safe = xp.where(small, xp.ones_like(angle), angle)
    return xp.where(small, 1.0 - angle * angle / 6.0, xp.sin(safe) / safe)


# --------------------------------------------------------------------------- quaternions (wxyz)
def quat_normalize(q: Array) -> Array:
    """(..., 4) -> unit quaternion, sign chosen so w >= 0."""
    xp = _xp(q)
    q = q / (_norm(q) + _EPS)
    return xp.where(q[..., :1] < 0, -q, q)


def quat_mul(a: Array, b: Array) -> Array:
    """Hamilton product a*b of (..., 4) wxyz quaternions."""
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return _stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        -1,
    )


def quat_conjugate(q: Array) -> Array:
    """Inverse of a unit quaternion (..., 4)."""
    return q * (q.new_tensor([1.0, -1.0, -1.0, -1.0]) if _is_torch(q) else np.array([1.0, -1.0, -1.0, -1.0]))


def quat_rotate(q: Array, v: Array) -> Array:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4)."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


def quat_to_matrix(q: Array) -> Array:
    """(..., 4) wxyz -> (..., 3, 3)."""
    q = q / (_norm(q) + _EPS)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    rows = [
        1 - 2 * (y * y + z * z),
        2 * (x * y - w * z),
        2 * (x * z + w * y),
        2 * (x * y + w * z),
        1 - 2 * (x * x + z * z),
        2 * (y * z - w * x),
        2 * (x * z - w * y),
        2 * (y * z + w * x),
        1 - 2 * (x * x + y * y),
    ]
    m = _stack(rows, -1)
    return m.reshape(*q.shape[:-1], 3, 3)


def matrix_to_quat(m: Array) -> Array:
    """(..., 3, 3) -> (..., 4) wxyz with w >= 0. Stable for all rotations (incl. angle π)."""
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # four candidate (un-normalised) quaternions, pick the best-conditioned one per element
    cands = _stack(
        [
            _stack(
                [
                    1 + m00 + m11 + m22,
                    m[..., 2, 1] - m[..., 1, 2],
                    m[..., 0, 2] - m[..., 2, 0],
                    m[..., 1, 0] - m[..., 0, 1],
                ],
                -1,
            ),
            _stack(
                [
                    m[..., 2, 1] - m[..., 1, 2],
                    1 + m00 - m11 - m22,
                    m[..., 0, 1] + m[..., 1, 0],
                    m[..., 0, 2] + m[..., 2, 0],
                ],
                -1,
            ),
            _stack(
                [
                    m[..., 0, 2] - m[..., 2, 0],
                    m[..., 0, 1] + m[..., 1, 0],
                    1 - m00 + m11 - m22,
                    m[..., 1, 2] + m[..., 2, 1],
                ],
                -1,
            ),
            _stack(
                [
                    m[..., 1, 0] - m[..., 0, 1],
                    m[..., 0, 2] + m[..., 2, 0],
                    m[..., 1, 2] + m[..., 2, 1],
                    1 - m00 - m11 + m22,
                ],
                -1,
            ),
        ],
        -2,
    )  # (..., 4 candidates, 4)
    diag = _stack([1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], -1)
    if _is_torch(m):
        best = diag.argmax(-1)
        q = torch.gather(cands, -2, best[..., None, None].expand(*best.shape, 1, 4)).squeeze(-2)
    else:
        best = diag.argmax(-1)
        q = np.take_along_axis(cands, best[..., None, None], axis=-2)[..., 0, :]
    return quat_normalize(q)


def axis_angle_to_quat(aa: Array) -> Array:
    """(..., 3) axis-angle -> (..., 4) wxyz. Smooth at the identity."""
    half = 0.5 * _norm(aa)
    parts = [_xp(aa).cos(half), aa * 0.5 * _sinc_safe(half)]
    return torch.cat(parts, -1) if _is_torch(aa) else np.concatenate(parts, -1)


def quat_to_axis_angle(q: Array) -> Array:
    """(..., 4) wxyz -> (..., 3) axis-angle with angle in [0, π]."""
    q = quat_normalize(q)
    sin_half = _norm(q[..., 1:])
    half = _atan2(sin_half, q[..., :1])
    # vec = axis·sin(half) and sinc(half) = sin(half)/half, so vec/sinc = axis·half
    return 2.0 * q[..., 1:] / _sinc_safe(half)


def axis_angle_to_matrix(aa: Array) -> Array:
    """(..., 3) -> (..., 3, 3) (Rodrigues via quaternion; differentiable at 0)."""
    return quat_to_matrix(axis_angle_to_quat(aa))


def matrix_to_axis_angle(m: Array) -> Array:
    """(..., 3, 3) -> (..., 3)."""
    return quat_to_axis_angle(matrix_to_quat(m))


# --------------------------------------------------------------------------- continuous 6D
def matrix_to_rot6d(m: Array) -> Array:
    """(..., 3, 3) -> (..., 6): first two columns, ``[R[:,0], R[:,1]]``."""
    xp = _xp(m)
    cols = [m[..., :, 0], m[..., :, 1]]
    return torch.cat(cols, -1) if _is_torch(m) else xp.concatenate(cols, -1)


def rot6d_to_matrix(d6: Array) -> Array:
    """(..., 6) -> (..., 3, 3) by Gram–Schmidt (any 6-vector maps to a valid rotation)."""
    a1, a2 = d6[..., :3], d6[..., 3:6]
    b1 = a1 / (_norm(a1) + _EPS)
    b2 = a2 - (b1 * a2).sum(-1)[..., None] * b1
    b2 = b2 / (_norm(b2) + _EPS)
    b3 = _cross(b1, b2)
    return _stack([b1, b2, b3], -1)


# --------------------------------------------------------------------------- heading (yaw about +Z)
def as_matrix(rot: Array) -> Array:
    """(..., 4) wxyz quaternions -> (..., 3, 3) matrices; (..., 3, 3) matrices pass through unchanged."""
    return quat_to_matrix(rot) if rot.shape[-1] == 4 else rot


def heading_angle(rot: Array) -> Array:
    """Yaw (rad) of the local +X axis projected on the ground, from a (..., 3, 3) matrix or (..., 4) quat."""
    rot = as_matrix(rot)
    return _atan2(rot[..., 1, 0], rot[..., 0, 0])


def yaw_matrix(yaw: Array) -> Array:
    """(...) yaw in radians -> (..., 3, 3) rotation about +Z."""
    xp = _xp(yaw)
    c, s = xp.cos(yaw), xp.sin(yaw)
    z, o = xp.zeros_like(yaw), xp.ones_like(yaw)
    return _stack([c, -s, z, s, c, z, z, z, o], -1).reshape(*yaw.shape, 3, 3)


def yaw_quat(yaw: Array) -> Array:
    """(...) yaw -> (..., 4) wxyz rotation about +Z."""
    xp = _xp(yaw)
    z = xp.zeros_like(yaw)
    return _stack([xp.cos(0.5 * yaw), z, z, xp.sin(0.5 * yaw)], -1)


def heading_inverse_matrix(rot: Array) -> Array:
    """(..., 3, 3) that maps world vectors into the heading frame (yaw removed, roll/pitch kept),
    from a (..., 3, 3) matrix or (..., 4) wxyz quaternion."""
    return yaw_matrix(-heading_angle(rot))


# --------------------------------------------------------------------------- finite differences
def linear_velocity(pos: Array, fps: float) -> Array:
    """(T, ..., 3) positions -> (T, ..., 3) velocities (m/s); central differences, one-sided at ends."""
    if pos.shape[0] < 2:
        return pos * 0.0
    xp = _xp(pos)
    inner = (pos[2:] - pos[:-2]) * (0.5 * fps)
    first = (pos[1:2] - pos[0:1]) * fps
    last = (pos[-1:] - pos[-2:-1]) * fps
    cat = torch.cat if _is_torch(pos) else xp.concatenate
    return cat([first, inner, last], 0)


def angular_velocity(rotmat: Array, fps: float) -> Array:
    """(T, ..., 3, 3) world rotations -> (T, ..., 3) world angular velocity (rad/s).

    ω_t = log(R_{t+1} R_tᵀ) · fps (forward difference, last frame repeats the previous value).
    """
    if rotmat.shape[0] < 2:
        return rotmat[..., 0] * 0.0
    rel = (
        rotmat[1:] @ rotmat[:-1].transpose(-1, -2)
        if _is_torch(rotmat)
        else rotmat[1:] @ np.swapaxes(rotmat[:-1], -1, -2)
    )
    w = matrix_to_axis_angle(rel) * fps
    cat = torch.cat if _is_torch(w) else np.concatenate
    return cat([w, w[-1:]], 0)


def slerp(q0: Array, q1: Array, t: Array) -> Array:
    """Spherical interpolation between (..., 4) quaternions at fraction t (...,) in [0, 1]."""
    xp = _xp(q0)
    dot = (q0 * q1).sum(-1)
    q1 = xp.where(dot[..., None] < 0, -q1, q1)
    dot = dot.abs() if _is_torch(dot) else np.abs(dot)
    dot = _clip(dot, -1.0, 1.0)
    theta = xp.arccos(dot)
    sin_t = xp.sin(theta)
    small = sin_t < 1e-6
    safe = xp.where(small, xp.ones_like(sin_t), sin_t)
    w0 = xp.where(small, 1.0 - t, xp.sin((1.0 - t) * theta) / safe)
    w1 = xp.where(small, t, xp.sin(t * theta) / safe)
    return quat_normalize(w0[..., None] * q0 + w1[..., None] * q1)


__all__ = [
    "quat_normalize",
    "quat_mul",
    "quat_conjugate",
    "quat_rotate",
    "quat_to_matrix",
    "matrix_to_quat",
    "axis_angle_to_quat",
    "quat_to_axis_angle",
    "axis_angle_to_matrix",
    "matrix_to_axis_angle",
    "matrix_to_rot6d",
    "rot6d_to_matrix",
    "as_matrix",
    "heading_angle",
    "yaw_matrix",
    "yaw_quat",
    "heading_inverse_matrix",
    "linear_velocity",
    "angular_velocity",
    "slerp",
]
