"""Climb segments fitted to the humanoid: platform choice, clip-frame IK targets, IK and platform placement.

Input: one climb-up (:class:`~padhoi.sim.climb_segmentation.ClimbEvent`) of scaled SMPL-24 joint positions
(``padhoi.sim.climb_segmentation``); output: a :class:`ClimbSegment` (humanoid ``qpos`` in the clip frame, platform
centre at the xy origin). Steps 3-5 of the climb reference pipeline (``padhoi.sim.climb_reference``):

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

Units: metres, radians, seconds; quaternions wxyz.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from padhoi.body.constants import HUMANOID_ANKLE_HEIGHT, HUMANOID_BODY_INDEX, SMPL_JOINT_INDEX
from padhoi.geometry.rotations import quat_rotate, yaw_quat
from padhoi.sim.climb_segmentation import FOOT_SMPL, FPS, ClimbEvent, SegmentRule, foot_signals
from padhoi.sim.configuration_sim import SimConfig
from padhoi.sim.humanoid_ik import HumanoidIK
from padhoi.sim.scene import GC_FLOOR, GC_OBJECT, Scene, SceneObject, fixed_object_scene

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
    ank = list(FOOT_SMPL["ankle"])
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
    mocap_xy = seg[:, [FOOT_SMPL["ankle"][0], FOOT_SMPL["ankle"][1]], :2] - np.array([cx, cy])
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
        [
            kinematic_penetrations(scene, qpos, np.array([e + ext[0] / 2, cy, ext[2] / 2]))[0].max()
            for e in cands
        ]
    )
    cost = pen + overhang
    good = np.flatnonzero(cost <= cost.min() + 0.002)
    return float(cands[good[len(good) // 2]])


def kinematic_penetrations(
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


__all__ = ["ClimbSegment", "build_segment", "choose_platform", "kinematic_penetrations"]
