"""Naturalness judge: held-out reference vs its corruptions, scoring unseen motion."""

import numpy as np

from padhoi.rl.naturalness import NaturalnessJudge, corrupted_transitions


def _smooth_clips(n=6, t=80, f=6, seed=0):
    rng = np.random.default_rng(seed)
    time = np.arange(t)[:, None] / 30.0
    return [
        np.sin(2 * np.pi * rng.uniform(0.3, 0.8, f) * time + rng.uniform(0, 6, f)).astype(np.float32)
        for _ in range(n)
    ]


def test_corruptions_are_well_formed():
    clips = _smooth_clips()
    x = corrupted_transitions(clips, 30, np.random.default_rng(0))
    assert x.shape == (30, 12) and np.isfinite(x).all()


def test_judge_prefers_unseen_smooth_motion_over_jerky_and_noisy_motion():
    judge = NaturalnessJudge(_smooth_clips(seed=0), steps=600)
    unseen = _smooth_clips(n=3, seed=1)  # same kind of motion, other clips
    smooth = np.concatenate([np.concatenate([c[:-1], c[1:]], 1) for c in unseen])
    jerky = np.concatenate([np.concatenate([c[:-6], c[6:]], 1) for c in unseen])
    noisy = smooth + np.random.default_rng(2).normal(0, 0.5, smooth.shape).astype(np.float32)
    s, j, n = judge.score(smooth), judge.score(jerky), judge.score(noisy)
    assert s > j and s > n and s > 0.5 > n
    assert np.isnan(judge.score(np.zeros((0, 12), np.float32)))
