"""Contact metrics (CHOIS definitions, docs/paper.md#contact-metrics).

A hand is *in contact* when its hand joint (SMPL indices 22/23) lies within ``threshold`` (0.05 m)
of the object surface, i.e. its signed distance φ < threshold — points inside the object
(φ < 0) count as contact. A frame is in contact when either hand is. Per sequence:
``C_prec = TP / (TP + FP)``, ``C_rec = TP / (TP + FN)``, ``C_F1 = 2 P R / (P + R)``,
``C_% = predicted-contact frames / frames``. Averages are plain means over sequences.

Zero denominators (documented behaviour, ``zero_division``):
- ``"zero"`` (default, CHOIS's code: ``TP / (TP + FP + 1e-8)``): an undefined precision/recall is 0,
  and F1 is 0 when P + R = 0. A sequence with no contact in either prediction or reference
  therefore scores 0 — pessimistic but comparable with the paper.
- ``"one"``: an undefined ratio is 1 (nothing to find, nothing wrongly claimed).
- ``"skip"``: an undefined ratio is NaN and the sequence is left out of that metric's average.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

import numpy as np

from padhoi.body.constants import L_HAND, R_HAND
from padhoi.metrics.frames import SDFFunction, signed_distance_world

CONTACT_THRESHOLD_M = 0.05
ZeroDivision = Literal["zero", "one", "skip"]


def hand_signed_distance(
    hand_points: np.ndarray, obj_trans: np.ndarray, obj_rot: np.ndarray, sdf: SDFFunction
) -> np.ndarray:
    """Signed distance [m] of the two hand points to the object.

    ``hand_points``: ``(T, 2, 3)`` world [left, right] hand joints, or full joints ``(T, 24, 3)``
    (indices 22/23 are taken). ``obj_trans (T, 3)`` [m], ``obj_rot (T, 3, 3)``. Returns ``(T, 2)``.
    """
    hand_points = np.asarray(hand_points, dtype=np.float64)
    if hand_points.ndim == 3 and hand_points.shape[1] == 24:
        hand_points = hand_points[:, [L_HAND, R_HAND]]
    if hand_points.ndim != 3 or hand_points.shape[1:] != (2, 3):
        raise ValueError(
            f"hand_points must be (T, 2, 3) [left, right] or joints (T, 24, 3); got {hand_points.shape}"
        )
    return signed_distance_world(hand_points, obj_trans, obj_rot, sdf)


def hand_contact(signed_distance: np.ndarray, threshold: float = CONTACT_THRESHOLD_M) -> np.ndarray:
    """Per-hand contact flags ``(T, 2)`` bool from signed distances [m]: φ < ``threshold`` [m]."""
    if threshold <= 0:
        raise ValueError(f"threshold must be > 0 metres (CHOIS uses 0.05); got {threshold}")
    return np.asarray(signed_distance) < threshold


def _frame_contact(flags: np.ndarray, name: str) -> np.ndarray:
    flags = np.asarray(flags).astype(bool)
    if flags.ndim == 2:
        return flags.any(axis=1)
    if flags.ndim == 1:
        return flags
    raise ValueError(
        f"{name} must be per-frame (T,) or per-hand (T, 2) contact flags; got shape {flags.shape}"
    )


@dataclass(frozen=True)
class ContactScores:
    """Per-sequence contact scores. Ratios are in [0, 1] (NaN only under ``zero_division="skip"``)."""

    precision: float
    recall: float
    f1: float
    percent: float  # C_%: fraction of frames predicted in contact, in [0, 1]
    true_positive: int
    false_positive: int
    false_negative: int
    frames: int

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def _ratio(num: int, den: int, zero_division: ZeroDivision) -> float:
    if den > 0:
        return num / den
    return {"zero": 0.0, "one": 1.0, "skip": float("nan")}[zero_division]


def contact_scores(
    pred_contact: np.ndarray, gt_contact: np.ndarray, zero_division: ZeroDivision = "zero"
) -> ContactScores:
    """Score one sequence: predicted vs reference contact, each ``(T,)`` per frame or ``(T, 2)`` per hand.

    Per-hand flags are reduced to per-frame with "either hand". See the module docstring for the
    zero-denominator rule.
    """
    if zero_division not in ("zero", "one", "skip"):
        raise ValueError(f"zero_division must be 'zero', 'one' or 'skip'; got {zero_division!r}")
    pred = _frame_contact(pred_contact, "pred_contact")
    gt = _frame_contact(gt_contact, "gt_contact")
    if pred.shape != gt.shape:
        raise ValueError(
            f"pred_contact and gt_contact need the same number of frames; got {pred.shape} vs {gt.shape}"
        )
    if pred.size == 0:
        raise ValueError("contact_scores needs at least one frame")
    tp = int(np.sum(pred & gt))
    fp = int(np.sum(pred & ~gt))
    fn = int(np.sum(~pred & gt))
    precision = _ratio(tp, tp + fp, zero_division)
    recall = _ratio(tp, tp + fn, zero_division)
    if np.isnan(precision) or np.isnan(recall):
        f1 = float("nan")
    elif precision + recall > 0:
        f1 = 2 * precision * recall / (precision + recall)
    else:
        f1 = 0.0
    return ContactScores(precision, recall, f1, float(pred.mean()), tp, fp, fn, int(pred.size))


def sequence_contact_scores(
    pred_joints: np.ndarray,
    obj_trans: np.ndarray,
    obj_rot: np.ndarray,
    sdf: SDFFunction,
    gt_contact: np.ndarray | None = None,
    gt_joints: np.ndarray | None = None,
    gt_obj_trans: np.ndarray | None = None,
    gt_obj_rot: np.ndarray | None = None,
    threshold: float = CONTACT_THRESHOLD_M,
    zero_division: ZeroDivision = "zero",
) -> ContactScores:
    """Contact scores of one sequence from joint positions.

    ``pred_joints (T, 24, 3)`` or hands ``(T, 2, 3)`` world [m] with the predicted object pose
    ``obj_trans (T, 3)``, ``obj_rot (T, 3, 3)``. The reference is either ``gt_contact`` ((T,) or
    (T, 2) flags, e.g. simulator indicators) or ``gt_joints`` with the reference object pose
    (``gt_obj_*``, defaulting to the predicted pose) scored by the same 0.05 m rule.
    """
    pred = hand_contact(hand_signed_distance(pred_joints, obj_trans, obj_rot, sdf), threshold)
    if gt_contact is None:
        if gt_joints is None:
            raise ValueError(
                "sequence_contact_scores needs gt_contact (flags) or gt_joints (reference joints)"
            )
        gt_t = obj_trans if gt_obj_trans is None else gt_obj_trans
        gt_r = obj_rot if gt_obj_rot is None else gt_obj_rot
        gt_contact = hand_contact(hand_signed_distance(gt_joints, gt_t, gt_r, sdf), threshold)
    return contact_scores(pred, gt_contact, zero_division)


def average_contact_scores(scores: list[ContactScores]) -> dict[str, float]:
    """Mean over sequences → ``{"C_prec", "C_rec", "C_F1", "C_%"}`` (NaN entries, from "skip", ignored)."""
    if not scores:
        raise ValueError("average_contact_scores needs at least one sequence")

    def mean(values: list[float]) -> float:
        arr = np.asarray(values, dtype=np.float64)
        return float(np.nanmean(arr)) if np.any(~np.isnan(arr)) else float("nan")

    return {
        "C_prec": mean([s.precision for s in scores]),
        "C_rec": mean([s.recall for s in scores]),
        "C_F1": mean([s.f1 for s in scores]),
        "C_%": mean([s.percent for s in scores]),
    }
