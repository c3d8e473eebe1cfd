"""Feature normaliser and the conditioned sampler (model + schedule + normaliser).

Raw features are the 216(+4)-d canonical-frame windows of ``padhoi.dataset.features``; the model
works on ``(x − mean) / std``. Conditions (``known`` under ``mask``, raw units) enter the model as input channels
(CHOIS: concatenation); the sample is the model's own, so condition-matching metrics measure the model. Hard
inpainting (the known entries substituted into every step's x0 estimate and returned bit-exact) is an option:
``inpaint=True`` for every condition, or a mask of the entries to inpaint (long sequences: the overlap frames).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

from padhoi.diffusion.configuration_diffusion import DenoiserConfig, ScheduleConfig
from padhoi.diffusion.modeling_diffusion import HOIDenoiser

if TYPE_CHECKING:
    from padhoi.diffusion.guidance import Guidance
from padhoi.diffusion.schedule import CosineSchedule, ddim_sample, ddpm_sample

STD_FLOOR = 1e-3  # features with less spread than this (units of the feature) are not scaled up


class Normalizer:
    """Per-channel mean/std ``(D,)`` over valid frames of the training windows."""

    def __init__(self, mean: np.ndarray, std: np.ndarray) -> None:
        self.mean = np.asarray(mean, np.float32)
        self.std = np.maximum(np.asarray(std, np.float32), STD_FLOOR)
        if self.mean.shape != self.std.shape or self.mean.ndim != 1:
            raise ValueError(
                f"Normalizer mean/std must both be (D,); got {self.mean.shape} / {self.std.shape}"
            )

    @classmethod
    def fit(cls, windows: list[np.ndarray]) -> Normalizer:
        """Fit on a list of ``(T_i, D)`` arrays of valid frames."""
        if not windows:
            raise ValueError("Normalizer.fit needs at least one window of frames")
        frames = np.concatenate([np.asarray(w, np.float64) for w in windows], 0)
        return cls(frames.mean(0), frames.std(0))

    def normalize(self, x):
        mean, std = self._like(x)
        return (x - mean) / std

    def denormalize(self, x):
        mean, std = self._like(x)
        return x * std + mean

    def _like(self, x):
        if isinstance(x, torch.Tensor):
            return (
                torch.as_tensor(self.mean, device=x.device, dtype=x.dtype),
                torch.as_tensor(self.std, device=x.device, dtype=x.dtype),
            )
        return self.mean, self.std

    def state_dict(self) -> dict[str, np.ndarray]:
        return {"mean": self.mean, "std": self.std}

    def save(self, path: str | Path) -> None:
        np.savez(path, **self.state_dict())

    @classmethod
    def load(cls, path: str | Path) -> Normalizer:
        with np.load(path) as d:
            return cls(d["mean"], d["std"])


class HOISampler:
    """Conditioned generation of canonical-frame windows with a trained denoiser."""

    def __init__(
        self,
        model: HOIDenoiser,
        normalizer: Normalizer,
        schedule_cfg: ScheduleConfig,
        device: str | torch.device = "cpu",
    ) -> None:
        self.model = model.eval().to(device)
        self.normalizer = normalizer
        self.schedule = CosineSchedule(schedule_cfg)
        self.device = torch.device(device)
        self.dtype = next(model.parameters()).dtype

    @property
    def cfg(self) -> DenoiserConfig:
        return self.model.cfg

    @torch.no_grad()
    def sample(
        self,
        known: np.ndarray,
        mask: np.ndarray,
        bps: np.ndarray,
        text: np.ndarray,
        lengths: np.ndarray | None = None,
        method: str = "ddim",
        steps: int = 50,
        eta: float = 0.0,
        seed: int = 0,
        progress: bool = False,
        inpaint: bool | np.ndarray = False,
        guidance: Guidance | None = None,
        bf16: bool = False,
    ) -> np.ndarray:
        """Generate raw windows ``(B, W, D)``.

        ``known`` ``(B, W, D)`` raw canonical features (only entries under ``mask`` are read);
        ``mask`` ``(B, W, D)`` bool, the conditions the model sees; ``bps`` ``(B, N, 3)`` [m]; ``text``
        ``(B, text_dim)``; ``lengths`` ``(B,)`` valid frames (default W). ``inpaint``: False = the model's sample
        as is; True = every known entry inpainted at each step and returned exactly; a ``(B, W, D)`` bool array =
        those entries only (a subset of ``mask``). ``guidance``: guide the last steps
        (``padhoi.diffusion.guidance``; None = unguided). ``bf16``: the denoiser's forwards under bfloat16 autocast
        (opt-in; CPU AVX-512-BF16 / GPU; the sampler's state and update stay in the model's dtype, the x0 estimate is
        cast back to it), see benchmarks/bench_diffusion.py for its speed and deviation from float32.
        """
        known = np.asarray(known, np.float32)
        mask = np.asarray(mask, bool)
        b, w, d = known.shape
        if mask.shape != known.shape:
            raise ValueError(f"mask must match known {known.shape}; got {mask.shape}")
        if isinstance(inpaint, (bool, np.bool_)):
            hard = mask if inpaint else None
        else:
            hard = np.asarray(inpaint, bool)
            if hard.shape != mask.shape or (hard & ~mask).any():
                raise ValueError(f"inpaint mask must be a {mask.shape} subset of mask (only known entries)")
        if d != self.cfg.feature_dim:
            raise ValueError(
                f"features are {d}-d but the model expects {self.cfg.feature_dim} (model.use_contacts)"
            )
        dev, dt = self.device, self.dtype
        known_n = torch.as_tensor(np.where(mask, self.normalizer.normalize(known), 0.0), device=dev, dtype=dt)
        mask_t = torch.as_tensor(mask, device=dev)
        bps_t = torch.as_tensor(np.asarray(bps, np.float32), device=dev, dtype=dt)
        text_t = torch.as_tensor(np.asarray(text, np.float32), device=dev, dtype=dt)
        len_t = (
            None if lengths is None else torch.as_tensor(np.asarray(lengths), device=dev, dtype=torch.long)
        )

        def x0_model(x_t: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
            with torch.autocast(dev.type, dtype=torch.bfloat16, enabled=bf16):
                x0 = self.model(x_t, t, known_n, mask_t, bps_t, text_t, len_t)
            return x0.to(x_t.dtype)

        gen = torch.Generator(device="cpu").manual_seed(int(seed))
        hard_t = None if hard is None else torch.as_tensor(hard, device=dev)
        guide = None
        if guidance is not None:
            from padhoi.diffusion.guidance import guided_x0

            lens = torch.full((b,), w, device=dev) if len_t is None else len_t
            raw_known = torch.as_tensor(known, device=dev)
            terms = guidance.terms(raw_known, mask_t, lens, bps_t.float())
            guide = guided_x0(guidance.config, terms, self.normalizer, self.schedule)
        if method == "ddpm":
            out = ddpm_sample(x0_model, self.schedule, (b, w, d), known_n, hard_t, gen, dev, progress, guide)
        elif method == "ddim":
            out = ddim_sample(
                x0_model, self.schedule, (b, w, d), steps, eta, known_n, hard_t, gen, dev, progress, guide
            )
        else:
            raise ValueError(f"sampling method must be 'ddpm' or 'ddim'; got {method!r}")
        raw = self.normalizer.denormalize(out.float().cpu().numpy()).astype(np.float32)
        return raw if hard is None else np.where(hard, known, raw).astype(np.float32)
