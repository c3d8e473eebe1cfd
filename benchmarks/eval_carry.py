"""Carry expert candidates side by side on the same start distributions (deterministic, one seed).

    python benchmarks/eval_carry.py --objects .padhoi/artifacts/objects/<key> FOLDER [FOLDER ...]
        [--episodes 32] [--seed 2026] [--clip omomo_demo:sub3_largebox_003]

FOLDER: a shipped expert (``policy.pt``) or a training checkpoint (``latest``/``best``; it is copied to a temporary
folder and exported there, so a live run's folder is never written). Columns (success = the box rests within 0.2 m of
the goal after being lifted; "clean" = success in an episode that did not also fall):

* held, clip goal: every episode starts at a held-and-lifted frame of the clip, goal = the clip's own put-down spot
  (what ``rollouts.held_starts`` + ``rollouts.scenes.carry.rsi_clip_goal`` generate), ends at a drop;
* held, paper goals: held starts, goals 1.5–3 m from the box (the paper's), ends at a drop;
* lowering, clip goal: starts within 1 s before the clip's put-down, clip goal;
* paper ranges: box on the floor 3–4 m away (no RSI).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from padhoi.rl.evaluate import run_expert
from padhoi.rl.training_checkpoint import policy_from_folder
from padhoi.sim.configuration_sim import SimConfig, default_task_config


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--objects", required=True, help="objects artifact folder holding the clip's box")
    ap.add_argument("--episodes", type=int, default=32)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--clip", default="omomo_demo:sub3_largebox_003")
    ap.add_argument("--n-envs", type=int, default=16)
    args = ap.parse_args()
    from padhoi.sim.interaction_reference import InteractionReference
    from padhoi.sim.reference import load_interaction_records
    from padhoi.sim.tasks import get_task
    from padhoi.sim.vec_env import _as_scene_objects

    inter = InteractionReference(
        load_interaction_records([args.clip]), _as_scene_objects(args.objects, get_task("carry")), SimConfig()
    )
    held = default_task_config("carry", rsi_prob=1.0, terminate_on_drop=True)
    columns = {
        "held, clip goal": (
            held.model_copy(update={"rsi_clip_goal": True}),
            lambda r: inter.sample_state(r, held_only=True),
        ),
        "held, paper goals": (held, lambda r: inter.sample_state(r, held_only=True)),
        "lowering, clip goal": (
            held.model_copy(update={"rsi_clip_goal": True}),
            lambda r: inter.sample_state(r, lowering_only=True),
        ),
        "paper ranges": (default_task_config("carry"), None),
    }
    rows = {}
    for folder in args.folders:
        pol = policy_from_folder(folder)
        row = {}
        for name, (tc, fn) in columns.items():
            res = run_expert(
                pol,
                "carry",
                args.episodes,
                n_envs=args.n_envs,
                task_config=tc,
                objects=args.objects,
                seed=args.seed,
                reset_state_fn=fn,
            )
            fig = res.figures()
            row[name] = {
                "success": fig["success_rate"],
                "clean_success": fig["clean_success_rate"],
                "falls": fig["fall_rate"],
            }
        rows[str(folder)] = row
        print(
            f"| {folder} | "
            + " | ".join(
                f"{v['success']:.1%} ({v['clean_success']:.1%} clean) / {v['falls']:.0%}"
                for v in row.values()
            )
            + " |",
            flush=True,
        )
    print(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
