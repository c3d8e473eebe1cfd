"""Climb segmentation of joints-only climbing mocap (``climb_demo``): leg scale and climb-ups found from the feet.

Input: SMPL-24 world joint positions ``joints (T, 24, 3)`` (Z-up metres, ``FPS`` = 30 frames/s). Steps 1-2 of the
climb reference pipeline (``padhoi.sim.climb_reference``):

1. **Scale** (:func:`leg_scale`): all joint positions × ``s`` = humanoid leg length (thigh + shin, 0.831 m) / the
   clip's mean hip->knee->ankle length (both legs), so the legs match; the upper body keeps its own proportions
   (the mocap neck sits ~0.11 m higher above the pelvis than the humanoid's head body origin: a fixed IK residual).
2. **Segment** (:func:`find_climbs`): *support height* S(t) = lowest toe height among the planted feet (foot speed
   < ``planted_speed``; held over frames with no planted foot); *standing* = pelvis ≥ ``standing_pelvis_m`` above S;
   *stances* = runs of standing frames at one support level (± ``level_tol_m``, ≥ ``min_stance_s``, both feet planted
   at the level on ≥ ``min_double_support_frac`` of the frames; same-level runs less than 1 s apart merged). A
   climb-up is a stance followed by one ≥ ``min_step_m`` higher, reached within ``max_transition_s`` of the lead foot
   leaving the lower level; its segment runs from ``lead_s`` before that (approach) to ``hold_s`` after both feet are
   planted on the upper level. Step height = difference of the two stances' median planted-ankle heights (m, scaled).

Units: metres, m/s, seconds; frame indices of the source clip.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from padhoi.body.constants import HUMANOID_BODY_INDEX, HUMANOID_OFFSETS, SMPL_JOINT_INDEX

FPS = 30.0
HUMANOID_LEG_M = float(
    -HUMANOID_OFFSETS[HUMANOID_BODY_INDEX["right_shin"]][2]
    - HUMANOID_OFFSETS[HUMANOID_BODY_INDEX["right_foot"]][2]
)  # hip -> ankle, straight leg, m
FOOT_SMPL = {
    "ankle": (SMPL_JOINT_INDEX["r_ankle"], SMPL_JOINT_INDEX["l_ankle"]),
    "toe": (SMPL_JOINT_INDEX["r_foot"], SMPL_JOINT_INDEX["l_foot"]),
}  # [right, left], humanoid foot order


def leg_scale(joints: np.ndarray) -> float:
    """Humanoid leg length / the clip's mean hip->knee->ankle length over both legs and all frames (``joints`` SMPL-24)."""
    j = np.asarray(joints, float)
    i = SMPL_JOINT_INDEX
    legs = [
        np.linalg.norm(j[:, i[f"{s}_hip"]] - j[:, i[f"{s}_knee"]], axis=-1)
        + np.linalg.norm(j[:, i[f"{s}_knee"]] - j[:, i[f"{s}_ankle"]], axis=-1)
        for s in ("l", "r")
    ]
    return HUMANOID_LEG_M / float(np.mean(legs))


@dataclass(frozen=True)
class Stance:
    """Frames ``[start, stop)`` of standing at one support level: ``level_m`` median lowest planted toe height,
    ``ankle_m`` median planted ankle height (m, in the clip being segmented)."""

    start: int
    stop: int
    level_m: float
    ankle_m: float


@dataclass(frozen=True)
class ClimbEvent:
    """One climb-up in a source clip (frame indices of that clip): segment ``[start, stop)``; ``lift`` = last frame with
    both feet at the lower level before the step up (the lead foot leaves after it); ``blend0``/``blend1`` = trailing
    foot's last planted frame on the lower level / first frame with both feet planted on the upper one; ``top`` =
    first frame of the upper stance. ``low``/``high`` are the two stances; ``step_m`` = difference of their ankle heights; ``reason``
    non-empty: not to be used (why)."""

    start: int
    stop: int
    lift: int
    blend0: int
    blend1: int
    top: int
    low: Stance
    high: Stance
    reason: str = ""

    @property
    def step_m(self) -> float:
        return self.high.ankle_m - self.low.ankle_m

    @property
    def transition_s(self) -> float:
        return (self.top - self.lift) / FPS


@dataclass(frozen=True)
class SegmentRule:
    """Thresholds of :func:`find_climbs` (m, m/s, s; module docstring)."""

    planted_speed: float = 0.15
    standing_pelvis_m: float = 0.75
    min_double_support_frac: float = 0.1
    level_tol_m: float = 0.05
    min_stance_s: float = 0.5
    min_step_m: float = 0.1
    max_transition_s: float = 12.0
    lead_s: float = 2.0
    hold_s: float = 1.5


def foot_signals(
    joints: np.ndarray, fps: float, planted_speed: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Toe heights ``(T, 2)``, ankle heights ``(T, 2)`` and planted flags ``(T, 2)`` [right, left] of SMPL-24 ``joints``
    (planted: toe and ankle speed, 5-frame mean, below ``planted_speed`` m/s)."""
    j = np.asarray(joints, float)
    toe = j[:, list(FOOT_SMPL["toe"])]
    ankle = j[:, list(FOOT_SMPL["ankle"])]
    speed = (
        np.maximum(
            np.linalg.norm(np.gradient(toe, axis=0), axis=-1),
            np.linalg.norm(np.gradient(ankle, axis=0), axis=-1),
        )
        * fps
    )
    kernel = np.ones(5) / 5
    speed = np.stack([np.convolve(np.pad(speed[:, f], 2, mode="edge"), kernel, "valid") for f in range(2)], 1)
    return toe[..., 2], ankle[..., 2], speed < planted_speed


def support_height(toe_z: np.ndarray, planted: np.ndarray) -> np.ndarray:
    """``(T,)`` lowest toe height among the planted feet, held over frames with no planted foot (m)."""
    s = np.where(planted, toe_z, np.inf).min(1)
    first = np.flatnonzero(np.isfinite(s))
    s0 = float(s[first[0]]) if first.size else float(toe_z.min())
    out = np.empty(len(s))
    last = s0
    for t, v in enumerate(s):
        last = v if np.isfinite(v) else last
        out[t] = last
    return out


def find_stances(joints: np.ndarray, fps: float = FPS, rule: SegmentRule = SegmentRule()) -> list[Stance]:
    """Standing stances of SMPL-24 ``joints (T, 24, 3)`` (module docstring, step 2), in time order; a stance also needs
    both feet planted at its level on at least ``rule.min_double_support_frac`` of its frames (standing on two feet, not
    one foot on a lower level while the other creeps up)."""
    toe_z, ankle_z, planted = foot_signals(joints, fps, rule.planted_speed)
    s = support_height(toe_z, planted)
    standing = np.asarray(joints, float)[:, 0, 2] - s >= rule.standing_pelvis_m
    runs: list[list[int]] = []
    start, total, count = -1, 0.0, 0
    for t in range(len(s) + 1):
        ok = t < len(s) and standing[t]
        if start >= 0 and (not ok or abs(s[t] - total / count) > rule.level_tol_m):
            runs.append([start, t])
            start = -1
        if ok and start < 0:
            start, total, count = t, 0.0, 0
        if ok:
            total, count = total + s[t], count + 1
    merged: list[list[int]] = []
    for r in runs:
        if r[1] - r[0] < rule.min_stance_s * fps:
            continue
        prev = merged[-1] if merged else None
        if (
            prev
            and r[0] - prev[1] < fps
            and abs(np.median(s[r[0] : r[1]]) - np.median(s[prev[0] : prev[1]])) < rule.level_tol_m
        ):
            merged[-1][1] = r[1]
        else:
            merged.append(r)
    out = []
    for a, b in merged:
        level = float(np.median(s[a:b]))
        at = planted[a:b] & (
            np.abs(toe_z[a:b] - level) < rule.level_tol_m
        )  # (n, 2) feet planted at the level
        if at.all(1).mean() < rule.min_double_support_frac:
            continue
        out.append(Stance(a, b, level, float(np.median(ankle_z[a:b][at]))))
    return out


def find_climbs(joints: np.ndarray, fps: float = FPS, rule: SegmentRule = SegmentRule()) -> list[ClimbEvent]:
    """Every rise of the support level by ``rule.min_step_m`` or more between consecutive stances of SMPL-24
    ``joints (T, 24, 3)`` (already scaled; module docstring, step 2), in time order; ``reason`` is non-empty for those
    to skip (transition longer than ``rule.max_transition_s``)."""
    toe_z, _, planted = foot_signals(joints, fps, rule.planted_speed)
    stances = find_stances(joints, fps, rule)
    events: list[ClimbEvent] = []
    for a, b in pairwise(stances):
        if b.level_m - a.level_m < rule.min_step_m:
            continue
        mid = 0.5 * (a.level_m + b.level_m)
        low = toe_z < a.level_m + rule.level_tol_m  # (T, 2)
        both_low = np.flatnonzero(low[a.start : b.start].all(1))
        lift = a.start + int(both_low[-1]) if both_low.size else a.stop - 1
        any_low = np.flatnonzero((low & planted)[lift : b.start + 1].any(1))
        blend0 = lift + int(any_low[-1]) if any_low.size else lift
        high = planted & (toe_z > mid) & (np.abs(toe_z - b.level_m) < rule.level_tol_m)
        both_high = np.flatnonzero(high[blend0 : b.stop].all(1))  # both feet planted on the upper level
        blend1 = max(blend0 + int(both_high[0]) if both_high.size else b.start, blend0 + 1)
        stand = max(b.start, blend1)
        start = max(a.start, lift - round(rule.lead_s * fps))
        stop = min(b.stop, stand + round(rule.hold_s * fps))
        gap = (b.start - lift) / fps
        reason = (
            f"transition {gap:.1f} s > max_transition_s {rule.max_transition_s} s"
            if gap > rule.max_transition_s
            else ""
        )
        events.append(ClimbEvent(start, stop, lift, blend0, blend1, b.start, a, b, reason))
    return events


__all__ = [
    "FOOT_SMPL",
    "FPS",
    "ClimbEvent",
    "SegmentRule",
    "Stance",
    "find_climbs",
    "find_stances",
    "foot_signals",
    "leg_scale",
    "support_height",
]
