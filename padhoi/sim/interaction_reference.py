"""Object-aware RSI from real human–object mocap (``omomo_demo:<clip>``): :class:`InteractionReference` converts each
clip into per-frame humanoid and object states on the simulator's floor (:class:`InteractionClip`), physics-checks every
frame in a scene and samples :class:`~padhoi.sim.rsi_state.InteractionState` starts from the valid ones (all frames,
held-and-lifted frames, or the lowering phase before a put-down). World frame, fixed floor at z = 0; metres, m/s,
radians, rad/s; quaternions wxyz.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from padhoi.body.constants import HUMANOID_BODY_NAMES
from padhoi.motion.clip_ref import clip_stem
from padhoi.sim.configuration_sim import SimConfig
from padhoi.sim.mjcf import humanoid_spec
from padhoi.sim.reference import (
    HELD_OUT_CLIPS,
    PlaybackFrames,
    ReferenceMotion,
    finite_difference_qvel,
    smpl22_to_humanoid15,
)
from padhoi.sim.rsi_state import InteractionState
from padhoi.sim.tracking import TrackingClip

PUT_DOWN_LEAD_FRAMES = 30  # frames (1 s at 30 Hz) before a clip's put-down that count as its lowering phase

LIFTED_CLEARANCE_M = 0.05
"""An object counts as lifted when its lowest corner is this far above the floor, metres."""


@dataclass
class InteractionClip:
    """Per-frame humanoid and object states of one clip in the simulator (world frame, fixed floor)."""

    name: str
    object_id: str
    qpos: np.ndarray  # (T, 7+A)
    qvel: np.ndarray  # (T, 6+A)
    obj_pos: np.ndarray  # (T, 3)
    obj_quat: np.ndarray  # (T, 4)
    obj_linvel: np.ndarray  # (T, 3) world
    obj_angvel: np.ndarray  # (T, 3) body frame
    contacts: np.ndarray  # (T, 2) bool
    lifted: np.ndarray  # (T,) bool
    valid: np.ndarray  # (T,) bool: passed the physics check
    check: dict[str, np.ndarray]  # per-frame figures of the physics check

    def put_down_frame(self, frame: int) -> int | None:
        """Where the clip sets the object down after ``frame``: the last frame of the rest that follows the next
        lifted stretch (at or after ``frame``), i.e. the settled put-down; None when the clip does not set it down."""
        lifted_after = np.flatnonzero(self.lifted[frame:])
        if not lifted_after.size:
            return None
        first_lift = frame + int(lifted_after[0])
        rest = np.flatnonzero(~self.lifted[first_lift:])
        if not rest.size:
            return None
        down = first_lift + int(rest[0])
        return down + int(np.flatnonzero(np.append(self.lifted[down:], True))[0]) - 1


def _object_lowest_z(obj, o_pos: np.ndarray, o_quat: np.ndarray) -> np.ndarray:
    """(T,) height (m) of the object's lowest primitive corner per frame, for centres ``o_pos (T, 3)`` (m) and
    orientations ``o_quat (T, 4)`` wxyz."""
    from padhoi.geometry import rotations as rot

    prim = obj.primitive_corners().reshape(-1, 3)  # (P*8, 3) object frame
    return (
        np.array(
            [
                (rot.quat_rotate(np.broadcast_to(o_quat[k], prim.shape[:-1] + (4,)), prim)[:, 2]).min()
                for k in range(len(o_quat))
            ]
        )
        + o_pos[:, 2]
    )


def _humanoid_lows_and_hands(scene, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Kinematics of ``qpos (T, 7+A)`` in ``scene``: per frame the humanoid's lowest point ``(T,)`` (m) and the
    left/right hand body positions ``(T, 2, 3)`` (m, world)."""
    m, d = scene.model, scene.data
    t = qpos.shape[0]
    lows = np.zeros(t)
    hands = np.zeros((t, 2, 3))
    lh, rh = HUMANOID_BODY_NAMES.index("left_hand"), HUMANOID_BODY_NAMES.index("right_hand")
    mujoco.mj_resetData(m, d)
    for k in range(t):
        d.qpos[:7] = qpos[k, :7]
        d.qpos[scene.joint_qpos_adr] = qpos[k, 7:]
        mujoco.mj_kinematics(m, d)
        lows[k] = scene.min_humanoid_height()
        hands[k] = d.xpos[scene.body_ids[[lh, rh]]]
    return lows, hands


def _object_velocities(o_pos: np.ndarray, o_quat: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Finite-difference object velocities at ``fps`` (Hz): world linear ``(T, 3)`` m/s (``np.gradient`` of
    ``o_pos (T, 3)``) and body-frame angular ``(T, 3)`` rad/s (``log(q_k^-1 q_k+1) * fps`` of ``o_quat (T, 4)``
    wxyz, the last frame repeating the previous one); zeros for a single frame."""
    from padhoi.geometry import rotations as rot

    t = o_pos.shape[0]
    o_lin = np.gradient(o_pos, 1.0 / fps, axis=0) if t > 1 else np.zeros_like(o_pos)
    o_ang = np.zeros((t, 3))
    for k in range(t - 1):
        dq = rot.quat_mul(rot.quat_conjugate(o_quat[k]), o_quat[k + 1])
        o_ang[k] = rot.quat_to_axis_angle(dq * np.sign(dq[0] + 1e-12)) * fps
    if t > 1:
        o_ang[-1] = o_ang[-2]
    return o_lin, o_ang


def _check_geoms(scene) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Geom ids of the physics check: the object's, the humanoid's trunk/legs and its arms/hands."""
    from padhoi.sim.scene import GC_FLOOR, GC_OBJECT

    m = scene.model
    obj_geoms = np.flatnonzero(scene.geom_class == GC_OBJECT)
    gname = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "" for g in range(m.ngeom)]
    limbs = np.array([g for g in range(m.ngeom) if gname[g].endswith(("_arm", "_hand"))])
    trunk = np.array(
        [g for g in range(m.ngeom) if scene.geom_class[g] not in (GC_OBJECT, GC_FLOOR) and g not in limbs]
    )
    return obj_geoms, trunk, limbs


def _object_penetration(d: mujoco.MjData, obj_geoms: np.ndarray, geoms: np.ndarray) -> float:
    """Deepest overlap (m, ≥ 0) between the object's ``obj_geoms`` and ``geoms`` among ``d``'s current contacts."""
    n = d.ncon
    g = d.contact.geom[:n]
    on = np.isin(g, obj_geoms).any(1) & np.isin(g, geoms).any(1)
    return float(-d.contact.dist[:n][on].min()) if on.any() else 0.0


def _holds_under_pd(scene, ctrl: np.ndarray, check_steps: int, substeps: int) -> tuple[bool, float]:
    """Run ``check_steps`` control steps (``substeps`` physics steps each) holding the PD targets ``ctrl (A,)``.
    Returns whether the humanoid stayed sound (no divergence, finite state, pelvis ≥ 0.5 m) and the object's height
    change (m)."""
    from padhoi.sim.scene import diverged

    m, d = scene.model, scene.data
    z0 = d.qpos[scene.obj_qpos_adr + 2]
    fine = True
    for _ in range(check_steps):
        d.ctrl[:] = ctrl
        for _ in range(substeps):
            mujoco.mj_step(m, d)
        if diverged(d) or not np.isfinite(d.qpos).all() or d.qpos[2] < 0.5:
            fine = False
            break
    return fine, float(d.qpos[scene.obj_qpos_adr + 2] - z0)


class InteractionReference:
    """Object-aware RSI from real human–object mocap (e.g. ``omomo_demo:sub3_largebox_003``).

    Conversion per clip: SMPL-22 -> humanoid qpos (``smpl22_to_humanoid15`` + ``record_to_qpos``),
    qvel by ``mj_differentiatePos`` at the clip fps; the floor level is moved to the object's resting
    bottom (lowest primitive corner over the clip = 0); the humanoid root height is shifted per clip
    so its lowest foot touches that floor on the clip's lowest frame. On frames where both hands hold
    the object, the object moves with the humanoid hands: its centre is offset by the mean of
    (sim hand body - mocap wrist) of both hands (different bone lengths), keeping the clip's grip.
    Physics check (per frame, at construction): place in a scene; where the object penetrates the
    humanoid's trunk/legs deeper than ``max_penetration_m`` (its capsules are thicker than the
    person), move it forward along the humanoid heading by the smallest 1 cm step up to
    ``max_shift_m`` that clears it, else reject the frame; where arms/hands overlap the object
    deeper than ``max_limb_penetration_m``, open both shoulders' roll hinges by the smallest 0.02 rad
    step (≤ 0.6) that brings the overlap under it (PD targets keep the clip pose: a squeezing grip),
    else reject; run ``check_steps`` control steps of zero-offset PD and reject frames
    that diverge, fall (pelvis < 0.5 m) or - when held and lifted in the clip - let the object sink
    more than ``max_drop_m`` (the 15-body humanoid's grip is weaker than the person's: the default
    keeps slipping-but-held states, measured ~0.15-0.2 m sink over 10 steps).
    """

    def __init__(
        self,
        records: Sequence,
        objects: Sequence,
        sim: SimConfig | None = None,
        check_steps: int = 10,
        max_penetration_m: float = 0.02,
        max_limb_penetration_m: float = 0.05,
        max_shift_m: float = 0.3,
        max_drop_m: float = 0.3,
    ) -> None:
        from padhoi.sim.scene import Scene

        if not records:
            raise ValueError("InteractionReference needs at least one human-object MotionRecord")
        self.sim = sim or SimConfig()
        self.spec = humanoid_spec(self.sim)
        self.shifts_m = np.arange(0.01, max_shift_m + 1e-9, 0.01)
        self.max_limb_penetration_m = max_limb_penetration_m
        self.open_rad = np.arange(0.02, 0.6 + 1e-9, 0.02)
        self.max_drop_m = max_drop_m
        by_id = {o.object_id: o for o in objects}
        self.objects = by_id
        self.motion = ReferenceMotion(
            [smpl22_to_humanoid15(r) if r.skeleton == "smpl22" else r for r in records], self.sim
        )
        self.clips: list[InteractionClip] = []
        for rec, pb in zip(records, self.motion.clips, strict=False):
            if clip_stem(rec.name) in HELD_OUT_CLIPS:
                raise ValueError(f"clip {rec.name!r} is held out for evaluation; do not train on it")
            if rec.obj_id not in by_id or rec.obj_trans is None or rec.obj_rot is None:
                raise ValueError(
                    f"clip {rec.name!r}: object {rec.obj_id!r} is not among the given objects {sorted(by_id)}"
                )
            self.clips.append(
                self._convert(
                    rec, pb, Scene(self.sim, by_id[rec.obj_id], fixed=False), check_steps, max_penetration_m
                )
            )
        # the ReferenceMotion's playback used the un-shifted root heights: replay with the corrected qpos
        for pb, c in zip(self.motion.clips, self.clips, strict=False):
            pb.qpos[:], pb.qvel[:] = c.qpos, c.qvel
        self.motion.clips = [self.motion._replay(pb) for pb in self.motion.clips]
        self.motion._amp = [self.motion.amp_features(i) for i in range(len(self.motion.clips))]
        self.tracking = [
            TrackingClip(
                c.name,
                np.clip(c.qpos[:, 7:], self.spec.joint_range[:, 0], self.spec.joint_range[:, 1]),
                c.qvel[:, 6:].copy(),
                pb.body_pos,
                c.obj_pos,
            )
            for c, pb in zip(self.clips, self.motion.clips, strict=False)
        ]
        self._valid = [np.flatnonzero(c.valid) for c in self.clips]
        self._held = [np.flatnonzero(c.valid & c.lifted & c.contacts.all(1)) for c in self.clips]
        # the lowering phase: held frames within PUT_DOWN_LEAD_FRAMES of the clip setting the object down
        self._lowering = [
            np.array(
                [
                    k
                    for k in h
                    if c.put_down_frame(int(k)) is not None
                    and (~c.lifted[k + 1 : k + 1 + PUT_DOWN_LEAD_FRAMES]).any()
                ],
                int,
            )
            for h, c in zip(self._held, self.clips, strict=False)
        ]
        if not any(len(v) for v in self._valid):
            raise RuntimeError("InteractionReference: no clip frame passed the physics check")

    # ------------------------------------------------------------------ conversion
    def _convert(self, rec, pb: PlaybackFrames, scene, check_steps: int, max_pen: float) -> InteractionClip:
        """One clip's playback ``pb`` -> its states in ``scene``: placed on the object's floor with the object in
        the humanoid's hands (:meth:`_place_clip`), finite-difference velocities at the clip fps, then the per-frame
        physics check (:meth:`_physics_check`; it may move the object forward or open the grip)."""
        qpos, o_pos, o_quat, contacts, lifted = self._place_clip(rec, pb, scene)
        qvel = finite_difference_qvel(self.motion.model, qpos, pb.fps)
        o_lin, o_ang = _object_velocities(o_pos, o_quat, pb.fps)
        ok, check = self._physics_check(
            scene, qpos, qvel, (o_pos, o_quat, o_lin, o_ang), lifted & contacts.all(1), check_steps, max_pen
        )
        return InteractionClip(
            rec.name, rec.obj_id, qpos, qvel, o_pos, o_quat, o_lin, o_ang, contacts, lifted, ok, check
        )

    def _place_clip(
        self, rec, pb: PlaybackFrames, scene
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The clip on the simulator's floor: humanoid ``qpos (T, 7+A)``, object centres ``(T, 3)`` (m) and
        quaternions ``(T, 4)`` wxyz, hand ``contacts (T, 2)`` bool and ``lifted (T,)`` bool. The object's lowest
        corner over the clip rests at z = 0, the root height is shifted so the humanoid's lowest point over the clip
        touches that floor, and on frames both hands hold the object its centre moves by the mean of (sim hand −
        mocap wrist) of both hands (the bone lengths differ; the grip is kept)."""
        from padhoi.geometry import rotations as rot

        t = pb.qpos.shape[0]
        qpos = pb.qpos.copy()
        o_pos = np.asarray(rec.obj_trans, float).copy()
        o_quat = rot.quat_normalize(np.asarray(rec.obj_rot, float))
        contacts = np.asarray(rec.contacts, bool) if rec.contacts is not None else np.zeros((t, 2), bool)
        low = _object_lowest_z(scene.obj, o_pos, o_quat)
        floor = float(low.min())
        o_pos[:, 2] -= floor
        qpos[:, 2] -= floor
        lows, hands = _humanoid_lows_and_hands(scene, qpos)
        qpos[:, 2] -= lows.min()
        hands[:, :, 2] -= lows.min()
        held = contacts.all(1)
        if rec.joints is not None and held.any():
            wrists = np.asarray(rec.joints, float)[:, [20, 21]].copy()
            wrists[:, :, 2] -= floor
            o_pos[held] += (hands[held] - wrists[held]).mean(1)
        lifted = (low - floor) > LIFTED_CLEARANCE_M
        return qpos, o_pos, o_quat, contacts, lifted

    def _physics_check(
        self,
        scene,
        qpos: np.ndarray,
        qvel: np.ndarray,
        obj_state: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
        held_lifted: np.ndarray,
        check_steps: int,
        max_pen: float,
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Per frame: place humanoid ``qpos (T, 7+A)``/``qvel (T, 6+A)`` and the object (``obj_state``: centres,
        quaternions, world linear and body angular velocities, ``(T, 3|4)`` each) in ``scene``, clear the trunk
        (:meth:`_shift_out_of_trunk`) and the arms (:meth:`_open_grip`), then hold zero-offset PD for
        ``check_steps`` control steps (:func:`_holds_under_pd`). Returns ``valid (T,)`` bool and the per-frame
        figures; writes the shifted object centres into ``obj_state[0]`` and the opened grips into ``qpos``.
        ``held_lifted (T,)``: both hands hold the lifted object in the clip (such frames must not drop it more than
        ``max_drop_m``)."""
        from padhoi.geometry import rotations as rot
        from padhoi.sim.scene import EpisodeLayout

        o_pos, o_quat, o_lin, o_ang = obj_state
        d = scene.data
        obj = scene.obj
        t = qpos.shape[0]
        pen = np.zeros(t)
        shift = np.zeros(t)
        drift = np.zeros(t)
        ok = np.zeros(t, bool)
        limb_pen = np.zeros(t)
        opened = np.zeros(t)
        obj_geoms, trunk, limbs = _check_geoms(scene)
        for k in range(t):
            q0 = qpos[k].copy()
            q0[7:] = np.clip(q0[7:], self.spec.joint_range[:, 0], self.spec.joint_range[:, 1])
            lay = EpisodeLayout(
                humanoid_xy=q0[:2].copy(),
                humanoid_yaw=float(rot.heading_angle(rot.quat_to_matrix(q0[3:7]))),
                object_pos=o_pos[k],
                object_yaw=0.0,
                goal=np.zeros(3),
                mass_kg=obj.mass_kg,
                friction=obj.friction,
            )
            scene.reset(lay, q0, qvel[k], (o_pos[k], o_quat[k], o_lin[k], o_ang[k]))
            fwd = np.array([np.cos(lay.humanoid_yaw), np.sin(lay.humanoid_yaw), 0.0])
            pen[k], shift[k] = self._shift_out_of_trunk(scene, obj_geoms, trunk, fwd, max_pen)
            if pen[k] > max_pen:
                continue
            if shift[k]:
                o_pos[k] += shift[k] * fwd
            ctrl = d.ctrl.copy()  # PD targets: the clip's (clipped) pose, also for an opened grip
            limb_pen[k], opened[k], joints = self._open_grip(scene, obj_geoms, limbs)
            if limb_pen[k] > self.max_limb_penetration_m:
                continue
            if joints is not None:
                qpos[k, 7:] = joints
                if _object_penetration(d, obj_geoms, trunk) > max_pen:
                    continue
            fine, drift[k] = _holds_under_pd(scene, ctrl, check_steps, self.sim.substeps)
            ok[k] = fine and not (held_lifted[k] and drift[k] < -self.max_drop_m)
        return ok, {
            "penetration_m": pen,
            "limb_penetration_m": limb_pen,
            "object_dz_m": drift,
            "forward_shift_m": shift,
            "arm_open_rad": opened,
        }

    def _shift_out_of_trunk(
        self, scene, obj_geoms: np.ndarray, trunk: np.ndarray, fwd: np.ndarray, max_pen: float
    ) -> tuple[float, float]:
        """Where the object overlaps the humanoid's trunk/legs deeper than ``max_pen`` (m; its capsules are thicker
        than the person), move it along the heading ``fwd (3,)`` by the smallest ``shifts_m`` step that clears it.
        Returns the overlap left (m) and the shift (m, 0 when none was needed or none cleared it); leaves
        ``scene.data`` at the last try."""
        m, d = scene.model, scene.data
        pen = _object_penetration(d, obj_geoms, trunk)
        if pen <= max_pen:
            return pen, 0.0
        a = scene.obj_qpos_adr
        base = d.qpos[a : a + 3].copy()
        for sh in self.shifts_m:
            d.qpos[a : a + 3] = base + sh * fwd
            mujoco.mj_forward(m, d)
            pen = _object_penetration(d, obj_geoms, trunk)
            if pen <= max_pen:
                return pen, float(sh)
        return pen, 0.0

    def _open_grip(
        self, scene, obj_geoms: np.ndarray, limbs: np.ndarray
    ) -> tuple[float, float, np.ndarray | None]:
        """Where the arms/hands overlap the object deeper than ``max_limb_penetration_m`` (the humanoid's arms are
        thicker), open both shoulders' roll hinges by the smallest ``open_rad`` step that leaves only a shallow
        overlap (the PD targets keep the clip pose: the grip squeezes). Returns the overlap left (m), the opening
        (rad) and the opened joint angles ``(A,)`` (rad); 0 and None when no opening was needed or none sufficed.
        Leaves ``scene.data`` at the last try."""
        m, d = scene.model, scene.data
        limb_pen = _object_penetration(d, obj_geoms, limbs)
        if limb_pen <= self.max_limb_penetration_m:
            return limb_pen, 0.0, None
        arm_x = [self.spec.joint_names.index(f"{side}_upper_arm_x") for side in ("right", "left")]
        j0 = d.qpos[scene.joint_qpos_adr].copy()
        for da in self.open_rad:
            jq = j0.copy()
            jq[arm_x[0]] -= da
            jq[arm_x[1]] += da
            jq = np.clip(jq, self.spec.joint_range[:, 0], self.spec.joint_range[:, 1])
            d.qpos[scene.joint_qpos_adr] = jq
            mujoco.mj_forward(m, d)
            limb_pen = _object_penetration(d, obj_geoms, limbs)
            if limb_pen <= self.max_limb_penetration_m:
                return limb_pen, float(da), jq
        return limb_pen, 0.0, None

    # ------------------------------------------------------------------ sampling
    def amp_transitions(self) -> np.ndarray:
        """(M, 2, amp_dim) consecutive AMP feature pairs of the clips' humanoid motion."""
        return self.motion.amp_transitions()

    def sample_state(
        self, rng: np.random.Generator, held_only: bool = False, lowering_only: bool = False
    ) -> InteractionState:
        """Random valid clip frame (clips weighted by valid frames), humanoid root xy moved to 0;
        ``held_only``: among the frames where both hands hold the lifted object (all valid frames if none);
        ``lowering_only``: among those held frames within ``PUT_DOWN_LEAD_FRAMES`` of the clip's put-down
        (the object on its way down; the held frames if the clips set nothing down)."""
        if lowering_only and any(len(v) for v in self._lowering):
            pools = self._lowering
        else:
            pools = (
                self._held
                if (held_only or lowering_only) and any(len(v) for v in self._held)
                else self._valid
            )
        w = np.array([len(v) for v in pools], float)
        c = int(rng.choice(len(self.clips), p=w / w.sum()))
        k = int(pools[c][int(rng.integers(len(pools[c])))])
        return self.state_at(c, k)

    def state_at(self, clip: int, frame: int) -> InteractionState:
        c = self.clips[clip]
        q = c.qpos[frame].copy()
        q[7:] = np.clip(q[7:], self.spec.joint_range[:, 0], self.spec.joint_range[:, 1])
        xy = q[:2].copy()
        q[:2] = 0.0
        p = c.obj_pos[frame].copy()
        p[:2] -= xy
        down = c.put_down_frame(frame)
        goal = None
        if down is not None:  # the object's settled centre after the clip's put-down
            goal = c.obj_pos[down].copy()
            goal[:2] -= xy
        return InteractionState(
            q,
            c.qvel[frame].copy(),
            c.object_id,
            p,
            c.obj_quat[frame].copy(),
            c.obj_linvel[frame].copy(),
            c.obj_angvel[frame].copy(),
            c.name,
            frame,
            c.contacts[frame].copy(),
            bool(c.lifted[frame]),
            goal,
            self.tracking[clip],
        )


__all__ = ["InteractionClip", "InteractionReference", "LIFTED_CLEARANCE_M", "PUT_DOWN_LEAD_FRAMES"]
