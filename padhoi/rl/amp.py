"""Adversarial motion prior: discriminator D(s_t, s_{t+1}), reference/replay transition sets, and the
SB3 callback that relabels PPO rollouts with the combined reward ``w_G r_G + w_S r_S - c·power``.

Transition features are pairs of the simulator's per-frame AMP features
(``padhoi.sim.observations.amp_features``, F-d, heading frame), concatenated to ``(2F,)``.

Objective (``objective="bce"``, default): D is a logistic classifier, reference = 1, policy = 0,
BCE loss + ``grad_penalty/2 · E_ref‖∇_x logit‖²`` + a small L2 on the output layer's weights.
The style reward is the paper's ``r_S = -log(1 - D) = softplus(logit)``, clipped to
``[0, style_reward_clip]`` (unbounded otherwise when D is confident). ``objective="lsgan"`` is AMP's
least-squares form (targets ±1, ``r_S = max(0, 1 - 0.25 (d - 1)^2)``, bounded in [0, 1]) for
comparison. We default to BCE because PAD-HOI (docs/paper.md#expert-reward) states r_S = −log(1 − D); with the
gradient penalty and the clip it trained as stably as LSGAN in our short runs.

Integration with SB3 (no fork): :class:`AMPRewardCallback`, a ``BaseCallback``. It records per-step
AMP transitions and task rewards from ``infos`` in ``_on_step``; in ``_on_rollout_end`` it scores the
rollout with D, writes the combined reward into ``model.rollout_buffer.rewards`` (keeping SB3's
timeout bootstrap term ``γ V(s_T)``), recomputes returns/advantages with
``rollout_buffer.compute_returns_and_advantage(last_values, dones)`` from the callback's locals,
then updates D. A callback (rather than a ``VecEnvWrapper`` relabelling per step) scores a whole
rollout in one batched forward, updates D once per rollout as in AMP, and keeps the env's own
reward untouched for monitoring (VecMonitor episode returns stay task returns).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from stable_baselines3.common.callbacks import BaseCallback
from torch import nn

AMP_INFO_KEY = (
    "amp_obs"  # infos[i][AMP_INFO_KEY] = (F,) AMP features of the frame after the step (or a (2F,) pair)
)
TERMINAL_AMP_KEY = (
    "terminal_amp_obs"  # at episode end: the terminal frame's features (amp_obs may be the reset frame)
)
LAST_AMP_ATTR = "last_amp_obs"  # VecEnv attribute (N, F): features of the current (post-reset) frames
TASK_REWARD_KEY = "task_reward"
POWER_KEY = "power"


# --------------------------------------------------------------------------- datasets
def clip_transitions(clips: Sequence[np.ndarray]) -> np.ndarray:
    """List of per-clip frame features ``(T_k, F)`` → ``(Σ(T_k-1), 2F)`` consecutive-frame pairs."""
    pairs = []
    for k, c in enumerate(clips):
        c = np.asarray(c, np.float32)
        if c.ndim != 2:
            raise ValueError(f"reference clip {k}: expected (T, F) AMP features, got shape {c.shape}")
        if len(c) >= 2:
            pairs.append(np.concatenate([c[:-1], c[1:]], axis=1))
    if not pairs:
        raise ValueError("reference clips hold no transition (every clip has < 2 frames)")
    dims = {p.shape[1] for p in pairs}
    if len(dims) != 1:
        raise ValueError(f"reference clips disagree on the feature size: {sorted(d // 2 for d in dims)}")
    return np.concatenate(pairs, 0)


class TransitionReplay:
    """Ring buffer of policy transitions ``(2F,)`` for the discriminator (numpy, float32)."""

    def __init__(self, capacity: int, dim: int, seed: int = 0) -> None:
        if capacity < 1 or dim < 1:
            raise ValueError(f"TransitionReplay needs capacity >= 1 and dim >= 1, got {capacity}, {dim}")
        self.data = np.zeros((capacity, dim), np.float32)
        self.capacity, self.size, self.pos = capacity, 0, 0
        self.rng = np.random.default_rng(seed)

    def add(self, x: np.ndarray) -> None:
        x = np.asarray(x, np.float32).reshape(-1, self.data.shape[1])
        if len(x) >= self.capacity:
            self.data[:] = x[-self.capacity :]
            self.size, self.pos = self.capacity, 0
            return
        end = self.pos + len(x)
        if end <= self.capacity:
            self.data[self.pos : end] = x
        else:
            cut = self.capacity - self.pos
            self.data[self.pos :] = x[:cut]
            self.data[: end - self.capacity] = x[cut:]
        self.pos = end % self.capacity
        self.size = min(self.capacity, self.size + len(x))

    def sample(self, n: int) -> np.ndarray:
        if self.size == 0:
            raise RuntimeError("TransitionReplay.sample on an empty replay; add policy transitions first")
        return self.data[self.rng.integers(0, self.size, n)]


# --------------------------------------------------------------------------- discriminator
def _mlp(sizes: Sequence[int], act: type[nn.Module] = nn.ReLU) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in itertools.pairwise(sizes):
        layers += [nn.Linear(a, b), act()]
    return nn.Sequential(*layers)


class AMPDiscriminator(nn.Module):
    """MLP D on normalised transitions ``(B, 2F)`` → logits ``(B,)``.

    Input normalisation (mean/std buffers) is fitted once on the reference transitions and clipped
    to ±10 σ; it is saved with the weights.
    """

    def __init__(self, in_dim: int, hidden: Sequence[int] = (256, 128)) -> None:
        super().__init__()
        if in_dim < 2 or in_dim % 2:
            raise ValueError(f"AMPDiscriminator.in_dim must be an even 2F >= 2, got {in_dim}")
        self.in_dim = int(in_dim)
        self.hidden = tuple(int(h) for h in hidden)
        self.trunk = _mlp((in_dim, *self.hidden))
        self.head = nn.Linear(self.hidden[-1] if self.hidden else in_dim, 1)
        self.register_buffer("mean", torch.zeros(in_dim))
        self.register_buffer("std", torch.ones(in_dim))

    def fit_normaliser(self, x: np.ndarray) -> None:
        x = torch.as_tensor(np.asarray(x, np.float32))
        self.mean.copy_(x.mean(0))
        self.std.copy_(x.std(0).clamp_min(1e-2))

    def normalise(self, x: torch.Tensor) -> torch.Tensor:
        return ((x - self.mean) / self.std).clamp(-10.0, 10.0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Logits ``(B,)`` from raw transitions ``(B, 2F)``."""
        return self.head(self.trunk(self.normalise(x))).squeeze(-1)


def style_reward_from_logits(logits: torch.Tensor, objective: str, clip: float) -> torch.Tensor:
    """r_S per transition: bce → clamp(-log(1 - σ(l)), 0, clip) = clamp(softplus(l)); lsgan → max(0, 1 - ¼(d-1)²)."""
    if objective == "bce":
        return F.softplus(logits).clamp(0.0, clip)
    if objective == "lsgan":
        return (1.0 - 0.25 * (logits - 1.0) ** 2).clamp_min(0.0)
    raise ValueError(f"objective must be 'bce' or 'lsgan', got {objective!r}")


def combined_reward(
    task_reward: np.ndarray,
    style_reward: np.ndarray,
    power: np.ndarray,
    w_goal: float,
    w_style: float,
    power_coef: float,
) -> np.ndarray:
    """r = w_G r_G + w_S r_S − c·power (all arrays broadcast, e.g. ``(n_steps, n_envs)``)."""
    return (
        w_goal * np.asarray(task_reward) + w_style * np.asarray(style_reward) - power_coef * np.asarray(power)
    ).astype(np.float32)


@dataclass
class DiscriminatorStats:
    loss: float = 0.0
    grad_penalty: float = 0.0
    ref_logit: float = 0.0
    policy_logit: float = 0.0
    accuracy: float = 0.0


class AMPTrainer:
    """Owns D, its optimiser, the reference set and the policy replay; scores and updates."""

    def __init__(
        self,
        reference: np.ndarray,
        hidden: Sequence[int] = (256, 128),
        objective: str = "bce",
        lr: float = 1e-4,
        grad_penalty: float = 5.0,
        logit_reg: float = 0.01,
        reward_clip: float = 5.0,
        replay_size: int = 200_000,
        batch: int = 512,
        device: str = "cpu",
        seed: int = 0,
    ) -> None:
        reference = np.asarray(reference, np.float32)
        if reference.ndim != 2 or len(reference) < 2:
            raise ValueError(f"AMP reference transitions must be (M >= 2, 2F), got {reference.shape}")
        if objective not in ("bce", "lsgan"):
            raise ValueError(f"objective must be 'bce' or 'lsgan', got {objective!r}")
        self.device = torch.device(device)
        self.objective, self.grad_penalty, self.logit_reg, self.reward_clip = (
            objective,
            grad_penalty,
            logit_reg,
            reward_clip,
        )
        self.batch = int(batch)
        self.reference = torch.as_tensor(reference, device=self.device)
        self.disc = AMPDiscriminator(reference.shape[1], hidden).to(self.device)
        self.disc.fit_normaliser(reference)
        self.optimizer = torch.optim.Adam(self.disc.parameters(), lr=lr)
        self.replay = TransitionReplay(replay_size, reference.shape[1], seed)
        self.gen = torch.Generator().manual_seed(seed)
        self.updates = 0

    @property
    def dim(self) -> int:
        return int(self.reference.shape[1])

    @torch.no_grad()
    def style_reward(self, transitions: np.ndarray) -> np.ndarray:
        """``(..., 2F)`` → ``(...)`` r_S (float32)."""
        x = np.asarray(transitions, np.float32)
        flat = torch.as_tensor(x.reshape(-1, self.dim), device=self.device)
        r = style_reward_from_logits(self.disc(flat), self.objective, self.reward_clip)
        return r.cpu().numpy().reshape(x.shape[:-1])

    @torch.no_grad()
    def logits(self, transitions: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(np.asarray(transitions, np.float32).reshape(-1, self.dim), device=self.device)
        return self.disc(x).cpu().numpy()

    def _loss(self, ref: torch.Tensor, pol: torch.Tensor) -> tuple[torch.Tensor, DiscriminatorStats]:
        ref = ref.clone().requires_grad_(True)
        l_ref, l_pol = self.disc(ref), self.disc(pol)
        if self.objective == "bce":
            loss = F.binary_cross_entropy_with_logits(
                l_ref, torch.ones_like(l_ref)
            ) + F.binary_cross_entropy_with_logits(l_pol, torch.zeros_like(l_pol))
            thresh = 0.0
        else:
            loss = 0.5 * (((l_ref - 1) ** 2).mean() + ((l_pol + 1) ** 2).mean())
            thresh = 0.0
        (grad,) = torch.autograd.grad(l_ref.sum(), ref, create_graph=True)
        gp = (grad**2).sum(-1).mean()
        total = loss + 0.5 * self.grad_penalty * gp + self.logit_reg * (self.disc.head.weight**2).sum()
        acc = 0.5 * ((l_ref > thresh).float().mean() + (l_pol < thresh).float().mean())
        return total, DiscriminatorStats(
            float(loss.detach()),
            float(gp.detach()),
            float(l_ref.detach().mean()),
            float(l_pol.detach().mean()),
            float(acc),
        )

    def update(self, steps: int) -> DiscriminatorStats:
        """``steps`` Adam steps on minibatches of ``batch/2`` reference + ``batch/2`` replayed policy transitions."""
        stats = DiscriminatorStats()
        if steps <= 0 or self.replay.size == 0:
            return stats
        half = max(1, self.batch // 2)
        acc: list[DiscriminatorStats] = []
        for _ in range(steps):
            idx = torch.randint(0, len(self.reference), (half,), generator=self.gen).to(self.device)
            ref = self.reference[idx]
            pol = torch.as_tensor(self.replay.sample(half), device=self.device)
            loss, s = self._loss(ref, pol)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            acc.append(s)
            self.updates += 1
        return DiscriminatorStats(
            *(
                float(np.mean([getattr(s, f) for s in acc]))
                for f in ("loss", "grad_penalty", "ref_logit", "policy_logit", "accuracy")
            )
        )

    @torch.no_grad()
    def accuracy(self, policy: np.ndarray, n_ref: int | None = None) -> float:
        """Balanced accuracy of D (logit > 0 = reference) on ``policy`` vs. (a sample of) the reference set."""
        n = len(policy) if n_ref is None else n_ref
        idx = torch.randint(0, len(self.reference), (n,), generator=self.gen).to(self.device)
        l_ref = self.disc(self.reference[idx])
        l_pol = self.disc(torch.as_tensor(np.asarray(policy, np.float32), device=self.device))
        return float(0.5 * ((l_ref > 0).float().mean() + (l_pol < 0).float().mean()))

    def save_scorer(self, path: Any) -> None:
        """Write ``disc.pt`` (weights + normaliser + objective) for :func:`load_discriminator`."""
        torch.save(
            {
                "disc": {k: v.detach().cpu() for k, v in self.disc.state_dict().items()},
                "hidden": list(self.disc.hidden),
                "objective": self.objective,
                "dim": self.dim,
                "reward_clip": self.reward_clip,
            },
            path,
        )

    def state_dict(self) -> dict[str, Any]:
        keep = min(self.replay.size, 50_000)  # a recent slice keeps checkpoints small
        order = (np.arange(self.replay.pos - keep, self.replay.pos)) % self.replay.capacity
        return {
            "disc": self.disc.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "updates": self.updates,
            "hidden": list(self.disc.hidden),
            "objective": self.objective,
            "dim": self.dim,
            "replay": torch.from_numpy(
                self.replay.data[order].copy() if keep else np.zeros((0, self.dim), np.float32)
            ),  # a tensor: checkpoints hold no numpy objects, so weights_only loading needs no allow-list
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if int(state["dim"]) != self.dim:
            raise ValueError(
                f"AMP checkpoint has transition dim {state['dim']}, reference has {self.dim}; "
                "the simulator's AMP features changed — retrain instead of resuming"
            )
        self.disc.load_state_dict(state["disc"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.updates = int(state.get("updates", 0))
        rep = state.get("replay", np.zeros((0, self.dim)))
        rep = rep.detach().cpu().numpy() if isinstance(rep, torch.Tensor) else np.asarray(rep)  # older: numpy
        rep = rep.astype(np.float32)
        if len(rep):
            self.replay.add(rep)


class DiscriminatorScorer:
    """A saved discriminator (``disc.pt``) used only to score style: ``style_reward((B, 2F)) -> (B,)``."""

    def __init__(self, disc: AMPDiscriminator, objective: str, reward_clip: float) -> None:
        self.disc, self.objective, self.reward_clip = disc.eval(), objective, reward_clip

    @property
    def dim(self) -> int:
        return self.disc.in_dim

    @torch.no_grad()
    def style_reward(self, transitions: np.ndarray) -> np.ndarray:
        x = np.asarray(transitions, np.float32)
        if x.shape[-1] != self.dim:
            raise ValueError(f"discriminator expects transitions of {self.dim} floats, got {x.shape[-1]}")
        r = style_reward_from_logits(
            self.disc(torch.as_tensor(x.reshape(-1, self.dim))), self.objective, self.reward_clip
        )
        return r.numpy().reshape(x.shape[:-1])


def load_discriminator(path: str | Any) -> DiscriminatorScorer:
    """Load ``disc.pt`` written by the trainer (``{"disc", "hidden", "objective", "dim", "reward_clip"}``)."""
    from padhoi.safe_load import load_torch

    d = load_torch(path, map_location="cpu")
    if not isinstance(d, dict) or "disc" not in d:
        raise ValueError(
            f"{path} is not a padhoi discriminator file (expected keys disc, hidden, objective, dim)"
        )
    disc = AMPDiscriminator(int(d["dim"]), d["hidden"])
    disc.load_state_dict(d["disc"])
    return DiscriminatorScorer(disc, d["objective"], float(d.get("reward_clip", 5.0)))


# --------------------------------------------------------------------------- SB3 callback
@dataclass
class RewardWeights:
    w_goal: float = 0.5
    w_style: float = 0.5
    power_coef: float = 1e-5


@dataclass
class RolloutAMPStats:
    style_reward: float = 0.0
    task_reward: float = 0.0
    combined_reward: float = 0.0
    disc: DiscriminatorStats = field(default_factory=DiscriminatorStats)


def _info_array(infos: Sequence[dict], key: str, dim: int | None, fallback: np.ndarray | None) -> np.ndarray:
    if all(key in inf for inf in infos):
        return np.stack([np.asarray(inf[key], np.float32) for inf in infos])
    if fallback is not None:
        return fallback
    raise KeyError(
        f"env infos lack {key!r}: the VecEnv must report AMP transitions per step "
        f"(infos[i][{key!r}] = concat(amp(s_t), amp(s_t+1)), {dim} floats)"
    )


class AMPRewardCallback(BaseCallback):
    """Relabels each PPO rollout with ``w_G r_G + w_S r_S − c·power`` and updates the discriminator.

    Per step reads ``infos[i]["amp_obs"]`` (required; per-frame features paired with the previous
    frame from the env attribute ``last_amp_obs``, ``terminal_amp_obs`` at episode ends),
    ``infos[i]["task_reward"]`` (default: the env reward) and ``infos[i]["power"]`` (default 0). ``weights`` may be changed between rollouts
    (curriculum).
    """

    def __init__(
        self, amp: AMPTrainer, weights: RewardWeights, disc_updates: int = 8, verbose: int = 0
    ) -> None:
        super().__init__(verbose)
        self.amp, self.weights, self.disc_updates = amp, weights, disc_updates
        self.last = RolloutAMPStats()
        self._amp: list[np.ndarray] = []
        self._task: list[np.ndarray] = []
        self._power: list[np.ndarray] = []
        self._env_rewards: list[np.ndarray] = []
        self._prev: np.ndarray | None = None

    def _on_rollout_start(self) -> None:
        self._amp, self._task, self._power, self._env_rewards = [], [], [], []
        self._prev = self._current_amp()

    def _current_amp(self) -> np.ndarray | None:
        """(N, F) AMP features of the frames the env's current observations describe (after auto-reset)."""
        try:
            return np.array(self.training_env.get_attr(LAST_AMP_ATTR)[0], np.float32, copy=True)
        except AttributeError:
            return None

    def _transitions(self, infos: Sequence[dict], dones: np.ndarray) -> np.ndarray:
        """(N, 2F) pairs (s_t, s_{t+1}); s_{t+1} is the terminal frame for envs that just ended."""
        nxt = np.stack(
            [
                np.asarray(
                    inf[TERMINAL_AMP_KEY] if d and TERMINAL_AMP_KEY in inf else inf[AMP_INFO_KEY], np.float32
                )
                for inf, d in zip(infos, dones, strict=False)
            ]
        )
        if nxt.shape[1] == self.amp.dim:  # the env already reports pairs
            return nxt
        if 2 * nxt.shape[1] != self.amp.dim:
            raise ValueError(
                f"env AMP features have {nxt.shape[1]} floats per frame but the discriminator expects "
                f"transitions of {self.amp.dim} = 2F; reference and simulator features disagree"
            )
        if self._prev is None:
            raise AttributeError(
                f"pairing per-frame AMP features needs the VecEnv attribute {LAST_AMP_ATTR!r} "
                "(features of the current, post-reset frames)"
            )
        pairs = np.concatenate([self._prev, nxt], 1)
        self._prev = self._current_amp()
        return pairs

    def _on_step(self) -> bool:
        infos = self.locals["infos"]
        dones = np.asarray(self.locals["dones"])
        env_rew = np.asarray(self.locals["rewards"], np.float32).copy()
        if any(AMP_INFO_KEY not in inf for inf in infos):
            raise KeyError(f"env infos lack {AMP_INFO_KEY!r}: the VecEnv must report AMP features per step")
        self._amp.append(self._transitions(infos, dones))
        self._task.append(_info_array(infos, TASK_REWARD_KEY, 1, env_rew).reshape(-1))
        self._power.append(_info_array(infos, POWER_KEY, 1, np.zeros_like(env_rew)).reshape(-1))
        self._env_rewards.append(env_rew)
        return True

    def relabel(
        self,
        buffer: Any,
        env_rewards: np.ndarray,
        amp_obs: np.ndarray,
        task: np.ndarray,
        power: np.ndarray,
        last_values: torch.Tensor,
        dones: np.ndarray,
    ) -> RolloutAMPStats:
        """Write combined rewards into ``buffer.rewards`` (n_steps, n_envs) and recompute GAE."""
        n = buffer.rewards.shape[0]
        if amp_obs.shape[0] != n:
            raise RuntimeError(
                f"AMP callback recorded {amp_obs.shape[0]} steps but the rollout buffer holds {n}"
            )
        bootstrap = buffer.rewards - env_rewards  # SB3's γ·V(terminal) on time-limit truncations
        r_s = self.amp.style_reward(amp_obs)
        r = combined_reward(
            task, r_s, power, self.weights.w_goal, self.weights.w_style, self.weights.power_coef
        )
        buffer.rewards[:] = r + bootstrap
        buffer.compute_returns_and_advantage(last_values=last_values, dones=dones)
        return RolloutAMPStats(
            style_reward=float(r_s.mean()), task_reward=float(task.mean()), combined_reward=float(r.mean())
        )

    def _on_rollout_end(self) -> None:
        buffer = self.model.rollout_buffer
        amp_obs = np.stack(self._amp)
        env_rewards = np.stack(self._env_rewards)
        stats = self.relabel(
            buffer,
            env_rewards,
            amp_obs,
            np.stack(self._task),
            np.stack(self._power),
            self.locals["values"],
            self.locals["dones"],
        )
        self.amp.replay.add(amp_obs.reshape(-1, amp_obs.shape[-1]))
        stats.disc = self.amp.update(self.disc_updates)
        self.last = stats
        for k, v in (
            ("amp/style_reward", stats.style_reward),
            ("amp/task_reward", stats.task_reward),
            ("amp/combined_reward", stats.combined_reward),
            ("amp/disc_loss", stats.disc.loss),
            ("amp/disc_accuracy", stats.disc.accuracy),
            ("amp/grad_penalty", stats.disc.grad_penalty),
            ("amp/ref_logit", stats.disc.ref_logit),
            ("amp/policy_logit", stats.disc.policy_logit),
            ("amp/w_goal", self.weights.w_goal),
            ("amp/w_style", self.weights.w_style),
        ):
            self.logger.record(k, v)


__all__ = [
    "AMP_INFO_KEY",
    "POWER_KEY",
    "TASK_REWARD_KEY",
    "AMPDiscriminator",
    "AMPRewardCallback",
    "AMPTrainer",
    "DiscriminatorScorer",
    "RewardWeights",
    "TransitionReplay",
    "clip_transitions",
    "combined_reward",
    "load_discriminator",
    "style_reward_from_logits",
]
