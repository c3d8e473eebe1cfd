"""Motion-accuracy and condition-matching metrics (CHOIS definitions, docs/paper.md#motion-accuracy-and-condition-matching).

All distances are returned in **centimetres**; inputs are world-frame metres. Every function
validates shapes and names the offending argument.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from padhoi.metrics.frames import check_pose

M_TO_CM = 100.0
FOOT_JOINTS = (7, 8, 10, 11)  # l_ankle, r_ankle, l_foot, r_foot (SMPL order)
FOOT_HEIGHT_THRESHOLDS_M = (0.08, 0.08, 0.04, 0.04)  # HuMoR/CHOIS: ankles 8 cm, toes 4 cm


def _pair(
    pred: np.ndarray, gt: np.ndarray, shape_tail: tuple[int, ...], what: str
) -> tuple[np.ndarray, np.ndarray]:
    pred = np.asarray(pred, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    if pred.shape != gt.shape:
        raise ValueError(f"{what}: pred and gt must have the same shape; got {pred.shape} vs {gt.shape}")
    if pred.shape[1:] != shape_tail or pred.shape[0] == 0:
        raise ValueError(
            f"{what}: expected shape (T, {', '.join(map(str, shape_tail))}) with T >= 1; got {pred.shape}"
        )
    return pred, gt


def mpjpe(pred_joints: np.ndarray, gt_joints: np.ndarray, root_relative: bool = True) -> float:
    """MPJPE [cm] over ``(T, J, 3)`` joints (24 for SMPL-22+hands); root-relative (joint 0 subtracted per frame)."""
    pred = np.asarray(pred_joints, dtype=np.float64)
    if pred.ndim != 3 or pred.shape[-1] != 3:
        raise ValueError(f"mpjpe: pred_joints must be (T, J, 3) world metres; got {pred.shape}")
    pred, gt = _pair(pred, gt_joints, pred.shape[1:], "mpjpe")
    if root_relative:
        pred = pred - pred[:, :1]
        gt = gt - gt[:, :1]
    return float(np.linalg.norm(pred - gt, axis=-1).mean() * M_TO_CM)


def hand_jpe(pred_joints: np.ndarray, gt_joints: np.ndarray) -> float:
    """Hand joint position error [cm]: mean world (not root-relative) error of joints 22/23 over frames."""
    pred, gt = _pair(pred_joints, gt_joints, (24, 3), "hand_jpe")
    return float(np.linalg.norm(pred[:, 22:24] - gt[:, 22:24], axis=-1).mean() * M_TO_CM)


def root_translation_error(pred_root: np.ndarray, gt_root: np.ndarray) -> float:
    """T_root [cm]: mean over frames of ‖root_pred − root_gt‖; roots ``(T, 3)`` or joints ``(T, 24, 3)`` (joint 0)."""
    pred_root = np.asarray(pred_root, dtype=np.float64)
    gt_root = np.asarray(gt_root, dtype=np.float64)
    if pred_root.ndim == 3:
        pred_root = pred_root[:, 0]
    if gt_root.ndim == 3:
        gt_root = gt_root[:, 0]
    pred, gt = _pair(pred_root, gt_root, (3,), "root_translation_error")
    return float(np.linalg.norm(pred - gt, axis=-1).mean() * M_TO_CM)


def object_centroids(
    obj_trans: np.ndarray, obj_rot: np.ndarray, centroid_offset: np.ndarray | None = None
) -> np.ndarray:
    """Object centroid in world [m] ``(T, 3)``: ``t + R c`` with ``c`` the centroid in the object frame (default 0)."""
    obj_trans, obj_rot = check_pose(obj_trans, obj_rot, np.asarray(obj_trans).shape[0])
    if centroid_offset is None:
        return obj_trans
    c = np.asarray(centroid_offset, dtype=np.float64)
    if c.shape != (3,):
        raise ValueError(f"centroid_offset must be (3,) metres in the object frame; got {c.shape}")
    return obj_trans + np.einsum("tij,j->ti", obj_rot, c)


def object_translation_error(pred_centroid: np.ndarray, gt_centroid: np.ndarray) -> float:
    """T_obj [cm]: mean over frames of the object-centroid distance; centroids ``(T, 3)`` world [m]."""
    pred, gt = _pair(pred_centroid, gt_centroid, (3,), "object_translation_error")
    return float(np.linalg.norm(pred - gt, axis=-1).mean() * M_TO_CM)


def start_end_object_error(
    pred_obj_pos: np.ndarray, target_start: np.ndarray, target_end: np.ndarray
) -> tuple[float, float]:
    """(T_s, T_e) [cm]: object position error at the first and the last frame against the conditions.

    ``pred_obj_pos (T, 3)`` world [m]; ``target_start``/``target_end`` ``(3,)`` [m] (the given
    start pose and end-frame object xyz).
    """
    pred = np.asarray(pred_obj_pos, dtype=np.float64)
    if pred.ndim != 2 or pred.shape[1] != 3 or pred.shape[0] == 0:
        raise ValueError(f"pred_obj_pos must be (T, 3) metres; got {pred.shape}")
    s = np.asarray(target_start, dtype=np.float64).reshape(3)
    e = np.asarray(target_end, dtype=np.float64).reshape(3)
    return float(np.linalg.norm(pred[0] - s) * M_TO_CM), float(np.linalg.norm(pred[-1] - e) * M_TO_CM)


def waypoint_xy_error(
    pred_obj_pos: np.ndarray, waypoint_frames: Sequence[int], waypoint_xy: np.ndarray
) -> float:
    """T_xy [cm]: mean over waypoint frames of the object's horizontal (xy) distance to the waypoint.

    ``pred_obj_pos (T, 3)`` world [m]; ``waypoint_frames`` frame indices (K,); ``waypoint_xy (K, 2)`` [m].
    """
    pred = np.asarray(pred_obj_pos, dtype=np.float64)
    frames = np.asarray(list(waypoint_frames), dtype=np.int64)
    xy = np.asarray(waypoint_xy, dtype=np.float64)
    if frames.size == 0:
        raise ValueError("waypoint_frames must name at least one frame")
    if xy.shape != (frames.size, 2):
        raise ValueError(
            f"waypoint_xy must be ({frames.size}, 2) metres, one row per waypoint frame; got {xy.shape}"
        )
    if frames.min() < 0 or frames.max() >= pred.shape[0]:
        raise ValueError(f"waypoint_frames must lie in [0, {pred.shape[0] - 1}]; got {frames.tolist()}")
    return float(np.linalg.norm(pred[frames, :2] - xy, axis=-1).mean() * M_TO_CM)


def object_orientation_error(pred_rot: np.ndarray, gt_rot: np.ndarray) -> float:
    """O_obj (unitless): mean over frames of ‖I − R̂ Rᵀ‖_F for rotation matrices ``(T, 3, 3)``.

    Ranges from 0 (equal) to 2√2 ≈ 2.83 (180° apart).
    """
    pred, gt = _pair(pred_rot, gt_rot, (3, 3), "object_orientation_error")
    rel = np.einsum("tij,tkj->tik", pred, gt)  # R̂ Rᵀ
    return float(np.linalg.norm(np.eye(3) - rel, axis=(1, 2)).mean())


def foot_sliding(joints: np.ndarray, floor_height: float = 0.0) -> float:
    """Foot sliding FS [cm per frame] (HuMoR / CHOIS definition).

    For each foot joint (ankles, foot/toe joints: SMPL 7, 8, 10, 11) and each pair of consecutive
    frames, the horizontal displacement is counted when the joint height ``h`` above the floor is
    below ``H`` (0.08 m ankles, 0.04 m toes), weighted by ``2 − 2^(h/H)`` (1 at the floor, 0 at H).
    Per joint: sum over frame pairs / (T − 1); result: mean over the 4 joints, in cm.
    ``joints (T, 24 or 22, 3)`` world [m], Z-up.
    """
    joints = np.asarray(joints, dtype=np.float64)
    if joints.ndim != 3 or joints.shape[1] < 12 or joints.shape[2] != 3 or joints.shape[0] < 2:
        raise ValueError(f"joints must be (T >= 2, 22 or 24, 3) world metres; got {joints.shape}")
    per_joint = []
    for j, h_max in zip(FOOT_JOINTS, FOOT_HEIGHT_THRESHOLDS_M, strict=False):
        pos = joints[:, j]
        disp = np.linalg.norm(pos[1:, :2] - pos[:-1, :2], axis=-1)
        h = pos[:-1, 2] - floor_height
        on_floor = h < h_max
        weight = np.clip(2.0 - np.power(2.0, h / h_max), 0.0, 1.0)
        per_joint.append(float(np.sum(disp * weight * on_floor)) / (joints.shape[0] - 1))
    return float(np.mean(per_joint) * M_TO_CM)
