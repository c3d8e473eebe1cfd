"""Configs that train in seconds, shared by the tests (``from tiny_configs import tiny_train_config``), and the
synthetic AMP reference they train against (``synthetic_reference``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from padhoi.rl.configuration_rl import CurriculumStage, TaskTrainConfig
from padhoi.rl.training_reference import Reference

NEAR_THEN_FULL = (
    CurriculumStage(name="near", until_samples=64, start_distance=(0.5, 1.0), rsi_prob=0.5),
    CurriculumStage(name="full", until_samples=10**9),
)


def tiny_train_config(**overrides: Any) -> TaskTrainConfig:
    """An expert config of 16-unit networks, 2 envs × 16 steps per update, evaluating every 64 and checkpointing
    every 32 samples, a near → full curriculum; any field may be overridden."""
    base: dict[str, Any] = {
        "policy_hidden": (16,),
        "value_hidden": (16,),
        "disc_hidden": (16,),
        "n_envs": 2,
        "n_steps": 16,
        "batch_size": 32,
        "n_epochs": 1,
        "disc_updates": 2,
        "disc_batch": 32,
        "eval_every_samples": 64,
        "checkpoint_every_samples": 32,
        "train_eval_episodes": 2,
        "curriculum": NEAR_THEN_FULL,
    }
    return TaskTrainConfig(**{**base, **overrides})


def synthetic_reference() -> Reference:
    """A reference of 200 standard-normal AMP frames (184 features, seed 0): what a discriminator trains against
    in tests that need no real motion."""
    frames = np.random.default_rng(0).standard_normal((200, 184)).astype(np.float32)
    return Reference(frames, None, "synthetic test reference")
