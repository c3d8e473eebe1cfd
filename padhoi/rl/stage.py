"""Stages ``experts`` (one part per task) and ``rollouts`` (one part per chunk of episodes).

``experts`` artifact::

    <task>/policy.pt      ExpertPolicy (obs normaliser + actor), padhoi.rl.policy
    <task>/disc.pt        the AMP discriminator (style scores)
    <task>/manifest.json  provenance of the weights (config, samples seen, training evaluation, command)
    <task>/eval.json      this stage's evaluation on the configured scenes (success, falls, return, style)
    experts.json          {task: eval figures + source}

``rollouts`` artifact (D_phys; ``padhoi.sim.episode.read_episodes(<artifact>)`` reads every chunk)::

    chunk_<task>_<kkkk>_00000.npz   episodes of chunk k of task (one writer per file)
    index.json                      padhoi.sim.episodes index over all chunks
    episodes.json                   one row per episode: chunk file, position, task, success, fell, kept, reasons, figures
    videos/<task>_success.mp4       one successful episode per task, or
    videos/<task>_best_no_success.mp4  the best non-falling episode when none succeeded

Filtering (``drop_falls``/``drop_failures`` with ``keep_success``/``min_frames``) marks episodes (``kept`` and the
``reasons`` in ``episodes.json``, ``figures["kept"]`` in each record); raw episodes stay in the artifact, and the
``retarget`` stage reads only the kept ones (D_sim).
"""

from __future__ import annotations

import json
import math
import shutil
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from padhoi.rl.amp import load_discriminator
from padhoi.rl.configuration_rl import ExpertsConfig, RolloutsConfig
from padhoi.rl.evaluate import run_expert
from padhoi.rl.policy import ExpertPolicy
from padhoi.sim.configuration_sim import SimConfig, default_task_config
from padhoi.stage import StageContext, StageSpec

ASSET_DIR = Path(__file__).resolve().parent.parent / "assets" / "experts"
EXPERT_FILES = ("policy.pt", "disc.pt", "manifest.json")


def _sim(ctx: StageContext) -> SimConfig:
    sim = ctx.shared.get("sim")
    return sim if isinstance(sim, SimConfig) else SimConfig()


def _objects(ctx: StageContext) -> str | None:
    p = ctx.inputs.get("objects")
    return str(p) if p is not None else None


def shipped_dir(cfg: ExpertsConfig) -> Path:
    return Path(cfg.shipped_dir) if cfg.shipped_dir else ASSET_DIR


def _style_fn(path: Path):
    if not path.exists():
        return None
    scorer = load_discriminator(path)
    return scorer.style_reward


# --------------------------------------------------------------------------- experts
def experts_num_parts(ctx: StageContext) -> int:
    return len(ctx.config.tasks)  # type: ignore[attr-defined]


def experts_run_part(ctx: StageContext, i: int) -> dict[str, Any]:
    """Copy (shipped) or train (train) task ``i``'s expert into ``out_dir/<task>/`` and evaluate it."""
    cfg: ExpertsConfig = ctx.config  # type: ignore[assignment]
    task = cfg.tasks[i]
    ctx.progress(0.0, f"{task}: {cfg.source} expert")
    out = ctx.out_dir / task
    out.mkdir(parents=True, exist_ok=True)
    sim = _sim(ctx)
    if cfg.source == "shipped":
        src = shipped_dir(cfg) / task
        missing = [f for f in EXPERT_FILES if not (src / f).exists()]
        if missing:
            raise FileNotFoundError(
                f"experts.source='shipped' but {src} lacks {missing}; set experts.source='train' "
                "or ship weights with `python -m typer padhoi.rl.cli run ship`"
            )
        for f in EXPERT_FILES:
            shutil.copy2(src / f, out / f)
        manifest = json.loads((out / "manifest.json").read_text())
    else:
        import torch

        from padhoi.rl.train import ExpertTrainer

        torch.set_num_threads(cfg.torch_threads)
        tr = ExpertTrainer(
            task,
            cfg.task_config(task),
            cfg.checkpoint_dir,
            sim=sim,
            objects=_objects(ctx),
            device=cfg.device,
            seed=cfg.seed,
        )
        try:
            result = tr.train()
            if tr.best is None:
                tr.evaluate_and_keep_best(cfg.task_config(task).train_eval_episodes)
        finally:
            tr.close()
        best = tr.dir / "best"
        manifest = write_manifest(
            best, out, task, f"experts stage (source=train, checkpoint_dir={cfg.checkpoint_dir})"
        )
        manifest["training"] = {k: result[k] for k in ("samples", "stage", "resumed")}
    ctx.progress(0.5, f"{task}: evaluating")
    policy = ExpertPolicy.load(out / "policy.pt")
    res = run_expert(
        policy,
        task,
        cfg.eval_episodes,
        n_envs=min(8, cfg.eval_episodes),
        sim=sim,
        task_config=default_task_config(task),
        objects=_objects(ctx),
        seed=cfg.seed + 1000 * i + 17,
        style_fn=_style_fn(out / "disc.pt"),
    )
    fig = {
        "task": task,
        "source": cfg.source,
        **res.figures(),
        "samples_seen": manifest.get("samples_seen"),
        "manifest_success_rate": manifest.get("success_rate"),
    }
    (out / "eval.json").write_text(json.dumps(fig, indent=1))
    return fig


def run_experts(ctx: StageContext) -> dict[str, Any]:
    cfg: ExpertsConfig = ctx.config  # type: ignore[assignment]
    parts = ctx.part_figures or [experts_run_part(ctx, i) for i in range(len(cfg.tasks))]
    table = {p["task"]: p for p in parts}
    (ctx.out_dir / "experts.json").write_text(json.dumps(table, indent=1))
    ctx.progress(1.0, "experts ready")
    return {"source": cfg.source, "tasks": table}


def write_manifest(
    src: Path, dst: Path, task: str, command: str, extra: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Copy ``policy.pt``/``disc.pt`` of a checkpoint folder ``src`` to ``dst`` with a provenance manifest."""
    state_file = src / "state.json"
    if not state_file.exists():
        raise FileNotFoundError(f"{src} is not a checkpoint folder (no state.json); train first")
    state = json.loads(state_file.read_text())
    dst.mkdir(parents=True, exist_ok=True)
    for f in ("policy.pt", "disc.pt"):
        if not (src / f).exists():
            raise FileNotFoundError(f"{src / f} missing: only 'best' checkpoints hold exported weights")
        shutil.copy2(src / f, dst / f)
    ev = state.get("eval") or state.get("best") or {}
    manifest = {
        "task": task,
        "format": "padhoi.rl.expert",
        "samples_seen": state.get("samples"),
        "strict_success_rate": ev.get("strict_success_rate"),
        "success_rate": ev.get("success_rate"),
        "fall_rate": ev.get("fall_rate"),
        "style_score": ev.get("style_score"),
        "episode_return": ev.get("episode_return"),
        "eval_episodes": ev.get("episodes"),
        "curriculum_stage": state.get("stage_name"),
        "config": state.get("config"),
        "reference": state.get("reference"),
        "train_wall_s": state.get("wall_s"),
        "date": datetime.now(UTC).isoformat(timespec="seconds"),
        "warm_start": state.get(
            "warm_start"
        ),  # {from, task, samples} when the run started from another task's weights
        "command": command,
        **(extra or {}),
    }
    (dst / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return manifest


# --------------------------------------------------------------------------- rollouts
def rollout_parts(cfg: RolloutsConfig) -> list[tuple[str, int, int]]:
    """(task, chunk index, episodes in chunk) for every part, tasks in config order."""
    out = []
    for task in cfg.tasks:
        n = cfg.episodes_for(task)
        for k in range(math.ceil(n / cfg.episodes_per_chunk)):
            out.append((task, k, min(cfg.episodes_per_chunk, n - k * cfg.episodes_per_chunk)))
    return out


def chunk_seed(seed: int, task: str, k: int) -> int:
    """Seed of rollout chunk ``k`` of ``task``: depends only on (seed, the task's registry position, k)."""
    from padhoi.sim.tasks import task_names

    return int(np.random.SeedSequence([seed, task_names().index(task), k]).generate_state(1)[0])


def keep_reasons(
    cfg: RolloutsConfig, success: bool, fell: bool, frames: int, strict: bool = False
) -> list[str]:
    """Why an episode is not kept (empty = kept): ``fell``, ``failed`` (no ``cfg.keep_success`` success), ``short``."""
    reasons = []
    if cfg.drop_falls and fell:
        reasons.append("fell")
    if cfg.drop_failures and not (strict if cfg.keep_success == "strict" else success):
        reasons.append("failed")
    if frames < cfg.min_frames:
        reasons.append("short")
    return reasons


def rollouts_num_parts(ctx: StageContext) -> int:
    return len(rollout_parts(ctx.config))  # type: ignore[arg-type]


def rollouts_run_part(ctx: StageContext, i: int) -> dict[str, Any]:
    """Roll chunk ``i`` (one task, ``episodes_per_chunk`` episodes) and write its own chunk file."""
    from padhoi.sim.episode import write_episodes

    cfg: RolloutsConfig = ctx.config  # type: ignore[assignment]
    task, k, n = rollout_parts(cfg)[i]
    ctx.progress(0.0, f"{task} chunk {k}: {n} episodes")
    exp_dir = Path(ctx.inputs["experts"]) / task
    policy = ExpertPolicy.load(exp_dir / "policy.pt")
    seed = chunk_seed(cfg.seed, task, k)
    reset_fn = None
    if (
        task in cfg.held_starts
    ):  # every episode starts at a held-and-lifted frame of the clip (object-aware RSI)
        from padhoi.rl.training_reference import held_start_sampler

        reset_fn = held_start_sampler(_sim(ctx), cfg.held_starts[task], _objects(ctx), task)
    res = run_expert(
        policy,
        task,
        n,
        n_envs=cfg.n_envs,
        sim=_sim(ctx),
        task_config=cfg.task_config(task),
        objects=_objects(ctx),
        seed=seed,
        deterministic=cfg.deterministic,
        style_fn=_style_fn(exp_dir / "disc.pt"),
        record=True,
        progress=True,
        reset_state_fn=reset_fn,
    )
    rows = []
    prefix = f"{task}_{k:04d}"
    for j, (rec, st) in enumerate(zip(res.records, res.episodes, strict=False)):
        strict = bool(rec.figures.get("strict_success", 0.0))
        reasons = keep_reasons(cfg, rec.success, rec.fell, rec.num_frames, strict)
        rec.figures.update(
            {
                "kept": float(not reasons),
                "return": st.ret,
                "hands_on_frames": float(st.hands_on_frames),
                **({} if math.isnan(st.lift) else {"max_lift_m": st.lift}),
            }
        )
        rows.append(
            {
                "chunk": f"chunk_{prefix}_00000.npz",
                "position": j,
                "task": task,
                "chunk_index": k,
                "object_id": rec.object_id,
                "seed": rec.seed,
                "success": rec.success,
                "fell": rec.fell,
                "frames": rec.num_frames,
                "kept": not reasons,
                "reasons": reasons,
                "figures": {kk: float(v) for kk, v in rec.figures.items()},
            }
        )
    write_episodes(ctx.out_dir, res.records, episodes_per_chunk=max(1, len(res.records)), prefix=prefix)
    (ctx.out_dir / "parts").mkdir(exist_ok=True)
    (ctx.out_dir / "parts" / f"{prefix}.json").write_text(json.dumps(rows))
    ctx.progress(1.0, f"{task} chunk {k}: {sum(r['success'] for r in rows)}/{len(rows)} successes")
    return {
        "task": task,
        "chunk": k,
        "episodes": len(rows),
        "successes": int(sum(r["success"] for r in rows)),
        "falls": int(sum(r["fell"] for r in rows)),
        "kept": int(sum(r["kept"] for r in rows)),
        "frames": int(sum(r["frames"] for r in rows)),
        "seed": seed,
    }


def _render_video(ep_dir: Path, row: dict[str, Any], path: Path, size: tuple[int, int]) -> str:
    """Render one episode with ``padhoi.viz.mujoco_render``; returns the backend that ran (or why none did)."""
    from padhoi.sim.episode import read_episode

    files = sorted(ep_dir.glob("chunk_*.npz"))
    index = 0
    for f in files:
        if f.name == row["chunk"]:
            break
        with np.load(f) as z:
            index += len(z["episode_ends"])
    episode = read_episode(ep_dir, index + row["position"])
    try:
        from padhoi.viz.mujoco_render import render_episode, render_frame_strip
        from padhoi.viz.video import write_video
    except ImportError as exc:
        return f"none: padhoi.viz renderer unavailable ({exc})"
    try:
        frames, backend = render_episode(episode, width=size[1], height=size[0])
        write_video(frames, path, fps=episode.fps)
        if backend != "matplotlib":  # a frame strip beside the video (8 frames, humanoid >= 150 px tall)
            render_frame_strip(episode, path.with_name(f"{path.stem}_strip.png"))
    except Exception as exc:  # noqa: BLE001 - rendering is best effort: the data is the product
        return f"failed: {type(exc).__name__}: {exc}"
    return backend


def run_rollouts(ctx: StageContext) -> dict[str, Any]:
    from padhoi.sim.episode import EpisodeWriter

    cfg: RolloutsConfig = ctx.config  # type: ignore[assignment]
    parts = ctx.part_figures or [rollouts_run_part(ctx, i) for i in range(rollouts_num_parts(ctx))]
    EpisodeWriter(ctx.out_dir).close()  # refresh index.json over every writer's chunks
    rows: list[dict[str, Any]] = []
    for task, k, _n in rollout_parts(cfg):
        p = ctx.out_dir / "parts" / f"{task}_{k:04d}.json"
        rows += json.loads(p.read_text())
    (ctx.out_dir / "episodes.json").write_text(json.dumps(rows, indent=1))
    shutil.rmtree(ctx.out_dir / "parts", ignore_errors=True)
    per_task: dict[str, Any] = {}
    for task in cfg.tasks:
        r = [x for x in rows if x["task"] == task]
        if not r:
            per_task[task] = {"episodes": 0}
            continue
        per_task[task] = {
            "episodes": len(r),
            "strict_success_rate": float(
                np.mean([x["figures"].get("strict_success", 0.0) for x in r])
            ),  # headline
            "success_rate": float(np.mean([x["success"] for x in r])),
            # success on the last frame too (sit still seated, climb still standing on top; not a pass-through)
            "success_at_end_rate": float(np.mean([x["figures"].get("success_at_end", 0.0) for x in r])),
            "fall_rate": float(np.mean([x["fell"] for x in r])),
            "kept": int(sum(x["kept"] for x in r)),
            "dropped": {why: sum(why in x["reasons"] for x in r) for why in ("fell", "failed", "short")},
            "frames": int(sum(x["frames"] for x in r)),
            "style_score": float(np.nanmean([x["figures"].get("style_score", np.nan) for x in r]))
            if any("style_score" in x["figures"] for x in r)
            else None,
            "scenes": "paper ranges"
            if task not in cfg.scenes and task not in cfg.held_starts
            else cfg.task_config(task).model_dump(mode="json"),
            "starts": f"held-and-lifted frames of {cfg.held_starts[task]}"
            if task in cfg.held_starts
            else "scene layout",
        }
        if cfg.video:
            # a strict success first, then a success that still holds on the last frame, then the first success, else the
            # best episode
            succ = sorted(
                (x for x in r if x["success"]),
                key=lambda x: (
                    -x["figures"].get("strict_success", 0.0),
                    -x["figures"].get("success_at_end", 0.0),
                ),
            )
            pick = succ[0] if succ else max(r, key=lambda x: (not x["fell"], x["figures"].get("return", 0.0)))
            (ctx.out_dir / "videos").mkdir(exist_ok=True)
            name = f"videos/{task}_{'success' if succ else 'best_no_success'}.mp4"  # the name never claims a success
            how = _render_video(ctx.out_dir, pick, ctx.out_dir / name, cfg.video_size)
            held = bool(succ) and bool(pick["figures"].get("success_at_end", 0.0))
            per_task[task]["video"] = {
                "file": name,
                "strip": name.replace(".mp4", "_strip.png"),
                "episode_is_success": bool(succ),
                "success_at_end": held,
                "strict_success": bool(pick["figures"].get("strict_success", 0.0)),
                "chosen": (
                    "success held to the end" if held else "first success (goal reached, not held to the end)"
                )
                if succ
                else "best episode (no success)",
                "renderer": how,
                "chunk": pick["chunk"],
                "position": pick["position"],
            }
    ctx.progress(1.0, f"{len(rows)} episodes")
    return {
        "episodes": len(rows),
        "kept": int(sum(x["kept"] for x in rows)),
        "chunks": len(parts),
        "frames": int(sum(x["frames"] for x in rows)),
        "tasks": per_task,
        "filters": {
            "drop_falls": cfg.drop_falls,
            "drop_failures": cfg.drop_failures,
            "keep_success": cfg.keep_success,
            "min_frames": cfg.min_frames,
        },
    }


def shipped_expert_files(cfg: ExpertsConfig) -> list[Path]:
    """With ``source="shipped"`` the weights are an input from outside the store: their contents join the key."""
    if cfg.source != "shipped":
        return []
    root = shipped_dir(cfg)
    return [root / task / f for task in cfg.tasks for f in EXPERT_FILES if (root / task / f).exists()]


EXPERTS_STAGE = StageSpec(
    name="experts",
    schema_version=1,
    config_section="experts",
    upstream=("objects",),
    run=run_experts,
    description="PPO + adversarial-motion-prior experts per task (shipped weights or trained from checkpoints)",
    shared_sections=("sim",),
    num_parts=experts_num_parts,
    run_part=experts_run_part,
    external_inputs=shipped_expert_files,  # type: ignore[arg-type]
)

ROLLOUTS_STAGE = StageSpec(
    name="rollouts",
    schema_version=1,
    config_section="rollouts",
    upstream=("experts", "objects"),
    run=run_rollouts,
    description="Expert episodes over randomised scenes (D_phys), chunked, with success/fall flags and videos",
    shared_sections=("sim",),
    num_parts=rollouts_num_parts,
    run_part=rollouts_run_part,
)

__all__ = [
    "EXPERTS_STAGE",
    "ROLLOUTS_STAGE",
    "rollout_parts",
    "run_experts",
    "run_rollouts",
    "write_manifest",
]
