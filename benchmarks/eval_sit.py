"""Sit expert candidates side by side: strict success, falls, seated posture and naturalness on three start sets.

    python benchmarks/eval_sit.py --objects .padhoi/artifacts/objects/<key> FOLDER [FOLDER ...] [--episodes 32] [--seed 2718]

FOLDER: a shipped expert (``policy.pt``) or a training checkpoint (``latest``/``best``; copied to a temporary folder and
exported there, so a live run's folder is never written). Start sets (deterministic policy, one seed):

* clip: every episode starts at a frame of an authored ``sit_down`` clip at its chair (object-aware RSI, no tracking
  reward in evaluation): can the expert finish sitting down and stay seated?
* back: 0.5–1.0 m in front of the chair (±30° of its front), turned away from it ±30° (the reverse curriculum's
  first stage: a person about to sit down);
* near: 0.4–1.5 m from the chair, random heading (the tracking stage's own non-RSI starts);
* paper: the paper's ranges (``default_task_config``): what the fixed ship evaluation measures.

Each cell: strict success / any-frame success / falls; then the seated posture over frames near the seat (hip / knee
angle, torso tilt, degrees) and the naturalness score (``padhoi.rl.naturalness``, the same judge for every folder).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from padhoi.rl.evaluate import posture_figures, run_expert
from padhoi.rl.naturalness import judge_for
from padhoi.rl.training_checkpoint import policy_from_folder
from padhoi.rl.training_reference import load_reference
from padhoi.sim.configuration_sim import SimConfig, default_task_config


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--objects", required=True, help="objects artifact folder (its chairs)")
    ap.add_argument("--episodes", type=int, default=32)
    ap.add_argument("--seed", type=int, default=2718)
    a = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    ref = load_reference(SimConfig(), ("walk",), ("authored:sit_down",), 1.0, a.objects, "sit")
    judge, what = judge_for("sit")
    sets = {
        "clip": (default_task_config("sit", rsi_prob=1.0), ref.sample_state),
        "back": (
            default_task_config(
                "sit",
                start_distance=(0.5, 1.0),
                start_arc_deg=30.0,
                back_to_object_prob=1.0,
                start_yaw_jitter_deg=30.0,
            ),
            None,
        ),
        "near": (default_task_config("sit", start_distance=(0.4, 1.5)), None),
        "paper": (default_task_config("sit"), None),
    }
    print(f"sit, {a.episodes} episodes per cell, seed {a.seed}; naturalness judge: {what}")
    print(
        "| expert | "
        + " | ".join(f"{k}: strict / any / falls" for k in sets)
        + " | paper: hip / knee / tilt | naturalness |"
    )
    print("|---" * (len(sets) + 3) + "|")
    for folder in a.folders:
        pol = policy_from_folder(folder)
        cells, post, nat = [], {}, float("nan")
        for name, (tc, reset) in sets.items():
            seen: list[np.ndarray] = []

            def keep(x: np.ndarray) -> np.ndarray:
                seen.append(np.asarray(x, np.float32))  # noqa: B023 -- used within this iteration
                return np.zeros(len(x))

            res = run_expert(
                pol,
                "sit",
                a.episodes,
                n_envs=min(16, a.episodes),
                task_config=tc,
                objects=a.objects,
                seed=a.seed,
                reset_state_fn=reset,
                record=True,
                style_fn=keep,
            )
            f = res.figures()
            cells.append(f"{f['strict_success_rate']:.0%} / {f['success_rate']:.0%} / {f['fall_rate']:.0%}")
            if name == "paper":
                post = posture_figures("sit", res.records)
                nat = judge.score(np.concatenate(seen, 0))
        pose = " / ".join(
            f"{post.get(k, float('nan')):.0f}"
            for k in ("seated_hip_deg", "seated_knee_deg", "seated_torso_tilt_deg")
        )
        print(f"| {folder} | " + " | ".join(cells) + f" | {pose} | {nat:.3f} |", flush=True)


if __name__ == "__main__":
    main()
