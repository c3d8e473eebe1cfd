"""Naturalness score: a discriminator trained on a task's *held-out* reference clips, never on any expert's motion.

The expert's own AMP discriminator is no judge of the expert (it was trained against it). This one sees only
held-out reference motion (positives: consecutive AMP feature pairs ``(a_t, a_{t+1})``, the layout of
``padhoi.sim.observations.amp_features``) against motion that is *not* a person's, made from the same clips:

* time-warped pairs ``(a_t, a_{t+k})``, k ∈ [3, 8]: too fast / jerky;
* noised pairs: both frames plus Gaussian noise of 0.5 × the per-feature std: implausible poses and velocities;
* mixed pairs ``(a_t of clip i, a_s of clip j)``: transitions that do not follow from each other.

``naturalness_score(expert transitions)`` = the mean probability the discriminator gives to "held-out reference";
the same discriminator (fixed seed and steps) scores every expert of the task, so the figures compare. Weak by
construction: it knows only what the held-out clips show and what the corruptions are not (e.g. a slow, smooth but
odd posture can still score high); read it beside the posture statistics.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from padhoi.rl.amp import AMPTrainer

NATURALNESS_STEPS = 4000
NATURALNESS_HIDDEN = (128, 64)


def corrupted_transitions(clips: Sequence[np.ndarray], n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 2F) non-human transitions from per-clip AMP features ``clips[i] (T_i, F)`` (module docstring), a third each."""
    clips = [np.asarray(c, np.float32) for c in clips if len(c) > 9]
    if not clips:
        raise ValueError("naturalness: need reference clips of at least 10 frames")
    std = np.concatenate(clips, 0).std(0) + 1e-6
    out = []
    for k in range(n):
        c = clips[int(rng.integers(len(clips)))]
        kind = k % 3
        if kind == 0:
            lag = int(rng.integers(3, 9))
            t = int(rng.integers(len(c) - lag))
            out.append(np.concatenate([c[t], c[t + lag]]))
        elif kind == 1:
            t = int(rng.integers(len(c) - 1))
            out.append(
                np.concatenate([c[t], c[t + 1]]) + 0.5 * np.tile(std, 2) * rng.standard_normal(2 * c.shape[1])
            )
        else:
            d = clips[int(rng.integers(len(clips)))]
            out.append(np.concatenate([c[int(rng.integers(len(c)))], d[int(rng.integers(len(d)))]]))
    return np.asarray(out, np.float32)


class NaturalnessJudge:
    """A discriminator fit once on ``held_out`` clips (list of ``(T, F)`` AMP features) vs their corruptions."""

    def __init__(self, held_out: Sequence[np.ndarray], steps: int = NATURALNESS_STEPS, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        torch.manual_seed(seed)
        pairs = np.concatenate([np.concatenate([c[:-1], c[1:]], 1) for c in held_out if len(c) > 1], 0)
        self.trainer = AMPTrainer(
            pairs,
            NATURALNESS_HIDDEN,
            "bce",
            lr=1e-3,
            grad_penalty=0.1,
            replay_size=len(pairs) * 3,
            batch=512,
            seed=seed,
        )
        self.trainer.replay.add(corrupted_transitions(held_out, len(pairs) * 3, rng))
        self.stats = self.trainer.update(steps)
        self.held_out_pairs = pairs

    @torch.no_grad()
    def score(self, transitions: np.ndarray) -> float:
        """Mean P(held-out reference) over ``transitions (M, 2F)`` (nan when empty)."""
        x = np.asarray(transitions, np.float32).reshape(-1, self.trainer.dim)
        if not len(x):
            return float("nan")
        return float(torch.sigmoid(torch.as_tensor(self.trainer.logits(x))).mean())


def held_out_reference(task: str, sim=None) -> tuple[list[np.ndarray], str]:
    """Per-clip AMP features of ``task``'s held-out reference clips and what they are (``Task.held_out_reference``):
    DeepMimic walk plus — carry: the held-out OMOMO clip (never trained on: a truly independent reference); sit: the
    authored sit_down/stand_up clips on the built-in fallback chairs (same authoring recipe as training: not
    independent); climb: the IK'd climbing mocap on the fallback platforms (not independent either)."""
    from padhoi.sim.configuration_sim import SimConfig
    from padhoi.sim.tasks import get_task

    return get_task(task).held_out_reference(sim or SimConfig())


_JUDGES: dict[str, tuple[NaturalnessJudge, str]] = {}


def judge_for(task: str) -> tuple[NaturalnessJudge, str]:
    """The task's judge (built once per process, seed 0: every expert of the task is scored by the same one) and what
    its held-out clips are."""
    if task not in _JUDGES:
        clips, what = held_out_reference(task)
        _JUDGES[task] = (NaturalnessJudge(clips), what)
    return _JUDGES[task]


__all__ = [
    "NATURALNESS_STEPS",
    "NaturalnessJudge",
    "corrupted_transitions",
    "held_out_reference",
    "judge_for",
]
