"""Throughput of the batched HOI env vs the raw physics ceiling (interleaved rounds, medians).

    python benchmarks/bench_env.py [--envs 64] [--steps 40] [--rounds 7] [--threads 2]

Rows (all on the env's own compiled carry scenes, physics_dt 1/120, 4 substeps per control step):
  raw serial / raw threads       physics steps/s of bare mj_step on the N env scenes compiled without
                                 the state sensors, 1 thread / a thread pool over the scenes: the ceiling
  raw +sensors serial            the env's own models (state sensors evaluated every mj_step): what
                                 the sensors would cost if they were not disabled between control steps
  rollout threads                mujoco.rollout (persistent C++ pool, GIL released), the N env models,
                                 one call per control step (nstep = substeps), state fed back, open loop
  env serial / env threads       HOIVecEnv.step (physics + gather + obs + reward + infos + auto-reset),
                                 samples/s × substeps
η = env ÷ raw at the same thread count; scaling = threads ÷ serial. Every round runs every row
once (interleaved), so a load change hits all rows alike. The serial rows are also timed in CPU
time of the main thread (``time.thread_time``): on a loaded machine that η is the robust one.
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
from padhoi.sim.scene import compile_scene_model
from padhoi.sim.vec_env import make_vec_env


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=40, help="control steps per round")
    ap.add_argument("--rounds", type=int, default=7)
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
    scenes = envs["serial"].sim.scenes
    # raw scenes: the env's scenes (same object set) without sensors / with sensors, in the standing state
    raw = [
        (m := compile_scene_model(sc.cfg, sc.obj, sc.fixed, sensors=False), mujoco.MjData(m)) for sc in scenes
    ]
    withsens = [(sc.model, mujoco.MjData(sc.model)) for sc in scenes]
    for pairs in (raw, withsens):
        for (_m, d), sc in zip(pairs, scenes, strict=False):
            d.qpos[:] = sc.data.qpos
            d.ctrl[:] = sc.spec.default_pose
    pool = ThreadPoolExecutor(th)
    chunks = np.array_split(np.arange(n), th)

    def raw_chunk(idx, pairs=raw):
        for i in idx:
            m, d = pairs[i]
            for _ in range(T * sub):
                mujoco.mj_step(m, d)

    models = [m for m, _ in withsens]  # rollout returns sensordata: give it the env's sensor models
    datas = [mujoco.MjData(models[0]) for _ in range(th)]
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.zeros((n, mujoco.mj_stateSize(models[0], spec)))
    for i, (m, d) in enumerate(withsens):
        mujoco.mj_getState(m, d, state0[i], spec)
    ctrl = np.tile(scenes[0].spec.default_pose, (n, sub, 1))
    ro_state = np.zeros((n, sub, state0.shape[1]))
    ro_sens = np.zeros((n, sub, models[0].nsensordata))
    acts = np.zeros((n, envs["serial"].action_space.shape[0]), np.float32)
    names = (
        "raw serial",
        "raw threads",
        "raw +sensors serial",
        "rollout threads",
        "env serial",
        "env threads",
    )
    res: dict[str, list[float]] = {k: [] for k in names}
    cpu: dict[str, list[float]] = {k: [] for k in ("raw serial", "raw +sensors serial", "env serial")}
    loads = []
    with rollout.Rollout(nthread=th) as ro:
        for _ in range(a.rounds):
            loads.append(os.getloadavg()[0])
            t, c = time.perf_counter(), time.thread_time()
            raw_chunk(np.arange(n))
            res["raw serial"].append(n * T * sub / (time.perf_counter() - t))
            cpu["raw serial"].append(n * T * sub / (time.thread_time() - c))
            t = time.perf_counter()
            list(pool.map(raw_chunk, chunks))
            res["raw threads"].append(n * T * sub / (time.perf_counter() - t))
            t, c = time.perf_counter(), time.thread_time()
            raw_chunk(np.arange(n), withsens)
            res["raw +sensors serial"].append(n * T * sub / (time.perf_counter() - t))
            cpu["raw +sensors serial"].append(n * T * sub / (time.thread_time() - c))
            st = state0.copy()
            t = time.perf_counter()
            for _ in range(T):
                ro.rollout(
                    models, datas, st, ctrl, nstep=sub, state=ro_state, sensordata=ro_sens, skip_checks=True
                )
                st = ro_state[:, -1].copy()
            res["rollout threads"].append(n * T * sub / (time.perf_counter() - t))
            for k, e in envs.items():
                t, c = time.perf_counter(), time.thread_time()
                for _ in range(T):
                    e.step(acts)
                res[f"env {k}"].append(n * T * sub / (time.perf_counter() - t))
                if k == "serial":
                    cpu["env serial"].append(n * T * sub / (time.thread_time() - c))
    med = {k: statistics.median(v) for k, v in res.items()}
    print(
        f"envs={n} control_steps/round={T} substeps={sub} threads={th} rounds={a.rounds} "
        f"load avg (1 min) {min(loads):.2f}-{max(loads):.2f}"
    )
    print(f"{'pipeline':<20}{'physics steps/s':>16}{'samples/s':>12}")
    for k, v in med.items():
        print(f"{k:<20}{v:>16,.0f}{v / sub:>12,.0f}")
    mc = {k: statistics.median(v) for k, v in cpu.items()}
    print(
        f"cpu-time rows (main thread): raw serial {mc['raw serial']:,.0f}, raw +sensors serial "
        f"{mc['raw +sensors serial']:,.0f}, env serial {mc['env serial']:,.0f} physics steps/s"
    )
    print(
        f"eta serial, cpu time = {mc['env serial'] / mc['raw serial']:.2f} "
        f"(raw with/without sensors {mc['raw +sensors serial'] / mc['raw serial']:.2f})"
    )
    s_raw, s_env = med["raw threads"] / med["raw serial"], med["env threads"] / med["env serial"]
    print(
        f"eta serial  (env/raw, 1 thread)  = {med['env serial'] / med['raw serial']:.2f} "
        f"(vs raw with sensors every step {med['env serial'] / med['raw +sensors serial']:.2f})"
    )
    print(f"eta threads (env/raw, {th} threads) = {med['env threads'] / med['raw threads']:.2f}")
    print(f"eta threads vs 1-core raw ceiling x{th} = {med['env threads'] / (th * med['raw serial']):.2f}")
    print(
        f"thread scaling raw = {s_raw:.2f}x, env = {s_env:.2f}x (env/raw scaling {s_env / s_raw:.2f}), "
        f"rollout/raw-threads = {med['rollout threads'] / med['raw threads']:.2f}, "
        f"raw with/without sensors = {med['raw +sensors serial'] / med['raw serial']:.2f}"
    )
    pool.shutdown()
    for e in envs.values():
        e.close()


if __name__ == "__main__":
    main()
