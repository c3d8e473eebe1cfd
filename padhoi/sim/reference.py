"""Reference motion in the simulator: humanoid15 clips → this MJCF's qpos, played back kinematically.

Conversion (``record_to_qpos``): root position/quaternion copied; every 3-DoF joint's local
quaternion becomes the three hinge angles of ``BALL_HINGE_ORDER`` (intrinsic Euler "YXZ");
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
from padhoi.sim.configuration_sim import SimConfig
from padhoi.sim.humanoid import BALL_HINGE_ORDER, humanoid_mjcf, humanoid_spec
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


def record_to_qpos(record, sim: SimConfig | None = None) -> np.ndarray:
    """(T, 7+A) qpos of this humanoid MJCF from a ``MotionRecord`` with ``skeleton='humanoid15'``."""
    if getattr(record, "skeleton", None) != "humanoid15":
        raise ValueError(f"record {getattr(record, 'name', '?')!r}: skeleton must be 'humanoid15', got {getattr(record, 'skeleton', None)!r}")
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
            eul = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_euler(BALL_HINGE_ORDER.upper())
            out[:, col:col + 3] = eul
        col += nj
    if col != out.shape[1]:
        raise RuntimeError(f"joint layout mismatch: filled {col} of {out.shape[1]} qpos entries")
    return out


class ReferenceMotion:
    """A set of reference clips in this humanoid's joint space (for AMP and RSI)."""

    def __init__(self, records: Sequence, sim: SimConfig | None = None) -> None:
        if not records:
            raise ValueError("ReferenceMotion needs at least one humanoid15 MotionRecord")
        self.sim = sim or SimConfig()
        self.spec = humanoid_spec(self.sim)
        self.model = mujoco.MjModel.from_xml_string(humanoid_mjcf(self.sim))
        self.data = mujoco.MjData(self.model)
        self.clips: list[PlaybackFrames] = [self._playback(r) for r in records]
        self._amp = [self.amp_features(i) for i in range(len(self.clips))]

    @classmethod
    def from_deepmimic(cls, clips: Sequence[str] | None = None, sim: SimConfig | None = None) -> ReferenceMotion:
        """DeepMimic clips shipped with pybullet_data (``clips`` names like "walk"; None = all)."""
        from padhoi.motion.configuration_motion import MotionSourceConfig
        from padhoi.motion.loaders import load_source

        src = MotionSourceConfig(name="deepmimic", kind="deepmimic", clips=tuple(clips) if clips else None)
        return cls(load_source(src), sim)

    def _playback(self, record) -> PlaybackFrames:
        m, d = self.model, self.data
        qpos = record_to_qpos(record, self.sim)
        t = qpos.shape[0]
        fps = float(record.fps)
        qvel = np.zeros((t, m.nv))
        for k in range(t - 1):
            mujoco.mj_differentiatePos(m, qvel[k], 1.0 / fps, qpos[k], qpos[k + 1])
        if t > 1:
            qvel[-1] = qvel[-2]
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
        return PlaybackFrames(record.name, pos, quat, lin, ang, qpos, qvel, fps)

    def amp_features(self, clip: int) -> np.ndarray:
        """(T, amp_dim) AMP features of clip ``clip`` (same layout as the env's ``amp_obs``)."""
        c = self.clips[clip]
        return amp_features(c.body_pos, c.body_quat, c.body_linvel, c.body_angvel, c.qpos[:, 7:], c.qvel[:, 6:])

    def amp_transitions(self) -> np.ndarray:
        """(M, 2, amp_dim) all consecutive (t, t+1) feature pairs over all clips (real transitions)."""
        return np.concatenate([np.stack([a[:-1], a[1:]], 1) for a in self._amp if len(a) > 1], 0)

    def sample_amp_transitions(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n, 2, amp_dim) random real transitions, clips weighted by length."""
        lengths = np.array([len(a) - 1 for a in self._amp])
        clip = rng.choice(len(self._amp), size=n, p=lengths / lengths.sum())
        frame = (rng.random(n) * lengths[clip]).astype(int)
        return np.stack([np.stack([self._amp[c][f], self._amp[c][f + 1]]) for c, f in zip(clip, frame)])

    def sample_state(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Random clip/frame humanoid state ``(qpos (7+A,), qvel (6+A,))`` for RSI (joints clipped to limits)."""
        c = self.clips[int(rng.integers(len(self.clips)))]
        k = int(rng.integers(c.qpos.shape[0]))
        q = c.qpos[k].copy()
        q[7:] = np.clip(q[7:], self.spec.joint_range[:, 0], self.spec.joint_range[:, 1])
        return q, c.qvel[k].copy()


__all__ = ["ReferenceMotion", "PlaybackFrames", "record_to_qpos"]
