"""Reference motion in the simulator: humanoid15 clips → this MJCF's qpos, played back kinematically.

Conversion (``record_to_qpos``): root position/quaternion copied; every 3-DoF joint's local
quaternion becomes the three hinge angles of ``BALL_HINGE_ORDER`` (intrinsic Euler "YXZ", of the two equivalent
solutions the one inside the joint's limits, :func:`ball_hinge_angles`);
1-DoF joints (elbows, and knees when ``knee_dof=1``) take the angle about local +Y. Playback runs
``mj_kinematics``/``mj_comPos``/``mj_comVel`` with finite-difference ``qvel`` (``mj_differentiatePos``),
so positions/velocities and AMP features are computed exactly like the simulator's own.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from padhoi.body.constants import HUMANOID_BODY_NAMES
from padhoi.motion.clip_ref import OMOMO_DEMO, ClipRef, clip_stem
from padhoi.sim.configuration_sim import SimConfig
from padhoi.sim.mjcf import BALL_HINGE_ORDER, humanoid_mjcf, humanoid_spec
from padhoi.sim.observations import amp_features
from padhoi.sim.tracking import TrackingClip


@dataclass
class PlaybackFrames:
    """Kinematic playback of one clip (world frame): ``body_pos (T,15,3)``, ``body_quat (T,15,4)``,
    ``body_linvel (T,15,3)``, ``body_angvel (T,15,3)``, ``qpos (T,7+A)``, ``qvel (T,6+A)``, ``fps``."""

    name: str
    body_pos: np.ndarray
    body_quat: np.ndarray
    body_linvel: np.ndarray
    body_angvel: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    fps: float


def finite_difference_qvel(model: mujoco.MjModel, qpos: np.ndarray, fps: float) -> np.ndarray:
    """``(T, nv)`` forward-difference velocities of ``qpos (T, nq)`` at ``fps`` (``mj_differentiatePos``; the
    last frame repeats the previous one, a single frame gives zeros)."""
    t = qpos.shape[0]
    qvel = np.zeros((t, model.nv))
    for k in range(t - 1):
        mujoco.mj_differentiatePos(model, qvel[k], 1.0 / fps, qpos[k], qpos[k + 1])
    if t > 1:
        qvel[-1] = qvel[-2]
    return qvel


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def ball_hinge_angles(quat: np.ndarray, ranges: np.ndarray) -> np.ndarray:
    """(T, 3) hinge angles (``BALL_HINGE_ORDER``: y, x, z; rad) of local rotations ``quat (T, 4)`` wxyz, choosing per
    frame between the two equivalent Euler solutions ``(y, x, z)`` and ``(y + π, π − x, z + π)`` the one that leaves
    the joint's ``ranges (3, 2)`` (rad) least (e.g. an arm raised above the head: scipy's branch puts the shoulder at
    y ≈ 174° against a 60° limit, the other at y ≈ −6°)."""
    a = Rotation.from_quat(np.asarray(quat, float)[:, [1, 2, 3, 0]]).as_euler(BALL_HINGE_ORDER.upper())
    b = _wrap(a + np.array([np.pi, 0.0, np.pi]))
    b[:, 1] = _wrap(np.pi - a[:, 1])

    def excess(e: np.ndarray) -> np.ndarray:
        return np.maximum(np.maximum(ranges[:, 0] - e, e - ranges[:, 1]), 0.0).sum(-1)

    return np.where((excess(b) < excess(a) - 1e-9)[:, None], b, a)


def record_to_qpos(record, sim: SimConfig | None = None) -> np.ndarray:
    """(T, 7+A) qpos of this humanoid MJCF from a ``MotionRecord`` with ``skeleton='humanoid15'``."""
    if getattr(record, "skeleton", None) != "humanoid15":
        raise ValueError(
            f"record {getattr(record, 'name', '?')!r}: skeleton must be 'humanoid15', got {getattr(record, 'skeleton', None)!r}"
        )
    if record.root_rot is None or record.local_rot is None:
        raise ValueError(f"record {record.name!r}: root_rot and local_rot are required for playback")
    spec = humanoid_spec(sim or SimConfig())
    t = record.root_trans.shape[0]
    local = np.asarray(record.local_rot, float)
    out = np.zeros((t, 7 + spec.num_actions))
    out[:, :3] = record.root_trans
    out[:, 3:7] = record.root_rot
    col = 7
    for b, body in enumerate(HUMANOID_BODY_NAMES[1:], start=0):
        nj = sum(1 for jb in spec.joint_body if jb == body)
        if nj == 0:
            continue
        q = local[:, b]
        if nj == 1:
            out[:, col] = 2.0 * np.arctan2(q[:, 2], q[:, 0])  # angle about +Y (pure-Y quaternion)
            out[:, col] = (out[:, col] + np.pi) % (2 * np.pi) - np.pi
        else:
            out[:, col : col + 3] = ball_hinge_angles(q, spec.joint_range[col - 7 : col - 4])
        col += nj
    if col != out.shape[1]:
        raise RuntimeError(f"joint layout mismatch: filled {col} of {out.shape[1]} qpos entries")
    return out


class ReferenceMotion:
    """A set of reference clips in this humanoid's joint space (for AMP and RSI)."""

    def __init__(self, records: Sequence, sim: SimConfig | None = None) -> None:
        if not records:
            raise ValueError("ReferenceMotion needs at least one humanoid15 MotionRecord")
        self._setup(sim)
        self.clips: list[PlaybackFrames] = [self._playback(r) for r in records]
        self._amp = [self.amp_features(i) for i in range(len(self.clips))]

    def _setup(self, sim: SimConfig | None) -> None:
        self.sim = sim or SimConfig()
        self.spec = humanoid_spec(self.sim)
        self.model = mujoco.MjModel.from_xml_string(humanoid_mjcf(self.sim))
        self.data = mujoco.MjData(self.model)

    @classmethod
    def from_qpos(
        cls, clips: Sequence[tuple[str, np.ndarray, float]], sim: SimConfig | None = None
    ) -> ReferenceMotion:
        """Clips given directly in this MJCF's joint space: ``(name, qpos (T, 7+A), fps)`` each (joints clipped to
        their ranges; ``qvel`` by finite differences)."""
        if not clips:
            raise ValueError("ReferenceMotion.from_qpos needs at least one (name, qpos, fps) clip")
        self = cls.__new__(cls)
        self._setup(sim)
        lo, hi = self.spec.joint_range[:, 0], self.spec.joint_range[:, 1]
        self.clips = []
        for name, qpos, fps in clips:
            q = np.asarray(qpos, float).copy()
            q[:, 7:] = np.clip(q[:, 7:], lo, hi)
            qvel = finite_difference_qvel(self.model, q, float(fps))
            self.clips.append(self._replay(PlaybackFrames(name, None, None, None, None, q, qvel, float(fps))))  # type: ignore[arg-type]
        self._amp = [self.amp_features(i) for i in range(len(self.clips))]
        return self

    @classmethod
    def from_deepmimic(
        cls, clips: Sequence[str] | None = None, sim: SimConfig | None = None
    ) -> ReferenceMotion:
        """DeepMimic clips shipped with pybullet_data (``clips`` names like "walk"; None = all)."""
        from padhoi.motion.configuration_motion import MotionSourceConfig
        from padhoi.motion.loaders import load_source

        src = MotionSourceConfig(name="deepmimic", kind="deepmimic", clips=tuple(clips) if clips else None)
        return cls(load_source(src), sim)

    def _playback(self, record) -> PlaybackFrames:
        qpos = record_to_qpos(record, self.sim)
        fps = float(record.fps)
        qvel = finite_difference_qvel(self.model, qpos, fps)
        return self._replay(PlaybackFrames(record.name, None, None, None, None, qpos, qvel, fps))  # type: ignore[arg-type]

    def _replay(self, pb: PlaybackFrames) -> PlaybackFrames:
        """Body poses/velocities of ``pb.qpos``/``pb.qvel`` by MuJoCo kinematics (new PlaybackFrames)."""
        m, d = self.model, self.data
        qpos, qvel, t = pb.qpos, pb.qvel, pb.qpos.shape[0]
        pos = np.zeros((t, 15, 3))
        quat = np.zeros((t, 15, 4))
        lin = np.zeros((t, 15, 3))
        ang = np.zeros((t, 15, 3))
        for k in range(t):
            d.qpos[:] = qpos[k]
            d.qvel[:] = qvel[k]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_comVel(m, d)
            pos[k] = d.xpos[1:16]
            quat[k] = d.xquat[1:16]
            cv = d.cvel[1:16]
            ang[k] = cv[:, :3]
            lin[k] = cv[:, 3:] + np.cross(cv[:, :3], pos[k] - d.subtree_com[1])
        return PlaybackFrames(pb.name, pos, quat, lin, ang, qpos, qvel, pb.fps)

    def amp_features(self, clip: int) -> np.ndarray:
        """(T, amp_dim) AMP features of clip ``clip`` (same layout as the env's ``amp_obs``)."""
        c = self.clips[clip]
        return amp_features(
            c.body_pos, c.body_quat, c.body_linvel, c.body_angvel, c.qpos[:, 7:], c.qvel[:, 6:]
        )

    def amp_transitions(self) -> np.ndarray:
        """(M, 2, amp_dim) all consecutive (t, t+1) feature pairs over all clips (real transitions)."""
        return np.concatenate([np.stack([a[:-1], a[1:]], 1) for a in self._amp if len(a) > 1], 0)

    def sample_amp_transitions(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n, 2, amp_dim) random real transitions, clips weighted by length."""
        lengths = np.array([len(a) - 1 for a in self._amp])
        clip = rng.choice(len(self._amp), size=n, p=lengths / lengths.sum())
        frame = (rng.random(n) * lengths[clip]).astype(int)
        return np.stack(
            [np.stack([self._amp[c][f], self._amp[c][f + 1]]) for c, f in zip(clip, frame, strict=False)]
        )

    def sample_state(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Random clip/frame humanoid state ``(qpos (7+A,), qvel (6+A,))`` for RSI (joints clipped to limits)."""
        c = self.clips[int(rng.integers(len(self.clips)))]
        k = int(rng.integers(c.qpos.shape[0]))
        q = c.qpos[k].copy()
        q[7:] = np.clip(q[7:], self.spec.joint_range[:, 0], self.spec.joint_range[:, 1])
        return q, c.qvel[k].copy()


# --------------------------------------------------------------------------- human–object clips (RSI)
HELD_OUT_CLIPS: tuple[str, ...] = ("sub10_largebox_049",)
"""OMOMO demo clips kept out of training (evaluation only)."""

PUT_DOWN_LEAD_FRAMES = 30  # frames (1 s at 30 Hz) before a clip's put-down that count as its lowering phase

LIFTED_CLEARANCE_M = 0.05
"""An object counts as lifted when its lowest corner is this far above the floor, metres."""


def smpl22_to_humanoid15(record):
    """A ``smpl22`` ``MotionRecord`` (with rotations) -> ``humanoid15`` record (object fields kept).

    World joint rotations are accumulated along ``SMPL_PARENTS``; humanoid body b takes the world
    rotation of SMPL joint ``HUMANOID_TO_SMPL[b]`` (``smpl_to_humanoid_bodies``) and its local
    rotation follows from the humanoid tree; the root is the SMPL pelvis. The humanoid's own bone
    lengths then place the bodies (heights are fixed later, in the simulator)."""
    from padhoi.body.constants import SMPL_PARENTS
    from padhoi.body.humanoid import humanoid_local_quats, smpl_to_humanoid_bodies
    from padhoi.geometry import rotations as rot

    if record.skeleton != "smpl22" or record.root_rot is None or record.local_rot is None:
        raise ValueError(
            f"record {record.name!r}: need an smpl22 record with rotations, got skeleton={record.skeleton!r}"
        )
    local = np.asarray(record.local_rot, float)
    glob = [np.asarray(record.root_rot, float)]
    for j in range(1, 22):
        glob.append(rot.quat_mul(glob[SMPL_PARENTS[j]], local[:, j - 1]))
    g = rot.quat_normalize(np.stack(glob, 1))
    joints = np.asarray(record.joints, float) if record.joints is not None else np.zeros((len(g), 24, 3))
    _, body_quat = smpl_to_humanoid_bodies(joints, rot.quat_to_matrix(g))
    return record.replace(
        skeleton="humanoid15",
        root_trans=np.asarray(record.root_trans, float),
        root_rot=body_quat[:, 0],
        local_rot=humanoid_local_quats(body_quat),
        joints=None,
    )


@dataclass
class InteractionState:
    """One RSI start of a human–object clip, in the clip's world orientation with the humanoid root
    at the origin of xy: humanoid ``qpos (7+A,)``/``qvel (6+A,)``; object ``obj_pos (3,)`` (centre,
    m), ``obj_quat (4,)`` wxyz, ``obj_linvel (3,)`` world m/s, ``obj_angvel (3,)`` body-frame rad/s."""

    qpos: np.ndarray
    qvel: np.ndarray
    object_id: str
    obj_pos: np.ndarray
    obj_quat: np.ndarray
    obj_linvel: np.ndarray
    obj_angvel: np.ndarray
    clip: str = ""
    frame: int = 0
    contacts: np.ndarray | None = None  # (2,) clip's [left, right] hand contacts at this frame
    lifted: bool = False
    # where the clip puts the object down after this frame: its resting centre (3,), same frame as obj_pos;
    # None when the object is not set down again later in the clip
    put_down_pos: np.ndarray | None = None
    # the clip's per-frame reference (padhoi.sim.tracking), for a tracking reward from ``frame`` on
    reference: TrackingClip | None = None

    def object_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self.obj_pos, self.obj_quat, self.obj_linvel, self.obj_angvel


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


def object_clip_start(
    pb: PlaybackFrames, frame: int, object_id: str, obj_pos: np.ndarray, reference: TrackingClip | None = None
) -> InteractionState:
    """Frame ``frame`` of a played-back clip whose (fixed) object sits at ``obj_pos (3,)`` (centre, clip frame, yaw 0)
    as an RSI start: the humanoid root xy moved to 0 and the object with it, identity object quaternion (object yaw =
    clip-frame yaw), zero object velocity (authored sit clips, IK'd climbing mocap)."""
    q = pb.qpos[frame].copy()
    xy = q[:2].copy()
    q[:2] = 0.0
    obj = np.asarray(obj_pos, float).copy()
    obj[:2] -= xy
    return InteractionState(
        q,
        pb.qvel[frame].copy(),
        object_id,
        obj,
        np.array([1.0, 0.0, 0.0, 0.0]),
        np.zeros(3),
        np.zeros(3),
        pb.name,
        frame,
        reference=reference,
    )


def load_interaction_records(clips: Sequence[str]) -> list:
    """``"omomo_demo:<clip>"`` names -> MotionRecords (held-out clips refused)."""
    from padhoi.motion.configuration_motion import MotionSourceConfig
    from padhoi.motion.loaders import load_source

    by_kind: dict[str, list[str]] = {}
    for name in clips:
        try:
            ref = ClipRef.parse(name)
        except ValueError:
            ref = None
        if ref is None or ref.kind != OMOMO_DEMO:
            raise ValueError(f"interaction clip {name!r}: use 'omomo_demo:<clip>'")
        if ref.clip in HELD_OUT_CLIPS:
            raise ValueError(f"interaction clip {name!r} is held out for evaluation; do not train on it")
        by_kind.setdefault(ref.kind, []).append(ref.clip)
    out = []
    for kind, names in by_kind.items():
        out += load_source(MotionSourceConfig(name=kind, kind=kind, clips=tuple(names)))
    return out


__all__ = [
    "HELD_OUT_CLIPS",
    "InteractionClip",
    "InteractionReference",
    "InteractionState",
    "LIFTED_CLEARANCE_M",
    "PUT_DOWN_LEAD_FRAMES",
    "PlaybackFrames",
    "ReferenceMotion",
    "ball_hinge_angles",
    "finite_difference_qvel",
    "load_interaction_records",
    "object_clip_start",
    "record_to_qpos",
    "smpl22_to_humanoid15",
]
