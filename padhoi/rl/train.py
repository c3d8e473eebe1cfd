"""Train one task's expert: SB3 PPO + adversarial motion prior, curriculum, evaluation, resumable checkpoints.

Checkpoint folder ``<checkpoint_dir>/<task>/``::

    latest/ppo.zip          SB3 PPO (policy, value, Adam state, num_timesteps = samples seen)
    latest/vecnormalize.json observation normaliser statistics (data; older runs: SB3's vecnormalize.pkl)
    latest/amp.pt           discriminator + its Adam state + a recent slice of the policy replay
    latest/state.json       {samples, stage, evals: [...], best, config, reference}
    best/                   the same files for the best evaluation so far (+ policy.pt, disc.pt, eval.json)
    tb/                     TensorBoard logs

A second run with the same folder resumes from ``latest/`` (the sample counter continues); it never
restarts. Optimisation hyper-parameters (n_steps, batch, epochs, lr, gamma, lambda, clip, entropy) of the
current config apply on resume; network sizes come from the checkpoint. ``python -m padhoi.rl.train --task carry --samples 2000000`` trains until 2e6 samples in
total; ``--device cuda --n-envs 256`` is the GPU path (same code).

The reference (AMP clips, RSI samplers) comes from ``padhoi.rl.training_reference``, the curriculum stage from
``padhoi.rl.curriculum``; exporting/compacting checkpoint folders is ``padhoi.rl.training_checkpoint``.
"""

from __future__ import annotations

import json
import shutil
import signal
import threading
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import torch
import typer
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize
from torch import nn

from padhoi.rl.amp import AMPRewardCallback, AMPTrainer, RewardWeights
from padhoi.rl.checkpoint_io import load_ppo, read_normaliser, write_normaliser
from padhoi.rl.configuration_rl import TaskTrainConfig
from padhoi.rl.curriculum import replay_configs, stage_at, stage_task_config
from padhoi.rl.evaluate import run_expert
from padhoi.rl.policy import ExpertPolicy
from padhoi.rl.training_checkpoint import ACTIVATION
from padhoi.rl.training_reference import Reference, load_reference
from padhoi.safe_load import load_torch
from padhoi.sim.configuration_sim import SimConfig, TaskConfig, default_task_config

_STOP = {"flag": False}


def _request_stop(signum: int, frame: Any) -> None:  # SIGTERM/SIGINT: finish the rollout, save, exit
    _STOP["flag"] = True


def _best_key(fig: dict[str, Any]) -> tuple[float, ...]:
    """Order of evaluations for ``best/``: strict success (paper scenes, then the curriculum stage's scenes), any-frame
    success, then object progress (carry: lifts, two-hand grips, then success and frames held from held RSI starts),
    falls, return."""
    return (
        fig.get("strict_success_rate", 0.0),
        fig.get("stage_strict_success_rate", 0.0),
        fig["success_rate"],
        fig.get("stage_success_rate", 0.0),
        fig.get("lift_rate", 0.0),
        fig.get("hands_on_rate", 0.0),
        fig.get("hold_success_rate", 0.0),
        fig.get("hold_episode_length", 0.0),
        -fig["fall_rate"],
        fig["episode_return"],
    )


# --------------------------------------------------------------------------- trainer
EXPERT_NORMALISER_COUNT = (
    1e6  # samples the shipped observation normaliser counts for when a warm start resumes it
)


class _TrainCallback(BaseCallback):
    """Curriculum switches, checkpoints, periodic evaluation, graceful stop."""

    def __init__(self, trainer: ExpertTrainer) -> None:
        super().__init__(0)
        self.t = trainer
        self._t0 = time.time()
        self._n0 = 0

    def _on_training_start(self) -> None:
        self._t0, self._n0 = time.time(), self.num_timesteps

    def _on_rollout_start(self) -> None:
        self.t.apply_stage(self.num_timesteps)

    def _on_step(self) -> bool:
        return not _STOP["flag"]

    def _on_rollout_end(self) -> None:  # (runs before PPO's update of this rollout)
        t = self.t
        n = self.num_timesteps
        t.set_actor_frozen(t.actor_only_warm_start and n <= t.cfg.critic_warmup_samples)
        self.logger.record("train/samples_per_s", (n - self._n0) / max(time.time() - self._t0, 1e-6))
        self.logger.record("curriculum/stage", t.stage_index)
        if n - t.last_checkpoint >= t.cfg.checkpoint_every_samples:
            t.save("latest")
        if n - t.last_eval >= t.cfg.eval_every_samples:
            t.evaluate_and_keep_best(t.cfg.train_eval_episodes)
            for k, v in t.evals[-1].items():  # (train_rsi_* figures included)
                if isinstance(v, (int, float)):
                    self.logger.record(f"eval/{k}", v)


class ExpertTrainer:
    """PPO + AMP for one task, resuming from ``<checkpoint_dir>/<task>/latest`` when it exists."""

    def __init__(
        self,
        task: str,
        cfg: TaskTrainConfig,
        checkpoint_dir: str | Path,
        sim: SimConfig | None = None,
        objects: Any = None,
        device: str = "cpu",
        seed: int = 0,
        reference: Reference | None = None,
        n_envs: int | None = None,
        verbose: int = 0,
        init_from: str | Path | None = None,
    ) -> None:
        self.task, self.cfg, self.sim = task, cfg, sim or SimConfig()
        self.dir = Path(checkpoint_dir) / task
        self.dir.mkdir(parents=True, exist_ok=True)
        self.device = (
            "cuda"
            if device == "auto" and torch.cuda.is_available()
            else ("cpu" if device == "auto" else device)
        )
        self.objects, self.seed = objects, seed
        self.stages = cfg.stages(task)
        for st in self.stages:  # every stage's TaskConfig is valid before any sample is spent
            stage_task_config(task, st)
        self.reference = (
            reference
            if reference is not None
            else load_reference(
                self.sim,
                cfg.reference_clips,
                cfg.rsi_clips,
                cfg.rsi_clip_frac,
                objects,
                task,
                cfg.rsi_held_frac,
                cfg.rsi_put_down_frac,
            )
        )
        self.n_envs = n_envs or cfg.n_envs
        from padhoi.sim.vec_env import make_vec_env

        state = self._read_state()
        samples = int(state.get("samples", 0))
        self.stage_index = stage_at(self.stages, samples)
        raw = make_vec_env(
            task,
            self.n_envs,
            objects=objects,
            sim=self.sim,
            task_config=stage_task_config(task, self.stages[self.stage_index]),
            seed=seed + 7919 * (samples // max(cfg.n_envs * cfg.n_steps, 1) + 1),
            reset_state_fn=self.reference.sample_state,
        )
        raw.sim.tracking_triggers = dict(self.reference.trigger_states or {})
        self.raw_env = raw
        self._set_replay()
        mon = VecMonitor(raw, info_keywords=("success", "rsi_object", "rsi_lift_frac"))
        latest = self.dir / "latest"
        if (latest / "ppo.zip").exists():
            self.venv = read_normaliser(latest).wrap(mon)
            self.venv.training, self.venv.norm_reward = True, False
            self.model = load_ppo(
                latest / "ppo.zip",
                env=self.venv,
                device=self.device,
                custom_objects={
                    "n_steps": cfg.n_steps,
                    "batch_size": cfg.batch_size,
                    "n_epochs": cfg.n_epochs,
                    "learning_rate": cfg.learning_rate,
                    "gamma": cfg.gamma,
                    "gae_lambda": cfg.gae_lambda,
                    "clip_range": cfg.clip_range,
                    "ent_coef": cfg.ent_coef,
                    "target_kl": cfg.target_kl,
                },
            )
            self.model.tensorboard_log = str(self.dir / "tb")
            self.resumed = True
        else:
            self.venv = VecNormalize(mon, norm_obs=True, norm_reward=False, clip_obs=10.0, gamma=cfg.gamma)
            self.model = PPO(
                "MlpPolicy",
                self.venv,
                learning_rate=cfg.learning_rate,
                n_steps=cfg.n_steps,
                batch_size=cfg.batch_size,
                n_epochs=cfg.n_epochs,
                gamma=cfg.gamma,
                gae_lambda=cfg.gae_lambda,
                clip_range=cfg.clip_range,
                ent_coef=cfg.ent_coef,
                max_grad_norm=cfg.max_grad_norm,
                target_kl=cfg.target_kl,
                device=self.device,
                seed=seed,
                verbose=verbose,
                tensorboard_log=str(self.dir / "tb"),
                policy_kwargs={
                    "net_arch": {"pi": list(cfg.policy_hidden), "vf": list(cfg.value_hidden)},
                    "activation_fn": nn.ReLU,
                    "log_std_init": cfg.log_std_init,
                },
            )
            self.resumed = False
        self.warm_start: dict[str, Any] | None = state.get("warm_start")
        self.amp = AMPTrainer(
            self.reference.transitions,
            cfg.disc_hidden,
            cfg.disc_objective,
            cfg.disc_lr,
            cfg.grad_penalty,
            cfg.logit_reg,
            cfg.style_reward_clip,
            cfg.replay_size,
            cfg.disc_batch,
            self.device,
            seed,
        )
        if (latest / "amp.pt").exists():
            self.amp.load_state_dict(load_torch(latest / "amp.pt", map_location=self.device))
        if init_from is not None and not self.resumed:  # a run that has its own checkpoint resumes it instead
            self._warm_start(Path(init_from))
            if cfg.warm_start_log_std is not None:
                with torch.no_grad():
                    self.model.policy.log_std.fill_(cfg.warm_start_log_std)
                self.warm_start["log_std"] = cfg.warm_start_log_std
        if cfg.fixed_log_std is not None:  # held, not learned (resumed runs too)
            with torch.no_grad():
                self.model.policy.log_std.fill_(cfg.fixed_log_std)
            self.model.policy.log_std.requires_grad_(False)
        st = self.stages[self.stage_index]
        self.weights = RewardWeights(st.w_goal, st.w_style, stage_task_config(task, st).power_coef)
        self.amp_callback = AMPRewardCallback(self.amp, self.weights, cfg.disc_updates)
        self.evals: list[dict[str, Any]] = list(state.get("evals", []))
        self.best: dict[str, Any] | None = state.get("best")
        self.last_checkpoint = samples
        self.last_eval = int(self.evals[-1]["samples"]) if self.evals else samples
        self.wall_s = float(state.get("wall_s", 0.0))

    @property
    def actor_only_warm_start(self) -> bool:
        """This run started from a shipped expert (actor + normaliser, critic untrained)."""
        return bool(self.warm_start and self.warm_start.get("kind") == "expert")

    def set_actor_frozen(self, frozen: bool) -> None:
        """Freeze/unfreeze the actor (policy MLP, action head, log std): frozen, PPO's updates fit only the critic
        (frozen parameters get no gradient, and Adam skips them)."""
        pol = self.model.policy
        for mod in (pol.mlp_extractor.policy_net, pol.action_net):
            for prm in mod.parameters():
                prm.requires_grad_(not frozen)
        pol.log_std.requires_grad_(not frozen and self.cfg.fixed_log_std is None)

    def _warm_start(self, src: Path) -> None:
        """Start a fresh run from another checkpoint folder (e.g. the sit expert's ``latest`` for climb: same
        observation layout, so its walking transfers): policy/value weights, observation normalisation and the
        discriminator are copied; samples, curriculum and evaluations start at 0. Shapes must match.
        ``src`` may also be a shipped expert folder (``policy.pt`` [+ ``disc.pt``], e.g. ``padhoi/assets/experts/carry``):
        then only the actor, its normaliser and the discriminator carry over (``critic_warmup_samples`` fits the critic)."""
        if not (src / "ppo.zip").exists() and (src / "policy.pt").exists():
            self._warm_start_from_expert(src)
            return
        if not (src / "ppo.zip").exists():
            raise FileNotFoundError(
                f"init_from={src}: no ppo.zip or policy.pt there (give a checkpoint folder "
                "<dir>/<task>/latest or best, or a shipped expert folder padhoi/assets/experts/<task>)"
            )
        other = load_ppo(src / "ppo.zip", device=self.device)
        mine = (self.model.observation_space.shape, self.model.action_space.shape)
        theirs = (other.observation_space.shape, other.action_space.shape)
        if mine != theirs:
            raise ValueError(
                f"init_from={src}: observation/action shapes {theirs} differ from {self.task}'s {mine}; "
                "warm starts need the same task observation layout (sit <-> climb)"
            )
        self.model.policy.load_state_dict(other.policy.state_dict())
        self.venv.obs_rms = read_normaliser(src).obs_rms()
        if (src / "amp.pt").exists():
            self.amp.load_state_dict(load_torch(src / "amp.pt", map_location=self.device))
        src_state = json.loads((src / "state.json").read_text()) if (src / "state.json").exists() else {}
        self.warm_start = {
            "from": str(src),
            "task": src_state.get("task"),
            "samples": src_state.get("samples"),
        }

    def _warm_start_from_expert(self, src: Path) -> None:
        """Actor weights, log std and observation normaliser from ``src/policy.pt``; discriminator from ``disc.pt``."""
        expert = ExpertPolicy.load(src / "policy.pt")
        obs_dim, act_dim = int(self.model.observation_space.shape[0]), int(self.model.action_space.shape[0])
        if (expert.obs_dim, expert.act_dim) != (obs_dim, act_dim) or expert.activation != ACTIVATION:
            raise ValueError(
                f"init_from={src}: expert ({expert.task}: obs {expert.obs_dim}, act {expert.act_dim}, "
                f"{expert.activation}) does not fit {self.task} (obs {obs_dim}, act {act_dim}, {ACTIVATION})"
            )
        if tuple(expert.hidden) != tuple(self.cfg.policy_hidden):
            raise ValueError(
                f"init_from={src}: expert hidden {list(expert.hidden)} differs from policy_hidden "
                f"{list(self.cfg.policy_hidden)}; set policy_hidden to the expert's widths"
            )
        pol = self.model.policy
        src_linears = [m for m in expert.actor if isinstance(m, nn.Linear)]
        dst_linears = [m for m in pol.mlp_extractor.policy_net if isinstance(m, nn.Linear)] + [pol.action_net]
        with torch.no_grad():
            for a, b in zip(src_linears, dst_linears, strict=True):
                b.weight.copy_(a.weight)
                b.bias.copy_(a.bias)
            pol.log_std.copy_(expert.log_std)
        rms = self.venv.obs_rms
        rms.mean, rms.var = (
            expert.obs_mean.numpy().astype(np.float64),
            expert.obs_var.numpy().astype(np.float64),
        )
        rms.count = EXPERT_NORMALISER_COUNT
        self.venv.clip_obs = expert.clip_obs
        if (src / "disc.pt").exists():
            d = load_torch(src / "disc.pt", map_location=self.device)
            if int(d["dim"]) != self.amp.dim or list(d["hidden"]) != list(self.amp.disc.hidden):
                raise ValueError(
                    f"init_from={src}: disc.pt (dim {d['dim']}, hidden {d['hidden']}) does not fit "
                    f"this run's discriminator (dim {self.amp.dim}, hidden {list(self.amp.disc.hidden)})"
                )
            self.amp.disc.load_state_dict(d["disc"])
        manifest = json.loads((src / "manifest.json").read_text()) if (src / "manifest.json").exists() else {}
        self.warm_start = {
            "from": str(src),
            "kind": "expert",
            "task": expert.task,
            "samples": manifest.get("samples_seen"),
        }

    # ------------------------------------------------------------------ state
    def _read_state(self) -> dict[str, Any]:
        p = self.dir / "latest" / "state.json"
        return json.loads(p.read_text()) if p.exists() else {}

    @property
    def samples(self) -> int:
        return int(self.model.num_timesteps)

    def apply_stage(self, samples: int) -> None:
        i = stage_at(self.stages, samples)
        if i != self.stage_index:
            self.stage_index = i
            st = self.stages[i]
            self.raw_env.sim.task_cfg = stage_task_config(self.task, st)
            self._set_replay()
            self.weights.w_goal, self.weights.w_style = st.w_goal, st.w_style
            self.weights.power_coef = self.raw_env.sim.task_cfg.power_coef

    def _set_replay(self) -> None:
        """The training env's replay of earlier stages' scenes for the active stage (``replay_configs``)."""
        self.raw_env.sim.replay_cfgs, self.raw_env.sim.replay_prob = replay_configs(
            self.task, self.stages, self.stage_index
        )

    def expert(self) -> ExpertPolicy:
        return ExpertPolicy.from_sb3(self.task, self.model, self.venv.obs_rms, ACTIVATION, self.venv.clip_obs)

    def save(self, which: str = "latest", extra: dict[str, Any] | None = None) -> Path:
        """Atomic-ish checkpoint: write into ``<which>.tmp`` then swap."""
        tmp = self.dir / f"{which}.tmp"
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir(parents=True)
        self.model.save(tmp / "ppo.zip")
        write_normaliser(self.venv, tmp)
        torch.save(self.amp.state_dict(), tmp / "amp.pt")
        state = {
            "task": self.task,
            "samples": self.samples,
            "stage": self.stage_index,
            "stage_name": self.stages[self.stage_index].name,
            "evals": self.evals,
            "best": self.best,
            "config": self.cfg.model_dump(mode="json"),
            "reference": self.reference.source,
            "disc_updates": self.amp.updates,
            "device": self.device,
            "physics_backend": self.sim.physics_backend,
            "n_envs": self.n_envs,
            "wall_s": self.wall_s,
            "saved_at": datetime.now(UTC).isoformat(timespec="seconds"),
            "warm_start": self.warm_start,
            **(extra or {}),
        }
        (tmp / "state.json").write_text(json.dumps(state, indent=1))
        if which == "best":
            self.expert().save(tmp / "policy.pt")
            self.amp.save_scorer(tmp / "disc.pt")
        final = self.dir / which
        old = self.dir / f"{which}.old"
        if final.exists():
            if old.exists():
                shutil.rmtree(old)
            final.rename(old)
        tmp.rename(final)
        if old.exists():
            shutil.rmtree(old)
        if which == "latest":
            self.last_checkpoint = self.samples
        return final

    def train_rsi_figures(self) -> dict[str, float]:
        """Recent training episodes (SB3's last 100): ``train_success_rate`` = their success rate;
        ``train_rsi_object_frac`` = fraction started from
        object-aware RSI; ``train_rsi_lift_frac`` = mean fraction of those episodes' frames with the object lifted;
        ``train_rsi_episode_length`` = their mean length, frames (with ``terminate_on_drop``: frames until the drop)."""
        buf = list(getattr(self.model, "ep_info_buffer", None) or [])
        rsi = [e for e in buf if e.get("rsi_object", 0.0) > 0.5]
        out = {"train_rsi_object_frac": float(len(rsi) / len(buf)) if buf else 0.0}
        if (
            buf
        ):  # the training scenes' own success rate (stage scenes, RSI starts included, stochastic actions)
            out["train_success_rate"] = float(np.mean([bool(e.get("success", False)) for e in buf]))
        if rsi:
            out["train_rsi_lift_frac"] = float(np.mean([e["rsi_lift_frac"] for e in rsi]))
            out["train_rsi_episode_length"] = float(np.mean([e["l"] for e in rsi]))
        return out

    def evaluate(
        self,
        n_episodes: int,
        seed: int = 10_000,
        task_config: TaskConfig | None = None,
        reset_state_fn: Any = None,
    ) -> dict[str, Any]:
        """Deterministic expert on the paper's scene ranges (full episodes); figures incl. style score."""
        res = run_expert(
            self.expert(),
            self.task,
            n_episodes,
            n_envs=min(16, n_episodes),
            sim=self.sim,
            task_config=task_config or default_task_config(self.task),
            objects=self.objects,
            seed=seed,
            style_fn=self.amp.style_reward,
            reset_state_fn=reset_state_fn,
        )
        return {"samples": self.samples, "stage": self.stages[self.stage_index].name, **res.figures()}

    def evaluate_and_keep_best(self, n_episodes: int) -> dict[str, Any]:
        """Paper-range evaluation (selects ``best``); while a curriculum stage changes the scene, the same
        figures on that stage's scenes are added with a ``stage_`` prefix (full episodes, no early stop)."""
        fig = self.evaluate(n_episodes)
        fig.update(self.train_rsi_figures())
        st = self.stages[self.stage_index]
        if st.scene_overrides():
            tc = stage_task_config(self.task, st).model_copy(
                update={
                    "rsi_prob": 0.0,
                    "terminate_on_success": False,
                    "terminate_on_drop": False,
                    "tracking_max_error_m": None,
                }
            )
            staged = self.evaluate(n_episodes, task_config=tc)
            fig.update({f"stage_{k}": v for k, v in staged.items() if k not in ("samples", "stage")})
        if self.cfg.rsi_held_frac > 0 and self.reference.sample_held_state is not None:
            # hold: every episode starts with the box held and lifted (clip frame), stage scene, ends at a drop
            tc = stage_task_config(self.task, st).model_copy(
                update={
                    "rsi_prob": 1.0,
                    "terminate_on_success": False,
                    "terminate_on_drop": True,
                    "tracking_max_error_m": None,
                }
            )
            held = self.evaluate(n_episodes, task_config=tc, reset_state_fn=self.reference.sample_held_state)
            fig.update({f"hold_{k}": held[k] for k in ("success_rate", "fall_rate", "episode_length")})
        self.evals.append(fig)
        self.last_eval = self.samples
        if self.best is None or _best_key(fig) > _best_key(self.best):
            self.best = fig
            self.save("best", {"eval": fig})
        self.save("latest")
        return fig

    def train(self, total_samples: int | None = None) -> dict[str, Any]:
        """Train until ``total_samples`` samples in total (default: config); resumes, then saves ``latest``."""
        total = int(total_samples or self.cfg.total_samples)
        remaining = total - self.samples
        if remaining > 0:
            # SIGTERM/SIGINT -> save and stop; only the main thread may install handlers (a flow's
            # thread runner calls this from worker threads, where the task runner handles stops)
            in_main = threading.current_thread() is threading.main_thread()
            old = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGINT)} if in_main else {}
            for s in old:
                signal.signal(s, _request_stop)
            t0 = time.time()
            try:
                self.model.learn(
                    total_timesteps=remaining,
                    callback=CallbackList([self.amp_callback, _TrainCallback(self)]),
                    reset_num_timesteps=False,
                    tb_log_name="ppo_amp",
                    progress_bar=False,
                )
            finally:
                self.wall_s += time.time() - t0
                for s, h in old.items():
                    signal.signal(s, h)
                self.save("latest")
        return {
            "task": self.task,
            "samples": self.samples,
            "stage": self.stages[self.stage_index].name,
            "resumed": self.resumed,
            "stopped": _STOP["flag"],
            "last_eval": self.evals[-1] if self.evals else None,
            "best": self.best,
        }

    def close(self) -> None:
        self.venv.close()


def train_expert(
    task: str,
    cfg: TaskTrainConfig,
    checkpoint_dir: str | Path,
    total_samples: int | None = None,
    **kwargs: Any,
) -> dict[str, Any]:
    """Convenience: build an :class:`ExpertTrainer`, train to ``total_samples``, close."""
    tr = ExpertTrainer(task, cfg, checkpoint_dir, **kwargs)
    try:
        return tr.train(total_samples)
    finally:
        tr.close()


# --------------------------------------------------------------------------- CLI (python -m padhoi.rl.train)
def main(
    task: Annotated[list[str], typer.Option("--task", help="carry | sit | climb (repeatable)")],
    samples: int = 2_000_000,
    chunk_samples: int = 0,
    checkpoint_dir: str = ".padhoi/training",
    device: str = "cpu",
    n_envs: int = 0,
    seed: int = 0,
    threads: int = 1,
    config_json: str = "",
    objects: str = "",
    init_from: str = "",
    backend: str = "threads",
    minutes: float = 0.0,
) -> None:
    """Train each ``--task`` to ``--samples`` total samples; with ``--chunk-samples`` rotate tasks in chunks.

    ``backend``: the env's physics (``SimConfig.physics_backend``; ``warp`` runs MuJoCo Warp on the torch device's
    GPU, or on Warp's CPU device with ``device="cpu"``). ``minutes`` > 0: stop after that wall time as SIGTERM does
    (finish the rollout, save ``latest``)."""
    torch.set_num_threads(threads)
    cfg = TaskTrainConfig.model_validate_json(config_json) if config_json else TaskTrainConfig()
    on_gpu = device == "cuda" or (device == "auto" and torch.cuda.is_available())
    sim = SimConfig.model_validate(
        {
            "physics_backend": backend,
            "warp_device": ("cuda" if on_gpu else "cpu") if backend == "warp" else None,
        }
    )
    if minutes > 0:
        timer = threading.Timer(minutes * 60.0, _request_stop, (0, None))
        timer.daemon = True
        timer.start()
    goal = {t: 0 for t in task}
    step = chunk_samples or samples
    while not _STOP["flag"]:
        progressed = False
        for t in task:
            target = min(samples, goal[t] + step)
            if goal[t] >= samples:
                continue
            tr = ExpertTrainer(
                t,
                cfg,
                checkpoint_dir,
                sim=sim,
                device=device,
                seed=seed,
                n_envs=n_envs or None,
                objects=objects or None,
                init_from=init_from or None,
            )
            target = max(target, min(samples, tr.samples + step))
            out = tr.train(target)
            goal[t] = tr.samples
            tr.close()
            print(
                json.dumps({k: out[k] for k in ("task", "samples", "stage", "last_eval")}, default=str),
                flush=True,
            )
            progressed = True
            if _STOP["flag"]:
                break
        if not progressed:
            break


if __name__ == "__main__":
    typer.run(main)
