"""``padhoi rl ...``: train experts (resumable), evaluate checkpoints, ship small experts into the repo."""

from __future__ import annotations

import json
import shlex
from pathlib import Path
from typing import Annotated

import typer

app = typer.Typer(help="RL experts: PPO + adversarial motion prior (train / evaluate / ship).", no_args_is_help=True)


@app.command()
def train(
    task: Annotated[list[str], typer.Option("--task", help="carry | sit | climb (repeatable; rotated in chunks)")],
    samples: int = typer.Option(2_000_000, help="train each task until this many samples in total"),
    chunk_samples: int = typer.Option(0, help="rotate tasks every this many samples (0 = one task at a time)"),
    checkpoint_dir: str = typer.Option(".padhoi/training", help="checkpoint root (resumes from <dir>/<task>/latest)"),
    device: str = typer.Option("cpu", help="cpu | cuda | auto"),
    n_envs: int = typer.Option(0, help="parallel scenes (0 = config)"),
    seed: int = 0,
    threads: int = typer.Option(1, help="torch threads"),
    config_json: str = typer.Option("", help="TaskTrainConfig as JSON (default: the pydantic defaults)"),
    objects: str = typer.Option("", help="objects artifact folder (default: the built-in fallback objects)"),
    init_from: str = typer.Option("", help="fresh runs only: start from this checkpoint folder of another task "
                                  "with the same observation layout (e.g. .padhoi/training/sit/latest for climb)"),
) -> None:
    """Train (resuming) each task's expert; GPU: ``--device cuda --n-envs 512``."""
    from padhoi.rl.train import main

    main(task, samples, chunk_samples, checkpoint_dir, device, n_envs, seed, threads, config_json, objects, init_from)


def _evaluate_folder(folder: Path, task: str, episodes: int, seed: int, n_envs: int, objects: str = "",
                     scene: str = "", held_starts: str = "") -> dict:
    """Deterministic figures of the expert in ``folder``: paper ranges, or ``scene`` (TaskConfig overrides as JSON);
    ``objects`` = an objects artifact folder (default: the fallback set); ``held_starts`` = an ``omomo_demo:<clip>``
    whose held-and-lifted frames start every episode (carry), which then ends at a drop."""
    from padhoi.rl.amp import load_discriminator
    from padhoi.rl.evaluate import run_expert
    from padhoi.rl.policy import ExpertPolicy
    from padhoi.rl.train import export_checkpoint
    from padhoi.sim.configuration_sim import SimConfig, default_task_config

    policy = ExpertPolicy.load(export_checkpoint(folder) / "policy.pt")
    disc = folder / "disc.pt"
    style = load_discriminator(disc).style_reward if disc.exists() else None
    try:
        overrides = json.loads(scene) if scene else {}
    except json.JSONDecodeError as exc:
        raise typer.BadParameter(f"--scene must be a JSON object of TaskConfig fields, e.g. '{{\"max_top_height\": 0.3}}' ({exc})")
    if not isinstance(overrides, dict):
        raise typer.BadParameter("--scene must be a JSON object of TaskConfig fields")
    reset_fn = None
    if held_starts:
        from padhoi.rl.train import held_start_sampler

        reset_fn = held_start_sampler(SimConfig(), held_starts, objects or None, task)
        overrides = {"rsi_prob": 1.0, "terminate_on_drop": True, **overrides}
    tc = default_task_config(task, **overrides)
    res = run_expert(policy, task, episodes, n_envs=n_envs, task_config=tc, objects=objects or None, seed=seed,
                     style_fn=style, progress=True, reset_state_fn=reset_fn)
    return res.figures()


@app.command()
def evaluate(
    task: str = typer.Option(..., help="carry | sit | climb"),
    folder: str = typer.Option("", help="folder with policy.pt (+ disc.pt), or a training checkpoint (ppo.zip: exported "
                                       "into it first); default <checkpoint_dir>/<task>/best"),
    checkpoint_dir: str = ".padhoi/training",
    episodes: int = 20,
    seed: int = 12345,
    n_envs: int = 10,
    objects: str = typer.Option("", help="objects artifact folder (default: the built-in fallback objects)"),
    scene: str = typer.Option("", help="TaskConfig overrides as JSON, e.g. '{\"start_distance\": [0.3, 1.0], "
                                       "\"max_top_height\": 0.26}' (default: the paper's ranges)"),
    held_starts: str = typer.Option("", help="carry: start every episode from this clip's held-and-lifted frames "
                                             "(omomo_demo:<clip>; the objects must hold its box); a drop ends it"),
) -> None:
    """Success rate, falls, return and style score of an expert (deterministic; paper scene ranges by default)."""
    import torch

    torch.set_num_threads(1)
    f = Path(folder) if folder else Path(checkpoint_dir) / task / "best"
    fig = _evaluate_folder(f, task, episodes, seed, n_envs, objects, scene, held_starts)
    typer.echo(json.dumps({"task": task, "folder": str(f), "objects": objects or "fallback", "scene": scene or "paper ranges",
                           "held_starts": held_starts or None, **fig}, indent=1))


@app.command()
def ship(
    task: Annotated[list[str], typer.Option("--task", help="tasks to ship")],
    checkpoint_dir: str = ".padhoi/training",
    which: str = typer.Option("best", help="checkpoint to ship: best | latest (or any <task>/<name> checkpoint copy; "
                                           "policy.pt/disc.pt are exported into it when missing)"),
    dest: str = typer.Option("", help="destination root (default padhoi/assets/experts)"),
    episodes: int = typer.Option(20, help="evaluation episodes written into the manifest"),
    seed: int = 12345,
    objects: str = typer.Option("", help="objects artifact folder holding the mocap clips' objects (needed when the "
                                         "expert's reference_clips include omomo_demo clips, e.g. carry); evaluation "
                                         "stays on the fallback objects"),
    held_starts: str = typer.Option("", help="carry: also evaluate from this 'omomo_demo:<clip>''s held-and-lifted frames "
                                             "with the clip's own put-down spot as the goal (the smoke rollouts' starts; "
                                             "needs --objects) and record it in the manifest"),
) -> None:
    """Evaluate the checkpoint and copy its small weights + manifest.json into ``padhoi/assets/experts/<task>/``."""
    from padhoi.rl.stage import ASSET_DIR, write_manifest

    import torch

    torch.set_num_threads(1)
    root = Path(dest) if dest else ASSET_DIR
    for t in task:
        src = Path(checkpoint_dir) / t / which
        fig = _evaluate_folder(src, t, episodes, seed, min(10, episodes))
        cmd = (f"python -m typer padhoi.rl.cli run ship --task {t} --checkpoint-dir {shlex.quote(checkpoint_dir)} "
               f"--which {which} --episodes {episodes} --seed {seed}" + (f" --dest {shlex.quote(dest)}" if dest else "")
               + (f" --objects {shlex.quote(objects)}" if objects else "")
               + (f" --held-starts {shlex.quote(held_starts)}" if held_starts else ""))
        held_fig = None
        if held_starts:
            if not objects:
                raise typer.BadParameter("--held-starts needs --objects (an objects artifact holding the clip's box)")
            h = _evaluate_folder(src, t, episodes, seed, min(10, episodes), objects, json.dumps({"rsi_clip_goal": True}),
                                 held_starts)
            held_fig = {"starts": f"held-and-lifted frames of {held_starts}, goal = the clip's put-down spot, ends at a drop",
                        **{k: h[k] for k in ("episodes", "success_rate", "clean_success_rate", "fall_rate", "episode_length")}}
        state = json.loads((src / "state.json").read_text())
        from padhoi.rl.amp import load_discriminator
        from padhoi.rl.train import load_reference
        from padhoi.sim.configuration_sim import SimConfig

        ref = load_reference(SimConfig(), (state.get("config") or {}).get("reference_clips"), objects=objects or None, task=t)
        ref_style = float(load_discriminator(src / "disc.pt").style_reward(ref.transitions).mean())
        man = write_manifest(src, root / t, t, cmd, extra={
            "style_score_reference": ref_style,
            "success_rate": fig["success_rate"], "fall_rate": fig["fall_rate"], "style_score": fig["style_score"],
            "episode_return": fig["episode_return"], "eval_episodes": fig["episodes"], "eval_seed": seed,
            "eval_scenes": "paper ranges (default_task_config), fallback objects, full-length episodes, deterministic",
            "training_eval": state.get("eval"),
            **({"held_start_eval": held_fig} if held_fig else {}),
        })
        typer.echo(json.dumps({k: man[k] for k in ("task", "samples_seen", "success_rate", "fall_rate", "style_score")}))


if __name__ == "__main__":
    app()
