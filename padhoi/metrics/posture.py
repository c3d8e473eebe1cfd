"""Posture statistics of the 15-body humanoid (naturalness figures an expert is compared on against its reference set).

Inputs are world-frame body origins ``body_pos (T, 15, 3)`` (m) and rotations ``body_quat (T, 15, 4)`` wxyz in the
``HUMANOID_BODY_NAMES`` order, at ``fps``. Body origins sit on the joints (thigh = hip, shin = knee, foot = ankle,
torso = abdomen), so joint angles follow from positions:

* hip angle: between pelvis→torso and hip→knee, degrees (180 standing, ≈ 90 seated), mean of both legs;
* knee angle: between knee→hip and knee→ankle, degrees (180 straight, ≈ 90 seated), mean of both legs;
* torso tilt: the torso body's +Z axis from vertical, degrees;
* foot skate: mean horizontal speed of a foot while it is within ``FOOT_LOW_M`` of its flat standing height on the
  floor, m/s (0 for planted feet);
* pelvis height above a given surface (the seat), m.
"""

from __future__ import annotations

import numpy as np

from padhoi.body.constants import HUMANOID_ANKLE_HEIGHT, HUMANOID_BODY_INDEX
from padhoi.geometry.rotations import quat_to_matrix

FOOT_LOW_M = 0.02  # m: a foot this close to its flat standing height counts as on the floor (foot skate)
_B = HUMANOID_BODY_INDEX
_LEGS = (("right_thigh", "right_shin", "right_foot"), ("left_thigh", "left_shin", "left_foot"))


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(...,) angle between vectors ``a`` and ``b`` (..., 3), degrees."""
    cos = (a * b).sum(-1) / np.maximum(np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1), 1e-9)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def joint_angles(body_pos: np.ndarray, body_quat: np.ndarray) -> dict[str, np.ndarray]:
    """Per-frame ``hip_deg``, ``knee_deg`` (means of both legs) and ``torso_tilt_deg``, each (T,)."""
    up = body_pos[:, _B["torso"]] - body_pos[:, _B["pelvis"]]
    hips, knees = [], []
    for thigh, shin, foot in _LEGS:
        h, k, a = body_pos[:, _B[thigh]], body_pos[:, _B[shin]], body_pos[:, _B[foot]]
        hips.append(_angle_deg(up, k - h))
        knees.append(_angle_deg(h - k, a - k))
    tilt = np.degrees(np.arccos(np.clip(quat_to_matrix(body_quat[:, _B["torso"]])[:, 2, 2], -1.0, 1.0)))
    return {"hip_deg": np.mean(hips, 0), "knee_deg": np.mean(knees, 0), "torso_tilt_deg": tilt}


def foot_skate(body_pos: np.ndarray, fps: float) -> float:
    """Mean horizontal foot speed while the foot is on the floor (``FOOT_LOW_M``), m/s; nan if it never is."""
    speeds = []
    for foot in ("right_foot", "left_foot"):
        p = body_pos[:, _B[foot]]
        low = p[:-1, 2] < HUMANOID_ANKLE_HEIGHT + FOOT_LOW_M
        if low.any():
            speeds.append(np.linalg.norm(np.diff(p[:, :2], axis=0), axis=-1)[low] * fps)
    return float(np.concatenate(speeds).mean()) if speeds else float("nan")


def posture_summary(
    body_pos: np.ndarray,
    body_quat: np.ndarray,
    fps: float,
    frames: np.ndarray | None = None,
    surface_z: float | np.ndarray | None = None,
) -> dict[str, float]:
    """Means over ``frames`` (bool (T,) or indices; None = all) of the joint angles, the pelvis height above
    ``surface_z`` (m, scalar or (T,); omitted when None) and the foot skate over the whole clip."""
    ang = joint_angles(body_pos, body_quat)
    sel = np.arange(len(body_pos)) if frames is None else np.asarray(frames)
    if sel.dtype == bool:
        sel = np.flatnonzero(sel)
    out = {"frames": float(len(sel)), "foot_skate_m_s": foot_skate(body_pos, fps)}
    for k, v in ang.items():
        out[k] = float(v[sel].mean()) if len(sel) else float("nan")
    if surface_z is not None:
        dz = body_pos[:, _B["pelvis"], 2] - np.broadcast_to(np.asarray(surface_z, float), (len(body_pos),))
        out["pelvis_above_m"] = float(dz[sel].mean()) if len(sel) else float("nan")
    return out


__all__ = ["FOOT_LOW_M", "foot_skate", "joint_angles", "posture_summary"]
