"""Rollouts episodes/s vs task-runner workers: a local Ray instance beside the ``threads`` runner, one run.

    python benchmarks/bench_ray_rollouts.py [--workers 1,2] [--runners threads,ray] [--tasks sit,climb]
        [--episodes 8] [--episodes-per-chunk 2] [--rounds 1] [--profile smoke] [--set key=value] [--note TEXT]

Each row is one ``padhoi run rollouts`` flow (``flows.pipeline.run_flow``) with ``runner.kind`` and
``runner.max_workers`` set: the rollouts stage is computed the way every flow computes it, one Prefect
task per chunk of ``--episodes-per-chunk`` episodes (``padhoi.rl.stage.rollout_parts``; one writer per
chunk file) submitted to the runner (Ray: one Ray task per chunk, in Ray worker processes of a fresh
local instance with ``max_workers`` CPUs), then the finalise in the flow's process (no videos). Its
upstream stages (objects, shipped experts evaluated on one episode) are computed once beforehand and
reused by every row; the rollouts artifact is removed before each row, so every row rolls out the
same episodes (same seeds: the figures are checked equal across rows).

``rollouts s``: the stage's own duration (first part submitted to published); ``flow s``: the whole
flow run, including starting and stopping the runner (Ray: once per flow run) and the reused stages.
Rounds are interleaved (every row once per round); medians are reported.
"""

from __future__ import annotations

import argparse
import json
import shlex
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench_machine import machine

from flows.pipeline import run_flow
from padhoi.pipeline import Pipeline, load_config


def rollouts_row(profile: str, overrides: list[str], kind: str, workers: int) -> dict[str, Any]:
    """One ``rollouts`` flow run on ``kind`` with ``workers`` workers (the rollouts artifact removed first)."""
    sets = [*overrides, f"runner.kind={kind}", f"runner.max_workers={workers}"]
    store = Pipeline(load_config(profile, sets)).store
    for man in store.list("rollouts"):
        store.remove("rollouts", man.key)
    t0 = time.perf_counter()
    rows = run_flow("rollouts", profile, sets)
    flow_s = time.perf_counter() - t0
    (row,) = [r for r in rows if r["stage"] == "rollouts"]
    assert row["status"] == "computed", row
    man = store.manifest("rollouts", row["ref"].split(":", 1)[1])
    figures = {k: man.figures[k] for k in ("episodes", "kept", "chunks", "frames")}
    return {"stage_s": man.duration_s, "flow_s": flow_s, "figures": figures}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", default="1,2", help="comma-separated runner.max_workers values")
    ap.add_argument("--runners", default="threads,ray", help="comma-separated runner.kind values")
    ap.add_argument("--tasks", default="sit,climb", help="rollouts (and experts) tasks")
    ap.add_argument("--episodes", type=int, default=8, help="episodes per task")
    ap.add_argument("--episodes-per-chunk", type=int, default=2, help="episodes per chunk = per Ray task")
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--profile", default="smoke")
    ap.add_argument("--set", dest="sets", action="append", default=[], help="extra config override")
    ap.add_argument("--note", default="", help="printed with the machine line (e.g. what else loads it)")
    a = ap.parse_args()
    tasks = a.tasks.split(",")
    root = Path(tempfile.mkdtemp(prefix="bench_ray_rollouts_"))
    overrides = [
        f"store.root={root / 'store'}",
        f"experts.tasks={json.dumps(tasks)}",
        "experts.eval_episodes=1",
        f"rollouts.tasks={json.dumps(tasks)}",
        *(f"rollouts.episodes.{t}={a.episodes}" for t in tasks),
        f"rollouts.episodes_per_chunk={a.episodes_per_chunk}",
        f"rollouts.n_envs={min(a.episodes, a.episodes_per_chunk)}",
        "rollouts.video=false",
        *a.sets,
    ]
    t0 = time.perf_counter()
    Pipeline(load_config(a.profile, overrides)).run(["experts"])  # upstream once, reused by every row
    print(f"upstream (objects, experts) computed in {time.perf_counter() - t0:.1f} s", flush=True)
    configs = [(k, int(w)) for k in a.runners.split(",") for w in a.workers.split(",")]
    res: dict[tuple[str, int], list[dict[str, Any]]] = {c: [] for c in configs}
    for r in range(a.rounds):
        for kind, workers in configs:
            out = rollouts_row(a.profile, overrides, kind, workers)
            res[kind, workers].append(out)
            print(f"round {r} {kind} x{workers}: {out}", flush=True)
    figures = {json.dumps(o["figures"], sort_keys=True) for rows in res.values() for o in rows}
    assert len(figures) == 1, f"rows rolled out different episodes: {figures}"
    fig = json.loads(figures.pop())
    med = {
        c: {k: statistics.median(o[k] for o in rows) for k in ("stage_s", "flow_s")}
        for c, rows in res.items()
    }
    print(f"\nmachine: {machine()}" + (f"; {a.note}" if a.note else ""))
    print(f"command: {shlex.join(['python', *sys.argv])}")
    print(
        f"{fig['episodes']} episodes ({', '.join(tasks)}; {fig['frames']} frames) in {fig['chunks']} chunks of "
        f"{a.episodes_per_chunk}, medians of {a.rounds} round(s)\n"
    )
    print("| runner | workers | rollouts s | episodes/s | frames/s | × threads, same workers | flow s |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for kind, workers in configs:
        m = med[kind, workers]
        base = med.get(("threads", workers))
        ratio = f"{base['stage_s'] / m['stage_s']:.2f}" if base else "–"
        print(
            f"| {kind} | {workers} | {m['stage_s']:.1f} | {fig['episodes'] / m['stage_s']:.3f} | "
            f"{fig['frames'] / m['stage_s']:.1f} | {ratio} | {m['flow_s']:.1f} |"
        )


if __name__ == "__main__":
    main()
