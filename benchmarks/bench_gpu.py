"""GPU table: env samples/s of the MuJoCo Warp backend at 1k/4k/8k worlds beside the CPU env on all cores, and
PPO+AMP training samples/s on the device. Under 8 minutes on one GPU.

    python benchmarks/bench_gpu.py [--task sit] [--worlds 1024 4096 8192] [--steps 30] [--train-seconds 120]
    python benchmarks/bench_gpu.py --device cpu --worlds 8 32 --train-seconds 0   # Warp's CPU device (a check)

Rows (the task's fallback objects, random actions in [-0.5, 0.5], auto-reset on):
  cpu threads N      ``BatchedHOISim`` with ``physics_backend="threads"`` on all the machine's cores (N = 4 × cores)
  warp <device> N    ``physics_backend="warp"``: N worlds of one padded model stepped at once on the device; obs,
                     AMP features, rewards and resets are the CPU env's numpy code (host copies every step)
  train <device>     ``padhoi experts train --backend warp --device cuda`` for ``--train-seconds`` into a scratch
                     checkpoint folder: samples / wall seconds after the first rollout (kernel compile excluded)
Samples/s = worlds × control steps / wall s (median of ``--rounds``, after one warm-up round that compiles).
Without a CUDA device the warp/train rows print "not measured: no device" (unless ``--device cpu``): a projected
number is never printed as a measurement.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from padhoi.sim.configuration_sim import SimConfig, default_task_config
from padhoi.sim.vec_env import BatchedHOISim


def _cuda_name() -> str | None:
    try:
        import torch

        return torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    except Exception:  # noqa: BLE001 - no driver, no torch CUDA build: no device
        return None


def env_samples_per_s(task: str, n: int, sim: SimConfig, steps: int, rounds: int) -> float:
    """Median samples/s of ``BatchedHOISim.step`` over ``rounds`` rounds of ``steps`` control steps (one warm-up)."""
    env = BatchedHOISim(task, n, sim=sim, task_config=default_task_config(task), seed=0)
    env.reset()
    rng = np.random.default_rng(0)
    actions = rng.uniform(-0.5, 0.5, (steps, n, env.num_actions))
    rates = []
    for r in range(rounds + 1):
        t0 = time.perf_counter()
        for a in actions:
            env.step(a)
        if r:  # round 0 compiles kernels / scenes
            rates.append(n * steps / (time.perf_counter() - t0))
    return statistics.median(rates)


def train_samples_per_s(task: str, device: str, n: int, seconds: float) -> tuple[float, str]:
    """Samples/s of ``padhoi experts train --backend warp`` on ``device`` for ``seconds`` (fresh scratch run;
    rate from the two saved states, so kernel compile and the first rollout are excluded)."""
    import json

    root = tempfile.mkdtemp(prefix="bench_gpu_train_")
    state = Path(root) / task / "latest" / "state.json"
    base = [sys.executable, "-m", "flows.cli", "experts", "train", "--task", task, "--backend", "warp"]
    base += ["--device", device, "--n-envs", str(n), "--checkpoint-dir", root]
    try:
        subprocess.run(
            [*base, "--samples", str(n * 64)], check=True, capture_output=True
        )  # compile + 2 rollouts
        s0 = json.loads(state.read_text())
        subprocess.run(
            [*base, "--samples", str(10**12), "--minutes", str(seconds / 60)], check=True, capture_output=True
        )
        s1 = json.loads(state.read_text())
        rate = (s1["samples"] - s0["samples"]) / max(s1["wall_s"] - s0["wall_s"], 1e-9)
        return rate, f"{s1['samples'] - s0['samples']} samples in {s1['wall_s'] - s0['wall_s']:.0f} s"
    finally:
        shutil.rmtree(root, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="sit")
    ap.add_argument("--worlds", type=int, nargs="+", default=[1024, 4096, 8192])
    ap.add_argument("--steps", type=int, default=30, help="control steps per round")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--device", default="cuda", help="Warp device of the warp rows: cuda | cpu")
    ap.add_argument("--train-seconds", type=float, default=120.0, help="0 = no training row")
    a = ap.parse_args()
    cores = os.cpu_count() or 1
    gpu = _cuda_name()
    card = gpu if a.device.startswith("cuda") else f"Warp CPU device ({platform.processor() or 'cpu'})"
    print(f"# bench_gpu: task {a.task}, {cores} CPU cores, device: {card or 'none'}")
    print(f"# command: python benchmarks/{os.path.basename(__file__)} {' '.join(sys.argv[1:])}")
    print("| row | worlds | samples/s | note |\n|---|---:|---:|---|")
    n_cpu = 4 * cores
    rate = env_samples_per_s(a.task, n_cpu, SimConfig(physics_backend="threads"), a.steps, a.rounds)
    print(
        f"| cpu threads ({cores} cores) | {n_cpu} | {rate:,.0f} | BatchedHOISim.step, MuJoCo C |", flush=True
    )
    if a.device.startswith("cuda") and gpu is None:
        for n in a.worlds:
            print(f"| warp cuda | {n} | not measured: no device | |")
        if a.train_seconds > 0:
            print("| train cuda | | not measured: no device | |")
        return
    for n in a.worlds:
        sim = SimConfig(physics_backend="warp", warp_device=a.device)
        rate = env_samples_per_s(a.task, n, sim, a.steps, a.rounds)
        print(f"| warp {a.device} | {n} | {rate:,.0f} | {card} |", flush=True)
    if a.train_seconds > 0:
        n = a.worlds[min(1, len(a.worlds) - 1)]
        torch_device = "cuda" if a.device.startswith("cuda") else "cpu"
        rate, note = train_samples_per_s(a.task, torch_device, n, a.train_seconds)
        print(f"| train {a.device} | {n} | {rate:,.0f} | {note}; {card} |")


if __name__ == "__main__":
    main()
