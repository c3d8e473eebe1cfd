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


def _evaluate_folder(folder: Path, task: str, episodes: int, seed: int, n_envs: int) -> dict:
    from padhoi.rl.amp import load_discriminator
    from padhoi.rl.evaluate import run_expert
    from padhoi.rl.policy import ExpertPolicy
    from padhoi.sim.configuration_sim import default_task_config

    policy = ExpertPolicy.load(folder / "policy.pt")
    disc = folder / "disc.pt"
    style = load_discriminator(disc).style_reward if disc.exists() else None
    res = run_expert(policy, task, episodes, n_envs=n_envs, task_config=default_task_config(task), seed=seed,
                     style_fn=style, progress=True)
    return res.figures()


@app.command()
def evaluate(
    task: str = typer.Option(..., help="carry | sit | climb"),
    folder: str = typer.Option("", help="folder with policy.pt (+ disc.pt); default <checkpoint_dir>/<task>/best"),
    checkpoint_dir: str = ".padhoi/training",
    episodes: int = 20,
    seed: int = 12345,
    n_envs: int = 10,
) -> None:
    """Success rate, falls, return and style score of an expert on the paper's scene ranges."""
    import torch

    torch.set_num_threads(1)
    f = Path(folder) if folder else Path(checkpoint_dir) / task / "best"
    typer.echo(json.dumps({"task": task, "folder": str(f), **_evaluate_folder(f, task, episodes, seed, n_envs)}, indent=1))


@app.command()
def ship(
    task: Annotated[list[str], typer.Option("--task", help="tasks to ship")],
    checkpoint_dir: str = ".padhoi/training",
    which: str = typer.Option("best", help="checkpoint to ship: best | latest (latest must hold policy.pt)"),
    dest: str = typer.Option("", help="destination root (default padhoi/assets/experts)"),
    episodes: int = typer.Option(20, help="evaluation episodes written into the manifest"),
    seed: int = 12345,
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
               f"--which {which} --episodes {episodes} --seed {seed}" + (f" --dest {shlex.quote(dest)}" if dest else ""))
        state = json.loads((src / "state.json").read_text())
        from padhoi.rl.amp import load_discriminator
        from padhoi.rl.train import load_reference
        from padhoi.sim.configuration_sim import SimConfig

        ref = load_reference(SimConfig(), (state.get("config") or {}).get("reference_clips"))
        ref_style = float(load_discriminator(src / "disc.pt").style_reward(ref.transitions).mean())
        man = write_manifest(src, root / t, t, cmd, extra={
            "style_score_reference": ref_style,
            "success_rate": fig["success_rate"], "fall_rate": fig["fall_rate"], "style_score": fig["style_score"],
            "episode_return": fig["episode_return"], "eval_episodes": fig["episodes"], "eval_seed": seed,
            "eval_scenes": "paper ranges (default_task_config), fallback objects, full-length episodes, deterministic",
            "training_eval": state.get("eval"),
        })
        typer.echo(json.dumps({k: man[k] for k in ("task", "samples_seen", "success_rate", "fall_rate", "style_score")}))


if __name__ == "__main__":
    app()
