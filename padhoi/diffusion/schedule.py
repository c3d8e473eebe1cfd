"""Cosine noise schedule, forward noising, and DDPM / DDIM samplers with hard inpainting.

Samplers work on normalised features ``(B, W, D)``. Optional hard inpainting: ``known`` holds values and ``mask``
(bool, same shape) the entries to inpaint; at every step the model's x0 estimate gets them substituted before the
posterior step, and the returned sample holds them exactly. Without ``mask`` the sample is the model's own (its
conditions reach it as inputs, ``padhoi.diffusion.sampling.HOISampler``). ``guide(x0, t, steps_left)`` (optional,
``padhoi.diffusion.guidance.guided_x0``) edits each step's x0 estimate before the update (then inpainting again).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch

from padhoi.diffusion.configuration_diffusion import ScheduleConfig
from padhoi.progress import progress_bar

X0Model = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]  # (x_t (B,W,D), t (B,)) -> x0_hat (B,W,D)


class CosineSchedule:
    """Nichol & Dhariwal cosine schedule: ᾱ(t) = cos²(((t/T)+s)/(1+s)·π/2) / ᾱ(0), β clipped."""

    def __init__(self, cfg: ScheduleConfig | None = None) -> None:
        cfg = cfg or ScheduleConfig()
        self.num_steps = T = cfg.num_steps
        steps = torch.arange(T + 1, dtype=torch.float64)
        f = torch.cos(((steps / T) + cfg.cosine_s) / (1 + cfg.cosine_s) * math.pi / 2) ** 2
        alpha_bar = f / f[0]
        betas = (1 - alpha_bar[1:] / alpha_bar[:-1]).clamp(max=cfg.max_beta)
        self.betas = betas  # (T,) float64, index t = 0..T-1
        self.alphas = 1 - betas
        self.alphas_cumprod = torch.cumprod(self.alphas, 0)
        self.alphas_cumprod_prev = torch.cat([torch.ones(1, dtype=torch.float64), self.alphas_cumprod[:-1]])
        self.posterior_variance = betas * (1 - self.alphas_cumprod_prev) / (1 - self.alphas_cumprod)
        self.posterior_coef_x0 = betas * self.alphas_cumprod_prev.sqrt() / (1 - self.alphas_cumprod)
        self.posterior_coef_xt = (
            (1 - self.alphas_cumprod_prev) * self.alphas.sqrt() / (1 - self.alphas_cumprod)
        )

    @staticmethod
    def _at(values: torch.Tensor, t: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
        return values.to(like.device)[t].to(like.dtype).view(-1, *([1] * (like.ndim - 1)))

    def q_sample(self, x0: torch.Tensor, t: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """x_t = √ᾱ_t x0 + √(1−ᾱ_t) ε for steps ``t (B,)``."""
        ab = self._at(self.alphas_cumprod, t, x0)
        return ab.sqrt() * x0 + (1 - ab).sqrt() * noise


def _inpaint(x: torch.Tensor, known: torch.Tensor | None, mask: torch.Tensor | None) -> torch.Tensor:
    if known is None or mask is None:
        return x
    return torch.where(mask, known.to(x.dtype), x)


Guide = Callable[
    [torch.Tensor, int, int], torch.Tensor
]  # (x0 estimate, timestep, steps left incl. this) -> x0


def _noise(shape: torch.Size, generator: torch.Generator | None, device: torch.device) -> torch.Tensor:
    return torch.randn(
        shape, generator=generator, device=generator.device if generator is not None else device
    ).to(device)


@torch.no_grad()
def ddpm_sample(
    model: X0Model,
    schedule: CosineSchedule,
    shape: tuple[int, ...],
    known: torch.Tensor | None = None,
    mask: torch.Tensor | None = None,
    generator: torch.Generator | None = None,
    device: torch.device | str = "cpu",
    progress: bool = False,
    guide: Guide | None = None,
) -> torch.Tensor:
    """Ancestral DDPM sampling over all T steps (posterior variance β̃_t). Returns ``(B, W, D)``."""
    device = torch.device(device)
    x = _noise(torch.Size(shape), generator, device)
    for i in progress_bar(range(schedule.num_steps - 1, -1, -1), enabled=progress, desc="ddpm", leave=False):
        t = torch.full((shape[0],), i, device=device, dtype=torch.long)
        x0 = _inpaint(model(x, t), known, mask)
        if guide is not None:
            x0 = _inpaint(guide(x0, i, i + 1), known, mask)
        mean = (
            schedule._at(schedule.posterior_coef_x0, t, x) * x0
            + schedule._at(schedule.posterior_coef_xt, t, x) * x
        )
        if i > 0:
            x = mean + schedule._at(schedule.posterior_variance, t, x).sqrt() * _noise(
                x.shape, generator, device
            )
        else:
            x = mean
    return _inpaint(x, known, mask)


def ddim_timesteps(num_steps: int, ddim_steps: int) -> list[int]:
    """Evenly spaced decreasing steps from T−1 to 0 (``ddim_steps`` of them, always ending at 0)."""
    if not 1 <= ddim_steps <= num_steps:
        raise ValueError(f"ddim_steps must be in [1, {num_steps}]; got {ddim_steps}")
    ts = torch.linspace(num_steps - 1, 0, ddim_steps).round().long().tolist()
    return sorted(set(ts), reverse=True)


@torch.no_grad()
def ddim_sample(
    model: X0Model,
    schedule: CosineSchedule,
    shape: tuple[int, ...],
    steps: int = 50,
    eta: float = 0.0,
    known: torch.Tensor | None = None,
    mask: torch.Tensor | None = None,
    generator: torch.Generator | None = None,
    device: torch.device | str = "cpu",
    progress: bool = False,
    guide: Guide | None = None,
) -> torch.Tensor:
    """DDIM sampling over ``steps`` steps; η = 0 is deterministic given x_T, η = 1 with all T steps
    reproduces DDPM's posterior exactly. Returns ``(B, W, D)``."""
    device = torch.device(device)
    ts = ddim_timesteps(schedule.num_steps, steps)
    x = _noise(torch.Size(shape), generator, device)
    ac = schedule.alphas_cumprod
    for k, i in enumerate(progress_bar(ts, enabled=progress, desc="ddim", leave=False)):
        t = torch.full((shape[0],), i, device=device, dtype=torch.long)
        x0 = _inpaint(model(x, t), known, mask)
        if guide is not None:
            x0 = _inpaint(guide(x0, i, len(ts) - k), known, mask)
        ab = ac[i]
        ab_prev = ac[ts[k + 1]] if k + 1 < len(ts) else torch.tensor(1.0, dtype=torch.float64)
        eps = (x - ab.sqrt().to(x.dtype) * x0) / (1 - ab).sqrt().to(x.dtype)
        sigma = eta * ((1 - ab_prev) / (1 - ab) * (1 - ab / ab_prev)).clamp(min=0).sqrt()
        dir_coef = (1 - ab_prev - sigma**2).clamp(min=0).sqrt()
        x = ab_prev.sqrt().to(x.dtype) * x0 + dir_coef.to(x.dtype) * eps
        if k + 1 < len(ts) and eta > 0:
            x = x + sigma.to(x.dtype) * _noise(x.shape, generator, device)
    return _inpaint(x, known, mask)
