"""Throughput of the batched HOI env vs the raw physics ceiling (interleaved rounds, medians).

    python benchmarks/bench_env.py [--envs 32] [--steps 100] [--rounds 5]

Rows (all on the same compiled carry scene, physics_dt 1/120, 4 substeps per control step):
  raw mj_step serial           physics steps/s of bare mj_step on N scenes, 1 thread (ceiling, 1 core)
  raw mj_step threads          same with a thread pool over the scenes (ceiling, all cores)
  mujoco.rollout threads       mujoco.rollout (persistent pool) stepping the same N states, open loop
  env serial / env threads     HOIVecEnv.step (physics + gather + obs + reward + auto-reset), samples/s × substeps
η = env ÷ raw at the same thread count; scaling = threads ÷ serial.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np
from mujoco import rollout

from padhoi.sim.configuration_sim import SimConfig, default_task_config
from padhoi.sim.vec_env import make_vec_env


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--envs", type=int, default=32)
    ap.add_argument("--steps", type=int, default=100, help="control steps per round")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 2)
    a = ap.parse_args()
    n, T, th = a.envs, a.steps, a.threads
    tc = default_task_config("carry", episode_frames=10_000)  # no timeouts inside a round
    envs = {
        "serial": make_vec_env("carry", n, sim=SimConfig(physics_backend="serial"), task_config=tc, seed=0),
        "threads": make_vec_env("carry", n, sim=SimConfig(num_threads=th), task_config=tc, seed=0),
    }
    sub = SimConfig().substeps
    for e in envs.values():
        e.reset()
    # raw scenes: copies of the env's compiled models/datas (same object set) in the standing state
    raw = [(sc.model, mujoco.MjData(sc.model)) for sc in envs["serial"].sim.scenes]
    for (m, d), sc in zip(raw, envs["serial"].sim.scenes):
        d.qpos[:] = sc.data.qpos
        d.ctrl[:] = sc.spec.default_pose
    pool = ThreadPoolExecutor(th)
    chunks = np.array_split(np.arange(n), th)

    def raw_chunk(idx):
        for i in idx:
            m, d = raw[i]
            for _ in range(T * sub):
                mujoco.mj_step(m, d)

    # mujoco.rollout needs identical model sizes: use env 0's model for every state
    m0 = raw[0][0]
    datas = [mujoco.MjData(m0) for _ in range(th)]
    state0 = np.zeros((n, mujoco.mj_stateSize(m0, mujoco.mjtState.mjSTATE_FULLPHYSICS)))
    for i in range(n):
        mujoco.mj_getState(m0, raw[0][1], state0[i], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    ctrl = np.tile(envs["serial"].sim.spec.default_pose, (n, T * sub, 1))
    acts = np.zeros((n, 32), np.float32)
    res: dict[str, list[float]] = {k: [] for k in ("raw serial", "raw threads", "rollout threads", "env serial", "env threads")}
    with rollout.Rollout(nthread=th) as ro:
        for _ in range(a.rounds):
            t = time.perf_counter()
            raw_chunk(np.arange(n))
            res["raw serial"].append(n * T * sub / (time.perf_counter() - t))
            t = time.perf_counter()
            list(pool.map(raw_chunk, chunks))
            res["raw threads"].append(n * T * sub / (time.perf_counter() - t))
            t = time.perf_counter()
            ro.rollout([m0] * n, datas, state0, ctrl)
            res["rollout threads"].append(n * T * sub / (time.perf_counter() - t))
            for k, e in envs.items():
                t = time.perf_counter()
                for _ in range(T):
                    e.step(acts)
                res[f"env {k}"].append(n * T * sub / (time.perf_counter() - t))
    med = {k: statistics.median(v) for k, v in res.items()}
    print(f"envs={n} control_steps/round={T} substeps={sub} threads={th} rounds={a.rounds}")
    print(f"{'pipeline':<18}{'physics steps/s':>16}{'samples/s':>12}")
    for k, v in med.items():
        print(f"{k:<18}{v:>16,.0f}{v / sub:>12,.0f}")
    print(f"eta serial  (env/raw, 1 thread)  = {med['env serial'] / med['raw serial']:.2f}")
    print(f"eta threads (env/raw, {th} threads) = {med['env threads'] / med['raw threads']:.2f}")
    print(f"eta threads vs 1-core raw ceiling x{th} = {med['env threads'] / (th * med['raw serial']):.2f}")
    print(f"thread scaling raw = {med['raw threads'] / med['raw serial']:.2f}x, env = {med['env threads'] / med['env serial']:.2f}x, "
          f"rollout/raw-threads = {med['rollout threads'] / med['raw threads']:.2f}")
    pool.shutdown()
    for e in envs.values():
        e.close()


if __name__ == "__main__":
    main()
