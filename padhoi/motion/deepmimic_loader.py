"""DeepMimic motion-file loader -> humanoid15 ``MotionRecord`` (Z-up, metres, wxyz, resampled to 30 fps).

**DeepMimic** (``pybullet_data/data/motions/humanoid3d_*.txt``): JSON ``{"Loop", "Frames"}``,
44 floats/frame: ``dt`` (s, to the next frame), root pos (3), root quat (wxyz), then in this order
chest, neck, right hip (4), right knee (1), right ankle (4), right shoulder (4), right elbow (1),
left hip (4), left knee (1), left ankle (4), left shoulder (4), left elbow (1). Y-up (+X forward,
+Z right). Mapped to ``HUMANOID_BODY_NAMES``: torso<-chest, head<-neck, right_upper_arm<-right
shoulder, right_lower_arm<-right elbow, right_hand<-identity (welded), left arm alike,
right_thigh<-right hip, right_shin<-right knee, right_foot<-right ankle, left leg alike. The
world and every body frame are rotated Y-up -> Z-up (``C = Rx(+90°)``; positions ``C p``,
quaternions ``C R Cᵀ``). 1-DoF knee/elbow angles θ are about DeepMimic's +Z, i.e. padhoi's -Y:
``local = axis_angle((0, -θ, 0))``. Varying dt is resampled to 30 fps.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from padhoi.geometry import rotations as rot
from padhoi.motion.record import Y_UP_TO_Z_UP, MotionRecord, MotionRecordError, check_plausible
from padhoi.motion.source_common import TARGET_FPS

_C_QUAT = rot.matrix_to_quat(Y_UP_TO_Z_UP)
# (humanoid body index, number of floats) in file order after the root
DEEPMIMIC_LAYOUT: tuple[tuple[int, int], ...] = (
    (1, 4),
    (2, 4),  # chest -> torso, neck -> head
    (9, 4),
    (10, 1),
    (11, 4),
    (3, 4),
    (4, 1),  # right hip/knee/ankle -> thigh/shin/foot, right shoulder/elbow
    (12, 4),
    (13, 1),
    (14, 4),
    (6, 4),
    (7, 1),  # left
)


def _yup_quat_to_zup(q: np.ndarray) -> np.ndarray:
    c = np.broadcast_to(_C_QUAT, q.shape)
    return rot.quat_normalize(rot.quat_mul(rot.quat_mul(c, q), rot.quat_conjugate(c)))


def load_deepmimic_file(path: str | Path, fps: float = TARGET_FPS, name: str | None = None) -> MotionRecord:
    """One DeepMimic ``humanoid3d_*.txt`` clip -> humanoid15 record at ``fps`` (see module docstring)."""
    p = Path(path)
    try:
        data = json.loads(p.read_text())
        frames = np.asarray(data["Frames"], dtype=np.float64)
    except (OSError, json.JSONDecodeError, KeyError, ValueError, TypeError) as exc:
        raise MotionRecordError(
            f"{p}: not a DeepMimic motion file (JSON with 'Frames': [[44 floats], ...]): {exc}"
        ) from exc
    if frames.ndim != 2 or frames.shape[1] != 44 or frames.shape[0] < 2:
        raise MotionRecordError(
            f"{p}: 'Frames' must be (T>=2, 44) (dt, root pos 3, root quat 4, 8 joint quats, 4 angles), got {frames.shape}"
        )
    dt = frames[:-1, 0]
    if np.any(dt <= 0):
        raise MotionRecordError(f"{p}: frame durations (column 0) must be > 0 except the last frame's")
    t = frames.shape[0]
    check_plausible(
        str(p),
        frames=t,
        positions={"Frames[:, 1:4] (root position)": frames[:, 1:4]},
        values={"Frames": frames},
        frame_dt=dt,
        dt_field="Frames[:, 0] (dt)",
    )
    root_pos = frames[:, 1:4] @ Y_UP_TO_Z_UP.T
    root_q = _yup_quat_to_zup(frames[:, 4:8])
    local = np.zeros((t, 14, 4))
    local[..., 0] = 1.0
    col = 8
    for body, n in DEEPMIMIC_LAYOUT:
        if n == 4:
            local[:, body - 1] = _yup_quat_to_zup(frames[:, col : col + 4])
        else:
            theta = frames[:, col]
            aa = np.stack([np.zeros(t), -theta, np.zeros(t)], -1)
            local[:, body - 1] = rot.axis_angle_to_quat(aa)
        col += n
    assert col == 44
    from padhoi.body.humanoid import humanoid_fk

    body_pos, _ = humanoid_fk(root_pos, root_q, local)
    clip = name or p.stem.replace("humanoid3d_", "")
    rec = MotionRecord(
        name=clip,
        fps=1.0 / float(np.median(dt)),
        skeleton="humanoid15",
        root_trans=root_pos,
        root_rot=root_q,
        local_rot=local,
        joints=body_pos,
        text=f"A person performs a {clip.replace('_', ' ')} motion.",
        source="real",
        meta={"format": "deepmimic", "file": p.name, "loop": data.get("Loop", "none")},
    )
    times = np.concatenate([[0.0], np.cumsum(dt)])
    new_t = np.arange(int(np.floor(times[-1] * fps + 1e-6)) + 1) / fps
    frac = np.interp(new_t, times, np.arange(t, dtype=np.float64))
    return rec.sample_at(frac, fps)


__all__ = ["DEEPMIMIC_LAYOUT", "load_deepmimic_file"]
