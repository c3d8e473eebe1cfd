"""A trained expert as a small, self-contained torch module: observation normaliser + actor MLP.

The shipped format (``policy.pt``) holds only what rollouts need (no critic, no optimiser):
``{"format": "padhoi.rl.expert", "version": 1, "task", "obs_dim", "act_dim", "hidden", "activation",
"obs_mean", "obs_var", "clip_obs", "state_dict" (actor), "log_std"}``. Actions are normalised PD-target
offsets in [-1, 1] (the simulator's action space).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

EXPERT_FORMAT = "padhoi.rl.expert"
EXPERT_VERSION = 1
ACTIVATIONS: dict[str, type[nn.Module]] = {"relu": nn.ReLU, "tanh": nn.Tanh, "elu": nn.ELU}


def build_actor(obs_dim: int, act_dim: int, hidden: Sequence[int], activation: str) -> nn.Sequential:
    act = ACTIVATIONS[activation]
    layers: list[nn.Module] = []
    last = obs_dim
    for h in hidden:
        layers += [nn.Linear(last, h), act()]
        last = h
    layers.append(nn.Linear(last, act_dim))
    return nn.Sequential(*layers)


class ExpertPolicy(nn.Module):
    """obs ``(N, obs_dim)`` raw simulator observations → actions ``(N, act_dim)`` in [-1, 1]."""

    def __init__(
        self,
        task: str,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int],
        activation: str = "relu",
        obs_mean: np.ndarray | None = None,
        obs_var: np.ndarray | None = None,
        clip_obs: float = 10.0,
        log_std: np.ndarray | None = None,
    ) -> None:
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation must be one of {sorted(ACTIVATIONS)}, got {activation!r}")
        self.task, self.obs_dim, self.act_dim = task, int(obs_dim), int(act_dim)
        self.hidden, self.activation, self.clip_obs = (
            tuple(int(h) for h in hidden),
            activation,
            float(clip_obs),
        )
        self.actor = build_actor(self.obs_dim, self.act_dim, self.hidden, activation)
        self.register_buffer(
            "obs_mean",
            torch.as_tensor(np.zeros(obs_dim) if obs_mean is None else obs_mean, dtype=torch.float32),
        )
        self.register_buffer(
            "obs_var", torch.as_tensor(np.ones(obs_dim) if obs_var is None else obs_var, dtype=torch.float32)
        )
        self.register_buffer(
            "log_std",
            torch.as_tensor(np.full(act_dim, -1.0) if log_std is None else log_std, dtype=torch.float32),
        )

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Mean action (before clipping) for raw observations."""
        x = ((obs - self.obs_mean) / torch.sqrt(self.obs_var + 1e-8)).clamp(-self.clip_obs, self.clip_obs)
        return self.actor(x)

    @torch.no_grad()
    def act(
        self, obs: np.ndarray, deterministic: bool = True, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """``(N, obs_dim)`` numpy → ``(N, act_dim)`` float32 actions clipped to [-1, 1]."""
        obs = np.asarray(obs, np.float32)
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(
                f"ExpertPolicy({self.task}).act expects obs (N, {self.obs_dim}), got {obs.shape}; "
                "was the expert trained on another simulator observation layout?"
            )
        mean = self(torch.as_tensor(obs, device=self.obs_mean.device)).cpu().numpy()
        if not deterministic:
            rng = rng or np.random.default_rng()
            mean = mean + np.exp(self.log_std.cpu().numpy()) * rng.standard_normal(mean.shape)
        return np.clip(mean, -1.0, 1.0).astype(np.float32)

    # ------------------------------------------------------------------ conversion / IO
    @classmethod
    def from_sb3(
        cls, task: str, model: Any, obs_rms: Any | None, activation: str, clip_obs: float = 10.0
    ) -> ExpertPolicy:
        """From an SB3 ``PPO`` (MlpPolicy, separate pi/vf nets) and a VecNormalize ``obs_rms``."""
        pol = model.policy
        sd = pol.state_dict()
        linear_keys = sorted(
            {
                k.rsplit(".", 2)[-2]
                for k in sd
                if k.startswith("mlp_extractor.policy_net.") and k.endswith(".weight")
            },
            key=int,
        )
        hidden = [int(sd[f"mlp_extractor.policy_net.{i}.weight"].shape[0]) for i in linear_keys]
        obs_dim = int(model.observation_space.shape[0])
        act_dim = int(model.action_space.shape[0])
        out = cls(
            task,
            obs_dim,
            act_dim,
            hidden,
            activation,
            None if obs_rms is None else obs_rms.mean,
            None if obs_rms is None else obs_rms.var,
            clip_obs,
            sd["log_std"].detach().cpu().numpy() if "log_std" in sd else None,
        )
        linears = [m for m in out.actor if isinstance(m, nn.Linear)]
        for lin, i in zip(linears[:-1], linear_keys, strict=False):
            lin.weight.data.copy_(sd[f"mlp_extractor.policy_net.{i}.weight"])
            lin.bias.data.copy_(sd[f"mlp_extractor.policy_net.{i}.bias"])
        linears[-1].weight.data.copy_(sd["action_net.weight"])
        linears[-1].bias.data.copy_(sd["action_net.bias"])
        return out.to("cpu")

    def payload(self) -> dict[str, Any]:
        return {
            "format": EXPERT_FORMAT,
            "version": EXPERT_VERSION,
            "task": self.task,
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            "hidden": list(self.hidden),
            "activation": self.activation,
            "obs_mean": self.obs_mean.detach().cpu().clone(),  # tensors, not numpy: loads with weights_only
            "obs_var": self.obs_var.detach().cpu().clone(),
            "clip_obs": self.clip_obs,
            "log_std": self.log_std.detach().cpu().clone(),
            "state_dict": {k: v.detach().cpu() for k, v in self.actor.state_dict().items()},
        }

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save(self.payload(), path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> ExpertPolicy:
        """Read ``policy.pt`` as data (``torch.load(weights_only=True)``; older files' numpy arrays allowed)."""
        from padhoi.safe_load import load_torch

        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(
                f"expert policy {path} does not exist; train one (experts.source='train') "
                "or ship one into padhoi/assets/experts/<task>/policy.pt"
            )
        d = load_torch(path, map_location="cpu", what="expert policy file")
        if not isinstance(d, dict) or d.get("format") != EXPERT_FORMAT:
            raise ValueError(f"{path} is not a padhoi expert (format {EXPERT_FORMAT!r} expected)")
        out = cls(
            d["task"],
            d["obs_dim"],
            d["act_dim"],
            d["hidden"],
            d["activation"],
            d["obs_mean"],
            d["obs_var"],
            d["clip_obs"],
            d["log_std"],
        )
        out.actor.load_state_dict(d["state_dict"])
        return out.eval()


__all__ = ["EXPERT_FORMAT", "ExpertPolicy", "build_actor"]
