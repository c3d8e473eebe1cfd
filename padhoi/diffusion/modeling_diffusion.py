"""CHOIS-style geometry-aware HOI denoiser (docs/paper.md#denoiser).

Per frame the input token is ``[x_t (D), condition values (D, zero where unknown), condition mask
(D), BPS feature (bps_dim)]`` → Linear → ``d_model``, plus a sinusoidal frame position. One extra
token carries the diffusion step (sinusoidal embedding → MLP) plus the projected text embedding.
A transformer encoder with full self-attention (``num_heads`` heads of size ``head_dim`` for keys
and values) maps the tokens; a linear head predicts clean ``x0`` (normalised features) per frame.
All tensors are in the window's canonical frame and in normalised feature units.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from padhoi.diffusion.configuration_diffusion import DenoiserConfig


def sinusoidal_embedding(positions: torch.Tensor, dim: int, max_period: float = 10_000.0) -> torch.Tensor:
    """Sinusoidal embedding of integer/float positions ``(...)`` → ``(..., dim)``."""
    half = dim // 2
    freqs = torch.exp(
        -math.log(max_period) * torch.arange(half, device=positions.device, dtype=torch.float32) / half
    )
    args = positions.float()[..., None] * freqs
    emb = torch.cat([torch.cos(args), torch.sin(args)], -1)
    if dim % 2:
        emb = F.pad(emb, (0, 1))
    return emb


class BPSEncoder(nn.Module):
    """Object BPS deltas ``(B, N, 3)`` [m] → ``(B, bps_dim)`` (paper: 3072→512→256)."""

    def __init__(self, points: int, hidden: int, out: int) -> None:
        super().__init__()
        self.points = points
        self.net = nn.Sequential(nn.Linear(3 * points, hidden), nn.GELU(), nn.Linear(hidden, out))

    def forward(self, bps: torch.Tensor) -> torch.Tensor:
        if bps.shape[-2:] != (self.points, 3):
            raise ValueError(f"bps must be (B, {self.points}, 3) deltas in metres; got {tuple(bps.shape)}")
        return self.net(bps.flatten(-2))


class MultiHeadSelfAttention(nn.Module):
    """Full self-attention with per-head key/value size ``head_dim`` (independent of ``d_model``)."""

    def __init__(self, d_model: int, num_heads: int, head_dim: int, dropout: float) -> None:
        super().__init__()
        self.num_heads, self.head_dim = num_heads, head_dim
        self.qkv = nn.Linear(d_model, 3 * num_heads * head_dim)
        self.out = nn.Linear(num_heads * head_dim, d_model)
        self.dropout = dropout

    def forward(self, x: torch.Tensor, key_padding: torch.Tensor | None) -> torch.Tensor:
        b, n, _ = x.shape
        q, k, v = self.qkv(x).view(b, n, 3, self.num_heads, self.head_dim).permute(2, 0, 3, 1, 4)
        attn_mask = None
        if key_padding is not None:  # True = padded → not attended
            attn_mask = (~key_padding)[:, None, None, :]
        y = F.scaled_dot_product_attention(
            q, k, v, attn_mask=attn_mask, dropout_p=self.dropout if self.training else 0.0
        )
        return self.out(y.transpose(1, 2).reshape(b, n, self.num_heads * self.head_dim))


class EncoderLayer(nn.Module):
    """Pre-norm transformer block."""

    def __init__(self, cfg: DenoiserConfig) -> None:
        super().__init__()
        self.norm1 = nn.LayerNorm(cfg.d_model)
        self.attn = MultiHeadSelfAttention(cfg.d_model, cfg.num_heads, cfg.head_dim, cfg.dropout)
        self.norm2 = nn.LayerNorm(cfg.d_model)
        self.ff = nn.Sequential(
            nn.Linear(cfg.d_model, cfg.ff_dim),
            nn.GELU(),
            nn.Dropout(cfg.dropout),
            nn.Linear(cfg.ff_dim, cfg.d_model),
        )
        self.drop = nn.Dropout(cfg.dropout)

    def forward(self, x: torch.Tensor, key_padding: torch.Tensor | None) -> torch.Tensor:
        x = x + self.drop(self.attn(self.norm1(x), key_padding))
        return x + self.drop(self.ff(self.norm2(x)))


class HOIDenoiser(nn.Module):
    """x0-predicting denoiser: ``forward(x_t, t, cond, mask, bps, text) -> x0_hat`` all ``(B, W, D)``.

    ``x_t``/``cond``: ``(B, W, D)`` normalised features (``cond`` zero where ``mask`` is False);
    ``mask`` ``(B, W, D)`` bool/float; ``t`` ``(B,)`` int steps; ``bps`` ``(B, N, 3)`` deltas [m];
    ``text`` ``(B, text_dim)``; ``lengths`` ``(B,)`` valid frames (padding is masked out of attention).
    """

    def __init__(self, cfg: DenoiserConfig) -> None:
        super().__init__()
        self.cfg = cfg
        d, feat = cfg.d_model, cfg.feature_dim
        self.bps = BPSEncoder(cfg.bps_points, cfg.bps_hidden, cfg.bps_dim)
        self.input = nn.Linear(3 * feat + cfg.bps_dim, d)
        self.time_mlp = nn.Sequential(nn.Linear(d, 4 * d), nn.SiLU(), nn.Linear(4 * d, d))
        self.text_proj = nn.Linear(cfg.text_dim, d)
        self.layers = nn.ModuleList([EncoderLayer(cfg) for _ in range(cfg.num_layers)])
        self.norm = nn.LayerNorm(d)
        self.head = nn.Linear(d, feat)
        self.register_buffer(
            "frame_pos", sinusoidal_embedding(torch.arange(cfg.window + 1), d), persistent=False
        )

    def forward(
        self,
        x_t: torch.Tensor,
        t: torch.Tensor,
        cond: torch.Tensor,
        mask: torch.Tensor,
        bps: torch.Tensor,
        text: torch.Tensor,
        lengths: torch.Tensor | None = None,
    ) -> torch.Tensor:
        b, w, feat = x_t.shape
        if feat != self.cfg.feature_dim or w > self.cfg.window:
            raise ValueError(
                f"x_t must be (B, <= {self.cfg.window}, {self.cfg.feature_dim}); got {tuple(x_t.shape)}"
            )
        if text.shape != (b, self.cfg.text_dim):
            raise ValueError(
                f"text must be (B, {self.cfg.text_dim}) embeddings; got {tuple(text.shape)} — "
                "check model.text_dim against the text encoder"
            )
        m = mask.to(x_t.dtype)
        obj = self.bps(bps.to(x_t.dtype))[:, None, :].expand(b, w, -1)
        frames = self.input(torch.cat([x_t, cond * m, m, obj], -1)) + self.frame_pos[1 : w + 1]
        step = self.time_mlp(sinusoidal_embedding(t, self.cfg.d_model).to(x_t.dtype)) + self.text_proj(
            text.to(x_t.dtype)
        )
        tokens = torch.cat([(step + self.frame_pos[0])[:, None, :], frames], 1)
        key_padding = None
        if lengths is not None:
            idx = torch.arange(w, device=x_t.device)[None, :]
            pad = idx >= lengths.to(x_t.device)[:, None]
            key_padding = torch.cat([torch.zeros(b, 1, dtype=torch.bool, device=x_t.device), pad], 1)
        for layer in self.layers:
            tokens = layer(tokens, key_padding)
        return self.head(self.norm(tokens[:, 1:]))


def count_parameters(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
