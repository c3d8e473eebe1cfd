"""Reference motion in the simulator: humanoid15 clips → this MJCF's qpos, played back kinematically.

Conversion (``record_to_qpos``): root position/quaternion copied; every 3-DoF joint's local
quaternion becomes the three hinge angles of ``BALL_HINGE_ORDER`` (intrinsic Euler "YXZ", of the two equivalent
solutions the one inside the joint's limits, :func:`ball_hinge_angles`);
1-DoF joints (elbows, and knees when ``knee_dof=1``) take the angle about local +Y. Playback runs
``mj_kinematics``/``mj_comPos``/``mj_comVel`` with finite-difference ``qvel`` (``mj_differentiatePos``),
so positions/velocities and AMP features are computed exactly like the simulator's own.

Also the clip-loading side of the human–object references: ``smpl22_to_humanoid15`` (SMPL-22 mocap -> humanoid15
record), ``load_interaction_records`` (``omomo_demo:<clip>`` names -> records) and ``HELD_OUT_CLIPS`` (evaluation-only
clips). Object-aware RSI states are built in ``padhoi.sim.interaction_reference`` (``padhoi.sim.rsi_state``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from padhoi.body.constants import HUMANOID_BODY_NAMES
from padhoi.motion.clip_ref import OMOMO_DEMO, ClipRef
from padhoi.sim.configuration_sim import SimConfig
from padhoi.sim.mjcf import BALL_HINGE_ORDER, humanoid_mjcf, humanoid_spec
from padhoi.sim.observations import amp_features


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


# --------------------------------------------------------------------------- human–object clips (loading)
HELD_OUT_CLIPS: tuple[str, ...] = ("sub10_largebox_049",)
"""OMOMO demo clips kept out of training (evaluation only)."""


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
    "PlaybackFrames",
    "ReferenceMotion",
    "ball_hinge_angles",
    "finite_difference_qvel",
    "load_interaction_records",
    "record_to_qpos",
    "smpl22_to_humanoid15",
]
