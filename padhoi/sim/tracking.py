"""DeepMimic-style tracking reward against the human-object clip an episode started from (object-aware RSI).

A convergence lever for small sample budgets (docs/paper.md#convergence-levers): mixed into the goal reward as a curriculum,
``r_G = (1 − w) r_task + w r_track`` (``TaskConfig.tracking_weight``), for episodes whose start state came from an
``InteractionClip`` frame k. At control frame t of the episode the reference is clip frame ``min(k + t, T − 1)``
(clip fps = control rate; after the clip's end its last frame is held), moved rigidly like the start state was:
world = R(Δyaw) (clip − clip root xy at k) + humanoid start xy, heights unchanged (plus the start's floor
correction). Every term is in [0, 1] (Peng et al. 2018 forms, wider scales for a warm-started policy):

* pose: ``exp(-0.5 Σ_a (q_a − q̂_a)²)`` over the A hinge angles (rad);
* velocity: ``exp(-0.05 Σ_a (q̇_a − q̂̇_a)²)`` (rad/s);
* end effectors: ``exp(-10 Σ_e ‖p_e − p̂_e‖²)`` over hands and feet (world, m);
* root: ``exp(-10 ‖p_0 − p̂_0‖²)`` (pelvis, world, m);
* object: ``exp(-10 ‖o − ô‖²)`` (object centre, world, m).

The episode ends as a failure (no bootstrap, like a fall) once the pelvis or the object is more than
``TaskConfig.tracking_max_error_m`` from its reference (DeepMimic's early termination), when that is set.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from padhoi.body.constants import HUMANOID_BODY_INDEX
from padhoi.geometry.rotations import quat_rotate, yaw_quat
from padhoi.sim.observations import BatchState

TRACKING_WEIGHTS: dict[str, float] = {
    "pose": 0.4,
    "velocity": 0.1,
    "end_effector": 0.15,
    "root": 0.1,
    "object": 0.25,
}
TRACKING_SCALES: dict[str, float] = {
    "pose": 0.5,
    "velocity": 0.05,
    "end_effector": 10.0,
    "root": 10.0,
    "object": 10.0,
}
END_EFFECTORS: tuple[int, ...] = tuple(
    HUMANOID_BODY_INDEX[n] for n in ("left_hand", "right_hand", "left_foot", "right_foot")
)


@dataclass(frozen=True)
class TrackingClip:
    """Per-frame reference of one clip in its own world frame: ``joint_pos (T, A)`` rad (clipped to the joint
    ranges), ``joint_vel (T, A)`` rad/s, ``body_pos (T, 15, 3)`` m, ``obj_pos (T, 3)`` m (object centre)."""

    name: str
    joint_pos: np.ndarray
    joint_vel: np.ndarray
    body_pos: np.ndarray
    obj_pos: np.ndarray

    def __post_init__(self) -> None:
        t = len(self.joint_pos)
        for f in ("joint_vel", "body_pos", "obj_pos"):
            if len(getattr(self, f)) != t:
                raise ValueError(
                    f"TrackingClip {self.name!r}: {f} has {len(getattr(self, f))} frames, joint_pos {t}"
                )

    @property
    def num_frames(self) -> int:
        return int(len(self.joint_pos))


class TrackingState:
    """Which clip and frame each of N envs tracks and the rigid map from that clip's frame to the env's world."""

    def __init__(self, n: int) -> None:
        self.clips: list[TrackingClip | None] = [None] * n
        self.frame0 = np.zeros(n, int)
        self.yaw = np.zeros(n)
        self.clip_xy = np.zeros((n, 2))  # clip root xy at the start frame
        self.world_xy = np.zeros((n, 2))  # env humanoid root xy at the start
        self.dz = np.zeros(n)  # height correction applied at the start (floor penetration lift)

    def start(
        self,
        i: int,
        clip: TrackingClip | None,
        frame: int = 0,
        yaw: float = 0.0,
        world_xy: np.ndarray | None = None,
        dz: float = 0.0,
    ) -> None:
        """Env ``i`` tracks ``clip`` from ``frame`` (None: untracked): ``yaw`` rad rotates clip → world about z, the
        clip's root xy at ``frame`` lands on ``world_xy`` and heights shift by ``dz`` m."""
        self.clips[i] = clip
        if clip is None:
            return
        self.frame0[i], self.yaw[i], self.dz[i] = frame, yaw, dz
        self.clip_xy[i] = clip.body_pos[frame, 0, :2]
        self.world_xy[i] = np.zeros(2) if world_xy is None else world_xy

    @property
    def tracked(self) -> np.ndarray:
        """(N,) bool: envs with a reference."""
        return np.array([c is not None for c in self.clips], bool)

    def _to_world(self, idx: np.ndarray, p: np.ndarray) -> np.ndarray:
        """(M, ..., 3) clip-frame points of envs ``idx`` -> world."""
        shape = p.shape
        p = p.reshape(len(idx), -1, 3).copy()
        p[..., :2] -= self.clip_xy[idx][:, None]
        q = np.broadcast_to(yaw_quat(self.yaw[idx])[:, None], p.shape[:-1] + (4,))
        out = quat_rotate(q, p)
        out[..., :2] += self.world_xy[idx][:, None]
        out[..., 2] += self.dz[idx][:, None]
        return out.reshape(shape)

    def reference(self, idx: np.ndarray, frames: np.ndarray) -> dict[str, np.ndarray]:
        """World reference of envs ``idx`` (all tracked) ``frames`` control frames after their start:
        ``joint_pos``/``joint_vel (M, A)``, ``body_pos (M, 15, 3)``, ``obj_pos (M, 3)``."""
        rows = []
        for i, t in zip(idx.tolist(), frames.tolist(), strict=False):
            c = self.clips[i]
            j = min(max(self.frame0[i] + int(t), 0), c.num_frames - 1)
            rows.append((c.joint_pos[j], c.joint_vel[j], c.body_pos[j], c.obj_pos[j]))
        jp, jv, bp, op = (np.stack(x) for x in zip(*rows, strict=False))
        return {
            "joint_pos": jp,
            "joint_vel": jv,
            "body_pos": self._to_world(idx, bp),
            "obj_pos": self._to_world(idx, op),
        }

    def mix(
        self,
        state: BatchState,
        frames: np.ndarray,
        task_r: np.ndarray,
        weight: float,
        max_error_m: float | None,
    ) -> np.ndarray:
        """Mix the tracking reward into ``task_r`` (N,) in place for the tracked envs, ``(1 − weight) r + weight r_track``,
        ``frames`` (N,) control frames since each start; returns (N,) bool: tracked envs more than ``max_error_m`` off
        their reference (None: never)."""
        lost = np.zeros(len(task_r), bool)
        if not weight and max_error_m is None:
            return lost
        idx = np.flatnonzero(self.tracked)
        if not len(idx):
            return lost
        ref = self.reference(idx, frames[idx])
        if weight:
            terms = tracking_terms(
                state.joint_pos[idx], state.joint_vel[idx], state.body_pos[idx], state.obj_pos[idx], ref
            )
            task_r[idx] = (1.0 - weight) * task_r[idx] + weight * tracking_reward(terms)
        if max_error_m is not None:
            lost[idx] = tracking_errors(state.body_pos[idx], state.obj_pos[idx], ref) > max_error_m
        return lost


def tracking_terms(
    joint_pos: np.ndarray,
    joint_vel: np.ndarray,
    body_pos: np.ndarray,
    obj_pos: np.ndarray,
    ref: dict[str, np.ndarray],
) -> dict[str, np.ndarray]:
    """(M,) each term in [0, 1] (module docstring) of M envs' state (same shapes as ``ref``)."""
    s = TRACKING_SCALES
    ee = list(END_EFFECTORS)
    return {
        "pose": np.exp(-s["pose"] * ((joint_pos - ref["joint_pos"]) ** 2).sum(-1)),
        "velocity": np.exp(-s["velocity"] * ((joint_vel - ref["joint_vel"]) ** 2).sum(-1)),
        "end_effector": np.exp(
            -s["end_effector"] * ((body_pos[:, ee] - ref["body_pos"][:, ee]) ** 2).sum((-1, -2))
        ),
        "root": np.exp(-s["root"] * ((body_pos[:, 0] - ref["body_pos"][:, 0]) ** 2).sum(-1)),
        "object": np.exp(-s["object"] * ((obj_pos - ref["obj_pos"]) ** 2).sum(-1)),
    }


def tracking_reward(terms: dict[str, np.ndarray]) -> np.ndarray:
    """(M,) weighted sum of :func:`tracking_terms` with ``TRACKING_WEIGHTS`` (sum 1, so in [0, 1])."""
    return sum(TRACKING_WEIGHTS[k] * v for k, v in terms.items())


def tracking_errors(body_pos: np.ndarray, obj_pos: np.ndarray, ref: dict[str, np.ndarray]) -> np.ndarray:
    """(M,) the larger of the pelvis and object distances to their references, m (early termination)."""
    root = np.linalg.norm(body_pos[:, 0] - ref["body_pos"][:, 0], axis=-1)
    obj = np.linalg.norm(obj_pos - ref["obj_pos"], axis=-1)
    return np.maximum(root, obj)


__all__ = [
    "END_EFFECTORS",
    "TRACKING_SCALES",
    "TRACKING_WEIGHTS",
    "TrackingClip",
    "TrackingState",
    "tracking_errors",
    "tracking_reward",
    "tracking_terms",
]
