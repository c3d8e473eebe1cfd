"""Data-engine scale benchmark (issue 21): wall time and peak memory per stage for N simulated episodes.

    python benchmarks/bench_engine.py [--episodes 8,32,128] [--frames 60] [--task sit] [--profile smoke]
        [--set key=value ...] [--store DIR] [--note TEXT]

For every N, the stages ``rollouts → retarget → refine → shards → diffusion`` run through the pipeline
(``padhoi.pipeline.Pipeline.run``, the same stage functions as ``padhoi run``) on the ``--profile`` (smoke: tiny
models and iteration budgets) with N episodes of ``--task`` of ``--frames`` frames each. Every failed or fallen
episode is kept (``rollouts.drop_failures/drop_falls = false``) and refined (``refine.max_episodes = N``), so all N
reach every stage. The diffusion row is one epoch: ``ceil(train windows / batch)`` optimiser steps (the window count
read from a 1-step run of the same stage first, not timed). Upstream stages (objects, motions, body shape, experts,
retargeter) are computed once beforehand and reused.

Each (N, stage) runs in a fresh child process (upstream cached), so memory is per stage:
``peak RSS`` = the child's ``ru_maxrss`` (resource.getrusage, RUSAGE_SELF) minus its RSS (/proc/self/status VmRSS)
just before the stage (after importing torch and mujoco), i.e. what the stage itself added, in MB (the stage's own
lazy imports, e.g. the body model or the text encoder, included). Time is the stage's own
duration (``StageRun.duration_s``: compute, write and publish). ``/ep`` columns are per episode; ``frames`` are the
stage's input frames (N × --frames). The last line projects the paper's counts (≈4,500 rollouts × 300 frames)
linearly from the largest N's per-frame cost — a **projection**, not a measurement (refine and diffusion costs do
not scale with frames alone; the smoke profile's iteration budgets and model sizes are far below the paper's).
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench_machine import machine

STAGES = ("rollouts", "retarget", "refine", "shards", "diffusion")
UPSTREAM = ("objects", "motions", "body_shape", "experts", "retargeter")
PAPER_EPISODES, PAPER_FRAMES = 4500, 300


def overrides(store: Path, task: str, episodes: int, frames: int, extra: list[str]) -> list[str]:
    """Config overrides of one N: ``episodes`` episodes of ``task``, ``frames`` frames each, all kept."""
    return [
        f"store.root={store}",
        "runner.kind=threads",
        "runner.max_workers=1",
        f"experts.tasks={json.dumps([task])}",
        "experts.eval_episodes=1",
        f"rollouts.tasks={json.dumps([task])}",
        f"rollouts.episodes.{task}={episodes}",
        f"rollouts.episodes_per_chunk={min(episodes, 32)}",
        f"rollouts.n_envs={min(episodes, 16)}",
        f"rollouts.scenes.{task}.episode_frames={frames}",
        f"rollouts.min_frames={min(30, frames)}",
        "rollouts.drop_failures=false",
        "rollouts.drop_falls=false",
        "rollouts.video=false",
        "retarget.max_episodes=null",
        f"refine.max_episodes={episodes}",
        *extra,
    ]


def _rss_mb() -> float:
    """Current resident set size of this process [MB] (/proc/self/status VmRSS)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def child(stage: str, profile: str, sets: list[str]) -> dict[str, Any]:
    """Run ``stage`` (upstream cached) in this process → duration [s], RSS before [MB], peak RSS added [MB]."""
    from padhoi.pipeline import Pipeline, load_config

    figures: dict[str, Any] = {}
    if stage == "diffusion":  # one epoch: the window count of a 1-step run (not timed) sets the step count
        probe = Pipeline(load_config(profile, [*sets, "diffusion.train.steps=1"])).run([stage])[stage]
        cfg = load_config(profile, sets)
        batch = cfg.diffusion.train.batch_size
        steps = max(1, math.ceil(int(probe.figures["train_windows"]) / batch))
        sets = [*sets, f"diffusion.train.steps={steps}"]
        figures = {"train_windows": probe.figures["train_windows"], "steps": steps, "batch": batch}
    import torch  # noqa: F401  (the heavy imports every stage makes, before the baseline RSS)

    try:
        import mujoco  # noqa: F401
    except ImportError:
        pass
    before = _rss_mb()
    run = Pipeline(load_config(profile, sets)).run([stage], force=[stage])[stage]
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # kB on Linux
    if run.status != "computed":
        raise RuntimeError(f"{stage} was {run.status}, expected computed (store not fresh?)")
    return {
        "seconds": run.duration_s,
        "rss_before_mb": before,
        "peak_added_mb": max(0.0, peak - before),
        **figures,
    }


def run_child(stage: str, profile: str, sets: list[str]) -> dict[str, Any]:
    """``child`` in a fresh interpreter (same core affinity); its JSON result."""
    cmd = [sys.executable, __file__, "--child", stage, "--profile", profile, "--sets-json", json.dumps(sets)]
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1])
    if out.returncode != 0:
        raise RuntimeError(f"{stage} child failed ({out.returncode}):\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", default="8,32,128", help="comma list of episode counts N")
    ap.add_argument("--frames", type=int, default=60, help="frames per episode (30 Hz control frames)")
    ap.add_argument("--task", default="sit")
    ap.add_argument("--profile", default="smoke")
    ap.add_argument("--set", dest="sets", action="append", default=[], help="extra config override")
    ap.add_argument("--store", help="artifact store root (default: a fresh temporary folder)")
    ap.add_argument("--note", default="", help="printed with the machine line (what else loads the machine)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--sets-json", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(child(a.child, a.profile, json.loads(a.sets_json))))
        return
    from padhoi.pipeline import Pipeline, load_config

    store = Path(a.store) if a.store else Path(tempfile.mkdtemp(prefix="bench_engine_")) / "store"
    ns = [int(n) for n in a.episodes.split(",")]
    t0 = time.perf_counter()
    Pipeline(load_config(a.profile, overrides(store, a.task, ns[0], a.frames, a.sets))).run(list(UPSTREAM))
    print(f"upstream ({', '.join(UPSTREAM)}) computed once in {time.perf_counter() - t0:.1f} s", flush=True)
    rows: dict[tuple[int, str], dict[str, Any]] = {}
    for n in ns:
        sets = overrides(store, a.task, n, a.frames, a.sets)
        for stage in STAGES:
            rows[n, stage] = run_child(stage, a.profile, sets)
            print(f"N={n} {stage}: {rows[n, stage]}", flush=True)
    print(f"\nmachine: {machine()}" + (f"; {a.note}" if a.note else ""))
    print(f"command: {shlex.join(['python', *sys.argv])}")
    print(
        f"profile {a.profile}, task {a.task}, {a.frames} frames/episode; time = stage duration; "
        "peak = child ru_maxrss − RSS before the stage (MB)\n"
    )
    print("| stage | N | frames | s | s/ep | ms/frame | peak MB | peak MB/ep |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for stage in STAGES:
        for n in ns:
            r = rows[n, stage]
            note = (
                f" ({r['steps']} steps × {r['batch']}, {r['train_windows']} windows)"
                if stage == "diffusion"
                else ""
            )
            print(
                f"| {stage}{note} | {n} | {n * a.frames} | {r['seconds']:.1f} | {r['seconds'] / n:.3f} "
                f"| {1000 * r['seconds'] / (n * a.frames):.2f} | {r['peak_added_mb']:.0f} | {r['peak_added_mb'] / n:.2f} |"
            )
    big = max(ns)
    total = sum(rows[big, s]["seconds"] for s in STAGES)
    per_frame = total / (big * a.frames)
    proj = per_frame * PAPER_EPISODES * PAPER_FRAMES
    print(
        f"\nprojection (not measured): {PAPER_EPISODES:,} episodes × {PAPER_FRAMES} frames at N={big}'s "
        f"{1000 * per_frame:.2f} ms/frame over these five stages ≈ {proj / 3600:.1f} h on this core, "
        f"{a.profile} profile budgets (the paper's refinement iterations and diffusion size cost more per frame)"
    )


if __name__ == "__main__":
    main()
