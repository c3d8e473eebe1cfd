"""Guidance during denoising: CHOIS's terms plus two it lacks, applied to the model's x0 estimate at the last
``steps`` sampling steps (docs/paper.md#guidance).

At such a step with timestep ``t``: ``x0 ← x0 − scale · β̃_t · ∇_{x0} Σ_k w_k L_k(raw x0)`` (one gradient step on the
normalised x0; β̃_t the posterior variance, so guidance fades to nothing at ``t = 0``), then the usual update.
Terms, on the raw canonical-frame features of the valid frames (metres; ``padhoi.dataset.features`` layout):

- ``contact``: palms (hand joints 22/23) on frames whose predicted contact channel is > ``contact_on`` pulled to
  within ``contact_margin`` of the object surface: ``relu(φ(palm) − margin)²`` (φ the object SDF, object frame).
- ``consistency``: on those frames each palm keeps one position in the object frame (variance over the frames).
- ``floor_object``: object surface points (BPS basis + deltas, posed) below the floor: ``relu(−z)²``.
- ``feet_floor``: the lower toe (joints 10/11) of every frame at ``toe_height``: ``(min z − toe_height)²``.
- ``penetration`` (not in CHOIS): wrists and hand joints (20–23) inside the object: ``relu(−φ)²``.
- ``waypoint`` (not in CHOIS): the object centre at its conditioned entries (start, waypoints, end) matches them.

``contact``/``consistency`` need contact channels (``D = 220``) and an SDF; ``floor_object`` needs the BPS basis;
``penetration`` needs an SDF; a term whose input is missing is left out (``GuidanceTerms.available``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from padhoi.dataset.features import (
    CONTACTS,
    FEATURE_DIM_WITH_CONTACTS,
    JOINTS,
    NUM_JOINTS,
    OBJ_ROT,
    OBJ_TRANS,
    OBJ_XYZ,
)
from padhoi.diffusion.configuration_diffusion import GuidanceConfig
from padhoi.diffusion.schedule import CosineSchedule

TorchSDF = Callable[
    [str, torch.Tensor], torch.Tensor
]  # (object id, object-frame points (..., 3)) -> φ (...) m
TERMS = ("contact", "consistency", "floor_object", "feet_floor", "penetration", "waypoint")


def available_terms(contacts: bool, sdf: bool, basis: bool) -> tuple[str, ...]:
    """The terms that can act given contact channels in the features, an object SDF and the BPS basis."""
    need = {
        "contact": sdf and contacts,
        "consistency": contacts,
        "floor_object": basis,
        "feet_floor": True,
        "penetration": sdf,
        "waypoint": True,
    }
    return tuple(t for t in TERMS if need[t])


@dataclass
class Guidance:
    """What a sampler needs to guide a batch beyond its conditions: the weights, the objects' BPS basis ``(P, 3)``
    (object frame; None = no object-floor term) and, per window, its object id and the SDF (None = no contact or
    penetration terms)."""

    config: GuidanceConfig
    basis: np.ndarray | None = None
    object_ids: list[str] | None = None
    sdf: TorchSDF | None = None

    def terms(
        self, known: torch.Tensor, mask: torch.Tensor, lengths: torch.Tensor, bps: torch.Tensor
    ) -> GuidanceTerms:
        basis = (
            None if self.basis is None else torch.as_tensor(self.basis, dtype=bps.dtype, device=bps.device)
        )
        return GuidanceTerms(self.config, known, mask, lengths, bps, basis, self.object_ids, self.sdf)


class GuidanceTerms:
    """The guidance losses of one batch of windows; ``__call__(raw (B, W, D)) -> {term: scalar tensor}``."""

    def __init__(
        self,
        cfg: GuidanceConfig,
        known: torch.Tensor,
        mask: torch.Tensor,
        lengths: torch.Tensor,
        bps: torch.Tensor,
        basis: torch.Tensor | None = None,
        object_ids: list[str] | None = None,
        sdf: TorchSDF | None = None,
    ) -> None:
        self.cfg = cfg
        self.known, self.mask = known, mask  # raw condition values (B, W, D) and where they are given
        w = known.shape[1]
        self.valid = (torch.arange(w, device=known.device)[None, :] < lengths[:, None]).float()  # (B, W)
        self.points = None if basis is None else basis[None] + bps  # (B, P, 3) object frame
        self.object_ids, self.sdf = object_ids, sdf

    @property
    def available(self) -> tuple[str, ...]:
        return available_terms(
            contacts=self.known.shape[-1] == FEATURE_DIM_WITH_CONTACTS,
            sdf=self.sdf is not None and self.object_ids is not None,
            basis=self.points is not None,
        )

    def _mean(self, per_frame: torch.Tensor, weights: torch.Tensor | None = None) -> torch.Tensor:
        wts = self.valid if weights is None else self.valid * weights
        return (per_frame * wts).sum() / wts.sum().clamp_min(1.0)

    def _object_frame(self, raw: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
        """World (canonical) points ``(B, W, K, 3)`` in the predicted object frame: ``Rᵀ (p − t)``."""
        rot = raw[..., OBJ_ROT].reshape(*raw.shape[:-1], 3, 3)
        return torch.einsum("bwji,bwkj->bwki", rot, points - raw[..., OBJ_TRANS][:, :, None])

    def _sdf(self, local: torch.Tensor) -> torch.Tensor:
        """φ ``(B, W, K)`` of object-frame points ``(B, W, K, 3)``, each window through its own object."""
        assert self.sdf is not None and self.object_ids is not None
        return torch.stack([self.sdf(oid, local[b]) for b, oid in enumerate(self.object_ids)])

    def __call__(self, raw: torch.Tensor) -> dict[str, torch.Tensor]:
        cfg = self.cfg
        joints = raw[..., JOINTS].reshape(*raw.shape[:-1], NUM_JOINTS, 3)
        out: dict[str, torch.Tensor] = {}
        terms = [t for t in self.available if getattr(cfg, f"w_{t}") > 0]
        if "contact" in terms or "consistency" in terms or "penetration" in terms:
            local = self._object_frame(raw, joints[:, :, 20:24])  # wrists, hands
        if "contact" in terms or "consistency" in terms:
            on = (raw[..., CONTACTS][..., :2] > cfg.contact_on).float()  # (B, W, 2) predicted hand contact
        if "contact" in terms:
            phi = self._sdf(local[:, :, 2:4])
            out["contact"] = self._mean((torch.relu(phi - cfg.contact_margin) ** 2 * on).sum(-1))
        if "consistency" in terms:
            palms, weight = local[:, :, 2:4], on * self.valid[..., None]
            centre = (palms * weight[..., None]).sum(1, keepdim=True) / weight.sum(1)[
                :, None, :, None
            ].clamp_min(1)
            out["consistency"] = self._mean((((palms - centre) ** 2).sum(-1) * on).sum(-1))
        if "penetration" in terms:
            out["penetration"] = self._mean((torch.relu(-self._sdf(local)) ** 2).sum(-1))
        if "floor_object" in terms:
            rot = raw[..., OBJ_ROT].reshape(*raw.shape[:-1], 3, 3)
            z = torch.einsum("bwj,bpj->bwp", rot[..., 2, :], self.points) + raw[..., OBJ_TRANS][..., 2:3]
            out["floor_object"] = self._mean((torch.relu(-z) ** 2).mean(-1))
        if "feet_floor" in terms:
            toe = joints[:, :, [10, 11], 2].min(-1).values
            out["feet_floor"] = self._mean((toe - cfg.toe_height) ** 2)
        if "waypoint" in terms:
            given = self.mask[..., OBJ_XYZ].float()
            err = ((raw[..., OBJ_XYZ] - self.known[..., OBJ_XYZ]) ** 2 * given).sum(-1)
            out["waypoint"] = self._mean(err, (given.sum(-1) > 0).float())
        return out

    def total(self, raw: torch.Tensor) -> torch.Tensor:
        terms = self(raw)
        return sum((getattr(self.cfg, f"w_{k}") * v for k, v in terms.items()), raw.new_zeros(()))


def guided_x0(
    cfg: GuidanceConfig, terms: GuidanceTerms, normalizer: Any, schedule: CosineSchedule
) -> Callable[[torch.Tensor, int, int], torch.Tensor]:
    """The samplers' ``guide(x0, t, steps_left)`` hook: one gradient step on the normalised x0 at the last
    ``cfg.steps`` steps (``steps_left <= cfg.steps``), x0 unchanged elsewhere. ``normalizer``: the sampler's
    ``Normalizer`` (``denormalize`` maps the model's units to raw features)."""
    variance = schedule.posterior_variance

    def guide(x0: torch.Tensor, t: int, steps_left: int) -> torch.Tensor:
        if steps_left > cfg.steps:
            return x0
        with torch.enable_grad():
            x = x0.detach().float().requires_grad_(True)
            loss = terms.total(normalizer.denormalize(x))
            if not loss.requires_grad:
                return x0
            (grad,) = torch.autograd.grad(loss, x)
        step = cfg.scale * float(variance[t])
        return (x - step * grad).detach().to(x0.dtype)

    return guide
