"""η_train: end-to-end PPO+AMP training samples/s × substeps vs raw ``mj_step``/s of the same scenes, one run.

    python benchmarks/bench_train.py [--samples 8192] [--rounds 3] [--task carry] [--device cpu] [--cold]

Raw ceiling: the same N compiled carry scenes stepped with ``mj_step`` only (no Python obs/reward,
no policy, sensors disabled), on the same physics thread pool as the env. Training: ``ExpertTrainer.train`` (SB3 PPO +
AMP callback: rollout, relabel, D updates, PPO epochs) on a fresh checkpoint folder whose scenes are compiled up front
(steady state; ``--cold`` leaves the ≈6 ms per (env, object) compiles inside the timed window). Rounds are
interleaved (raw, then each config) and medians reported. The AMP reference set is synthetic here
(its content does not change the cost).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np
import torch

from padhoi.rl.configuration_rl import TaskTrainConfig
from padhoi.rl.train import ExpertTrainer
from padhoi.rl.training_reference import Reference
from padhoi.sim.configuration_sim import SimConfig
from padhoi.sim.vec_env import make_vec_env


def _config(hidden: tuple[int, int], n_envs: int, n_steps: int, batch_size: int, n_epochs: int) -> dict:
    """One benchmarked setting: the same MLP sizes for policy, value and discriminator."""
    return {
        "policy_hidden": hidden,
        "value_hidden": hidden,
        "disc_hidden": hidden,
        "n_envs": n_envs,
        "n_steps": n_steps,
        "batch_size": batch_size,
        "n_epochs": n_epochs,
    }


# name -> (hidden, n_envs, n_steps, batch_size, n_epochs)
CONFIGS: dict[str, dict] = {
    "amp_1024x512_b512": _config((1024, 512), 32, 32, 512, 4),
    "mid_256x128_b512": _config((256, 128), 32, 32, 512, 4),
    "mid_256x128_b2048_e2": _config((256, 128), 64, 32, 2048, 2),
    "chosen_128x64_b1024_e4": _config((128, 64), 64, 32, 1024, 4),
    "small_128x64_e128_b2048_e2": _config((128, 64), 128, 32, 2048, 2),
    "small_128x64_b4096_e2_s64": _config((128, 64), 64, 64, 4096, 2),
    "small_128x64_b2048_e2": _config((128, 64), 64, 32, 2048, 2),
}


def raw_steps_per_s(task: str, n_envs: int, control_steps: int, sim: SimConfig) -> float:
    """mj_step/s of the env's own compiled scenes on the env's thread pool."""
    venv = make_vec_env(task, n_envs, sim=sim, seed=0)
    venv.reset()
    core = venv.sim
    sub = sim.substeps
    chunks = core._chunks
    zero = core.spec.default_pose

    for sc in core.scenes:  # the env evaluates sensors once per control step; the ceiling evaluates none
        sc.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_SENSOR)

    def run(idx: np.ndarray) -> None:
        for i in idx:
            sc = core.scenes[i]
            sc.data.ctrl[:] = zero
            for _ in range(sub * control_steps):
                mujoco.mj_step(sc.model, sc.data)

    pool = ThreadPoolExecutor(len(chunks)) if len(chunks) > 1 else None
    t = time.perf_counter()
    if pool is None:
        run(np.arange(n_envs))
    else:
        list(pool.map(run, chunks))
        pool.shutdown()
    dt = time.perf_counter() - t
    venv.close()
    return n_envs * sub * control_steps / dt


def train_samples_per_s(task: str, overrides: dict, samples: int, device: str, steady: bool = True) -> float:
    cfg = TaskTrainConfig(**overrides, eval_every_samples=10**12, checkpoint_every_samples=10**12)
    ref = Reference(
        np.random.default_rng(0).standard_normal((4096, 184)).astype(np.float32),
        None,
        "synthetic",
    )
    with tempfile.TemporaryDirectory() as d:
        tr = ExpertTrainer(task, cfg, d, device=device, reference=ref)
        if (
            steady
        ):  # every (env, object) scene compiled up front, as a long run has them after its first minutes
            tr.raw_env.sim.precompile_scenes()
        rollout = cfg.n_envs * cfg.n_steps
        tr.train(rollout)  # warm-up rollout (allocations, first torch calls)
        n0, t = tr.samples, time.perf_counter()
        tr.model.learn(
            total_timesteps=max(samples, rollout),
            callback=tr.amp_callback,
            reset_num_timesteps=False,
        )
        dt = time.perf_counter() - t
        n = tr.samples - n0
        tr.close()
    return n / dt


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=8192)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--task", default="carry")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--configs", default=",".join(CONFIGS))
    ap.add_argument(
        "--cold",
        action="store_true",
        help="compile scenes at first draw inside the timed window "
        "(the first minutes of a run) instead of up front (steady state, default)",
    )
    args = ap.parse_args()
    torch.set_num_threads(1)
    sim = SimConfig()
    names = args.configs.split(",")
    raw: list[float] = []
    res: dict[str, list[float]] = {n: [] for n in names}
    for r in range(args.rounds):
        raw.append(raw_steps_per_s(args.task, 32, 64, sim))
        for n in names:
            res[n].append(
                train_samples_per_s(args.task, CONFIGS[n], args.samples, args.device, steady=not args.cold)
            )
        print(
            f"round {r + 1}/{args.rounds}: raw {raw[-1]:.0f} mj_step/s; "
            + ", ".join(f"{n} {res[n][-1]:.0f} samples/s" for n in names),
            flush=True,
        )
    raw_med = statistics.median(raw)
    print(
        f"\ntask={args.task} device={args.device} substeps={sim.substeps} torch_threads=1 "
        f"physics_threads={sim.num_threads or 'all'} scenes={'cold' if args.cold else 'precompiled'}; raw mj_step/s (median) = {raw_med:.0f} "
        f"(= {raw_med / sim.substeps:.0f} control steps/s)"
    )
    print(f"{'config':28s} {'samples/s':>10s} {'eta(medians)':>12s} {'eta(median of rounds)':>22s}")
    for n in names:
        s = statistics.median(res[n])
        per_round = statistics.median(x * sim.substeps / r for x, r in zip(res[n], raw, strict=False))
        print(f"{n:28s} {s:10.0f} {s * sim.substeps / raw_med:12.3f} {per_round:22.3f}")


if __name__ == "__main__":
    main()
