"""Coarse retargeter (AvatarPoser-style, docs/paper.md#coarse-retargeter): 15-body humanoid features → SMPL-22 rotations.

Input: windows ``(B, W=40, 270)`` of humanoid features (normalised with the training mean/std).
``Linear 270→256`` (+ learned positional embedding, see ``CoarseModelConfig.positional_encoding``)
→ 3-layer ``TransformerEncoder`` (8 heads) → the last ``K=3`` tokens go through two heads:
``256→256→6`` root orientation (6D, in the root's heading frame: the features are yaw-invariant,
so the yaw comes from the simulator pelvis at inference) and ``256→256→126`` 21 local joint rotations (6D).

Loss (all L1, on the last K frames of each window): ``L = 0.02 L_root + L_pose + L_jpos + 0.5 L_vel``
with ``L_root`` on root 6D, ``L_pose`` on 21-joint 6D, ``L_jpos`` on the 24 FK joint positions
(pelvis at the origin, fitted β, metres) and ``L_vel`` on FK joint displacements between
consecutive supervised frames (m/frame). Adam 1e-4, batch 256, lr ×0.5 at the milestones.
Inference: one window per frame (the frame is the window's last, the episode start is padded by
repeating frame 0), batched; the last token's output is the frame's pose.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from padhoi.geometry.rotations import matrix_to_rot6d, rot6d_to_matrix
from padhoi.paths import cache_root
from padhoi.retarget.body_utils import BodyModelLike, pelvis_rest_offset
from padhoi.retarget.configuration_retarget import CoarseModelConfig, RetargeterTrainConfig
from padhoi.safe_load import load_torch

NUM_LOCAL = 21


class CoarseRetargeter(nn.Module):
    """Window ``(B, W, 270)`` → root 6D ``(B, K, 6)`` and local 6D ``(B, K, 21, 6)`` for the last K frames."""

    def __init__(self, config: CoarseModelConfig) -> None:
        super().__init__()
        self.config = config
        d = config.embed_dim
        self.register_buffer("feat_mean", torch.zeros(config.input_dim))
        self.register_buffer("feat_std", torch.ones(config.input_dim))
        self.embed = nn.Linear(config.input_dim, d)
        self.pos_embed = (
            nn.Parameter(torch.zeros(1, config.window, d)) if config.positional_encoding else None
        )
        layer = nn.TransformerEncoderLayer(
            d, config.num_heads, dim_feedforward=config.ff_dim, dropout=config.dropout, batch_first=True
        )
        self.encoder = nn.TransformerEncoder(layer, config.num_layers, enable_nested_tensor=False)
        self.root_head = nn.Sequential(nn.Linear(d, d), nn.ReLU(), nn.Linear(d, 6))
        self.pose_head = nn.Sequential(nn.Linear(d, d), nn.ReLU(), nn.Linear(d, NUM_LOCAL * 6))

    def set_normalisation(self, mean: torch.Tensor, std: torch.Tensor) -> None:
        """Store the training-feature mean/std ``(270,)`` (std floored at 1e-3)."""
        self.feat_mean.copy_(mean)
        self.feat_std.copy_(std.clamp_min(1e-3))

    def forward(self, window: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if window.ndim != 3 or window.shape[1:] != (self.config.window, self.config.input_dim):
            raise ValueError(
                f"CoarseRetargeter input must be (B, {self.config.window}, {self.config.input_dim}); got {tuple(window.shape)}"
            )
        x = self.embed((window - self.feat_mean) / self.feat_std)
        if self.pos_embed is not None:
            x = x + self.pos_embed
        h = self.encoder(x)[:, -self.config.supervised_frames :]
        root6d = self.root_head(h)
        pose6d = self.pose_head(h).reshape(*h.shape[:2], NUM_LOCAL, 6)
        return root6d, pose6d


# --------------------------------------------------------------------------- loss
def retarget_loss(
    root6d: torch.Tensor,
    pose6d: torch.Tensor,
    target_root: torch.Tensor,
    target_local: torch.Tensor,
    body: BodyModelLike,
    betas: torch.Tensor,
    config: RetargeterTrainConfig,
    target_joints: torch.Tensor | None = None,
) -> dict[str, torch.Tensor]:
    """Weighted L1 loss of docs/paper.md#coarse-retargeter.

    ``root6d (B,K,6)``, ``pose6d (B,K,21,6)`` predictions; ``target_root (B,K,3,3)`` world root
    rotations, ``target_local (B,K,21,3,3)``; FK with ``betas (num_betas,)``, pelvis at the origin.
    Returns ``{"loss", "root", "pose", "jpos", "vel"}`` (scalars).
    """
    b, k = root6d.shape[:2]
    l_root = (root6d - matrix_to_rot6d(target_root)).abs().mean()
    l_pose = (pose6d - matrix_to_rot6d(target_local)).abs().mean()
    offset = pelvis_rest_offset(body, betas)
    zero = (-offset).expand(b * k, 3)
    pred_j = body.forward(
        zero,
        rot6d_to_matrix(root6d).reshape(b * k, 3, 3),
        rot6d_to_matrix(pose6d).reshape(b * k, NUM_LOCAL, 3, 3),
        betas,
    ).joints
    pred_j = pred_j.reshape(b, k, -1, 3)
    if target_joints is None:
        with torch.no_grad():
            target_joints = body.forward(
                zero, target_root.reshape(b * k, 3, 3), target_local.reshape(b * k, NUM_LOCAL, 3, 3), betas
            ).joints
        target_joints = target_joints.reshape(b, k, -1, 3)
    l_jpos = (pred_j - target_joints).abs().mean()
    if k > 1:
        l_vel = (
            ((pred_j[:, 1:] - pred_j[:, :-1]) - (target_joints[:, 1:] - target_joints[:, :-1])).abs().mean()
        )
    else:
        l_vel = pred_j.new_zeros(())
    loss = config.w_root * l_root + config.w_pose * l_pose + config.w_jpos * l_jpos + config.w_vel * l_vel
    return {"loss": loss, "root": l_root, "pose": l_pose, "jpos": l_jpos, "vel": l_vel}


# --------------------------------------------------------------------------- windows
@dataclass
class PairedClips:
    """Paired training data: per clip ``features (T,270)``, ``root_rot (T,3,3)`` (heading frame), ``local_rot (T,21,3,3)``."""

    names: list[str]
    features: list[np.ndarray]
    root_rot: list[np.ndarray]
    local_rot: list[np.ndarray]

    def __len__(self) -> int:
        return len(self.names)

    @property
    def frames(self) -> int:
        return int(sum(f.shape[0] for f in self.features))


class WindowSampler:
    """Random batches of windows from left-padded, concatenated clips (numpy gather, no per-window loop)."""

    def __init__(self, clips: PairedClips, window: int, supervised: int, seed: int = 0) -> None:
        if len(clips) == 0:
            raise ValueError(
                "WindowSampler needs at least one paired clip; the motions artifact had no usable smpl22 record"
            )
        feats, roots, locs, ends = [], [], [], []
        offset = 0
        for f, r, lr in zip(clips.features, clips.root_rot, clips.local_rot, strict=False):
            pad = window - 1
            feats.append(np.concatenate([np.repeat(f[:1], pad, 0), f], 0))
            roots.append(np.concatenate([np.repeat(r[:1], pad, 0), r], 0))
            locs.append(np.concatenate([np.repeat(lr[:1], pad, 0), lr], 0))
            t = f.shape[0]
            # window end e (exclusive) covers clip frames; last supervised frames must be real frames
            first_end = offset + pad + supervised
            ends.append(np.arange(first_end, offset + pad + t + 1))
            offset += pad + t
        self.features = torch.from_numpy(np.concatenate(feats).astype(np.float32))
        self.root = torch.from_numpy(np.concatenate(roots).astype(np.float32))
        self.local = torch.from_numpy(np.concatenate(locs).astype(np.float32))
        self.ends = np.concatenate(ends)
        self.window, self.supervised = window, supervised
        self.rng = np.random.default_rng(seed)

    def sample(self, batch: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(B,W,270)`` windows, ``(B,K,3,3)`` root and ``(B,K,21,3,3)`` local targets of the last K frames."""
        e = torch.from_numpy(self.rng.choice(self.ends, size=batch))
        idx = e[:, None] - self.window + torch.arange(self.window)[None]
        tgt = idx[:, -self.supervised :]
        return self.features[idx], self.root[tgt], self.local[tgt]


def pad_start(features: torch.Tensor, window: int) -> torch.Tensor:
    """``(T, D)`` → ``(T + W − 1, D)``: frame 0 repeated ``W − 1`` times before the episode, so that the window ending
    at frame t starts at padded frame t."""
    return torch.cat([features[:1].expand(window - 1, -1), features], 0)


def sliding_windows(features: torch.Tensor, window: int) -> torch.Tensor:
    """``(T, D)`` → ``(T, W, D)``: window t ends at frame t; the start is padded with frame 0 (:func:`pad_start`).

    A strided view of the padded features (no copy of the ``T·W·D`` windows)."""
    return pad_start(features, window).unfold(0, window, 1).permute(0, 2, 1)


def _window_ends(num_frames: int, decode_frames: int) -> torch.Tensor:
    """Last frames ``(n,)`` of the windows that decode an episode of ``num_frames`` frames, ``decode_frames`` apart
    and ending at the episode's last frame (every frame is one of the last ``decode_frames`` of some window)."""
    return torch.arange(num_frames - 1, -1, -decode_frames).flip(0)


def predict_rotations_many(
    model: CoarseRetargeter,
    features: list[np.ndarray | torch.Tensor],
    batch_size: int = 1024,
    decode_frames: int = 1,
    bf16: bool = False,
    shared: bool = True,
) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """Several episodes in shared forwards: ``features[i] (T_i, 270)`` → per episode heading-frame root
    ``(T_i, 3, 3)`` and local ``(T_i, 21, 3, 3)`` (as :func:`predict_rotations` on each, in one set of batches of
    ``batch_size`` windows drawn from all episodes).

    ``bf16``: bfloat16 weights and activations (CPU AVX-512-BF16 / GPU tensor cores; opt-in: outputs differ from
    float32 by bf16 rounding, ≈0.5° largest rotation change on the shipped trained retargeter, see
    benchmarks/bench_retarget.py). ``shared``: compute per-frame work once per frame
    (:func:`padhoi.retarget.window_inference.shared_window_forward`; False = the plain per-window ``model.forward``)."""
    s_frames = model.config.supervised_frames
    if not 1 <= decode_frames <= s_frames:
        raise ValueError(f"decode_frames={decode_frames} must lie in [1, supervised_frames={s_frames}]")
    model.eval()
    w = model.config.window
    dt = torch.bfloat16 if bf16 else torch.float32
    padded, starts, window_ends, offset = [], [], [], 0
    for feats in features:
        f = torch.as_tensor(np.asarray(feats), dtype=torch.float32)
        padded.append(pad_start(f, w))  # the window ending at frame e starts at padded frame e
        ends = _window_ends(f.shape[0], decode_frames)
        window_ends.append(ends)
        starts.append(ends + offset)
        offset += f.shape[0] + w - 1
    if not padded:
        return []
    from padhoi.retarget.window_inference import (
        InferenceWeights,
        per_window_forward,
        shared_path_supported,
        shared_window_forward,
    )

    dev = model.feat_mean.device
    frames, all_starts = torch.cat(padded).to(dev), torch.cat(starts).to(dev)
    with torch.inference_mode():
        if shared and shared_path_supported(model):
            root6, local6 = shared_window_forward(
                model, InferenceWeights(model, dt), frames, all_starts, decode_frames, batch_size
            )
        else:
            root6, local6 = per_window_forward(model, frames, all_starts, decode_frames, batch_size, dt)
    # ordinary tensors again (inference tensors cannot be saved for backward, e.g. by the refinement's energies)
    root6, local6 = root6.clone(), local6.clone()
    with torch.no_grad():
        out = []
        k_back = torch.arange(decode_frames - 1, -1, -1)
        counts = [e.shape[0] for e in window_ends]
        for ends, r6, l6 in zip(window_ends, root6.split(counts), local6.split(counts), strict=True):
            frame = ends[:, None] - k_back[None, :]  # window i covers frames ends[i]-k+1 .. ends[i]
            keep = frame >= 0  # the first window reaches before frame 0 (padding): dropped
            order = torch.argsort(frame[keep])
            keep, order = keep.to(dev), order.to(dev)
            out.append((rot6d_to_matrix(r6[keep][order]), rot6d_to_matrix(l6[keep][order])))
    return out


def predict_rotations(
    model: CoarseRetargeter,
    features: np.ndarray | torch.Tensor,
    batch_size: int = 1024,
    decode_frames: int = 1,
    bf16: bool = False,
    shared: bool = True,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Whole-episode inference: ``features (T,270)`` → heading-frame root ``(T,3,3)`` and local ``(T,21,3,3)``.

    ``decode_frames = k`` (1 ≤ k ≤ ``supervised_frames``): one window every k frames, each giving its last k frames
    (the frames the model is trained to decode), k× fewer forwards; k = 1 is one window per frame, each giving its
    last frame (the exact per-window path). ``batch_size`` windows per forward; ``bf16``, ``shared``: see
    :func:`predict_rotations_many` (the float32 default equals the per-window ``model.forward`` to float rounding)."""
    return predict_rotations_many(model, [features], batch_size, decode_frames, bf16, shared)[0]


# --------------------------------------------------------------------------- training
def _resume_hash(config: RetargeterTrainConfig, extra: dict[str, Any]) -> str:
    d = config.model_dump(mode="json")
    for k in (
        "steps",
        "checkpoint_every",
        "log_every",
        "checkpoint_dir",
        "num_threads",
        "use_shipped",
        "shipped_dir",
    ):
        d.pop(k, None)
    return hashlib.sha256(
        json.dumps({"config": d, **extra}, sort_keys=True, default=str).encode()
    ).hexdigest()[:16]


def default_checkpoint_root() -> Path:
    """``$PADHOI_CACHE_DIR/retargeter`` or ``~/.cache/padhoi/retargeter``: survives failed/aborted stage runs."""
    return cache_root() / "retargeter"


def _atomic_save(obj: Any, path: Path) -> None:
    tmp = path.with_suffix(".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


@dataclass
class TrainResult:
    model: CoarseRetargeter
    loss_curve: list[dict[str, float]]
    steps_done: int
    resumed_from: int
    seconds: float


def train_retargeter(
    clips: PairedClips,
    body: BodyModelLike,
    betas: np.ndarray,
    config: RetargeterTrainConfig,
    checkpoint_dir: str | Path,
    resume_extra: dict[str, Any] | None = None,
    progress=None,
) -> TrainResult:
    """Train (or resume) the coarse retargeter on paired clips; checkpoints in ``checkpoint_dir``.

    A checkpoint is reused when its resume hash (config without step counts + ``resume_extra``,
    e.g. upstream artifact keys) matches, so a second run — also with more ``steps`` — continues.
    """
    torch.manual_seed(config.seed)
    ckdir = Path(checkpoint_dir)
    ckdir.mkdir(parents=True, exist_ok=True)
    resume_key = _resume_hash(config, resume_extra or {})
    ck_path = ckdir / f"checkpoint_{resume_key}.pt"
    b = torch.as_tensor(betas, dtype=torch.float32)
    model = CoarseRetargeter(config.model)
    feats = np.concatenate(clips.features)
    model.set_normalisation(torch.from_numpy(feats.mean(0)).float(), torch.from_numpy(feats.std(0)).float())
    opt = torch.optim.Adam(model.parameters(), lr=config.lr)
    sched = torch.optim.lr_scheduler.MultiStepLR(
        opt, milestones=list(config.lr_milestones), gamma=config.lr_gamma
    )
    sampler = WindowSampler(clips, config.model.window, config.model.supervised_frames, config.seed)
    step, curve = 0, []
    if ck_path.exists():
        state = load_torch(ck_path)
        model.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        step, curve = int(state["step"]), list(state["loss_curve"])
        sampler.rng = np.random.default_rng(state["sampler_seed"])
        torch.set_rng_state(state["torch_rng"])
    resumed_from = step
    t0 = time.perf_counter()
    model.train()
    acc: dict[str, float] = {}
    n_acc = 0

    def save() -> None:
        _atomic_save(
            {
                "model": model.state_dict(),
                "optimizer": opt.state_dict(),
                "scheduler": sched.state_dict(),
                "step": step,
                "loss_curve": curve,
                "sampler_seed": int(sampler.rng.integers(2**63)),
                "torch_rng": torch.get_rng_state(),
                "resume_key": resume_key,
            },
            ck_path,
        )

    while step < config.steps:
        x, tr, tl = sampler.sample(config.batch_size)
        r6, p6 = model(x)
        losses = retarget_loss(r6, p6, tr, tl, body, b, config)
        opt.zero_grad(set_to_none=True)
        losses["loss"].backward()
        opt.step()
        sched.step()
        step += 1
        for k, v in losses.items():
            acc[k] = acc.get(k, 0.0) + float(v.detach())
        n_acc += 1
        if step % config.log_every == 0 or step == config.steps:
            curve.append(
                {"step": step, "lr": opt.param_groups[0]["lr"], **{k: v / n_acc for k, v in acc.items()}}
            )
            acc, n_acc = {}, 0
            if progress is not None:
                progress(step / config.steps, f"retargeter step {step} loss {curve[-1]['loss']:.4f}")
        if step % config.checkpoint_every == 0 or step == config.steps:
            save()
    model.eval()
    return TrainResult(model, curve, step, resumed_from, time.perf_counter() - t0)


def save_model(
    model: CoarseRetargeter, path: str | Path, betas: np.ndarray, pelvis_offset: np.ndarray
) -> None:
    """Write the inference bundle (weights, model config, fitted β, pelvis offset) to ``path`` (``model.pt``)."""
    torch.save(
        {
            "state_dict": model.state_dict(),
            "model_config": model.config.model_dump(mode="json"),
            "betas": torch.as_tensor(np.asarray(betas, np.float32)),  # tensors: loads with weights_only
            "pelvis_offset": torch.as_tensor(np.asarray(pelvis_offset, np.float32)),
        },
        path,
    )


def load_model(path: str | Path) -> tuple[CoarseRetargeter, np.ndarray, np.ndarray]:
    """Read ``model.pt`` → ``(model (eval mode), betas, pelvis_offset)`` as data (``padhoi.safe_load.load_torch``;
    β and the offset are numpy arrays, whether the file holds tensors or, written before, numpy arrays)."""
    p = Path(path)
    if p.is_dir():
        p = p / "model.pt"
    if not p.exists():
        raise FileNotFoundError(
            f"{p} missing: expected a retargeter artifact (model.pt); run the retargeter stage"
        )
    state = load_torch(p, what="retargeter model file")
    model = CoarseRetargeter(CoarseModelConfig(**state["model_config"]))
    model.load_state_dict(state["state_dict"])
    model.eval()
    return model, _as_numpy(state["betas"]), _as_numpy(state["pelvis_offset"])


def _as_numpy(x: Any) -> np.ndarray:
    return x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)


def lr_at(step: int, config: RetargeterTrainConfig) -> float:
    """The step-decay learning rate at ``step`` (for documentation/tests)."""
    return config.lr * config.lr_gamma ** sum(step >= m for m in config.lr_milestones)


__all__ = [
    "CoarseRetargeter",
    "PairedClips",
    "TrainResult",
    "WindowSampler",
    "default_checkpoint_root",
    "load_model",
    "lr_at",
    "predict_rotations",
    "pad_start",
    "predict_rotations_many",
    "retarget_loss",
    "save_model",
    "sliding_windows",
    "train_retargeter",
]
