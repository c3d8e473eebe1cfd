"""Paired training data for the coarse retargeter: real SMPL-22 motion → 270-d humanoid features.

What is used, and why it is honest: every pair comes from one *real* clip (the ``motions``
artifact's ``smpl22`` records, e.g. the two OMOMO demo carries). The clip's rotations are played
through the body model with the **fitted β** (humanoid proportions); the 15 humanoid bodies are
read off that posed body (``smpl_to_humanoid_bodies``) and turned into the features the simulator
reports (``humanoid_features``: local/global 6D, linear/angular velocity by finite differences).
The target is the same clip's SMPL rotations, so input and target never come from different
motions and nothing is hand-labelled. Augmentations only create *more real-looking* motion from
the same clips: left/right mirroring (``MotionRecord.mirror``), a random yaw about +Z (the world
is yaw-symmetric; the 270-d feature and the heading-frame root target are yaw-invariant, so this is
off by default and only exercises that invariance), small temporally smooth rotation noise on every joint (peak 0.15 rad, so poses
stay inside the range the clip itself visits, up to that margin) and time-warping (playback 0.8×
and 1.25× by slerp resampling). Acknowledged gap: the simulator's humanoid does not move exactly
like a human (joint limits, PD tracking jitter, 1-DoF elbows, rigid feet); the features of real
motion are cleaner than rollouts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from padhoi.geometry.rotations import (
    axis_angle_to_matrix,
    heading_inverse_matrix,
    matrix_to_quat,
    quat_to_matrix,
    slerp,
    yaw_matrix,
)
from padhoi.retarget.body_utils import BodyModelLike
from padhoi.retarget.configuration_retarget import AugmentationConfig
from padhoi.retarget.modeling_retarget import PairedClips


@dataclass
class Clip:
    """SMPL-22 motion in matrices: ``pelvis (T,3)`` world, ``root_rot (T,3,3)``, ``local_rot (T,21,3,3)``."""

    name: str
    fps: float
    pelvis: np.ndarray
    root_rot: np.ndarray
    local_rot: np.ndarray

    @property
    def frames(self) -> int:
        return int(self.pelvis.shape[0])


def clip_from_record(record: Any) -> Clip:
    """A ``MotionRecord`` with ``skeleton == "smpl22"`` → :class:`Clip` (root_trans = world pelvis)."""
    if record.skeleton != "smpl22":
        raise ValueError(
            f"record {record.name!r}: skeleton {record.skeleton!r}; the retargeter trains on 'smpl22' records only"
        )
    return Clip(
        name=str(record.name),
        fps=float(record.fps),
        pelvis=np.asarray(record.root_trans, np.float64),
        root_rot=quat_to_matrix(np.asarray(record.root_rot, np.float64)),
        local_rot=quat_to_matrix(np.asarray(record.local_rot, np.float64)),
    )


def rotate_yaw(clip: Clip, yaw: float, suffix: str = "") -> Clip:
    """Rotate a clip about the world +Z axis through the origin by ``yaw`` rad."""
    rz = yaw_matrix(np.asarray(yaw, np.float64))
    return Clip(clip.name + suffix, clip.fps, clip.pelvis @ rz.T, rz @ clip.root_rot, clip.local_rot.copy())


def perturb(clip: Clip, rng: np.random.Generator, max_angle: float, smoothing: int, suffix: str = "") -> Clip:
    """Right-multiply every local rotation by exp(n_t), n smooth in time with peak |n| ≤ ``max_angle`` rad."""
    t = clip.frames
    noise = rng.normal(size=(t + 2 * smoothing, 21, 3))
    kernel = np.hanning(2 * smoothing + 1)
    kernel /= kernel.sum()
    sm = np.stack(
        [np.stack([np.convolve(noise[:, j, k], kernel, "valid") for k in range(3)], -1) for j in range(21)], 1
    )[:t]
    norm = np.linalg.norm(sm, axis=-1, keepdims=True)
    sm = sm / max(float(norm.max()), 1e-9) * max_angle * rng.uniform(0.5, 1.0)
    return Clip(
        clip.name + suffix,
        clip.fps,
        clip.pelvis.copy(),
        clip.root_rot.copy(),
        clip.local_rot @ axis_angle_to_matrix(sm),
    )


def time_warp(clip: Clip, speed: float, suffix: str = "") -> Clip:
    """Resample at ``speed``× playback (same fps): positions linearly, rotations by slerp."""
    t = clip.frames
    n = max(int(round((t - 1) / speed)) + 1, 2)
    src = np.linspace(0.0, t - 1, n)
    i0 = np.clip(np.floor(src).astype(int), 0, t - 1)
    i1 = np.clip(i0 + 1, 0, t - 1)
    a = src - i0
    pelvis = clip.pelvis[i0] * (1 - a)[:, None] + clip.pelvis[i1] * a[:, None]
    rq = matrix_to_quat(clip.root_rot)
    lq = matrix_to_quat(clip.local_rot)
    root = quat_to_matrix(slerp(rq[i0], rq[i1], a))
    local = quat_to_matrix(slerp(lq[i0], lq[i1], np.repeat(a[:, None], 21, 1)))
    return Clip(clip.name + suffix, clip.fps, pelvis, root, local)


def augment(records: list[Any], config: AugmentationConfig) -> list[Clip]:
    """Originals + mirrored + random-yaw + perturbed + time-warped clips (see module docstring)."""
    rng = np.random.default_rng(config.seed)
    base: list[Clip] = []
    for r in records:
        if not r.has_rotations or r.skeleton != "smpl22":
            continue  # joints-only or humanoid records carry no SMPL rotation targets
        base.append(clip_from_record(r))
        if config.mirror:
            m = clip_from_record(r.mirror())
            m.name = base[-1].name + "@mirror"
            base.append(m)
    out = list(base)
    for c in base:
        for k in range(config.random_yaw_copies):
            out.append(rotate_yaw(c, float(rng.uniform(-np.pi, np.pi)), f"@yaw{k}"))
        for k in range(config.perturbed_copies):
            out.append(
                rotate_yaw(
                    perturb(c, rng, config.perturb_max_angle, config.perturb_smoothing_frames),
                    float(rng.uniform(-np.pi, np.pi)),
                    f"@perturb{k}",
                )
            )
        for f in config.time_warp_factors:
            if abs(f - 1.0) > 1e-6:
                out.append(time_warp(c, f, f"@warp{f:g}"))
    return out


def _np(x: Any) -> np.ndarray:
    return x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)


def humanoid_playback(
    clip: Clip, body: BodyModelLike, betas: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Play a clip through the fitted body: ``joints (T,24,3)``, ``global_rot (T,22,3,3)``,
    humanoid ``body_pos (T,15,3)`` and ``body_quat (T,15,4)`` (world)."""
    from padhoi.body.humanoid import smpl_to_humanoid_bodies

    b = torch.as_tensor(betas, dtype=torch.float32)
    with torch.no_grad():
        out = body.forward(
            torch.as_tensor(clip.pelvis, dtype=torch.float32),
            torch.as_tensor(clip.root_rot, dtype=torch.float32),
            torch.as_tensor(clip.local_rot, dtype=torch.float32),
            b,
        )
    joints, grot = _np(out.joints), _np(out.global_rot)
    body_pos, body_quat = smpl_to_humanoid_bodies(joints, grot)
    return joints, grot, _np(body_pos).astype(np.float64), _np(body_quat).astype(np.float64)


def heading_root(root_rot: np.ndarray) -> np.ndarray:
    """World root rotations ``(T,3,3)`` → the same in the root's own heading frame, ``H_tᵀ R_t`` (the
    features are yaw-invariant, so the network predicts the root orientation without its yaw)."""
    return heading_inverse_matrix(root_rot) @ root_rot


def build_pairs(clips: list[Clip], body: BodyModelLike, betas: np.ndarray) -> PairedClips:
    """Features ``(T,270)`` of each clip (via the fitted body and the humanoid feature function) with SMPL
    targets: root rotation in its heading frame (:func:`heading_root`) and the 21 local rotations."""
    from padhoi.body.humanoid import humanoid_features

    names, feats, roots, locs = [], [], [], []
    for c in clips:
        if c.frames < 2:
            continue
        _, _, pos, quat = humanoid_playback(c, body, betas)
        f = _np(humanoid_features(pos, quat, c.fps)).astype(np.float32)
        if f.shape != (c.frames, 270):
            raise ValueError(
                f"humanoid_features returned {f.shape} for clip {c.name!r}; expected ({c.frames}, 270)"
            )
        names.append(c.name)
        feats.append(f)
        roots.append(heading_root(c.root_rot).astype(np.float32))
        locs.append(c.local_rot.astype(np.float32))
    return PairedClips(names, feats, roots, locs)
