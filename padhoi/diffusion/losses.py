"""Training losses of the HOI denoiser: CHOIS's released objective (docs/paper.md#auxiliary-losses).

``total = L_diff + w_contact·L_contact + w_fk·L_fk + w_obj·L_obj``, each averaged over the valid frames of the
windows (``lengths``), on the model's x0 prediction:

- ``L_diff``: L1 between predicted and true *normalised* x0, every channel.
- ``L_contact``: L1 between the predicted contact channels (raw units, labels in {0, 1}) and the labels; only
  when the model has contact channels (``D = 220``).
- ``L_fk``: forward kinematics of the prediction (``padhoi.body.kinematic``: its global rotations made local, its
  pelvis joint 0 as root) through the window's own bone offsets vs the true joints, L1 in metres on the hands (joints 20–23) and feet (7, 8, 10, 11),
  window (canonical) frame. The offsets are read off the true window: ``R_parent(t)ᵀ (p_j(t) − p_parent(t))``,
  averaged over its valid frames (a rigid skeleton has one), so no body model is needed.
- ``L_obj``: L1 in metres between ``obj_points`` object surface points (BPS basis + BPS delta, object frame; one
  random subset per batch) posed by the predicted and by the true object pose (``R p + t``).

Shapes: ``x0``, ``pred`` ``(B, W, D)``; ``bps`` ``(B, P, 3)`` deltas; ``basis`` ``(P, 3)``; ``lengths`` ``(B,)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from padhoi.body.kinematic import bone_offsets, forward_kinematics, local_from_global
from padhoi.dataset.features import (
    CONTACTS,
    FEATURE_DIM_WITH_CONTACTS,
    JOINTS,
    NUM_JOINTS,
    NUM_ROT_JOINTS,
    OBJ_ROT,
    OBJ_TRANS,
    ROT6D,
)
from padhoi.diffusion.schedule import CosineSchedule
from padhoi.geometry.rotations import rot6d_to_matrix

FK_JOINTS: tuple[int, ...] = (20, 21, 22, 23, 7, 8, 10, 11)
"""Joints L_fk compares: wrists and hand joints, ankles and feet (SMPL order)."""


@dataclass(frozen=True)
class LossWeights:
    """Weights of the auxiliary terms (CHOIS release: contact 1, FK 0.5, object points 1) and the points count."""

    contact: float = 1.0
    fk: float = 0.5
    obj: float = 1.0
    obj_points: int = 100


class DenoiserLoss:
    """The total training loss; ``__call__`` returns ``(total, {term: value})`` (floats for the log)."""

    def __init__(
        self,
        mean: np.ndarray,
        std: np.ndarray,
        basis: np.ndarray | None,
        weights: LossWeights | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        self.mean = torch.as_tensor(np.asarray(mean, np.float32), device=device)
        self.std = torch.as_tensor(np.asarray(std, np.float32), device=device)
        self.basis = None if basis is None else torch.as_tensor(np.asarray(basis, np.float32), device=device)
        self.weights = weights or LossWeights()

    def __call__(
        self,
        model: torch.nn.Module,
        schedule: CosineSchedule,
        x0: torch.Tensor,
        mask: torch.Tensor,
        bps: torch.Tensor,
        text: torch.Tensor,
        lengths: torch.Tensor,
        generator: torch.Generator | None = None,
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """One noised step per window (uniform ``t``) and the loss of the model's x0 prediction."""
        b, w, _ = x0.shape
        t = torch.randint(0, schedule.num_steps, (b,), device=x0.device)
        x_t = schedule.q_sample(x0, t, torch.randn_like(x0))
        pred = model(x_t, t, x0 * mask, mask, bps, text, lengths).float()
        valid = (torch.arange(w, device=x0.device)[None, :] < lengths[:, None]).float()  # (B, W)
        terms = {"diff": _masked_mean((pred - x0).abs().mean(-1), valid)}
        wts = self.weights
        if wts.contact or wts.fk or wts.obj:
            raw_pred, raw_true = pred * self.std + self.mean, x0.float() * self.std + self.mean
            if wts.contact and x0.shape[-1] == FEATURE_DIM_WITH_CONTACTS:
                err = (raw_pred[..., CONTACTS] - raw_true[..., CONTACTS]).abs().mean(-1)
                terms["contact"] = _masked_mean(err, valid)
            if wts.fk:
                terms["fk"] = fk_loss(raw_pred, raw_true, valid)
            if wts.obj and self.basis is not None:
                terms["obj"] = object_points_loss(
                    raw_pred, raw_true, self.basis + bps, valid, wts.obj_points, generator
                )
        weight = {"diff": 1.0, "contact": wts.contact, "fk": wts.fk, "obj": wts.obj}
        total = sum(weight[k] * v for k, v in terms.items())
        return total, {k: float(v.detach()) for k, v in terms.items()}


def _masked_mean(per_frame: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Mean of ``per_frame (B, W)`` over the valid frames."""
    return (per_frame * valid).sum() / valid.sum().clamp_min(1.0)


def _joints_and_rotations(raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(B, W, 24, 3)`` joint positions (m) and ``(B, W, 22, 3, 3)`` global rotations of raw features."""
    joints = raw[..., JOINTS].reshape(*raw.shape[:-1], NUM_JOINTS, 3)
    rots = rot6d_to_matrix(raw[..., ROT6D].reshape(*raw.shape[:-1], NUM_ROT_JOINTS, 6))
    return joints, rots


def fk_loss(raw_pred: torch.Tensor, raw_true: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """L_fk (m): FK of the predicted rotations and root through the true window's bone offsets vs true joints."""
    true_joints, true_rots = _joints_and_rotations(raw_true)
    pred_joints, pred_rots = _joints_and_rotations(raw_pred)
    rest = bone_offsets(true_joints, true_rots, valid).detach()[:, None]  # (B, 1, 24, 3)
    fk, _ = forward_kinematics(rest, pred_joints[:, :, 0], pred_rots[:, :, 0], local_from_global(pred_rots))
    err = (fk[:, :, FK_JOINTS] - true_joints[:, :, FK_JOINTS]).abs().mean((-1, -2))
    return _masked_mean(err, valid)


def object_points_loss(
    raw_pred: torch.Tensor,
    raw_true: torch.Tensor,
    points: torch.Tensor,
    valid: torch.Tensor,
    count: int,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """L_obj (m): ``count`` of the object-frame surface ``points (B, P, 3)`` posed by predicted vs true pose."""
    pick = torch.randperm(points.shape[1], generator=generator)[: min(count, points.shape[1])].to(
        points.device
    )
    pts = points[:, pick]  # (B, n, 3)

    def posed(raw: torch.Tensor) -> torch.Tensor:
        rot = raw[..., OBJ_ROT].reshape(*raw.shape[:-1], 3, 3)  # row-major
        return torch.einsum("bwij,bnj->bwni", rot, pts) + raw[..., OBJ_TRANS][:, :, None]

    err = (posed(raw_pred) - posed(raw_true)).abs().mean((-1, -2))
    return _masked_mean(err, valid)
