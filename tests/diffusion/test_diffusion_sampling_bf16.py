"""HOISampler.sample(bf16=True): bfloat16 autocast forwards, float32 sampler state (issue 21)."""

import numpy as np
import torch

from padhoi.diffusion.configuration_diffusion import DenoiserConfig, ScheduleConfig
from padhoi.diffusion.modeling_diffusion import HOIDenoiser
from padhoi.diffusion.sampling import HOISampler, Normalizer


def _sampler() -> HOISampler:
    torch.manual_seed(0)
    cfg = DenoiserConfig(
        window=16,
        d_model=32,
        num_layers=1,
        num_heads=2,
        head_dim=16,
        ff_dim=64,
        bps_points=8,
        bps_hidden=16,
        bps_dim=8,
        text_dim=12,
        dropout=0.0,
    )
    return HOISampler(HOIDenoiser(cfg), Normalizer(np.zeros(216), np.ones(216)), ScheduleConfig(num_steps=50))


def test_bf16_sampling_is_float32_out_close_to_fp32_and_keeps_inpainted_entries_exact():
    s = _sampler()
    rng = np.random.default_rng(0)
    known = rng.normal(size=(3, 16, 216)).astype(np.float32)
    mask = np.zeros_like(known, bool)
    mask[:, 0] = True
    args = (known, mask, rng.normal(size=(3, 8, 3)), rng.normal(size=(3, 12)))
    fp32 = s.sample(*args, steps=5, seed=1, inpaint=True)
    bf16 = s.sample(*args, steps=5, seed=1, inpaint=True, bf16=True)
    assert bf16.dtype == np.float32 and bf16.shape == fp32.shape
    assert np.isfinite(bf16).all()
    np.testing.assert_array_equal(bf16[mask], known[mask])  # inpainted entries returned exactly
    dev = float(np.abs(bf16 - fp32).max())
    assert 0 < dev < 0.25  # bf16 rounding of the forwards only (unit-variance noise, 5 steps)
    again = s.sample(*args, steps=5, seed=1, inpaint=True)
    np.testing.assert_array_equal(again, fp32)  # the flag leaves the default path untouched
