"""``padhoi rl ...``: train experts (resumable), evaluate checkpoints, ship small experts into the repo."""

from __future__ import annotations

import json
import shlex
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer

from padhoi.artifacts import artifact_parser
from padhoi.rl.ship import FIXED_EVAL_MIN_EPISODES

app = typer.Typer(
    help="RL experts: PPO + adversarial motion prior (train / evaluate / ship).", no_args_is_help=True
)


@app.command()
def train(
    task: Annotated[
        list[str], typer.Option("--task", help="carry | sit | climb (repeatable; rotated in chunks)")
    ],
    samples: int = typer.Option(2_000_000, help="train each task until this many samples in total"),
    chunk_samples: int = typer.Option(
        0, help="rotate tasks every this many samples (0 = one task at a time)"
    ),
    checkpoint_dir: str = typer.Option(
        ".padhoi/training", help="checkpoint root (resumes from <dir>/<task>/latest)"
    ),
    device: str = typer.Option("cpu", help="cpu | cuda | auto"),
    n_envs: int = typer.Option(0, help="parallel scenes (0 = config)"),
    seed: int = 0,
    threads: int = typer.Option(1, help="torch threads"),
    recipe: str = typer.Option(
        "", help="training recipe: configs/experts/<name>.toml (a TaskTrainConfig diff) or a path to one"
    ),
    config_json: str = typer.Option(
        "", help="TaskTrainConfig fields as JSON (over --recipe when given; default: the pydantic defaults)"
    ),
    objects: str = typer.Option(
        "",
        help="objects artifact: folder, objects:latest or key prefix (default: the built-in fallback objects)",
        parser=artifact_parser("objects"),
    ),
    init_from: str = typer.Option(
        "",
        help="fresh runs only: start from this checkpoint folder of another task "
        "with the same observation layout (e.g. .padhoi/training/sit/latest for climb)",
    ),
    backend: str = typer.Option(
        "threads",
        help="physics: threads | serial | warp (MuJoCo Warp, all scenes at once on the GPU; needs the warp extra)",
    ),
    minutes: float = typer.Option(
        0.0, min=0.0, help="stop after this many minutes (finish the rollout, save latest); 0 = no limit"
    ),
) -> None:
    """Train (resuming) each task's expert; GPU: ``--device cuda --backend warp --n-envs 4096``."""
    from padhoi.rl.train import main

    if backend not in ("threads", "serial", "warp"):
        raise typer.BadParameter(f"--backend {backend!r}: use threads, serial or warp")

    main(
        task,
        samples,
        chunk_samples,
        checkpoint_dir,
        device,
        n_envs,
        seed,
        threads,
        _train_config_json(recipe, config_json),
        objects,
        init_from,
        backend,
        minutes,
    )


def _train_config_json(recipe: str, config_json: str) -> str:
    """``--config-json`` with ``--recipe`` as its ``extends``, checked here so that a bad one is one clear line."""
    from pydantic import ValidationError

    from padhoi.rl.configuration_rl import TaskTrainConfig

    try:
        fields = json.loads(config_json) if config_json else {}
    except json.JSONDecodeError as exc:
        raise typer.BadParameter(f"--config-json is not JSON ({exc})") from exc
    if not isinstance(fields, dict):
        raise typer.BadParameter("--config-json must be a JSON object of TaskTrainConfig fields")
    if recipe:
        fields = {"extends": recipe, **fields}
    try:
        TaskTrainConfig.model_validate(fields)
    except (ValidationError, ValueError) as exc:
        errors = exc.errors() if isinstance(exc, ValidationError) else [{"loc": (), "msg": str(exc)}]
        why = "; ".join(f"{'.'.join(map(str, e['loc'])) or 'recipe'}: {e['msg']}" for e in errors)
        raise typer.BadParameter(f"training config: {why}") from exc
    return json.dumps(fields) if fields else ""


@contextmanager
def _scene_errors_as_bad_parameter() -> Iterator[None]:
    """A bad ``--scene`` (``padhoi.rl.ship.SceneError``) as the option's usage error (exit code 2)."""
    from padhoi.rl.ship import SceneError

    try:
        yield
    except SceneError as exc:
        raise typer.BadParameter(str(exc)) from exc


@app.command()
def evaluate(
    task: str = typer.Option(..., help="carry | sit | climb"),
    folder: str = typer.Option(
        "",
        help="folder with policy.pt (+ disc.pt), or a training checkpoint (ppo.zip: exported "
        "into it first); default <checkpoint_dir>/<task>/best",
    ),
    checkpoint_dir: str = ".padhoi/training",
    episodes: int = 20,
    seed: int = 12345,
    n_envs: int = 10,
    objects: str = typer.Option(
        "",
        help="objects artifact: folder, objects:latest or key prefix (default: the built-in fallback objects)",
        parser=artifact_parser("objects"),
    ),
    scene: str = typer.Option(
        "",
        help='TaskConfig overrides as JSON, e.g. \'{"start_distance": [0.3, 1.0], '
        "\"max_top_height\": 0.26}' (default: the paper's ranges)",
    ),
    held_starts: str = typer.Option(
        "",
        help="carry: start every episode from this clip's held-and-lifted frames "
        "(omomo_demo:<clip>; the objects must hold its box); a drop ends it",
    ),
    video: str = typer.Option(
        "",
        help="render the best episode (strict success first) to this .mp4, with an 8-frame "
        "PNG strip <video>_strip.png beside it",
    ),
    naturalness: bool = typer.Option(
        False,
        help="add the naturalness score: a discriminator trained on the task's "
        "held-out reference clips (not the expert's own) scores the episodes",
    ),
) -> None:
    """Strict success, success, falls, return and style score of an expert (deterministic; paper ranges by default)."""
    import torch

    torch.set_num_threads(1)
    if video and not video.endswith(".mp4"):
        raise typer.BadParameter(f"--video {video!r}: give a path ending in .mp4")
    from padhoi.rl.ship import evaluate_folder

    f = Path(folder) if folder else Path(checkpoint_dir) / task / "best"
    with _scene_errors_as_bad_parameter():
        fig = evaluate_folder(
            f, task, episodes, seed, n_envs, objects, scene, held_starts, video, naturalness
        )
    typer.echo(
        json.dumps(
            {
                "task": task,
                "folder": str(f),
                "objects": objects or "fallback",
                "scene": scene or "paper ranges",
                "held_starts": held_starts or None,
                **fig,
            },
            indent=1,
        )
    )


@app.command()
def references(
    task: str = typer.Option(..., help="carry | sit | climb"),
    recipe: str = typer.Option(
        "",
        help="training recipe whose reference_clips / rsi_clips make the set (configs/experts/<name>.toml)",
    ),
    config_json: str = typer.Option("", help="or TaskTrainConfig fields as JSON (over --recipe when given)"),
    folder: str = typer.Option(
        "", help="or: an expert folder (manifest.json) or checkpoint (state.json) to read them from"
    ),
    objects: str = typer.Option(
        "",
        help="objects artifact: folder, objects:latest or key prefix (authored clips and mocap objects come from it)",
        parser=artifact_parser("objects"),
    ),
    out: str = typer.Option("reference_set.json", help="where to write the reference-set manifest (JSON)"),
) -> None:
    """Play back every clip of a task's reference set and write its playback checks (penetration, joint limits, foot
    skate, posture; source deepmimic / omomo_demo / authored) to ``--out``."""
    from padhoi.rl.configuration_rl import TaskTrainConfig
    from padhoi.sim.reference_set import reference_set_manifest

    if folder:
        f = Path(folder)
        meta = f / "manifest.json" if (f / "manifest.json").exists() else f / "state.json"
        if not meta.exists():
            raise typer.BadParameter(f"--folder {folder}: no manifest.json or state.json there")
        cfg = TaskTrainConfig.model_validate((json.loads(meta.read_text()) or {}).get("config") or {})
    else:
        cfg = TaskTrainConfig.model_validate_json(_train_config_json(recipe, config_json) or "{}")
    man = reference_set_manifest(cfg.reference_clips, cfg.rsi_clips, objects or None, task)
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    Path(out).write_text(json.dumps(man, indent=1))
    typer.echo(
        json.dumps(
            {
                "out": out,
                "clips": len(man["clips"]),
                "passed": man["passed"],
                "failed": man["failed_clips"],
                "sources": man["sources"],
                "seated_reference": man["seated_reference"],
            }
        )
    )


@app.command("save-checkpoint")
def save_checkpoint(
    src: str = typer.Option(
        ..., "--from", help="training checkpoint folder, e.g. .padhoi/training_sit_authored/sit/latest"
    ),
    dst: str = typer.Option(
        ..., "--to", help="where to write the compact copy, e.g. checkpoints/sit_authored/sit/latest"
    ),
) -> None:
    """Keep a resumable checkpoint in the repository: everything but the AMP replay slice (≈ 1.5 MB). Resume it with
    ``cp -r checkpoints/<run> .padhoi/training_<run>`` and ``padhoi experts train --checkpoint-dir .padhoi/training_<run>``."""
    from padhoi.rl.training_checkpoint import compact_checkpoint

    out = compact_checkpoint(src, dst)
    size = sum(f.stat().st_size for f in out.iterdir())
    state = json.loads((out / "state.json").read_text())
    typer.echo(
        json.dumps(
            {"to": str(out), "bytes": size, "task": state.get("task"), "samples": state.get("samples")}
        )
    )


@app.command()
def ship(
    task: Annotated[list[str], typer.Option("--task", help="tasks to ship")],
    checkpoint_dir: str = ".padhoi/training",
    which: str = typer.Option(
        "best",
        help="checkpoint to ship: best | latest (or any <task>/<name> checkpoint copy; "
        "policy.pt/disc.pt are exported into it when missing)",
    ),
    dest: str = typer.Option("", help="destination root (default padhoi/assets/experts)"),
    episodes: int = typer.Option(
        FIXED_EVAL_MIN_EPISODES, help="fixed-evaluation episodes (>= 50 unless --force)"
    ),
    seed: int = typer.Option(12345, help="fixed-evaluation seed (use one the candidate was not selected on)"),
    objects: str = typer.Option(
        "",
        help="objects artifact (folder, objects:latest or key prefix): the fixed evaluation runs on its objects "
        "(the default profile's, `padhoi stage objects -c default`) and the reference "
        "clips' objects come from it; default: the built-in fallback objects",
        parser=artifact_parser("objects"),
    ),
    held_starts: str = typer.Option(
        "",
        help="carry: also evaluate from this 'omomo_demo:<clip>''s held-and-lifted frames "
        "with the clip's own put-down spot as the goal (the smoke rollouts' starts; "
        "needs --objects) and record it in the manifest",
    ),
    force: bool = typer.Option(
        False,
        help="ship even when the candidate's strict success does not beat the shipped "
        "expert's on the same evaluation (recorded in the manifest)",
    ),
    naturalness: bool = typer.Option(
        True,
        help="score both experts with the held-out-reference discriminator "
        "(padhoi.rl.naturalness, ~30 s to fit once)",
    ),
) -> None:
    """Measure the checkpoint and the shipped expert on the same fixed evaluation (paper ranges, ``--seed``,
    ``--episodes``, ``--objects``); ship (copy policy.pt/disc.pt + a manifest whose every figure this command wrote)
    only when the candidate's ``strict_success_rate`` beats the shipped one's."""
    import torch

    from padhoi.rl.ship import fixed_evaluation, held_start_evaluation, ship_decision, write_ship_manifest
    from padhoi.rl.stage import ASSET_DIR

    torch.set_num_threads(1)
    if episodes < FIXED_EVAL_MIN_EPISODES and not force:
        raise typer.BadParameter(
            f"--episodes {episodes}: a ship decision needs >= {FIXED_EVAL_MIN_EPISODES} episodes "
            "(or --force for a trial ship)"
        )
    if held_starts and not objects:
        raise typer.BadParameter("--held-starts needs --objects (an objects artifact holding the clip's box)")
    root = Path(dest) if dest else ASSET_DIR
    with _scene_errors_as_bad_parameter():
        for t in task:
            src = Path(checkpoint_dir) / t / which
            fig, before = fixed_evaluation(src, root / t, t, episodes, seed, objects, naturalness)
            cmd = _ship_command(
                t, checkpoint_dir, which, episodes, seed, dest, objects, held_starts, force, naturalness
            )
            decision = ship_decision(fig, before, force)
            if not decision["beats_shipped"] and not force:
                typer.echo(
                    json.dumps(
                        {
                            "task": t,
                            "shipped": False,
                            "reason": "strict_success_rate does not beat the shipped "
                            "expert's on the same fixed evaluation",
                            **decision,
                        }
                    )
                )
                continue
            held_fig = (
                held_start_evaluation(src, t, episodes, seed, objects, held_starts) if held_starts else None
            )
            man = write_ship_manifest(src, root / t, t, cmd, fig, decision, seed, objects, held_fig)
            shown = (
                "task",
                "samples_seen",
                "strict_success_rate",
                "success_rate",
                "fall_rate",
                "style_score",
            )
            typer.echo(json.dumps({"shipped": True, **{k: man[k] for k in shown}}))


def _ship_command(
    task: str,
    checkpoint_dir: str,
    which: str,
    episodes: int,
    seed: int,
    dest: str,
    objects: str,
    held_starts: str,
    force: bool,
    naturalness: bool,
) -> str:
    """The ``padhoi experts ship`` command line of this ship of ``task`` (recorded in its manifest to reproduce it)."""
    return (
        f"padhoi experts ship --task {task} --checkpoint-dir {shlex.quote(checkpoint_dir)} "
        f"--which {which} --episodes {episodes} --seed {seed}"
        + (f" --dest {shlex.quote(dest)}" if dest else "")
        + (f" --objects {shlex.quote(objects)}" if objects else "")
        + (f" --held-starts {shlex.quote(held_starts)}" if held_starts else "")
        + (" --force" if force else "")
        + ("" if naturalness else " --no-naturalness")
    )


if __name__ == "__main__":
    app()
