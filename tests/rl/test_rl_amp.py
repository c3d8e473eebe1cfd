"""Discriminator, style reward, replay and reward relabelling."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from rl_fixtures import smooth_reference
from stable_baselines3 import PPO
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.logger import Logger

from padhoi.rl.amp import (
    AMPRewardCallback,
    AMPTrainer,
    RewardWeights,
    TransitionReplay,
    clip_transitions,
    style_reward_from_logits,
)


def test_style_reward_forms():
    logits = torch.tensor([-3.0, 0.0, 2.0, 40.0])
    d = torch.sigmoid(logits)
    bce = style_reward_from_logits(logits, "bce", clip=5.0)
    expect = torch.clamp(-torch.log(1 - d[:3]), 0, 5)
    assert torch.allclose(bce[:3], expect, atol=1e-5)
    assert bce[3] == pytest.approx(5.0)  # clipped
    ls = style_reward_from_logits(logits, "lsgan", clip=5.0)
    assert torch.allclose(ls, torch.clamp(1 - 0.25 * (logits - 1) ** 2, min=0))
    with pytest.raises(ValueError, match="objective"):
        style_reward_from_logits(logits, "wgan", 1.0)


def test_clip_transitions_pairs_consecutive_frames():
    clips = [np.arange(10, dtype=np.float32).reshape(5, 2), np.ones((1, 2), np.float32)]
    pairs = clip_transitions(clips)
    assert pairs.shape == (4, 4)
    np.testing.assert_array_equal(pairs[0], [0, 1, 2, 3])
    with pytest.raises(ValueError, match="feature size"):
        clip_transitions([np.zeros((3, 2)), np.zeros((3, 3))])


def test_replay_ring_wraps():
    r = TransitionReplay(5, 2)
    r.add(np.arange(8).reshape(4, 2))
    r.add(np.arange(8, 14).reshape(3, 2))
    assert r.size == 5
    assert set(r.data[:, 0].tolist()) == {2, 4, 6, 8, 10, 12} - {2}  # oldest row overwritten
    assert r.sample(16).shape == (16, 2)


def test_discriminator_separates_reference_from_random():
    ref = clip_transitions(smooth_reference(dim=6))
    rng = np.random.default_rng(1)
    policy = rng.uniform(-1, 1, (2000, 12)).astype(np.float32)  # random "policy": frames unrelated in time
    amp = AMPTrainer(ref, hidden=(64, 32), lr=1e-3, batch=256, seed=0)
    before = amp.accuracy(policy[:500])
    amp.replay.add(policy)
    amp.update(150)
    acc = amp.accuracy(policy[1000:1500], n_ref=500)
    gap = float(amp.style_reward(ref[:500]).mean() - amp.style_reward(policy[1500:]).mean())
    assert acc > 0.9 and acc > before
    assert gap > 0.15  # untrained D: gap ≈ 0
    assert amp.logits(ref[:500]).mean() > 0 > amp.logits(policy[1500:]).mean()


def _buffer(n_steps, n_envs, gamma=0.9, lam=0.8):
    import gymnasium as gym

    buf = RolloutBuffer(
        n_steps,
        gym.spaces.Box(-1, 1, (3,)),
        gym.spaces.Box(-1, 1, (2,)),
        "cpu",
        gamma=gamma,
        gae_lambda=lam,
        n_envs=n_envs,
    )
    rng = np.random.default_rng(0)
    for t in range(n_steps):
        buf.add(
            rng.standard_normal((n_envs, 3)).astype(np.float32),
            rng.standard_normal((n_envs, 2)).astype(np.float32),
            rng.standard_normal(n_envs).astype(np.float32),
            np.array([t == 0] * n_envs, np.float32),
            torch.as_tensor(rng.standard_normal(n_envs), dtype=torch.float32),
            torch.zeros(n_envs),
        )
    return buf


def test_relabel_math_keeps_bootstrap_and_recomputes_gae():
    n_steps, n_envs, f = 6, 3, 2
    buf = _buffer(n_steps, n_envs)
    rng = np.random.default_rng(3)
    env_rewards = buf.rewards.copy()
    bootstrap = np.zeros_like(env_rewards)
    bootstrap[4, 1] = 0.7  # SB3 adds γV(terminal) on a time-limit truncation
    buf.rewards += bootstrap
    amp_obs = rng.standard_normal((n_steps, n_envs, 2 * f)).astype(np.float32)
    task = rng.uniform(0, 1, (n_steps, n_envs)).astype(np.float32)
    power = rng.uniform(0, 100, (n_steps, n_envs)).astype(np.float32)
    trainer = AMPTrainer(rng.standard_normal((50, 2 * f)).astype(np.float32), hidden=(8,))
    cb = AMPRewardCallback(trainer, RewardWeights(0.3, 0.7, 1e-3))
    last_values = torch.as_tensor(rng.standard_normal(n_envs), dtype=torch.float32)
    dones = np.array([0, 1, 0], bool)
    cb.relabel(buf, env_rewards, amp_obs, task, power, last_values, dones)
    r_s = trainer.style_reward(amp_obs)
    expect = 0.3 * task + 0.7 * r_s - 1e-3 * power + bootstrap
    np.testing.assert_allclose(buf.rewards, expect, rtol=1e-5, atol=1e-6)
    # GAE by hand
    adv = np.zeros((n_steps, n_envs))
    last = np.zeros(n_envs)
    for t in reversed(range(n_steps)):
        if t == n_steps - 1:
            nonterm, nextv = 1.0 - dones.astype(float), last_values.numpy()
        else:
            nonterm, nextv = 1.0 - buf.episode_starts[t + 1], buf.values[t + 1]
        delta = buf.rewards[t] + 0.9 * nextv * nonterm - buf.values[t]
        last = delta + 0.9 * 0.8 * nonterm * last
        adv[t] = last
    np.testing.assert_allclose(buf.advantages, adv, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(buf.returns, adv + buf.values, rtol=1e-4, atol=1e-5)


def test_callback_relabels_inside_ppo(fake_env):
    ref = clip_transitions(smooth_reference(dim=4))
    trainer = AMPTrainer(ref, hidden=(16,), batch=32)
    weights = RewardWeights(0.5, 0.5, 0.0)

    class Check(AMPRewardCallback):
        def _on_rollout_end(self):
            task = np.stack(self._task)
            pairs = np.stack(self._amp)
            super()._on_rollout_end()
            # pairs are (s_t, s_{t+1}): the next pair's first half equals this pair's second half unless reset
            self.checked_pairs = pairs
            self.expected = 0.5 * task + 0.5 * trainer.style_reward(pairs)

    cb = Check(trainer, weights, disc_updates=2)
    model = PPO("MlpPolicy", fake_env, n_steps=8, batch_size=16, n_epochs=1, device="cpu", seed=0)
    model.set_logger(
        Logger(folder=None, output_formats=[])
    )  # SB3's default logger would create a /tmp/SB3-* folder
    before = trainer.updates
    model.learn(32, callback=cb)
    assert trainer.updates - before == 2 * (32 // (8 * fake_env.num_envs))
    pairs = cb.checked_pairs
    np.testing.assert_allclose(
        pairs[1:5, :, :4], pairs[0:4, :, 4:], atol=1e-6
    )  # horizon 10 > 8 steps: no reset
    assert trainer.replay.size == 32
    assert np.isfinite(cb.last.style_reward)


def test_trainer_rejects_bad_reference():
    with pytest.raises(ValueError, match="reference"):
        AMPTrainer(np.zeros((1, 4)))
