"""Climb reference motions on the 15-body humanoid from the joints-only climbing mocap (``climb_demo``), by IK.

Pipeline per source clip (``MotionRecord`` with ``joints (T, 24, 3)`` SMPL-24 world positions, Z-up metres, 30 fps):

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
3. **Platform** (:func:`choose_platform`): among the climb objects (family ``platform`` / ``table``), the one whose
   ``top_height()`` is closest to the step height (segments with no platform within ``max_height_mismatch_m`` are
   skipped and listed in the manifest).
4. **Clip frame**: rotated about z so the climb direction (mean ankle xy before -> after) is +X; heights shifted so
   the floor-standing ankles sit at ``HUMANOID_ANKLE_HEIGHT`` and the top-standing ankles at platform top + that, the
   shift blended (smoothstep) from the trailing foot's last planted frame below to its first planted frame on top.
   Where the platform top differs from the step, feet (and hands planted on the top) get their own level's shift
   while the body shift blends (ankle, toe, wrist targets; knee, elbow by half; a foot between the levels blended by
   its toe height; planted wrists kept ``HAND_CLEARANCE_M`` above the top), so floor and top contacts both touch.
   After IK the clip is translated so the platform centre is at the xy origin: its near edge (x) where the humanoid
   overlaps the platform least, plus the heel overhang of feet resting on top (searched around the rearmost
   top-resting foot, :func:`build_segment`), its y at the top-resting feet. Platform frame = clip frame (yaw 0),
   centre ``(0, 0, extents_z / 2)``.
5. **IK** (``padhoi.sim.humanoid_ik.HumanoidIK``): per frame, damped least squares on this MJCF's Jacobians of the 15
   body origins plus a toe point on each foot and a head point (SMPL targets), warm-started from the previous frame.

Playback check per segment (:func:`check_segment`, kinematic in the platform scene): deepest humanoid–platform and
humanoid–floor penetration, the largest amount the last IK update per frame pushed a joint past its range (clipped
away), the fraction of frames with a joint at a limit, and foot skate (largest xy excursion of a humanoid foot within
one planted run of the mocap foot).

Units: metres, radians, seconds; quaternions wxyz. Clip names: ``<source clip>#<k>`` for the k-th climb-up found in
that clip (``climb_demo/mocap_climb_seq_0#1``), k counting skipped climbs too.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import pairwise
from typing import Any

import mujoco
import numpy as np

from padhoi.body.constants import (
    HUMANOID_ANKLE_HEIGHT,
    HUMANOID_BODY_INDEX,
    HUMANOID_OFFSETS,
    SMPL_JOINT_INDEX,
)
from padhoi.geometry.rotations import quat_rotate, yaw_quat
from padhoi.motion.clip_ref import CLIMB_DEMO, clip_of_kind
from padhoi.sim.configuration_sim import SimConfig
from padhoi.sim.humanoid_ik import HumanoidIK
from padhoi.sim.reference import InteractionState, ReferenceMotion, object_clip_start
from padhoi.sim.scene import (
    GC_FLOOR,
    GC_OBJECT,
    Scene,
    SceneObject,
    fixed_object_scene,
)
from padhoi.sim.tasks.climb import ClimbTask
from padhoi.sim.tracking import TrackingClip

CLIMB_FAMILIES: tuple[str, ...] = ClimbTask.object_families
FPS = 30.0
HUMANOID_LEG_M = float(
    -HUMANOID_OFFSETS[HUMANOID_BODY_INDEX["right_shin"]][2]
    - HUMANOID_OFFSETS[HUMANOID_BODY_INDEX["right_foot"]][2]
)  # hip -> ankle, straight leg, m
HAND_CLEARANCE_M = (
    0.11  # planted wrist target at least this far above the platform top (humanoid hand box length)
)
_LEG_SMPL = tuple(
    (SMPL_JOINT_INDEX[f"{s}_ankle"], SMPL_JOINT_INDEX[f"{s}_foot"], SMPL_JOINT_INDEX[f"{s}_knee"])
    for s in ("r", "l")
)  # (ankle, toe, knee) [right, left]
_ARM_SMPL = np.array(
    [(SMPL_JOINT_INDEX[f"{s}_wrist"], SMPL_JOINT_INDEX[f"{s}_elbow"]) for s in ("r", "l")]
)  # [right, left]
_FOOT_SMPL = {
    "ankle": (SMPL_JOINT_INDEX["r_ankle"], SMPL_JOINT_INDEX["l_ankle"]),
    "toe": (SMPL_JOINT_INDEX["r_foot"], SMPL_JOINT_INDEX["l_foot"]),
}  # [right, left], humanoid foot order


# --------------------------------------------------------------------------- segmentation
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
    toe = j[:, list(_FOOT_SMPL["toe"])]
    ankle = j[:, list(_FOOT_SMPL["ankle"])]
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


def choose_platform(objects: Sequence[SceneObject], step_m: float) -> SceneObject:
    """The object whose ``top_height()`` is closest to ``step_m`` (first of equals)."""
    return min(objects, key=lambda o: abs(o.top_height() - step_m))


def _smoothstep(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    u = np.clip((t - t0) / max(t1 - t0, 1e-9), 0.0, 1.0)
    return u * u * (3 - 2 * u)


# --------------------------------------------------------------------------- segments
@dataclass
class ClimbSegment:
    """One climb-up segment in its clip frame (platform centre at the xy origin, yaw 0, climb direction +X):
    ``qpos (T, 7+A)``; ``obj_pos (3,)`` platform centre; ``planted (T, 2)`` [right, left] mocap feet planted;
    ``top_frames (T,)`` both humanoid feet resting on the top; ``ik_error_m (T, 15)``; ``limit_excess (T,)``;
    ``at_limit (T,)``; ``mocap_ankle_xy (T, 2, 2)`` the mocap ankles in the clip frame; ``meta`` the manifest figures."""

    name: str
    source: str
    object_id: str
    qpos: np.ndarray
    fps: float
    obj_pos: np.ndarray
    planted: np.ndarray
    top_frames: np.ndarray
    ik_error_m: np.ndarray
    limit_excess: np.ndarray
    at_limit: np.ndarray
    mocap_ankle_xy: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)


def _heading_rotation(joints: np.ndarray, ev: ClimbEvent) -> float:
    """Yaw (rad) of the climb direction: mean ankle xy at ``ev.top`` minus at ``ev.lift``."""
    ank = list(_FOOT_SMPL["ankle"])
    d = joints[ev.top, ank, :2].mean(0) - joints[ev.lift, ank, :2].mean(0)
    return float(np.arctan2(d[1], d[0]))


def build_segment(
    joints: np.ndarray,
    ev: ClimbEvent,
    platform: SceneObject,
    ik: HumanoidIK,
    name: str,
    source: str,
    rule: SegmentRule = SegmentRule(),
    iters: int = 4,
    edge_search_m: float = 0.3,
) -> ClimbSegment:
    """IK + platform placement of climb ``ev`` of scaled SMPL-24 ``joints (T, 24, 3)`` onto ``platform`` (module
    docstring, steps 4-5; the near edge is searched from ``edge_search_m`` behind to 0.1 m in front of the rearmost
    top-resting foot in 2 cm steps)."""
    top = platform.top_height()
    seg, yaw, planted, corr, hand_corr = _climb_targets(joints, ev, top, rule)
    res = ik.solve(ik.targets(seg), iters=iters, joints0=seg[0])
    qpos = res.qpos
    _, corners = ik.forward(qpos)  # (T, 2, 8, 3)
    resting = planted & (
        np.abs(corners[..., 2].min(-1) - top) < 0.03
    )  # (T, 2) planted, sole at the top surface
    ext = platform.extents
    rest_x = corners[..., 0].min(-1)[resting]
    x_hi = float(rest_x.min()) if rest_x.size else float(qpos[-1, 0])
    cy = float(corners[..., 1].mean(-1)[resting].mean()) if rest_x.size else float(qpos[-1, 1])
    edge = _near_edge(platform, ik.sim, qpos, rest_x, x_hi, cy, edge_search_m)
    cx = edge + ext[0] / 2
    qpos[:, 0] -= cx
    qpos[:, 1] -= cy
    corners[..., 0] -= cx
    corners[..., 1] -= cy
    inside = (np.abs(corners[..., 0]) <= ext[0] / 2) & (np.abs(corners[..., 1]) <= ext[1] / 2)
    top_frames = (resting & inside.all(-1)).all(1)
    outside = (
        np.maximum(np.abs(corners[..., :2]) - ext[:2] / 2, 0.0).max(-1).max(-1)
    )  # (T, 2) m beyond the footprint
    meta = {
        "source_clip": source,
        "frames": [int(ev.start), int(ev.stop)],
        "lift_frame": int(ev.lift),
        "top_frame": int(ev.top),
        "blend_frames": [int(ev.blend0), int(ev.blend1)],
        "step_height_m": float(ev.step_m),
        "low_level_m": ev.low.level_m,
        "high_level_m": ev.high.level_m,
        "transition_s": float(ev.transition_s),
        "platform_id": platform.object_id,
        "platform_top_m": float(top),
        "height_mismatch_m": float(top - ev.step_m),
        "max_foot_height_correction_m": float(np.abs(corr).max()),
        "max_hand_height_correction_m": float(np.abs(hand_corr).max()),
        "climb_yaw_rad": yaw,
        "edge_behind_top_feet_m": float(x_hi - edge),
        "top_feet_heel_overhang_m": float(max(edge - x_hi, 0.0)),
        "top_feet_outside_m": float(outside[resting].max()) if resting.any() else 0.0,
        "top_standing_frames": int(top_frames.sum()),
        "ik_mean_error_m": float(res.body_error.mean()),
        "ik_max_error_m": float(res.body_error.max()),
        "ik_leg_mean_error_m": float(res.body_error[:, [0, 9, 10, 11, 12, 13, 14]].mean()),
        "ik_iters": iters,
    }
    mocap_xy = seg[:, [_FOOT_SMPL["ankle"][0], _FOOT_SMPL["ankle"][1]], :2] - np.array([cx, cy])
    return ClimbSegment(
        name,
        source,
        platform.object_id,
        qpos,
        FPS,
        np.array([0.0, 0.0, ext[2] / 2]),
        planted,
        top_frames,
        res.body_error,
        res.limit_excess,
        res.at_limit,
        mocap_xy,
        meta,
    )


def _climb_targets(
    joints: np.ndarray, ev: ClimbEvent, top: float, rule: SegmentRule
) -> tuple[np.ndarray, float, np.ndarray, np.ndarray, np.ndarray]:
    """Climb ``ev`` of scaled SMPL-24 ``joints (T, 24, 3)`` in its clip frame as IK targets for a platform of top
    height ``top`` (m; module docstring, step 4): the segment's joints ``(n, 24, 3)`` turned so the climb runs along +X
    and lifted by the smoothstep-blended body shift, with the feet and planted hands at their own level's height.
    Returns those joints, the climb yaw (rad), the mocap feet's ``planted (n, 2)`` and the foot ``(n, 2)`` and hand
    ``(n, 2)`` height corrections (m) on top of the body shift."""
    seg = np.asarray(joints[ev.start : ev.stop], float).copy()
    yaw = _heading_rotation(joints, ev)
    q = np.broadcast_to(yaw_quat(np.array(-yaw)), seg.shape[:-1] + (4,))
    seg = quat_rotate(q, seg)
    t = np.arange(ev.start, ev.stop, dtype=float)
    w = _smoothstep(t, ev.blend0, ev.blend1)
    dz = (1 - w) * (HUMANOID_ANKLE_HEIGHT - ev.low.ankle_m) + w * (
        top + HUMANOID_ANKLE_HEIGHT - ev.high.ankle_m
    )
    seg[..., 2] += dz[:, None]
    src = np.asarray(joints[ev.start : ev.stop], float)
    toe_z, _, planted = foot_signals(src, FPS, rule.planted_speed)
    dz_low = HUMANOID_ANKLE_HEIGHT - ev.low.ankle_m
    dz_high = top + HUMANOID_ANKLE_HEIGHT - ev.high.ankle_m
    corr = _correct_feet(seg, toe_z, ev, dz, dz_low, dz_high)
    hand_corr = _correct_hands(seg, src, ev, top, dz, dz_high, rule.planted_speed)
    return seg, yaw, planted, corr, hand_corr


def _correct_feet(
    seg: np.ndarray, toe_z: np.ndarray, ev: ClimbEvent, dz: np.ndarray, dz_low: float, dz_high: float
) -> np.ndarray:
    """Per-foot height correction of ``seg (n, 24, 3)`` in place, where the platform top differs from the step: a foot
    gets the lower level's shift ``dz_low`` at the lower level, the upper level's ``dz_high`` at the upper one (m),
    blended by its mocap toe height ``toe_z (n, 2)`` between them, instead of the body shift ``dz (n,)`` (knee by
    half). Returns the correction ``(n, 2)`` (m) [right, left]."""
    lam = _smoothstep(toe_z, ev.low.level_m, ev.high.level_m)  # (T, 2)
    corr = (1 - lam) * dz_low + lam * dz_high - dz[:, None]
    for f, (ank, toe, knee) in enumerate(_LEG_SMPL):
        seg[:, [ank, toe], 2] += corr[:, f : f + 1]
        seg[:, knee, 2] += 0.5 * corr[:, f]
    return corr


def _correct_hands(
    seg: np.ndarray,
    src: np.ndarray,
    ev: ClimbEvent,
    top: float,
    dz: np.ndarray,
    dz_high: float,
    planted_speed: float,
) -> np.ndarray:
    """Per-hand height correction of ``seg (n, 24, 3)`` in place: a hand planted on the upper level in the mocap
    ``src (n, 24, 3)`` (wrist at most 0.15 m above it, slower than ``2 * planted_speed`` m/s) gets the upper level's
    shift ``dz_high`` instead of the body shift ``dz (n,)`` (elbow by half), faded in and out over 0.3 s, its wrist kept
    ``HAND_CLEARANCE_M`` above the top ``top`` (m). Returns the correction ``(n, 2)`` (m) [right, left]."""
    wrist = src[:, list(_ARM_SMPL[:, 0])]  # (T, 2, 3)
    hand_speed = np.linalg.norm(np.gradient(wrist, axis=0), axis=-1) * FPS
    on_top = (
        (wrist[..., 2] > ev.high.level_m - 0.05)
        & (wrist[..., 2] < ev.high.level_m + 0.15)
        & (hand_speed < 2 * planted_speed)
    )
    k = max(round(0.3 * FPS), 1)
    hand_w = np.stack(
        [
            np.convolve(
                np.pad(on_top[:, h].astype(float), (k // 2, k - 1 - k // 2), mode="edge"),
                np.ones(k) / k,
                "valid",
            )
            for h in range(2)
        ],
        1,
    )
    hand_corr = hand_w * (dz_high - dz)[:, None]
    for h, (wr, el) in enumerate(_ARM_SMPL):
        # the humanoid's hand box reaches ~0.1 m below the wrist: keep a planted wrist that far above the top
        lifted = np.maximum(seg[:, wr, 2] + hand_corr[:, h], top + HAND_CLEARANCE_M) - seg[:, wr, 2]
        hand_corr[:, h] = np.where(hand_w[:, h] > 0, hand_w[:, h] * lifted, 0.0)
        seg[:, wr, 2] += hand_corr[:, h]
        seg[:, el, 2] += 0.5 * hand_corr[:, h]
    return hand_corr


def _near_edge(
    platform: SceneObject,
    sim: SimConfig,
    qpos: np.ndarray,
    rest_x: np.ndarray,
    x_hi: float,
    cy: float,
    edge_search_m: float,
) -> float:
    """x (m, clip frame) of the platform's near edge for the IK'd ``qpos (T, 7+A)``: among the candidates from
    ``edge_search_m`` behind to 0.1 m in front of the top-resting feet's rearmost point ``x_hi`` (2 cm steps), the one
    with the least (deepest humanoid-platform overlap + largest heel overhang of the top-resting foot-box corners
    ``rest_x``) over the segment (the middle one of those within 2 mm of the least); platform centre y at ``cy``."""
    ext = platform.extents
    scene = fixed_object_scene(platform, sim, np.array([x_hi + ext[0] / 2, cy, ext[2] / 2]))
    cands = x_hi + np.arange(-edge_search_m, 0.1 + 1e-9, 0.02)
    overhang = np.array([max(float((e - rest_x).max()), 0.0) if rest_x.size else 0.0 for e in cands])
    pen = np.array(
        [_penetrations(scene, qpos, np.array([e + ext[0] / 2, cy, ext[2] / 2]))[0].max() for e in cands]
    )
    cost = pen + overhang
    good = np.flatnonzero(cost <= cost.min() + 0.002)
    return float(cands[good[len(good) // 2]])


def _penetrations(
    scene: Scene, qpos: np.ndarray, obj_pos: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Kinematic playback of ``qpos (T, 7+A)`` in ``scene`` with its fixed object centred at ``obj_pos (3,)``: per frame
    the deepest humanoid–object and humanoid–floor overlap ``(T,)`` each (m, ≥ 0) and the foot bodies' xy ``(T, 2, 2)``
    [right, left]."""
    m, d = scene.model, scene.data
    m.body_pos[scene.obj_body] = obj_pos
    body_geoms = np.isin(scene.geom_class, (GC_OBJECT, GC_FLOOR), invert=True)
    is_obj = scene.geom_class == GC_OBJECT
    is_floor = scene.geom_class == GC_FLOOR
    feet = scene.body_ids[[HUMANOID_BODY_INDEX["right_foot"], HUMANOID_BODY_INDEX["left_foot"]]]
    n = len(qpos)
    pen_obj, pen_floor, foot_xy = np.zeros(n), np.zeros(n), np.zeros((n, 2, 2))
    for t, q in enumerate(qpos):
        d.qpos[:7] = q[:7]
        d.qpos[scene.joint_qpos_adr] = q[7:]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_collision(m, d)
        foot_xy[t] = d.xpos[feet, :2]
        if not d.ncon:
            continue
        g = d.contact.geom[: d.ncon]
        dist = -d.contact.dist[: d.ncon]
        body = body_geoms[g].any(1)
        on_obj = body & is_obj[g].any(1)
        on_floor = body & is_floor[g].any(1)
        pen_obj[t] = max(float(dist[on_obj].max()), 0.0) if on_obj.any() else 0.0
        pen_floor[t] = max(float(dist[on_floor].max()), 0.0) if on_floor.any() else 0.0
    return pen_obj, pen_floor, foot_xy


def _planted_skate(xy: np.ndarray, planted: np.ndarray) -> float:
    """Largest xy excursion (m) of ``xy (T, 2, 2)`` from its first position within each planted run of ``planted (T, 2)``."""
    skate = 0.0
    for f in range(2):
        p = np.concatenate([[False], planted[:, f], [False]])
        for a, b in zip(np.flatnonzero(~p[:-1] & p[1:]), np.flatnonzero(p[:-1] & ~p[1:]), strict=False):
            skate = max(skate, float(np.linalg.norm(xy[a:b, f] - xy[a, f], axis=-1).max()))
    return skate


def check_segment(seg: ClimbSegment, platform: SceneObject, sim: SimConfig | None = None) -> dict[str, float]:
    """Kinematic playback check of ``seg`` in ``platform``'s scene (module docstring): ``max_object_penetration_m``,
    ``max_floor_penetration_m``, ``max_joint_limit_excess_rad``, ``joint_limit_active_frac``, ``max_foot_skate_m``
    (humanoid feet) and ``mocap_foot_skate_m`` (the same measure on the mocap ankles, for comparison)."""
    sim = sim or SimConfig()
    scene = fixed_object_scene(platform, sim, seg.obj_pos)
    pen_obj, pen_floor, foot_xy = _penetrations(scene, seg.qpos, seg.obj_pos)
    return {
        "num_frames": float(len(seg.qpos)),
        "max_object_penetration_m": float(pen_obj.max()),
        "max_floor_penetration_m": float(pen_floor.max()),
        "max_joint_limit_excess_rad": float(seg.limit_excess.max()),
        "joint_limit_active_frac": float(seg.at_limit.mean()),
        "max_foot_skate_m": _planted_skate(foot_xy, seg.planted),
        "mocap_foot_skate_m": _planted_skate(seg.mocap_ankle_xy, seg.planted),
    }


# --------------------------------------------------------------------------- reference set
def load_climb_records(clips: Sequence[Any] | None = None) -> list:
    """``MotionRecord``s of ``clips``: records pass through, names (``climb_demo:<clip>``, ``climb_demo/<clip>`` or
    ``<clip>``, ``padhoi.motion.clip_ref.clip_of_kind``) load from the installed ``climb_demo`` source; None: every
    installed clip."""
    from padhoi.motion.configuration_motion import MotionSourceConfig
    from padhoi.motion.loaders import load_source

    if clips is not None and all(not isinstance(c, str) for c in clips):
        return list(clips)
    names = None if clips is None else [clip_of_kind(c, CLIMB_DEMO) for c in clips if isinstance(c, str)]
    recs = load_source(
        MotionSourceConfig(name="climb_demo", kind="climb_demo", clips=tuple(names) if names else None)
    )
    return recs + ([c for c in clips if not isinstance(c, str)] if clips is not None else [])


class ClimbMocapReference:
    """Climb-up segments of joints-only climbing mocap as humanoid qpos on the platforms in ``objects`` (module
    docstring), as an RSI source (``sample_state`` -> :class:`InteractionState` naming the platform, with a tracking
    reference) and AMP reference (``amp_transitions``); same interface as ``padhoi.sim.authored.AuthoredReference``.

    ``clips``: ``MotionRecord``s (skeleton smpl22 with ``joints``) or ``climb_demo`` clip names; None: all installed.
    ``segments[i]`` / ``checks[i]`` / ``tracking[i]`` / ``motion.clips[i]`` describe segment i; ``skipped`` lists the
    climbs found but not kept (too long a transition, or no platform within ``max_height_mismatch_m``)."""

    def __init__(
        self,
        objects: Sequence[SceneObject],
        sim: SimConfig | None = None,
        clips: Sequence[Any] | None = None,
        rule: SegmentRule = SegmentRule(),
        max_height_mismatch_m: float = 0.1,
        ik_iters: int = 4,
    ) -> None:
        platforms = [o for o in objects if o.family in CLIMB_FAMILIES]
        if not platforms:
            raise ValueError(
                f"climb reference needs climb objects (family {list(CLIMB_FAMILIES)}) among the objects; "
                "none were given"
            )
        self.sim = sim or SimConfig()
        self.rule = rule
        self.platforms = {o.object_id: o for o in platforms}
        self.ik = HumanoidIK(self.sim)
        self.segments: list[ClimbSegment] = []
        self.skipped: list[dict[str, Any]] = []
        self.scales: dict[str, float] = {}
        for rec in load_climb_records(clips):
            if rec.joints is None or np.asarray(rec.joints).shape[1:] != (24, 3):
                raise ValueError(
                    f"climb clip {rec.name!r}: needs SMPL-24 joints (T, 24, 3), got "
                    f"{None if rec.joints is None else np.asarray(rec.joints).shape}"
                )
            if abs(rec.fps - FPS) > 1e-6:
                rec = rec.resample(FPS)
            joints = np.asarray(rec.joints, float)
            s = leg_scale(joints)
            self.scales[rec.name] = s
            joints = joints * s
            for k, ev in enumerate(find_climbs(joints, FPS, rule)):
                plat = choose_platform(platforms, ev.step_m)
                row = {
                    "source_clip": rec.name,
                    "name": f"{rec.name}#{k}",
                    "frames": [ev.start, ev.stop],
                    "step_height_m": ev.step_m,
                    "low_level_m": ev.low.level_m,
                    "high_level_m": ev.high.level_m,
                    "transition_s": ev.transition_s,
                }
                if ev.reason:
                    self.skipped.append({**row, "reason": ev.reason})
                    continue
                if abs(plat.top_height() - ev.step_m) > max_height_mismatch_m:
                    self.skipped.append(
                        {
                            **row,
                            "reason": f"no platform within {max_height_mismatch_m} m of the step "
                            f"(closest {plat.object_id} top {plat.top_height():.3f} m)",
                        }
                    )
                    continue
                seg = build_segment(joints, ev, plat, self.ik, f"{rec.name}#{k}", rec.name, rule, ik_iters)
                seg.meta["leg_scale"] = s
                self.segments.append(seg)
        if not self.segments:
            raise ValueError(f"climb reference: no climb-up segment kept (skipped: {self.skipped})")
        self.checks = [check_segment(c, self.platforms[c.object_id], self.sim) for c in self.segments]
        self.motion = ReferenceMotion.from_qpos([(c.name, c.qpos, c.fps) for c in self.segments], self.sim)
        self.tracking = [
            TrackingClip(
                pb.name,
                pb.qpos[:, 7:].copy(),
                pb.qvel[:, 6:].copy(),
                pb.body_pos,
                np.broadcast_to(c.obj_pos, (len(pb.qpos), 3)).copy(),
            )
            for c, pb in zip(self.segments, self.motion.clips, strict=False)
        ]

    def amp_transitions(self) -> np.ndarray:
        """(M, 2, amp_dim) consecutive AMP feature pairs of every segment."""
        return self.motion.amp_transitions()

    def sample_state(self, rng: np.random.Generator, **_: Any) -> InteractionState:
        """A random frame of a random segment: humanoid root xy moved to 0, the platform where the segment has it."""
        c = int(rng.integers(len(self.segments)))
        return self.state_at(c, int(rng.integers(len(self.motion.clips[c].qpos))))

    def rsi_clip_indices(self) -> list[int]:
        """Indices of the segments RSI starts come from (all of them)."""
        return list(range(len(self.segments)))

    def state_at(self, clip: int, frame: int) -> InteractionState:
        """Segment ``clip``'s frame ``frame`` as an RSI start: ``qpos``/``qvel`` with the root xy at 0, ``obj_pos`` the
        platform centre relative to it (m, clip frame), identity ``obj_quat`` (platform yaw = clip-frame yaw)."""
        seg = self.segments[clip]
        return object_clip_start(
            self.motion.clips[clip], frame, seg.object_id, seg.obj_pos, self.tracking[clip]
        )

    def manifest(self) -> dict[str, Any]:
        """Reference-set manifest: per segment its source clip, frames, step height, platform, IK error and playback
        check (``source: mocap_ik``), the worst figures, the skipped climbs and per source clip IK error."""
        rows = [
            {"clip": c.name, "object_id": c.object_id, "source": "mocap_ik", "fps": c.fps, **c.meta, **chk}
            for c, chk in zip(self.segments, self.checks, strict=False)
        ]
        keys = (
            "max_object_penetration_m",
            "max_floor_penetration_m",
            "max_joint_limit_excess_rad",
            "max_foot_skate_m",
            "ik_max_error_m",
            "ik_mean_error_m",
        )
        worst = {k: float(np.nanmax([r[k] for r in rows])) for k in keys}
        per_source: dict[str, dict[str, float]] = {}
        for c in self.segments:
            e = per_source.setdefault(
                c.source, {"segments": 0, "frames": 0, "_sum": 0.0, "ik_max_error_m": 0.0}
            )
            e["segments"] += 1
            e["frames"] += c.ik_error_m.shape[0]
            e["_sum"] += float(c.ik_error_m.sum())
            e["ik_max_error_m"] = max(e["ik_max_error_m"], float(c.ik_error_m.max()))
        for e in per_source.values():
            e["ik_mean_error_m"] = e.pop("_sum") / (e["frames"] * 15)
        return {
            "kind": "climb_mocap",
            "clips": rows,
            "worst": worst,
            "skipped": self.skipped,
            "per_source": per_source,
            "leg_scale": self.scales,
            "how": "padhoi.sim.climb_reference: joints-only climb mocap, scaled by leg length, segmented into "
            "climb-ups, placed on the closest-height platform, DLS position IK on the humanoid MJCF",
        }


__all__ = [
    "CLIMB_FAMILIES",
    "ClimbEvent",
    "ClimbMocapReference",
    "ClimbSegment",
    "SegmentRule",
    "Stance",
    "build_segment",
    "check_segment",
    "choose_platform",
    "find_climbs",
    "find_stances",
    "foot_signals",
    "leg_scale",
    "load_climb_records",
    "support_height",
]
