import numpy as np
import pytest
import torch

from padhoi.diffusion.configuration_diffusion import DenoiserConfig, DiffusionConfig, ScheduleConfig
from padhoi.diffusion.modeling_diffusion import HOIDenoiser, count_parameters
from padhoi.diffusion.sampling import HOISampler, Normalizer
from padhoi.diffusion.schedule import CosineSchedule, ddim_sample, ddim_timesteps, ddpm_sample


def test_cosine_schedule_properties():
    s = CosineSchedule(ScheduleConfig(num_steps=1000))
    ac = s.alphas_cumprod
    assert ac.shape == (1000,)
    assert torch.all(ac[1:] < ac[:-1])  # strictly decreasing
    assert 0.99 < ac[0] <= 1.0 and ac[-1] < 1e-4
    assert torch.all(s.betas > 0) and torch.all(s.betas <= 0.999)

    # cosine formula at the midpoint: ᾱ(T/2) = cos²((0.5+s)/(1+s)·π/2)/cos²(s/(1+s)·π/2)
    def f(t):
        return np.cos((t + 0.008) / 1.008 * np.pi / 2) ** 2

    assert float(ac[499]) == pytest.approx(f(0.5) / f(0.0), rel=1e-9)
    assert torch.all(s.posterior_variance[1:] <= s.betas[1:] + 1e-12)


def test_q_sample_endpoints():
    s = CosineSchedule(ScheduleConfig(num_steps=100))
    x0 = torch.ones(2, 3, 4)
    noise = torch.zeros_like(x0)
    xt = s.q_sample(x0, torch.tensor([0, 99]), noise)
    assert xt[0].mean().item() == pytest.approx(float(s.alphas_cumprod[0].sqrt()), rel=1e-6)
    assert xt[1].abs().max().item() < 0.02


def test_ddim_eta1_full_steps_equals_ddpm():
    s = CosineSchedule(ScheduleConfig(num_steps=100))
    target = torch.linspace(-1, 1, 2 * 5 * 3).view(2, 5, 3).double()

    def model(x, t):  # a deterministic denoiser that depends on x_t
        return 0.5 * target + 0.1 * torch.tanh(x)

    a = ddpm_sample(model, s, (2, 5, 3), generator=torch.Generator().manual_seed(3))
    b = ddim_sample(model, s, (2, 5, 3), steps=100, eta=1.0, generator=torch.Generator().manual_seed(3))
    torch.testing.assert_close(a, b, atol=1e-4, rtol=1e-4)


def test_ddim_eta0_oracle_returns_x0_and_is_deterministic():
    s = CosineSchedule(ScheduleConfig(num_steps=1000))
    target = torch.randn(3, 6, 4)
    out = ddim_sample(lambda x, t: target, s, (3, 6, 4), steps=50, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(out, target, atol=1e-5, rtol=1e-5)
    assert ddim_timesteps(1000, 50)[0] == 999 and ddim_timesteps(1000, 50)[-1] == 0
    assert len(ddim_timesteps(1000, 1000)) == 1000


def test_inpainting_keeps_known_entries_exactly():
    s = CosineSchedule(ScheduleConfig(num_steps=20))
    known = torch.randn(2, 7, 5)
    mask = torch.rand(2, 7, 5) > 0.6
    for out in (
        ddpm_sample(lambda x, t: x * 0.3, s, (2, 7, 5), known, mask, torch.Generator().manual_seed(1)),
        ddim_sample(
            lambda x, t: x * 0.3, s, (2, 7, 5), 5, 0.0, known, mask, torch.Generator().manual_seed(1)
        ),
    ):
        assert torch.equal(out[mask], known[mask])
        assert not torch.equal(out[~mask], known[~mask])


def _small_cfg(**kw):
    base = dict(
        window=120, d_model=64, num_layers=2, num_heads=2, head_dim=32, ff_dim=128, bps_hidden=64, bps_dim=32
    )
    base.update(kw)
    return DenoiserConfig(**base)


@pytest.mark.parametrize("contacts", [False, True])
def test_model_output_shapes_smoke_size(contacts):
    cfg = _small_cfg(use_contacts=contacts)
    model = HOIDenoiser(cfg)
    d = cfg.feature_dim
    x = torch.randn(3, 120, d)
    out = model(
        x,
        torch.tensor([0, 5, 99]),
        x,
        torch.rand(3, 120, d) > 0.5,
        torch.randn(3, 1024, 3),
        torch.randn(3, 384),
        torch.tensor([120, 60, 1]),
    )
    assert out.shape == (3, 120, d) and torch.isfinite(out).all()


def test_padding_frames_do_not_change_valid_outputs():
    cfg = _small_cfg(dropout=0.0)
    model = HOIDenoiser(cfg).eval()
    x = torch.randn(1, 120, 216)
    args = dict(
        t=torch.tensor([10]),
        mask=torch.zeros(1, 120, 216, dtype=torch.bool),
        bps=torch.randn(1, 1024, 3),
        text=torch.randn(1, 384),
        lengths=torch.tensor([50]),
    )
    a = model(x, cond=x, **args)
    x2 = x.clone()
    x2[:, 50:] = 100.0
    b = model(x2, cond=x2, **args)
    torch.testing.assert_close(a[:, :50], b[:, :50], atol=1e-5, rtol=1e-5)


def test_paper_size_constructs_with_expected_structure():
    cfg = DiffusionConfig().model  # paper defaults
    assert (cfg.d_model, cfg.num_layers, cfg.num_heads, cfg.head_dim) == (512, 4, 4, 256)
    model = HOIDenoiser(cfg)
    n = count_parameters(model)
    bps = model.bps.net
    assert (bps[0].in_features, bps[0].out_features, bps[2].out_features) == (3072, 512, 256)
    assert model.layers[0].attn.qkv.out_features == 3 * 4 * 256
    assert model.text_proj.out_features == 512
    # BPS MLP alone: 3072*512+512 + 512*256+256
    assert sum(p.numel() for p in model.bps.parameters()) == 3072 * 512 + 512 + 512 * 256 + 256
    assert 8e6 < n < 20e6


def test_sampler_known_entries_exact_in_raw_units():
    cfg = _small_cfg(window=16)
    model = HOIDenoiser(cfg)
    norm = Normalizer(np.random.rand(216), np.random.rand(216) + 0.1)
    sampler = HOISampler(model, norm, ScheduleConfig(num_steps=10))
    known = np.random.randn(2, 16, 216).astype(np.float32)
    mask = np.zeros_like(known, bool)
    mask[:, 0] = True
    mask[:, -1, :3] = True
    out1 = sampler.sample(
        known, mask, np.random.randn(2, 1024, 3), np.random.randn(2, 384), steps=3, seed=7, inpaint=True
    )
    out2 = sampler.sample(
        known,
        mask,
        np.random.randn(2, 1024, 3) * 0 + out1[:, :1, :3].mean(),
        np.random.randn(2, 384),
        steps=3,
        seed=7,
        inpaint=True,
    )
    assert np.array_equal(out1[mask], known[mask])
    assert np.array_equal(out2[mask], known[mask])
    free = sampler.sample(known, mask, np.zeros((2, 1024, 3)), np.zeros((2, 384)), steps=3, seed=7)
    assert not np.allclose(free[mask], known[mask])  # not inpainted: the model's own values
    first = np.zeros_like(mask)
    first[:, 0] = True  # inpaint frame 0 only: the end condition stays the model's
    part = sampler.sample(
        known, mask, np.zeros((2, 1024, 3)), np.zeros((2, 384)), steps=3, seed=7, inpaint=first
    )
    assert np.array_equal(part[first], known[first]) and not np.allclose(part[:, -1, :3], known[:, -1, :3])
    with pytest.raises(ValueError, match="subset of mask"):
        sampler.sample(known, mask, np.zeros((2, 1024, 3)), np.zeros((2, 384)), steps=3, inpaint=~mask)
    out3 = sampler.sample(known, mask, np.zeros((2, 1024, 3)), np.zeros((2, 384)), steps=3, seed=7)
    out4 = sampler.sample(known, mask, np.zeros((2, 1024, 3)), np.zeros((2, 384)), steps=3, seed=7)
    assert np.array_equal(out3, out4)  # seeded
    with pytest.raises(ValueError, match="ddpm"):
        sampler.sample(known, mask, np.zeros((2, 1024, 3)), np.zeros((2, 384)), method="euler")


def test_config_validation_messages():
    with pytest.raises(ValueError, match="ddim_steps"):
        DiffusionConfig.model_validate({"schedule": {"num_steps": 10}, "sampling": {"ddim_steps": 50}})
    with pytest.raises(ValueError, match="text_dim"):  # an explicit size that does not fit the encoder
        DiffusionConfig.model_validate({"text": {"kind": "clip"}, "model": {"text_dim": 384}})
    assert (
        DiffusionConfig.model_validate({"text": {"kind": "clip"}}).model.text_dim == 512
    )  # unset: follows it
