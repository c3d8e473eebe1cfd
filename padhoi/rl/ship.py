"""Evaluating an expert folder and shipping an expert, as plain functions (``padhoi experts evaluate`` / ``ship`` in
``padhoi.rl.cli`` are the front end).

Shipping: the candidate checkpoint and the shipped expert are measured on the same fixed evaluation (paper ranges,
one seed, one number of episodes, one objects set; deterministic policies), the candidate ships only when its
``strict_success_rate`` beats the shipped one's (or when forced), and the shipped expert's manifest records every
figure of that evaluation. Rates are fractions of episodes; lengths are in frames.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

FIXED_EVAL_MIN_EPISODES = 50  # a ship decision is made on at least this many episodes
FIXED_EVAL_MAX_ENVS = 10  # parallel scenes of the fixed evaluation (fewer when it has fewer episodes)
DECISION_KEYS = (
    "strict_success_rate",
    "success_rate",
    "fall_rate",
    "style_score",
)  # the decision's brief figures
MANIFEST_EVAL_KEYS = (
    "strict_success_rate",
    "success_rate",
    "success_at_end_rate",
    "clean_success_rate",
    "fall_rate",
    "style_score",
    "episode_return",
)  # fixed-evaluation figures written into a shipped expert's manifest
HELD_START_KEYS = (
    "episodes",
    "strict_success_rate",
    "success_rate",
    "clean_success_rate",
    "fall_rate",
    "episode_length",
)  # held-start evaluation figures written into the manifest


class SceneError(ValueError):
    """A ``scene`` that is not a JSON object of ``TaskConfig`` fields; the message names what is wrong."""


def scene_overrides(scene: str) -> dict[str, Any]:
    """The ``TaskConfig`` fields set by ``scene`` (a JSON object of TaskConfig fields but ``task``; "" = none).
    Raises :class:`SceneError` for anything else."""
    from pydantic import ValidationError

    from padhoi.sim.configuration_sim import SceneOverrides

    try:
        overrides = json.loads(scene) if scene else {}
    except json.JSONDecodeError as exc:
        raise SceneError(
            f"--scene must be a JSON object of TaskConfig fields, e.g. '{{\"max_top_height\": 0.3}}' ({exc})"
        ) from exc
    if not isinstance(overrides, dict):
        raise SceneError("--scene must be a JSON object of TaskConfig fields")
    try:
        return SceneOverrides.model_validate(overrides).set_fields()
    except ValidationError as exc:
        why = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        raise SceneError(f"--scene: {why} (the fields of TaskConfig but task)") from exc


def evaluate_folder(
    folder: Path,
    task: str,
    episodes: int,
    seed: int,
    n_envs: int,
    objects: str = "",
    scene: str = "",
    held_starts: str = "",
    video: str = "",
    naturalness: bool = False,
) -> dict[str, Any]:
    """Deterministic figures of the expert in ``folder`` (``policy.pt`` + optional ``disc.pt``, exported first from a
    training checkpoint): paper ranges, or ``scene`` (TaskConfig overrides as JSON, :func:`scene_overrides`);
    ``objects`` = an objects artifact folder (default: the fallback set); ``held_starts`` = an ``omomo_demo:<clip>``
    whose held-and-lifted frames start every episode (carry), which then ends at a drop; ``video`` = an .mp4 path: the
    first strict success (else success, else the longest episode without a fall) is rendered there, with an 8-frame
    strip ``<video>_strip.png`` beside it; ``naturalness``: add the held-out-reference discriminator's score
    (``padhoi.rl.naturalness``) of the episodes' transitions."""
    import numpy as np

    from padhoi.rl.amp import load_discriminator
    from padhoi.rl.evaluate import posture_figures, run_expert
    from padhoi.rl.policy import ExpertPolicy
    from padhoi.rl.training_checkpoint import export_checkpoint
    from padhoi.sim.configuration_sim import SimConfig, default_task_config

    policy = ExpertPolicy.load(export_checkpoint(folder) / "policy.pt")
    disc = folder / "disc.pt"
    style = load_discriminator(disc).style_reward if disc.exists() else None
    overrides = scene_overrides(scene)
    reset_fn = None
    if held_starts:
        from padhoi.rl.training_reference import held_start_sampler

        reset_fn = held_start_sampler(SimConfig(), held_starts, objects or None, task)
        overrides = {"rsi_prob": 1.0, "terminate_on_drop": True, **overrides}
    tc = default_task_config(task, **overrides)
    seen: list = []

    def style_and_keep(x):
        seen.append(np.asarray(x, np.float32))
        return style(x) if style is not None else np.full(len(x), np.nan)

    res = run_expert(
        policy,
        task,
        episodes,
        n_envs=n_envs,
        task_config=tc,
        objects=objects or None,
        seed=seed,
        style_fn=style_and_keep,
        progress=True,
        reset_state_fn=reset_fn,
        record=True,
    )
    fig = res.figures()
    fig["posture"] = posture_figures(task, res.records)
    if naturalness:
        fig["naturalness"] = _naturalness_figures(task, seen)
    if video:
        fig["video"] = _render_best_episode(res, video)
    return fig


def _naturalness_figures(task: str, transitions: Sequence[Any]) -> dict[str, Any]:
    """Score of the episodes' AMP ``transitions`` (batches of ``(n, 2, amp_dim)``) by the discriminator trained on the
    task's held-out reference clips, beside that judge's score of the held-out pairs themselves."""
    import numpy as np

    from padhoi.rl.naturalness import judge_for

    judge, what = judge_for(task)
    return {
        "score": judge.score(np.concatenate(transitions, 0)),
        "held_out_score": judge.score(judge.held_out_pairs),
        "held_out": what,
        "method": "padhoi.rl.naturalness (held-out clips vs their corruptions)",
    }


def _render_best_episode(res: Any, video: str) -> dict[str, Any]:
    """Render the best recorded episode of ``res`` (``padhoi.rl.evaluate.EvalResult``: strict success first, then
    success, no fall, length) to the .mp4 ``video`` (480×360) and an 8-frame strip ``<video>_strip.png``; returns
    what was written and that episode's outcome."""
    from padhoi.viz.mujoco_render import render_episode, render_frame_strip
    from padhoi.viz.video import write_video

    k = max(
        range(len(res.records)),
        key=lambda i: (
            res.episodes[i].strict_success,
            res.episodes[i].success,
            not res.episodes[i].fell,
            res.episodes[i].length,
        ),
    )
    ep = res.records[k]
    frames, backend = render_episode(ep, width=480, height=360)
    out = write_video(frames, video, fps=ep.fps)
    strip, _ = render_frame_strip(ep, out.with_name(f"{out.stem}_strip.png"))
    return {
        "file": str(out),
        "strip": str(strip),
        "episode": k,
        "renderer": backend,
        "strict_success": res.episodes[k].strict_success,
        "success": res.episodes[k].success,
        "fell": res.episodes[k].fell,
    }


def fixed_evaluation(
    candidate: Path,
    shipped: Path,
    task: str,
    episodes: int,
    seed: int,
    objects: str,
    naturalness: bool,
) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """Figures (:func:`evaluate_folder`) of the ``candidate`` checkpoint and of the expert shipped in ``shipped``
    (None when it holds no ``policy.pt``) on the same fixed evaluation: paper ranges, ``seed``, ``episodes``,
    ``objects``."""
    n_envs = min(FIXED_EVAL_MAX_ENVS, episodes)
    fig = evaluate_folder(candidate, task, episodes, seed, n_envs, objects, naturalness=naturalness)
    before = (
        evaluate_folder(shipped, task, episodes, seed, n_envs, objects, naturalness=naturalness)
        if (shipped / "policy.pt").exists()
        else None
    )
    return fig, before


def _brief(fig: dict[str, Any]) -> dict[str, Any]:
    """The figures a ship decision shows of one expert: :data:`DECISION_KEYS` and the naturalness score."""
    return {**{k: fig[k] for k in DECISION_KEYS}, "naturalness": (fig.get("naturalness") or {}).get("score")}


def ship_decision(
    candidate: dict[str, Any], shipped_before: dict[str, Any] | None, force: bool
) -> dict[str, Any]:
    """Whether the ``candidate``'s ``strict_success_rate`` beats the shipped expert's on the same fixed evaluation
    (True when none is shipped), with both experts' brief figures; ``forced``: shipped although it does not beat it."""
    beats = shipped_before is None or candidate["strict_success_rate"] > shipped_before["strict_success_rate"]
    return {
        "candidate": _brief(candidate),
        "shipped_before": None if shipped_before is None else _brief(shipped_before),
        "beats_shipped": beats,
        "forced": bool(force and not beats),
    }


def held_start_evaluation(
    candidate: Path, task: str, episodes: int, seed: int, objects: str, held_starts: str
) -> dict[str, Any]:
    """Figures of the ``candidate`` started from the held-and-lifted frames of ``held_starts``
    (``omomo_demo:<clip>``) with the clip's own put-down spot as the goal, each episode ending at a drop."""
    n_envs = min(FIXED_EVAL_MAX_ENVS, episodes)
    h = evaluate_folder(
        candidate, task, episodes, seed, n_envs, objects, json.dumps({"rsi_clip_goal": True}), held_starts
    )
    return {
        "starts": f"held-and-lifted frames of {held_starts}, goal = the clip's put-down spot, ends at a drop",
        **{k: h[k] for k in HELD_START_KEYS},
    }


def write_ship_manifest(
    candidate: Path,
    dst: Path,
    task: str,
    command: str,
    fig: dict[str, Any],
    decision: dict[str, Any],
    seed: int,
    objects: str,
    held_fig: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Ship the ``candidate`` checkpoint into ``dst``: ``policy.pt``/``disc.pt`` and a manifest
    (``padhoi.rl.stage.write_manifest``) with the fixed-evaluation figures ``fig`` (``seed``, ``objects``), the ship
    ``decision``, the reference clips' style score under the candidate's discriminator, the reference set's playback
    checks (also written as ``dst/reference_set.json``), the training evaluation and ``held_fig`` when given;
    ``command`` reproduces it. Returns the manifest."""
    from padhoi.rl.amp import load_discriminator
    from padhoi.rl.stage import write_manifest
    from padhoi.rl.training_reference import load_reference
    from padhoi.sim.configuration_sim import SimConfig
    from padhoi.sim.reference_set import reference_set_manifest

    state = json.loads((candidate / "state.json").read_text())
    ref = load_reference(
        SimConfig(), (state.get("config") or {}).get("reference_clips"), objects=objects or None, task=task
    )
    ref_style = float(load_discriminator(candidate / "disc.pt").style_reward(ref.transitions).mean())
    conf = state.get("config") or {}
    ref_set = reference_set_manifest(
        conf.get("reference_clips"), conf.get("rsi_clips") or (), objects or None, task
    )
    man = write_manifest(
        candidate,
        dst,
        task,
        command,
        extra={
            "style_score_reference": ref_style,
            **{k: fig[k] for k in MANIFEST_EVAL_KEYS},
            "eval_episodes": fig["episodes"],
            "eval_seed": seed,
            "eval_scenes": f"paper ranges (default_task_config), objects {objects or 'fallback'}, full-length episodes, "
            "deterministic",
            "ship_decision": decision,
            "posture": fig["posture"],
            "posture_reference": ref_set["seated_reference"],
            "naturalness": fig.get("naturalness"),
            "reference_set": {
                "file": "reference_set.json",
                "clips": len(ref_set["clips"]),
                "passed": ref_set["passed"],
                "failed": ref_set["failed_clips"],
                "sources": ref_set["sources"],
            },
            "training_eval": state.get("eval"),
            **({"held_start_eval": held_fig} if held_fig else {}),
        },
    )
    (dst / "reference_set.json").write_text(json.dumps(ref_set, indent=1))
    return man


__all__ = [
    "FIXED_EVAL_MIN_EPISODES",
    "SceneError",
    "evaluate_folder",
    "fixed_evaluation",
    "held_start_evaluation",
    "scene_overrides",
    "ship_decision",
    "write_ship_manifest",
]
