"""Train/sample match of the condition patterns (issue 8): every condition mask (and valid length) that
``generate_long_horizon`` hands the model must be one that the training loop also draws."""

import numpy as np
import pytest
import torch
from diffusion_fixtures import stand_in_denoiser_config, tiny_config

from padhoi.dataset.features import FEATURE_DIM, OBJ_XY, condition_mask
from padhoi.diffusion import train as train_mod
from padhoi.diffusion.configuration_diffusion import (
    DiffusionConfig,
    TrainConfig,
)
from padhoi.diffusion.long_horizon import LongHorizonPlan, generate_long_horizon
from padhoi.diffusion.train import train_diffusion, training_conditions

W, OVERLAP, FRAMES = 32, 4, 80  # fixed stride: starts 0, 28, 56; the last window has 24 valid frames


class RecordingSampler:
    """Stands in for HOISampler: records each window's (mask, length) and returns the known entries."""

    def __init__(self) -> None:
        self.cfg = stand_in_denoiser_config(W)
        self.seen: list[tuple[np.ndarray, int]] = []

    def sample(self, known, mask, bps, text, lengths, **kw):
        self.seen.append((mask[0].copy(), int(lengths[0])))
        return np.where(mask, known, 0.0).astype(np.float32)


def long_horizon_patterns(boundaries: str) -> list[tuple[np.ndarray, int]]:
    start = np.zeros(FEATURE_DIM, np.float32)
    start[84:216] = np.tile([1, 0, 0, 0, 1, 0], 22)  # identity 6D rotations
    plan = LongHorizonPlan(
        frames=FRAMES,
        start_frame=start,
        waypoint_frames=np.zeros(0, int),
        waypoint_xy=np.zeros((0, 2)),
        final_object_xyz=np.array([2.0, 0.0, 0.2]),
        texts=["a"],
        bps=np.zeros((4, 3)),
    )
    sampler = RecordingSampler()
    generate_long_horizon(
        sampler,
        lambda p: np.zeros((len(p), 384), np.float32),
        plan,
        overlap=OVERLAP,
        steps=2,
        boundaries=boundaries,
    )
    return sampler.seen


@pytest.mark.parametrize("boundaries, lengths", [("fixed", [32, 32, 24]), ("avoid_conditions", [32, 32, 32])])
def test_every_long_horizon_condition_pattern_is_drawn_in_training(boundaries, lengths):
    patterns = long_horizon_patterns(
        boundaries
    )  # avoid_conditions: starts 0, 25, 48 (see test_long_horizon_conditions)
    assert [n for _, n in patterns] == lengths
    first, middle, last = (m for m, _ in patterns)
    assert (
        not first[W - 1, 2] and not middle[W - 1, 2] and last[lengths[-1] - 1, 2]
    )  # object z only at the sequence's end
    n = 20_000
    base = torch.as_tensor(condition_mask(W, W, FEATURE_DIM))[None].repeat(n, 1, 1)
    tc = TrainConfig(overlap=OVERLAP)  # the default probabilities
    masks, lengths = training_conditions(base, torch.full((n,), W), tc, torch.Generator().manual_seed(0))
    flat = masks.reshape(n, -1)
    for k, (m, length) in enumerate(patterns):
        hits = ((flat == torch.as_tensor(m).reshape(1, -1)).all(1) & (lengths == length)).sum().item()
        assert hits > 0, (
            f"long-horizon window {k} (length {length}) has a condition pattern training never draws"
        )
    # the draw rates follow the configuration
    assert (lengths < W).float().mean().item() == pytest.approx(tc.short_window_prob, abs=0.02)
    assert masks[:, 1:OVERLAP].all(-1).all(-1).float().mean().item() == pytest.approx(
        tc.overlap_condition_prob, abs=0.02
    )
    no_z = ~masks[torch.arange(n), lengths - 1, 2]
    assert no_z.float().mean().item() == pytest.approx(tc.last_xy_only_prob, abs=0.02)
    xy_given = masks[torch.arange(n), lengths - 1][:, OBJ_XY].all(-1)
    assert xy_given[~no_z].all()  # z is never given without xy
    assert (~xy_given).float().mean().item() == pytest.approx(
        tc.last_xy_only_prob * tc.last_free_prob, abs=0.02
    )


def test_training_conditions_without_augmentation_keep_the_loader_mask():
    base = torch.as_tensor(condition_mask(W, 26, FEATURE_DIM))[None].repeat(8, 1, 1)
    tc = TrainConfig(
        overlap=OVERLAP, overlap_condition_prob=0.0, last_xy_only_prob=0.0, short_window_prob=0.0
    )
    masks, lengths = training_conditions(base, torch.full((8,), 26), tc)
    assert torch.equal(masks, base) and (lengths == 26).all()
    tc = TrainConfig(
        overlap=OVERLAP, overlap_condition_prob=0.0, last_xy_only_prob=0.0, short_window_prob=1.0
    )
    masks, lengths = training_conditions(base, torch.full((8,), 26), tc, torch.Generator().manual_seed(1))
    assert ((lengths >= OVERLAP + 2) & (lengths < 26)).all()
    for m, length in zip(masks, lengths.tolist(), strict=False):  # rebuilt for the shorter length
        assert torch.equal(m, torch.as_tensor(condition_mask(W, length, FEATURE_DIM)))


def test_train_loop_feeds_the_drawn_conditions_to_the_loss(
    tmp_path, synthetic_dataset, hash_text, monkeypatch
):
    seen = []
    real = train_mod.DenoiserLoss.__call__

    def spy(self, model, schedule, x0, mask, bps, text, lengths, generator=None):
        seen.append((mask.clone(), lengths.clone()))
        return real(self, model, schedule, x0, mask, bps, text, lengths, generator)

    monkeypatch.setattr(train_mod.DenoiserLoss, "__call__", spy)
    cfg = tiny_config(steps=12, overlap_condition_prob=0.5, last_xy_only_prob=0.5, short_window_prob=0.5)
    train_diffusion(cfg, synthetic_dataset, tmp_path / "m", hash_text)
    masks = torch.cat([m for m, _ in seen])
    lengths = torch.cat([n for _, n in seen])
    assert (
        ~torch.isin(lengths, torch.tensor([W, W - 6]))
    ).any()  # some windows cut short (fixture: 32 and 26)
    assert (lengths == W).any()
    overlapped = masks[:, 1:OVERLAP, :FEATURE_DIM].all(-1).all(-1)
    assert overlapped.any() and (~overlapped).any()
    z = masks[torch.arange(len(lengths)), lengths - 1, 2]
    assert z.any() and (~z).any()


def test_train_and_sampling_overlap_must_agree():
    with pytest.raises(ValueError, match="must equal sampling.overlap"):
        DiffusionConfig.model_validate({"train": {"overlap": 10}, "sampling": {"overlap": 5}})
    DiffusionConfig.model_validate(
        {"train": {"overlap": 10, "overlap_condition_prob": 0.0}, "sampling": {"overlap": 5}}
    )
