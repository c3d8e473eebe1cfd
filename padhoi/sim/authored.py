"""Authored task reference motions on the 15-body humanoid, built from an object's geometry.

No installable mocap shows a person sitting down, so the sit reference is *authored* (and labelled so in every
manifest): keyframes in the chair's object frame (origin = AABB centre on the floor at ``z = extents_z / 2``,
yaw 0, the chair faces +X, docs/conventions.md#frames-and-units), interpolated, with both feet planted by planar
two-link leg IK at every frame.

``sit_down``: standing 0.40 m in front of the seat, facing +X (back to the chair) -> hips back and down, trunk
leaning forward up to ~45° over the planted feet -> pelvis on the seat, thighs on it, knees ~90°, trunk upright,
hands on the thighs -> seated hold (``hold_s``). ``stand_up`` is the same motion reversed (AMP reference only).

Sagittal angles (rad) are rotations about the body's +Y axis; for a limb hanging along −Z a negative angle swings
it forward (+X). World limb angle = pelvis pitch + hip angle (thigh), + knee (shin), + ankle (foot, 0 = flat).

Playback check per clip (:func:`check_clip`, kinematic in the chair scene, plus a short PD hold of the seated
pose): deepest humanoid–chair and humanoid–floor penetration, joint-limit excess, foot skate of planted feet, IK
error of the feet, and how far the pelvis drifts when the seated pose is held by zero-offset PD for 1 s.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from padhoi.body.constants import (
    HUMANOID_ANKLE_HEIGHT,
    HUMANOID_BODY_INDEX,
    HUMANOID_OFFSETS,
    HUMANOID_STANDING_PELVIS_HEIGHT,
)
from padhoi.motion.clip_ref import AUTHORED, ClipRef
from padhoi.sim.configuration_sim import SimConfig
from padhoi.sim.mjcf import humanoid_spec
from padhoi.sim.reference import ReferenceMotion
from padhoi.sim.rsi_state import InteractionState, object_clip_start
from padhoi.sim.scene import GC_FLOOR, GC_OBJECT, Scene, SceneObject, fixed_object_scene
from padhoi.sim.tracking import TrackingClip

AUTHORED_PREFIX = f"{AUTHORED}:"  # clip references 'authored:<clip>' (padhoi.motion.clip_ref)
AUTHORED_CLIPS: tuple[str, ...] = ("sit_down", "stand_up")
THIGH_M = float(-HUMANOID_OFFSETS[HUMANOID_BODY_INDEX["right_shin"]][2])  # hip -> knee, m
SHIN_M = float(-HUMANOID_OFFSETS[HUMANOID_BODY_INDEX["right_foot"]][2])  # knee -> ankle, m
ANKLE_M = HUMANOID_ANKLE_HEIGHT  # ankle above the floor with the foot flat, m
SEATED_PELVIS_CLEARANCE_M = (
    0.06  # pelvis origin above the seat surface when seated (thigh capsule radius 0.055 m)
)
SEATED_PELVIS_BACK_M = 0.05  # pelvis origin behind the seat centre when seated, m
FPS = 30.0


@dataclass(frozen=True)
class SitKeyframe:
    """Task-space pose at time ``t`` s: pelvis x relative to the seated pelvis (m, +X forward), pelvis height above
    the seated height (m), pelvis pitch and abdomen pitch (rad, + leans forward), shoulder flexion (rad, − forward),
    elbow (rad, − bends)."""

    t: float
    dx: float
    dz: float
    pelvis_pitch: float
    abdomen_pitch: float
    shoulder: float
    elbow: float


def sit_keyframes(standing_dz: float, feet_ahead_m: float = 0.40) -> tuple[SitKeyframe, ...]:
    """Stand (pelvis over the planted feet, ``feet_ahead_m`` ahead of the seated pelvis) -> lean and lower -> seat
    contact -> seated upright (``SEATED_UPPER_BODY``), hands on the thighs."""
    f = feet_ahead_m
    u = SEATED_UPPER_BODY
    return (
        SitKeyframe(0.0, f, standing_dz, 0.0, 0.0, 0.0, 0.0),
        SitKeyframe(0.5, f - 0.10, 0.62 * standing_dz, 0.30, 0.15, -0.35, -0.30),
        SitKeyframe(1.0, f - 0.28, 0.30 * standing_dz, 0.45, 0.30, -0.70, -0.50),
        SitKeyframe(1.4, 0.06, 0.04, 0.30, 0.20, -0.60, -0.60),
        SitKeyframe(1.8, 0.0, 0.0, u["pelvis_pitch"], u["abdomen_pitch"], u["shoulder"], u["elbow"]),
    )


def _smooth_interp(keys: Sequence[SitKeyframe], t: np.ndarray) -> dict[str, np.ndarray]:
    """Piecewise smoothstep interpolation of every keyframe field at times ``t`` (s); held after the last key."""
    times = np.array([k.t for k in keys])
    out = {}
    for name in ("dx", "dz", "pelvis_pitch", "abdomen_pitch", "shoulder", "elbow"):
        vals = np.array([getattr(k, name) for k in keys])
        seg = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(keys) - 2)
        u = np.clip((t - times[seg]) / (times[seg + 1] - times[seg]), 0.0, 1.0)
        s = u * u * (3 - 2 * u)
        out[name] = vals[seg] + s * (vals[seg + 1] - vals[seg])
    return out


def leg_ik(hip_xz: np.ndarray, ankle_xz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Planar two-link IK, knee in front: world thigh and shin angles (rad, about +Y from hanging down) that put the
    ankle at ``ankle_xz`` (T, 2) from the hip ``hip_xz`` (T, 2); out-of-reach targets are met as closely as the
    straight leg allows. Returns (thigh, shin, reach error m)."""
    v = ankle_xz - hip_xz
    d = np.linalg.norm(v, axis=-1)
    dc = np.clip(d, abs(THIGH_M - SHIN_M) + 1e-6, THIGH_M + SHIN_M - 1e-9)
    phi = np.arctan2(-v[:, 0], -v[:, 1])  # direction of the hip -> ankle line
    beta = np.arccos(np.clip((THIGH_M**2 + dc**2 - SHIN_M**2) / (2 * THIGH_M * dc), -1, 1))
    gamma = np.arccos(np.clip((SHIN_M**2 + dc**2 - THIGH_M**2) / (2 * SHIN_M * dc), -1, 1))
    return phi - beta, phi + gamma, np.abs(d - dc)


@dataclass
class AuthoredClip:
    """One authored clip of one object, in that object's frame: ``qpos (T, 7+A)`` (joints unclipped: the check
    reports limit excess), ``fps``; ``object_id``, ``obj_pos (3,)`` object centre; ``planted (T, 2)`` bool [right,
    left] feet meant to stay put; ``ik_error_m (T,)``; ``seated_from`` first frame of the seated hold (-1: none)."""

    name: str
    object_id: str
    qpos: np.ndarray
    fps: float
    obj_pos: np.ndarray
    planted: np.ndarray
    ik_error_m: np.ndarray
    seated_from: int = -1
    meta: dict[str, Any] = field(default_factory=dict)


def seated_ankle_x(hip_x: float, hip_z: float) -> float:
    """Planted ankle x (m) for a seated hip at (``hip_x``, ``hip_z``): the shin vertical under the knee when the seat is
    too high for a level thigh (thigh slopes down), else the thigh level and the shin slanting forward."""
    drop = hip_z - (ANKLE_M + SHIN_M)  # hip above the knee of a vertical shin
    if drop >= 0:
        return hip_x + float(np.sqrt(max(THIGH_M**2 - drop**2, 0.0)))
    return hip_x + THIGH_M + float(np.sqrt(max(SHIN_M**2 - (hip_z - ANKLE_M) ** 2, 0.0)))


def seated_pose(
    chair: SceneObject, sim: SimConfig | None = None, max_penetration_m: float = 0.01
) -> tuple[float, float, float]:
    """Seated pelvis ``(x, z)`` and planted ankle ``x`` (m, world = chair frame on the floor) for ``chair``: the
    lowest, then rearmost, pelvis among ``SEATED_PELVIS_BACK_M`` behind the seat centre .. 0.15 m before it and
    ``SEATED_PELVIS_CLEARANCE_M`` .. +0.10 m above the seat whose seated frame penetrates the chair by at most
    ``max_penetration_m`` (kinematic contacts); the least penetrating candidate if none does."""
    sim = sim or SimConfig()
    seat = chair.seat_point()
    seat_top = chair.extents[2] / 2 + seat[2]
    scene = chair_scene(chair, sim)
    m, d = scene.model, scene.data
    obj = np.flatnonzero(scene.geom_class == GC_OBJECT)
    best: tuple[float, tuple[float, float, float]] | None = None
    for dz in np.arange(SEATED_PELVIS_CLEARANCE_M, SEATED_PELVIS_CLEARANCE_M + 0.1001, 0.01):
        for dx in np.arange(-SEATED_PELVIS_BACK_M, 0.1501, 0.025):
            px, pz = float(seat[0] + dx), float(seat_top + dz)
            ax = seated_ankle_x(px, pz)
            q = _sit_qpos(
                np.array([px]),
                np.array([pz]),
                np.array([ax]),
                float(seat[1]),
                {k: np.array([v]) for k, v in SEATED_UPPER_BODY.items()},
                scene.spec,
            )[0]
            d.qpos[:7] = q[:7]
            d.qpos[scene.joint_qpos_adr] = np.clip(
                q[7:], scene.spec.joint_range[:, 0], scene.spec.joint_range[:, 1]
            )
            mujoco.mj_forward(m, d)
            g = d.contact.geom[: d.ncon]
            on = np.isin(g, obj).any(1) & ~np.isin(g, obj).all(1)
            pen = float(-d.contact.dist[: d.ncon][on].min()) if on.any() else 0.0
            if pen <= max_penetration_m:
                return px, pz, ax
            if best is None or pen < best[0]:
                best = (pen, (px, pz, ax))
    return best[1]  # type: ignore[index]


SEATED_UPPER_BODY = {"pelvis_pitch": 0.05, "abdomen_pitch": 0.05, "shoulder": -0.45, "elbow": -0.75}


def _sit_qpos(
    hip_x: np.ndarray, hip_z: np.ndarray, ankle_x: np.ndarray, y: float, upper: dict[str, np.ndarray], spec
) -> np.ndarray:
    """(T, 7+A) qpos facing +X: pelvis at (hip_x, y, hip_z), both ankles planted at (ankle_x, ANKLE_M) by leg IK
    (feet flat), upper body from ``upper`` (pelvis_pitch, abdomen_pitch, shoulder, elbow; (T,) rad each)."""
    n = len(hip_x)
    thigh, shin, _ = leg_ik(np.stack([hip_x, hip_z], 1), np.stack([ankle_x, np.full(n, ANKLE_M)], 1))
    j = {name: i for i, name in enumerate(spec.joint_names)}
    q = np.zeros((n, 7 + spec.num_actions))
    q[:, 0], q[:, 1], q[:, 2] = hip_x, y, hip_z
    p = upper["pelvis_pitch"]
    q[:, 3:7] = np.stack([np.cos(p / 2), np.zeros(n), np.sin(p / 2), np.zeros(n)], 1)  # pitch about +Y, yaw 0
    joints = q[:, 7:]
    joints[:, j["torso_y"]] = upper["abdomen_pitch"]
    joints[:, j["head_y"]] = -0.5 * upper["abdomen_pitch"]  # keep the gaze level
    for side in ("right", "left"):
        joints[:, j[f"{side}_thigh_y"]] = thigh - p
        joints[:, j[f"{side}_shin_y"]] = shin - thigh
        joints[:, j[f"{side}_foot_y"]] = -shin  # foot flat on the floor
        joints[:, j[f"{side}_upper_arm_y"]] = upper["shoulder"]
        joints[:, j[f"{side}_lower_arm"]] = upper["elbow"]
    return q


def author_sit_down(chair: SceneObject, sim: SimConfig | None = None, hold_s: float = 1.5) -> AuthoredClip:
    """The ``sit_down`` clip for ``chair`` (module docstring): (T, 7+A) qpos at 30 fps, yaw 0 (facing +X)."""
    sim = sim or SimConfig()
    spec = humanoid_spec(sim)
    seat = chair.seat_point()  # object frame, top of the seat
    centre_z = chair.extents[2] / 2
    seat_top = centre_z + seat[2]
    px0, pz0, ankle_x = seated_pose(chair, sim)
    py0 = float(seat[1])
    standing_dz = HUMANOID_STANDING_PELVIS_HEIGHT - 0.005 - pz0
    keys = sit_keyframes(standing_dz, ankle_x - px0)
    t = np.arange(0.0, keys[-1].t + hold_s + 1e-9, 1.0 / FPS)
    k = _smooth_interp(keys, t)
    n = len(t)
    hip = np.stack([px0 + k["dx"], pz0 + k["dz"]], 1)
    _, _, err = leg_ik(hip, np.stack([np.full(n, ankle_x), np.full(n, ANKLE_M)], 1))
    q = _sit_qpos(hip[:, 0], hip[:, 1], np.full(n, ankle_x), py0, k, spec)
    seated = int(np.searchsorted(t, keys[-1].t - 1e-9))
    return AuthoredClip(
        "sit_down",
        chair.object_id,
        q,
        FPS,
        np.array([0.0, 0.0, centre_z]),
        np.ones((n, 2), bool),
        err,
        seated,
        {
            "seat_top_m": float(seat_top),
            "seated_pelvis_m": [float(px0), py0, float(pz0)],
            "feet_ahead_m": float(ankle_x - px0),
            "keyframes_s": [kf.t for kf in keys],
            "hold_s": hold_s,
        },
    )


def author_stand_up(chair: SceneObject, sim: SimConfig | None = None) -> AuthoredClip:
    """``sit_down`` reversed from its seated pose (no hold): seated -> standing."""
    down = author_sit_down(chair, sim, hold_s=0.0)
    return AuthoredClip(
        "stand_up",
        chair.object_id,
        down.qpos[::-1].copy(),
        down.fps,
        down.obj_pos,
        down.planted[::-1].copy(),
        down.ik_error_m[::-1].copy(),
        -1,
        {**down.meta, "reversed": True},
    )


AUTHORS = {"sit_down": author_sit_down, "stand_up": author_stand_up}


def chair_scene(chair: SceneObject, sim: SimConfig) -> Scene:
    """A sensor-less scene with ``chair`` fixed at the authoring pose (centre (0, 0, extents_z / 2), yaw 0)."""
    return fixed_object_scene(chair, sim)


def check_clip(
    clip: AuthoredClip, chair: SceneObject, sim: SimConfig | None = None, hold_steps: int = 30
) -> dict[str, float]:
    """Playback check of ``clip`` in ``chair``'s scene (module docstring); every figure in metres / radians:
    ``max_object_penetration_m``, ``max_floor_penetration_m``, ``max_joint_limit_excess_rad``, ``max_foot_skate_m``
    (planted feet's largest xy excursion from their first planted position), ``max_ik_error_m`` and
    ``seated_hold_drift_m`` (pelvis displacement after ``hold_steps`` control steps of zero-offset PD from the seated
    frame; nan without a seated hold) and ``seated_hold_fell`` (1.0 when the head went below 0.6 m)."""
    sim = sim or SimConfig()
    scene = chair_scene(chair, sim)
    m, d = scene.model, scene.data
    spec = scene.spec
    body_geoms = np.flatnonzero(~np.isin(scene.geom_class, (GC_OBJECT, GC_FLOOR)))
    obj_geoms = np.flatnonzero(scene.geom_class == GC_OBJECT)
    floor = np.flatnonzero(scene.geom_class == GC_FLOOR)
    feet = scene.body_ids[[HUMANOID_BODY_INDEX["right_foot"], HUMANOID_BODY_INDEX["left_foot"]]]
    pen_obj = pen_floor = 0.0
    foot_xy = np.zeros((len(clip.qpos), 2, 2))
    for t, q in enumerate(clip.qpos):
        d.qpos[:7] = q[:7]
        d.qpos[scene.joint_qpos_adr] = q[7:]
        mujoco.mj_forward(m, d)
        g = d.contact.geom[: d.ncon]
        dist = d.contact.dist[: d.ncon]
        body = np.isin(g, body_geoms).any(1)
        on_obj = body & np.isin(g, obj_geoms).any(1)
        on_floor = body & np.isin(g, floor).any(1)
        if on_obj.any():
            pen_obj = max(pen_obj, float(-dist[on_obj].min()))
        if on_floor.any():
            pen_floor = max(pen_floor, float(-dist[on_floor].min()))
        foot_xy[t] = d.xpos[feet, :2]
    skate = 0.0
    for f in range(2):
        idx = np.flatnonzero(clip.planted[:, f])
        if idx.size:
            skate = max(skate, float(np.linalg.norm(foot_xy[idx, f] - foot_xy[idx[0], f], axis=-1).max()))
    excess = float(spec.limit_excess(clip.qpos[:, 7:]).max())
    out = {
        "frames": float(len(clip.qpos)),
        "max_object_penetration_m": max(pen_obj, 0.0),
        "max_floor_penetration_m": max(pen_floor, 0.0),
        "max_joint_limit_excess_rad": excess,
        "max_foot_skate_m": skate,
        "max_ik_error_m": float(clip.ik_error_m.max()),
        "seated_hold_drift_m": float("nan"),
        "seated_hold_fell": float("nan"),
    }
    if clip.seated_from >= 0:
        q = clip.qpos[clip.seated_from].copy()
        q[7:] = np.clip(q[7:], spec.joint_range[:, 0], spec.joint_range[:, 1])
        mujoco.mj_resetData(m, d)
        d.qpos[:7] = q[:7]
        d.qpos[scene.joint_qpos_adr] = q[7:]
        d.ctrl[:] = q[7:]
        mujoco.mj_forward(m, d)
        p0 = d.xpos[scene.root_body].copy()
        head = scene.body_ids[HUMANOID_BODY_INDEX["head"]]
        fell = False
        for _ in range(hold_steps * sim.substeps):
            mujoco.mj_step(m, d)
            fell |= bool(d.xpos[head, 2] < 0.6)
        out["seated_hold_drift_m"] = float(np.linalg.norm(d.xpos[scene.root_body] - p0))
        out["seated_hold_fell"] = float(fell)
    return out


class AuthoredReference:
    """Authored clips (``clips`` names of :data:`AUTHORED_CLIPS`) for every object in ``objects``, as an RSI source
    (``sample_state`` -> :class:`InteractionState` naming the object, with a tracking reference) and AMP reference
    (``amp_transitions``). Only ``rsi_clips`` are used for starts (default ``sit_down``: ``stand_up`` would teach
    leaving the chair). ``checks[i]`` = :func:`check_clip` figures of clip i (clipped joints in playback)."""

    def __init__(
        self,
        objects: Sequence[SceneObject],
        clips: Sequence[str] = AUTHORED_CLIPS,
        sim: SimConfig | None = None,
        rsi_clips: Sequence[str] = ("sit_down",),
    ) -> None:
        unknown = sorted(set(clips) - set(AUTHORS))
        if unknown:
            raise ValueError(f"authored clips {unknown} are unknown; choose from {list(AUTHORED_CLIPS)}")
        chairs = [o for o in objects if o.family == "chair"]
        if not chairs:
            raise ValueError(
                "authored sit clips need chairs among the objects (family 'chair'); none were given"
            )
        self.sim = sim or SimConfig()
        self.authored: list[AuthoredClip] = [AUTHORS[c](o, self.sim) for o in chairs for c in clips]
        self.checks = [
            check_clip(c, next(o for o in chairs if o.object_id == c.object_id), self.sim)
            for c in self.authored
        ]
        self.motion = ReferenceMotion.from_qpos(
            [(f"{ClipRef(AUTHORED, c.name)}/{c.object_id}", c.qpos, c.fps) for c in self.authored], self.sim
        )
        frames = self.motion.clips
        self.tracking = [
            TrackingClip(
                pb.name,
                pb.qpos[:, 7:].copy(),
                pb.qvel[:, 6:].copy(),
                pb.body_pos,
                np.broadcast_to(c.obj_pos, (len(pb.qpos), 3)).copy(),
            )
            for c, pb in zip(self.authored, frames, strict=False)
        ]
        self._rsi = [i for i, c in enumerate(self.authored) if c.name in rsi_clips]

    def amp_transitions(self) -> np.ndarray:
        """(M, 2, amp_dim) consecutive AMP feature pairs of every authored clip."""
        return self.motion.amp_transitions()

    def sample_state(self, rng: np.random.Generator, **_: Any) -> InteractionState:
        """A random frame of a random RSI clip: humanoid root xy moved to 0, the object where the clip has it."""
        if not self._rsi:
            raise ValueError("AuthoredReference: no RSI clip (rsi_clips) among the authored clips")
        c = self._rsi[int(rng.integers(len(self._rsi)))]
        return self.state_at(c, int(rng.integers(len(self.motion.clips[c].qpos))))

    def rsi_clip_indices(self) -> list[int]:
        """Indices of the clips RSI starts come from (``rsi_clips``)."""
        return list(self._rsi)

    def state_at(self, clip: int, frame: int) -> InteractionState:
        """Clip ``clip``'s frame ``frame`` as an RSI start (``padhoi.sim.rsi_state.object_clip_start``)."""
        ac = self.authored[clip]
        return object_clip_start(
            self.motion.clips[clip], frame, ac.object_id, ac.obj_pos, self.tracking[clip]
        )

    def manifest(self) -> dict[str, Any]:
        """Reference-set manifest: per clip its object, frames, playback-check figures and ``source: authored``."""
        rows = [
            {"clip": c.name, "object_id": c.object_id, "source": "authored", "fps": c.fps, **c.meta, **chk}
            for c, chk in zip(self.authored, self.checks, strict=False)
        ]
        worst = {
            k: float(np.nanmax([r[k] for r in rows]))
            for k in (
                "max_object_penetration_m",
                "max_floor_penetration_m",
                "max_joint_limit_excess_rad",
                "max_foot_skate_m",
                "max_ik_error_m",
                "seated_hold_drift_m",
            )
        }
        return {
            "kind": "authored",
            "clips": rows,
            "worst": worst,
            "how": "padhoi.sim.authored: keyframes in the chair frame + planar leg IK with planted feet (no mocap)",
        }


__all__ = [
    "AUTHORED_CLIPS",
    "AUTHORED_PREFIX",
    "AuthoredClip",
    "AuthoredReference",
    "SitKeyframe",
    "author_sit_down",
    "author_stand_up",
    "check_clip",
    "leg_ik",
    "sit_keyframes",
]
